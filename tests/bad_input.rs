//! Every malformed input is an error that names the file, the line and the problem, exits
//! non-zero without a panic, and leaves no output file behind.

mod common;
use common::*;

/// (name, file text, expected line, a phrase the message must contain)
const CASES: &[(&str, &str, usize, &str)] = &[
    (
        "missing-lines",
        "3\n10\n1\n5\n0 1 1 0 0\n1 3 3 0 0\n",
        6,
        "missing lines",
    ),
    (
        "extra-line",
        "1\n10\n1\n5\n0 1 1 0 0\n0 3 3 0 0\n",
        6,
        "extra line",
    ),
    (
        "short-row",
        "1\n10\n1\n5\n0 1 1 0\n",
        5,
        "expected 5 values",
    ),
    (
        "long-row",
        "1\n10\n1\n5\n0 1 1 0 0 7\n",
        5,
        "expected 5 values",
    ),
    (
        "not-a-number",
        "1\n10\n1\n5\n0 1 abc 0 0\n",
        5,
        "'abc' is not a number",
    ),
    (
        "infinite",
        "1\n10\n1\n5\n0 1 1 inf 0\n",
        5,
        "not a finite number",
    ),
    (
        "nan",
        "1\n10\n1\n5\n0 1 1 0 NaN\n",
        5,
        "not a finite number",
    ),
    (
        "zero-side",
        "1\n0\n1\n5\n0 1 1 0 0\n",
        2,
        "L must be positive",
    ),
    (
        "negative-side",
        "1\n-10\n1\n5\n0 1 1 0 0\n",
        2,
        "L must be positive",
    ),
    (
        "zero-radius",
        "1\n10\n0\n5\n0 1 1 0 0\n",
        3,
        "r must be positive",
    ),
    ("negative-n", "-1\n10\n1\n5\n", 1, "N must not be negative"),
    (
        "negative-steps",
        "1\n10\n1\n-5\n0 1 1 0 0\n",
        4,
        "S must not be negative",
    ),
    ("decimal-n", "1.5\n10\n1\n5\n0 1 1 0 0\n", 1, "expected N"),
    (
        "id-out-of-range",
        "2\n10\n1\n5\n0 1 1 0 0\n2 3 3 0 0\n",
        6,
        "id 2 is out of range",
    ),
    (
        "negative-id",
        "2\n10\n1\n5\n0 1 1 0 0\n-1 3 3 0 0\n",
        6,
        "id -1 is out of range",
    ),
    (
        "repeated-id",
        "2\n10\n1\n5\n1 1 1 0 0\n1 3 3 0 0\n",
        6,
        "id 1 appears twice",
    ),
    (
        "truncated-header",
        "2\n10\n",
        3,
        "ends before the header line for r",
    ),
    ("two-values-header", "2 3\n10\n1\n5\n", 1, "expected only N"),
    ("empty-file", "", 1, "ends before the header line for N"),
    (
        "no-steps-line",
        "2\n10\n1\n",
        4,
        "ends before the header line for S",
    ),
];

#[test]
fn a_byte_order_mark_is_skipped() {
    let dir = tmpdir("bom");
    let input = dir.join("bom.in");
    std::fs::write(&input, "\u{feff}1\n10\n1\n2\n0 5 5 1 0\n").unwrap();
    let o = collide_ok(&[input.to_str().unwrap(), "1"]);
    assert_eq!(
        String::from_utf8_lossy(&o.stdout),
        "2 0 7.00000000 5.00000000 1.00000000 0.00000000\n"
    );
}

