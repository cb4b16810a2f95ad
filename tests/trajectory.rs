//! `--trace FILE.npy` and `--trace FILE.xyz` hold exactly the text trace's states: the NPY read
//! back with an independent reader (npyz), the extended XYZ parsed column by column.

mod common;
use common::*;

fn fixed8(v: f64) -> String {
    let s = format!("{v:.8}");
    if s == "-0.00000000" {
        "0.00000000".into()
    } else {
        s
    }
}

#[test]
fn npy_and_xyz_traces_hold_the_text_trace() {
    let dir = tmpdir("trajectory");
    let (txt, npy, xyz) = (dir.join("t.trace"), dir.join("t.npy"), dir.join("t.xyz"));
    let input = data("small/1k_small.in");
    let input = if input.exists() {
        input
    } else {
        inputs("small")[0].clone()
    };
    let scene = load(&input);
    for p in [&txt, &npy, &xyz] {
        collide_ok(&[
            "run",
            input.to_str().unwrap(),
            "-t",
            "2",
            "-q",
            "--trace",
            p.to_str().unwrap(),
        ]);
    }
    let text = std::fs::read_to_string(&txt).unwrap();
    let want: Vec<Vec<&str>> = text.lines().map(|l| l.split(' ').collect()).collect();
    let (s, n) = (scene.steps as usize, scene.n());
    assert_eq!(want.len(), s * n);

    // NPY: shape (S, N, 4), float64, every value the text trace's after rounding.
    let bytes = std::fs::read(&npy).unwrap();
    let arr = npyz::NpyFile::new(&bytes[..]).unwrap();
    assert_eq!(arr.shape(), &[s as u64, n as u64, 4]);
    assert_eq!(arr.order(), npyz::Order::C);
    let data: Vec<f64> = arr.into_vec().unwrap();
    for (k, row) in want.iter().enumerate() {
        let (step, id) = (k / n + 1, k % n);
        assert_eq!(row[0], step.to_string());
        assert_eq!(row[1], id.to_string());
        for c in 0..4 {
            assert_eq!(
                fixed8(data[k * 4 + c]),
                row[2 + c],
                "step {step} id {id} column {c}"
            );
        }
    }
    // The data starts at a multiple of 64 bytes, as numpy.load(mmap_mode="r") expects.
    assert_eq!((bytes.len() - 8 * s * n * 4) % 64, 0);

    // Extended XYZ: S frames of a count line, a comment line, then N lines.
    let x = std::fs::read_to_string(&xyz).unwrap();
    let mut lines = x.lines();
    for step in 1..=s {
        assert_eq!(lines.next().unwrap(), n.to_string());
        let comment = lines.next().unwrap();
        let l = scene.l;
        assert!(
            comment.contains(&format!("Lattice=\"{l} 0 0 0 {l} 0 0 0 1\"")),
            "{comment}"
        );
        assert!(
            comment.contains("Properties=id:I:1:species:S:1:pos:R:3:velo:R:3:radius:R:1"),
            "{comment}"
        );
        assert!(comment.contains(&format!("Time={step} ")), "{comment}");
        for id in 0..n {
            let f: Vec<&str> = lines.next().unwrap().split(' ').collect();
            let row = &want[(step - 1) * n + id];
            assert_eq!(
                f,
                [
                    row[1],
                    "Ar",
                    row[2],
                    row[3],
                    "0",
                    row[4],
                    row[5],
                    "0",
                    &scene.r.to_string()
                ]
            );
        }
    }
    assert!(lines.next().is_none());
}

#[test]
fn a_failed_run_leaves_no_trajectory() {
    let dir = tmpdir("trajectory-fail");
    let input = jammed_input(&dir, 3);
    for name in ["j.npy", "j.xyz"] {
        let p = dir.join(name);
        let o = collide(&[
            "run",
            input.to_str().unwrap(),
            "-t",
            "2",
            "--trace",
            p.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(3));
        assert!(!p.exists());
    }
    assert!(
        dir.read_dir()
            .unwrap()
            .all(|e| !e.unwrap().file_name().to_string_lossy().contains(".tmp"))
    );
}
