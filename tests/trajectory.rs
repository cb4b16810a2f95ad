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

/// `collide check` reads every trace `collide run` writes (text, `.npy`, `.xyz`) and finds the
/// same verdict in each: valid as written; a changed velocity invalid (exit 4); a cut-off file
/// or a header that is not this scene's refused with the file and what was wrong (exit 2).
#[test]
fn check_reads_every_trace_format_run_writes() {
    let dir = tmpdir("check-formats");
    let input = dir.join("s.in");
    collide_ok(&[
        "gen",
        "--preset",
        "rush-10k-0.7",
        "--n",
        "600",
        "--l",
        "2000",
        "--r",
        "30",
        "--steps",
        "6",
        "--out",
        input.to_str().unwrap(),
    ]);
    let i = input.to_str().unwrap();
    for ext in ["txt", "npy", "xyz"] {
        let tr = dir.join(format!("t.{ext}"));
        let t = tr.to_str().unwrap();
        collide_ok(&["run", i, "-q", "-t", "2", "--trace", t]);
        let o = collide_ok(&["check", i, t]);
        assert!(
            String::from_utf8_lossy(&o.stdout).contains("valid: 6 steps of 600 discs"),
            "{ext}: {}",
            stderr(&o)
        );
        let bytes = std::fs::read(&tr).unwrap();
        // A velocity of the last step changed: the physics no longer follows.
        let bad = dir.join(format!("bad.{ext}"));
        let changed = match ext {
            "npy" => {
                let mut b = bytes.clone();
                let at = b.len() - 32 * 300 + 16;
                b[at..at + 8].copy_from_slice(&77.0f64.to_le_bytes());
                b
            }
            _ => {
                let text = String::from_utf8(bytes.clone()).unwrap();
                let mut lines: Vec<String> = text.lines().map(String::from).collect();
                let k = lines.len() - 300;
                let mut f: Vec<String> = lines[k].split(' ').map(String::from).collect();
                let vx = if ext == "txt" { 4 } else { 5 };
                f[vx] = "77.00000000".into();
                lines[k] = f.join(" ");
                (lines.join("\n") + "\n").into_bytes()
            }
        };
        std::fs::write(&bad, changed).unwrap();
        let o = collide(&["check", i, bad.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(4), "{ext}: {}", stderr(&o));
        // Cut off in the middle of a step.
        let cut = dir.join(format!("cut.{ext}"));
        std::fs::write(&cut, &bytes[..bytes.len() * 3 / 4]).unwrap();
        let o = collide(&["check", i, cut.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{ext}: {}", stderr(&o));
        let e = stderr(&o);
        // The file named, and what was wrong: a short last line, or the end of the records.
        assert!(e.contains(cut.to_str().unwrap()), "{ext}: {e}");
        if ext == "npy" {
            assert!(e.contains("cut off or not this scene's"), "{e}");
        }
    }
    // A .npy of another scene (its N), and a text trace named .npy, are refused by name.
    let other = dir.join("o.in");
    collide_ok(&[
        "gen",
        "--n",
        "500",
        "--steps",
        "6",
        "--out",
        other.to_str().unwrap(),
    ]);
    let e = stderr(&collide(&[
        "check",
        other.to_str().unwrap(),
        dir.join("t.npy").to_str().unwrap(),
    ]));
    assert!(
        e.contains("holds 600 discs a step; the scene has 500"),
        "{e}"
    );
    let fake = dir.join("fake.npy");
    std::fs::copy(dir.join("t.txt"), &fake).unwrap();
    let e = stderr(&collide(&["check", i, fake.to_str().unwrap()]));
    assert!(e.contains("not a NumPy file"), "{e}");
    let _ = std::fs::remove_dir_all(dir);
}
