//! Any input, endless or huge, ends with a clear error (or a result) in memory that follows
//! the N it declares: scenes, traces and study files, from `/dev/zero`, `/dev/urandom`,
//! files that declare far more discs than they hold, and endless blank lines. And property
//! tests: arbitrary bytes into every reader never panic and never hang.

mod common;
use collide::format::{parse_scene, parse_scene_by_lines, read_trace};
use collide::physics::scene::Scene;
use common::*;
use proptest::prelude::*;
use std::path::Path;

/// Peak resident memory of a child process, from `/usr/bin/time` where it exists.
fn peak_kb(args: &[&str]) -> (std::process::Output, Option<u64>) {
    let time = Path::new("/usr/bin/time");
    if !time.exists() {
        return (collide(args), None);
    }
    let o = std::process::Command::new(time)
        .args(["-f", "PEAK %M"])
        .arg(env!("CARGO_BIN_EXE_collide"))
        .args(args)
        .output()
        .unwrap();
    let kb = String::from_utf8_lossy(&o.stderr)
        .lines()
        .find_map(|l| l.strip_prefix("PEAK ").and_then(|v| v.trim().parse().ok()));
    (o, kb)
}

#[test]
fn endless_and_huge_inputs_end_with_an_error_in_little_memory() {
    let dir = tmpdir("bounded");
    let big = dir.join("big.in");
    std::fs::write(&big, "2000000000\n10\n1\n3\n0 1 1 1 1\n").unwrap();
    let blank = dir.join("blank.in");
    std::fs::write(&blank, format!("5\n10\n1\n3\n{}", "\n".repeat(200_000))).unwrap();
    let study = dir.join("huge.toml");
    std::fs::write(&study, format!("name = \"x\"\n# {}\n", "y".repeat(2 << 20))).unwrap();
    // A checkpoint declaring a billion discs, with 3000 lines that follow.
    let ckpt = dir.join("huge.ckpt");
    let mut text = String::from(
        "collide-checkpoint 2\n999999999 100 1 10\nstep 1\ntolerance 3e7ad7f29abcaf48\nprecision f64\nskin 0000000000000000\n",
    );
    for i in 0..3000 {
        text.push_str(&format!(
            "{i} 4014000000000000 4014000000000000 0000000000000000 0000000000000000\n"
        ));
    }
    std::fs::write(&ckpt, text).unwrap();
    let small = dir.join("ok.in");
    std::fs::write(&small, "1\n10\n1\n3\n0 5 5 0 0\n").unwrap();
    let (s1, s2) = (
        dir.join("s").to_str().unwrap().to_string(),
        dir.join("s2").to_str().unwrap().to_string(),
    );
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["run", "/dev/zero"],
            "/dev/zero:1: line longer than 4096 bytes",
        ),
        (
            vec!["run", "/dev/urandom"],
            "/dev/urandom:1: the file is not text",
        ),
        (vec!["/dev/zero", "2"], "/dev/zero:1: line longer"),
        (vec!["run", big.to_str().unwrap()], "the file has only 1"),
        (
            vec!["run", ckpt.to_str().unwrap()],
            "huge.ckpt: the checkpoint declares 999999999 discs but ends after 3000 of them",
        ),
        (vec!["run", blank.to_str().unwrap()], "blank lines"),
        (
            vec!["check", small.to_str().unwrap(), "/dev/zero"],
            "/dev/zero:1: line longer",
        ),
        (
            vec!["sweep", "/dev/zero", "--out", &s1],
            "at most 1048576 bytes",
        ),
        (
            vec!["sweep", study.to_str().unwrap(), "--out", &s2],
            "at most 1048576 bytes",
        ),
    ];
    for (args, msg) in cases {
        let (o, kb) = peak_kb(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        // Random bytes start with a short line of ASCII now and then (a newline one time in
        // 256, a control character and a newline): then that line is read as text, and saying
        // what it holds is as right as "not text".
        let random_blank = args.contains(&"/dev/urandom")
            && stderr(&o).contains("/dev/urandom:1: expected N, the number of discs");
        assert!(
            stderr(&o).contains(msg) || random_blank,
            "{args:?}: {}",
            stderr(&o)
        );
        // A few MB for the program itself; nothing that grows with the input.
        if let Some(kb) = kb {
            assert!(kb < 64 * 1024, "{args:?} peaked at {kb} KB");
        }
    }
}