#[test]
fn malformed_inputs_name_file_line_and_problem() {
    let dir = tmpdir("bad");
    for &(name, text, line, phrase) in CASES {
        let input = dir.join(format!("{name}.in"));
        std::fs::write(&input, text).unwrap();
        let out = dir.join(format!("{name}.out"));
        let o = collide(&[
            "run",
            input.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "-q",
        ]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{name}: exit code; stderr: {err}");
        let want = format!("{}:{}: ", input.display(), line);
        assert!(
            err.contains(&want),
            "{name}: message must name file and line ({want}): {err}"
        );
        assert!(
            err.contains(phrase),
            "{name}: message must say '{phrase}': {err}"
        );
        assert!(!err.contains("panicked"), "{name}: panicked: {err}");
        assert!(!out.exists(), "{name}: no output may be left behind");
        // The course's form reports the same way.
        let o = collide(&[input.to_str().unwrap(), "2"]);
        assert_eq!(o.status.code(), Some(2), "{name}: course form exit code");
        assert!(stderr(&o).contains(&want));
    }
    assert!(
        std::fs::read_dir(&dir).unwrap().all(|e| !e
            .unwrap()
            .file_name()
            .to_string_lossy()
            .contains(".tmp"))
    );
}

#[test]
fn unreadable_file_is_an_io_error() {
    let o = collide(&["run", "/nonexistent/scene.in", "-q"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("/nonexistent/scene.in"));
    let dir = tmpdir("binary");
    let p = dir.join("bin.in");
    std::fs::write(&p, [0xff, 0xfe, 0x00, 0x31]).unwrap();
    let o = collide(&["run", p.to_str().unwrap(), "-q"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("not text"));
}

#[test]
fn empty_runs_are_legal() {
    let dir = tmpdir("empty");
    for (name, text, lines) in [
        ("n0", "0\n10\n1\n5\n", 0),
        ("s0", "1\n10\n1\n0\n0 5 5 1 1\n", 1),
    ] {
        let input = dir.join(format!("{name}.in"));
        std::fs::write(&input, text).unwrap();
        let out = dir.join(format!("{name}.out"));
        collide_ok(&[
            "run",
            input.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--check",
            "-q",
        ]);
        let text = std::fs::read_to_string(&out).unwrap();
        assert_eq!(text.lines().count(), lines, "{name}");
    }
    let text = std::fs::read_to_string(dir.join("s0.out")).unwrap();
    assert_eq!(text, "0 0 5.00000000 5.00000000 1.00000000 1.00000000\n");
}

#[test]
fn bad_options_are_usage_errors() {
    let input = data("correctness/corner.in");
    let p = input.to_str().unwrap();
    for args in [
        vec!["run", p, "--threads", "0"],
        vec!["run", p, "--supercell", "0"],
        vec!["run", p, "--cell-size", "1"],
        vec!["run", p, "--pin", "fast"],
        vec!["run", p, "--engine", "gpu"],
        vec![p, "zero"],
        vec![p],
        vec!["gen", "--preset", "nope"],
        vec!["gen", "--n", "100000000000", "--r", "1", "--l", "10"],
    ] {
        let o = collide(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(!stderr(&o).contains("panicked"));
    }
    // The course's form without its thread count says what is missing.
    assert!(stderr(&collide(&[p])).contains("needs a thread count"));
    assert!(stderr(&collide(&["run", p, "--group-width", "0"])).contains("--group-width"));
}

/// Hints point the right way: each mistake a new user makes gets a message that says what
/// to type instead, not a parser's tip that fails when followed.
#[test]
fn hints_point_the_right_way() {
    let input = data("correctness/corner.in");
    let p = input.to_str().unwrap();
    let err = |args: &[&str]| {
        let o = collide(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        stderr(&o)
    };
    // Any thread count reaches the range check.
    for t in [
        &["-t", "-1"][..],
        &["--threads=-1"],
        &["-t", "0"],
        &["-t", "5000"],
    ] {
        let mut args = vec!["run", p];
        args.extend_from_slice(t);
        let e = err(&args);
        assert!(e.contains("must be between 1 and 1024"), "{t:?}: {e}");
        assert!(
            !e.contains("-- -1") && !e.contains("invalid digit"),
            "{t:?}: {e}"
        );
    }
    assert!(err(&["run", p, "-t", "two"]).contains("not a whole number"));
    // The course's form: no options, and its own message for every bad count.
    let e = err(&[p, "2", "-q"]);
    assert!(
        e.contains("takes no options") && e.contains(&format!("collide run {p} -t 2 -q")),
        "{e}"
    );
    // A word past the thread count is not carried into the hint, which would fail too.
    let e = err(&[p, "2", "3"]);
    assert!(
        e.contains("'3' is one too many") && !e.contains("-t 2 3"),
        "{e}"
    );
    // A negative value reaches the option's own rule, not clap's `-- -1`.
    let e = err(&["run", p, "--tolerance", "-1"]);
    assert!(
        e.contains("--tolerance must be a non-negative number, not -1") && !e.contains("-- -1"),
        "{e}"
    );
    for t in ["0", "-2", "x"] {
        let e = err(&[p, t]);
        assert!(
            e.contains("NUM_THREADS must be a whole number between 1 and 1024"),
            "{e}"
        );
    }
    // An unknown preset names the families too; a family's name says the rule it broke.
    let e = err(&["run", "--preset", "rush10k"]);
    assert!(e.contains("rush-N-D") && e.contains("gas-N-ETA"), "{e}");
    let e = err(&["run", "--preset", "rush-10"]);
    assert!(e.contains("rush-N-D takes N 10k, 100k, 1m or 10m"), "{e}");
    let e = err(&["gen", "--preset", "gas-400-0.9"]);
    assert!(
        e.contains("takes ETA above 0 and up to 0.85 (asked 0.9)"),
        "{e}"
    );
    let e = err(&["gen", "--preset", "random-100k-1.2"]);
    assert!(e.contains("takes D above 0 and below 1 (asked 1.2)"), "{e}");
    // Scenes that cannot exist are refused before any file is written; one past close packing
    // is made, with a warning.
    let dir = tmpdir("gen-limits");
    let out = dir.join("x.in");
    let o = out.to_str().unwrap();
    for (args, says) in [
        (
            &["--n", "100", "--l", "100", "--r", "20"][..],
            "more disc than box",
        ),
        (&["--n", "10", "--l", "10", "--r", "20"][..], "need 2r < L"),
        (&["--n", "10", "--l", "10", "--r", "5"][..], "need 2r < L"),
        (&["--density", "5"][..], "have density 5.027 "),
    ] {
        let mut all = vec!["gen", "--out", o];
        all.extend_from_slice(args);
        let e = err(&all);
        assert!(e.contains(says), "{args:?}: {e}");
        assert!(!out.exists(), "{args:?} left {o}");
    }
    let g = collide_ok(&[
        "gen",
        "--n",
        "2000",
        "--r",
        "10",
        "--density",
        "0.95",
        "--out",
        o,
    ]);
    assert!(
        stderr(&g).contains("past close packing (0.9069)"),
        "{}",
        stderr(&g)
    );
    assert!(out.exists());
    let g = collide_ok(&["gen", "--preset", "rush-10k-0.9", "--out", o]);
    assert!(!stderr(&g).contains("warning"), "{}", stderr(&g));
    // A missing file says so in words.
    let o = collide(&["run", "/nonexistent/scene.in"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("/nonexistent/scene.in: no such file or folder")
            && !stderr(&o).contains("os error"),
        "{}",
        stderr(&o)
    );
    // An exact run's summary does not offer --check, which that engine refuses.
    let dir = tmpdir("hints");
    let gas = dir.join("gas.in");
    collide_ok(&[
        "gen",
        "--preset",
        "gas-1k-0.3",
        "--steps",
        "2",
        "--out",
        gas.to_str().unwrap(),
    ]);
    let o = collide_ok(&["run", gas.to_str().unwrap(), "--engine", "exact"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("validation: does not apply") && !out.contains("add --check"),
        "{out}"
    );
}

#[test]
fn a_pin_list_naming_a_cpu_past_linux_s_ids_is_refused() {
    let input = data("correctness/corner.in");
    let o = collide(&[
        "run",
        input.to_str().unwrap(),
        "-t",
        "2",
        "--pin",
        "0,100000",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("CPU 100000 is past the largest CPU id Linux allows"),
        "{}",
        stderr(&o)
    );
    assert!(o.stdout.is_empty());
}