#[test]
fn a_trace_step_of_endless_lines_is_refused() {
    let dir = tmpdir("bounded-trace");
    let input = dir.join("two.in");
    std::fs::write(&input, "2\n10\n1\n1\n0 2 2 0 0\n1 6 6 0 0\n").unwrap();
    let trace = dir.join("t.trace");
    let line = "1 0 2.00000000 2.00000000 0.00000000 0.00000000\n";
    std::fs::write(&trace, line.repeat(1000)).unwrap();
    let o = collide(&["check", input.to_str().unwrap(), trace.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("t.trace:69: step 1 has more than 68 lines (N = 2)"),
        "{}",
        stderr(&o)
    );
}

fn scene_text_strategy() -> impl Strategy<Value = Vec<u8>> {
    // Near-valid scenes mutated, and plain garbage: most failures live next to valid input.
    let valid = "3\n100\n2\n4\n0 10 10 1 0\n2 50 50 -1 0.5\n1 90 90 0 -2\n";
    prop_oneof![
        proptest::collection::vec(any::<u8>(), 0..400),
        (proptest::collection::vec((0usize..80, any::<u8>()), 0..6)).prop_map(move |edits| {
            let mut b = valid.as_bytes().to_vec();
            for (at, byte) in edits {
                let at = at.min(b.len());
                if byte % 3 == 0 && at < b.len() {
                    b.remove(at);
                } else {
                    b.insert(at, byte);
                }
            }
            b
        }),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    /// The scene reader: a scene or an error with a line inside the input, never a panic.
    #[test]
    fn the_scene_reader_never_panics(bytes in scene_text_strategy()) {
        let text = String::from_utf8_lossy(&bytes);
        match parse_scene(Path::new("fuzz.in"), &text) {
            Ok(s) => prop_assert!(s.x.iter().chain(&s.vx).all(|v| v.is_finite())),
            Err(e) => {
                let msg = e.to_string();
                prop_assert!(msg.starts_with("fuzz.in:"), "{}", msg);
                prop_assert_eq!(e.exit_code(), 2);
            }
        }
    }

    /// The bulk reader (`format::bulk`) and the line-by-line reader agree on every input: the
    /// same scene, bit for bit, or the same error.
    #[test]
    fn the_bulk_reader_is_the_line_reader(bytes in scene_text_strategy(), crlf in any::<bool>(), pad in "[ \t]{0,3}") {
        let mut text = String::from_utf8_lossy(&bytes).into_owned();
        if crlf {
            text = text.replace('\n', "\r\n");
        }
        text = text.replace(' ', &format!(" {pad}"));
        let (a, b) = (parse_scene(Path::new("f.in"), &text), parse_scene_by_lines(Path::new("f.in"), &text));
        match (a, b) {
            (Ok(a), Ok(b)) => {
                let bits = |s: &collide::physics::scene::Scene| -> Vec<u64> {
                    s.x.iter().chain(&s.y).chain(&s.vx).chain(&s.vy).map(|v| v.to_bits()).collect()
                };
                prop_assert_eq!((a.l, a.r, a.steps), (b.l, b.r, b.steps));
                prop_assert_eq!(bits(&a), bits(&b));
            }
            (Err(a), Err(b)) => prop_assert_eq!(a.to_string(), b.to_string()),
            (a, b) => prop_assert!(false, "bulk {:?} against lines {:?}", a.map(|s| s.n()), b.map(|s| s.n())),
        }
    }

    /// The trace reader on arbitrary bytes: steps or an error, never a panic, and it ends.
    #[test]
    fn the_trace_reader_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..600), lines in proptest::collection::vec("[0-9 .\\-]{0,60}", 0..12)) {
        let dir = std::env::temp_dir().join(format!("collide-fuzz-trace-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(format!("t{}.trace", bytes.len() * 31 + lines.len()));
        let mut data = lines.join("\n").into_bytes();
        data.extend_from_slice(&bytes);
        std::fs::write(&p, &data).unwrap();
        let mut input = Scene::new(10.0, 1.0, 3);
        input.push(2.0, 2.0, 0.0, 0.0);
        input.push(6.0, 6.0, 0.0, 0.0);
        let mut r = read_trace(&p, &input).unwrap();
        let mut steps = 0;
        while let Ok(Some(_)) = r.next_step() {
            steps += 1;
            prop_assert!(steps <= 3);
        }
    }

    /// The checkpoint reader on a valid head and arbitrary disc lines: a state or an error
    /// naming the file, never a panic.
    #[test]
    fn the_checkpoint_reader_never_panics(n in 0usize..5, lines in proptest::collection::vec("[0-9a-f ]{0,90}", 0..7), tail in proptest::collection::vec(any::<u8>(), 0..80)) {
        let dir = std::env::temp_dir().join(format!("collide-fuzz-ckpt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(format!("c{}-{}.ckpt", n, lines.len() * 97 + tail.len()));
        let mut data = format!(
            "collide-checkpoint 2\n{n} 100 1 10\nstep 1\ntolerance 3e7ad7f29abcaf48\nprecision f64\nskin 0000000000000000\n{}",
            lines.join("\n")
        ).into_bytes();
        data.extend_from_slice(&tail);
        std::fs::write(&p, &data).unwrap();
        match collide::format::checkpoint::read_checkpoint(&p) {
            Ok((s, r)) => {
                prop_assert_eq!(s.n(), n);
                prop_assert_eq!(r.order.len(), n);
            }
            Err(e) => prop_assert!(e.to_string().contains(".ckpt"), "{}", e),
        }
    }

    /// The study parser on arbitrary text: a study or an error naming the file.
    #[test]
    fn the_study_parser_never_panics(text in "[a-z_=\\[\\]\"0-9, .\\n#:-]{0,300}") {
        let dir = std::env::temp_dir().join(format!("collide-fuzz-study-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(format!("s{}.toml", text.len()));
        std::fs::write(&p, &text).unwrap();
        if let Err(e) = collide_lab::experiment::study::Study::load(&p) {
            prop_assert!(e.to_string().contains(".toml"), "{}", e);
        }
    }
}

/// Every course input, read from its file (the bulk path) and line by line: the same scene.
#[test]
fn the_course_inputs_read_the_same_both_ways() {
    let mut files = 0;
    for dir in ["small", "standard", "correctness"] {
        for entry in std::fs::read_dir(data(dir)).unwrap() {
            let path = entry.unwrap().path();
            let text = std::fs::read_to_string(&path).unwrap();
            let a = collide::format::read_scene(&path).unwrap();
            let b = parse_scene_by_lines(&path, &text).unwrap();
            let bits = |s: &Scene| -> Vec<u64> {
                s.x.iter()
                    .chain(&s.y)
                    .chain(&s.vx)
                    .chain(&s.vy)
                    .map(|v| v.to_bits())
                    .collect()
            };
            assert_eq!(bits(&a), bits(&b), "{}", path.display());
            files += 1;
        }
    }
    assert!(files >= 10, "{files} course inputs found");
}
