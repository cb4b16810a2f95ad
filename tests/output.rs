//! Output and trace files: the exact format, a round trip through the reader, and the check
//! command agreeing with the in-memory validator.

mod common;
use collide::format::{parse_scene, read_trace};
use common::*;
use std::path::Path;

#[test]
fn final_state_round_trips() {
    let dir = tmpdir("roundtrip");
    let input = data("small/random10.in");
    let out = dir.join("final.out");
    collide_ok(&[
        "run",
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "-q",
        "-t",
        "2",
    ]);
    let text = std::fs::read_to_string(&out).unwrap();
    let scene = load(&input);
    assert_eq!(text.lines().count(), scene.n());
    // Each line: step id x y vx vy with exactly 8 decimals; re-read as an input it is the state.
    let mut as_input = format!("{}\n{}\n{}\n0\n", scene.n(), scene.l, scene.r);
    for (i, line) in text.lines().enumerate() {
        let f: Vec<&str> = line.split(' ').collect();
        assert_eq!(f.len(), 6, "{line}");
        assert_eq!(f[0], scene.steps.to_string());
        assert_eq!(f[1], i.to_string());
        for v in &f[2..] {
            let (_, dec) = v.split_once('.').expect("fixed notation");
            assert_eq!(dec.len(), 8, "{line}");
            assert_ne!(*v, "-0.00000000", "negative zero must print as 0.00000000");
        }
        as_input.push_str(&f[1..].join(" "));
        as_input.push('\n');
    }
    let back = parse_scene(Path::new("re-read"), &as_input).unwrap();
    let mut ran = scene.clone();
    collide::run::simulate(
        &mut ran,
        collide::engine::EngineKind::Pinned,
        &cfg(2),
        None,
        false,
    )
    .unwrap();
    for i in 0..scene.n() {
        assert!((back.x[i] - ran.x[i]).abs() <= 5e-9 && (back.vy[i] - ran.vy[i]).abs() <= 5e-9);
    }
}

#[test]
fn trace_holds_every_step_and_checks_valid() {
    let dir = tmpdir("trace");
    let input = data("small/random20.in");
    let trace = dir.join("t.trace");
    collide_ok(&[
        "run",
        input.to_str().unwrap(),
        "--trace",
        trace.to_str().unwrap(),
        "-q",
    ]);
    let scene = load(&input);
    let mut r = read_trace(&trace, &scene).unwrap();
    let mut steps = 0;
    while let Some(st) = r.next_step().unwrap() {
        steps += 1;
        assert_eq!(st.step, steps);
        assert!(st.counts.iter().all(|&c| c == 1));
    }
    assert_eq!(steps, scene.steps);
    let o = collide_ok(&["check", input.to_str().unwrap(), trace.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("valid: 100 steps"));
    // Cut off inside the last step, and after the first: each says where and what is missing.
    let text = std::fs::read_to_string(&trace).unwrap();
    let n = scene.n();
    let lines: Vec<&str> = text.lines().collect();
    for (keep, phrase) in [
        (
            lines.len() - 1,
            format!("ends inside step 100: {} of its {n} lines", n - 1),
        ),
        (n, "ends before step 2 of 100".to_string()),
    ] {
        let cut = dir.join("cut.trace");
        std::fs::write(&cut, lines[..keep].join("\n") + "\n").unwrap();
        let o = collide(&["check", input.to_str().unwrap(), cut.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        let want = format!("cut.trace:{keep}: the trace {phrase}");
        assert!(stderr(&o).contains(&want), "want '{want}': {}", stderr(&o));
    }
}

#[test]
fn failed_run_leaves_no_output() {
    let dir = tmpdir("failed");
    let input = dir.join("jam.in");
    // A disc wider than the box overlaps both walls; moving right it collides with the right
    // wall, but the rule reflects off the left one first (vx = |vx|), so it collides forever.
    std::fs::write(&input, "1\n10\n6\n5\n0 5 5 0.1 0\n").unwrap();
    let out = dir.join("jam.out");
    let tr = dir.join("jam.trace");
    let o = collide(&[
        "run",
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--trace",
        tr.to_str().unwrap(),
        "--max-passes",
        "50",
    ]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert!(!out.exists() && !tr.exists());
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        1,
        "only the input is left"
    );
}

#[test]
fn course_form_prints_the_final_state() {
    let input = data("correctness/corner.in");
    let o = collide_ok(&[input.to_str().unwrap(), "3"]);
    assert_eq!(
        String::from_utf8_lossy(&o.stdout),
        "25 0 7.00000000 7.00000000 1.00000000 1.00000000\n"
    );
}

#[test]
fn generator_is_reproducible() {
    let dir = tmpdir("gen");
    let (a, b) = (dir.join("a.in"), dir.join("b.in"));
    for p in [&a, &b] {
        collide_ok(&[
            "gen",
            "--n",
            "500",
            "--r",
            "2",
            "--density",
            "0.5",
            "--steps",
            "10",
            "--seed",
            "7",
            "--out",
            p.to_str().unwrap(),
        ]);
    }
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let s = load(&a);
    assert_eq!((s.n(), s.r, s.steps), (500, 2.0, 10));
    assert!((s.density() - 0.5).abs() < 0.01);
}

#[test]
fn an_interrupted_run_leaves_nothing_behind() {
    let dir = tmpdir("interrupt");
    let (trace, out) = (dir.join("t.trace"), dir.join("o.out"));
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_collide"))
        .args([
            "run",
            "--preset",
            "rush-100k-0.9",
            "-q",
            "--trace",
            trace.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Interrupted once the trace has its first step, far short of the run's seconds.
    wait_for_output(&dir, "t.trace", 1, 60, "the run traced no step within 60 s");
    let killed = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

/// The task log lists every resolve task of the run, in run order, the same for every thread
/// count; its candidate counts add up to the run's.
#[test]
fn task_log_is_complete_and_thread_count_independent() {
    let dir = tmpdir("tasklog");
    let input = data("standard/10k_density_0.9.in");
    let logs: Vec<String> = [("1", "1"), ("3", "1"), ("1", "2"), ("3", "2")]
        .iter()
        .map(|(t, tiles)| {
            let path = dir.join(format!("tasks{t}-{tiles}.csv"));
            collide_ok(&[
                "run",
                input.to_str().unwrap(),
                "--task-log",
                path.to_str().unwrap(),
                "-q",
                "-t",
                t,
                // Every worker in every step, so 3 workers on 2 cores run as 3.
                "--team",
                "fixed",
                "--tiles",
                tiles,
            ]);
            std::fs::read_to_string(&path).unwrap()
        })
        .collect();
    assert_eq!(
        logs[0], logs[1],
        "the log must not depend on the thread count"
    );
    assert_eq!(logs[2], logs[3], "nor with tiles");
    let scene = load(&input);
    for (log, tiles) in [(&logs[0], 1), (&logs[2], 2)] {
        let mut lines = log.lines();
        assert_eq!(
            lines.next(),
            Some("step,pass,index,sub,row,tile,examined,hits")
        );
        let rows: Vec<Vec<u64>> = lines
            .map(|l| l.split(',').map(|f| f.parse().unwrap()).collect())
            .collect();
        assert_eq!(rows.last().unwrap()[0], scene.steps, "every step is logged");
        // Every (step, pass, sub-pass) lists the same tasks, each row's tiles, once each.
        let n_rows = 1 + rows.iter().map(|r| r[4]).max().unwrap();
        assert_eq!(1 + rows.iter().map(|r| r[5]).max().unwrap(), tiles);
        let mut count = std::collections::BTreeMap::new();
        for r in &rows {
            *count.entry((r[0], r[1], r[2])).or_insert(0u64) += 1;
        }
        assert!(count.values().all(|&c| c == n_rows * tiles));
        assert!(
            rows.iter().map(|r| r[7]).sum::<u64>() > 0,
            "a dense scene collides"
        );
    }
    let refused = collide(&[
        "run",
        input.to_str().unwrap(),
        "--engine",
        "rayon",
        "--task-log",
        dir.join("x.csv").to_str().unwrap(),
    ]);
    assert!(!refused.status.success());
    assert!(stderr(&refused).contains("--engine pinned"));
    assert!(!dir.join("x.csv").exists());
}

/// Rows are counted as helped only when a worker wins a row that is not its own: never with
/// one worker, never without claims.
#[test]
fn helped_rows_are_counted_only_when_claimed_from_another_owner() {
    let dir = tmpdir("helped");
    let input = data("standard/10k_density_0.9.in");
    let helped = |args: &[&str]| -> f64 {
        let json = dir.join("s.json");
        let mut all = vec![
            "run",
            input.to_str().unwrap(),
            "-q",
            "--stats-json",
            json.to_str().unwrap(),
        ];
        all.extend_from_slice(args);
        collide_ok(&all);
        let doc: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        doc["summary"]["helped_rows_mean"].as_f64().unwrap()
    };
    assert_eq!(helped(&["-t", "1"]), 0.0);
    assert_eq!(
        helped(&["-t", "8", "--team", "fixed", "--rows", "cyclic"]),
        0.0
    );
    let stolen = helped(&["-t", "8", "--team", "fixed"]);
    // Two phases (gathering, detection) of at most all 12 supercell rows of this input.
    assert!((0.0..=2.0 * 12.0).contains(&stolen), "{stolen}");
}

/// `collide run ... | head -0`: stdout is closed before the summary is printed. That is no
/// error, and the files the run was asked for are still written.
#[test]
fn a_closed_stdout_is_no_error_and_the_files_are_still_written() {
    let dir = tmpdir("closed-stdout");
    let log = dir.join("tasks.csv");
    let out = dir.join("final.txt");
    let input = data("standard/10k_density_0.7.in");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_collide"))
        .args([
            "run",
            input.to_str().unwrap(),
            "-t",
            "2",
            "--out",
            out.to_str().unwrap(),
            "--task-log",
            log.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Close the read end at once: the run takes far longer than this, so its first write
    // finds the pipe closed.
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        std::fs::read_to_string(&log)
            .unwrap()
            .starts_with("step,pass,")
    );
    assert_eq!(
        std::fs::read_to_string(&out).unwrap().lines().count(),
        10_000
    );
}

/// Every output path of every subcommand is checked before any work, with one rule: the
/// folder that will hold it must exist (and take files), and a file output is not a folder.
/// A 100k-disc run with a typo in `--out` (or `--checkpoint`) fails at once, not at its end.
#[test]
fn every_output_path_is_checked_before_the_run() {
    let dir = tmpdir("out-paths");
    let d = |p: &str| dir.join(p).to_str().unwrap().to_string();
    let missing = d("nofolder/x");
    let scene = d("s.in");
    collide_ok(&[
        "gen",
        "--preset",
        "random-1k",
        "--steps",
        "2",
        "--out",
        &scene,
    ]);
    for option in [
        "--out",
        "--trace",
        "--observe",
        "--stats-json",
        "--task-log",
        "--checkpoint",
    ] {
        let args = [
            "run",
            "--preset",
            "rush-100k-0.9",
            "-t",
            "1",
            option,
            &missing,
        ];
        let t0 = std::time::Instant::now();
        let o = collide(&args);
        assert_eq!(o.status.code(), Some(1), "{option}: {}", stderr(&o));
        assert_eq!(
            stderr(&o).trim(),
            format!(
                "collide: error: cannot write {option} {missing}: the folder {} does not exist",
                d("nofolder")
            )
        );
        assert!(o.stdout.is_empty(), "{option}: no run, no summary");
        // Refused before the 100k scene is even made (the run itself takes seconds).
        assert!(
            t0.elapsed().as_secs_f64() < 1.0,
            "{option}: {:?}",
            t0.elapsed()
        );
        // Onto a folder.
        let o = collide(&["run", &scene, "-q", option, dir.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(1), "{option}");
        assert!(
            stderr(&o).contains("it is a folder; name a file in it"),
            "{}",
            stderr(&o)
        );
    }
    // The other subcommands, by the same rule and message.
    let chart_csv = d("c.csv");
    std::fs::write(&chart_csv, "a,b\n1,2\n2,3\n").unwrap();
    let refused: [&[&str]; 5] = [
        &["gen", "--preset", "random-1k", "--out", &missing],
        &[
            "render",
            &scene,
            "--out",
            &d("nofolder/frames"),
            "--frames",
            "2",
        ],
        &[
            "sweep",
            "experiments/quick.toml",
            "--out",
            &d("nofolder/study"),
        ],
        &[
            "chart",
            &chart_csv,
            "--x",
            "a",
            "--y",
            "b",
            "--out",
            &d("nofolder/c.png"),
        ],
        &["plot", &chart_csv, "--out", &d("nofolder/charts")],
    ];
    for args in refused {
        let o = collide(args);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {}", stderr(&o));
        let err = stderr(&o);
        assert!(
            err.contains("cannot write --out") && err.contains("nofolder does not exist"),
            "{args:?}: {err}"
        );
    }
    // A folder output may be made, one level: render's frames in a new folder of `dir`.
    collide_ok(&[
        "render",
        &scene,
        "--out",
        &d("frames"),
        "--frames",
        "2",
        "--size",
        "64",
    ]);
    assert!(dir.join("frames/run.gif").exists());
    // Nothing was made for the refused ones.
    assert!(!dir.join("nofolder").exists());
}

/// Outputs that are not regular files are written in place, and links are followed: renaming
/// a finished file over `/dev/null` (as root) once made the machine's null device a regular
/// file that later processes read back, and renaming over a link replaced the link.
#[test]
fn devices_pipes_and_links_are_written_through() {
    use std::os::unix::fs::FileTypeExt as _;
    let dir = tmpdir("through");
    let input = data("small/random10.in");
    let run = |out: &Path, more: &[&str]| {
        let mut args = vec!["run", input.to_str().unwrap(), "-q", "-t", "2"];
        args.extend_from_slice(more);
        args.extend_from_slice(&["--out", out.to_str().unwrap()]);
        collide_ok(&args);
    };
    // Every file output at once, into the null device.
    let null = Path::new("/dev/null");
    if null
        .metadata()
        .is_ok_and(|m| m.file_type().is_char_device())
    {
        run(
            null,
            &[
                "--trace",
                "/dev/null",
                "--observe",
                "/dev/null",
                "--stats-json",
                "/dev/null",
            ],
        );
        let m = null.metadata().unwrap();
        assert!(
            m.file_type().is_char_device(),
            "/dev/null is still the device"
        );
    }
    // /dev/stdout sent to a file by the shell: the state goes through the descriptor into
    // that file, beside the summary printed there; a rename over the file (the old way) kept
    // the state and lost the summary.
    let sent = dir.join("sent.out");
    let to_file = std::fs::File::create(&sent).unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_collide"))
        .args([
            "run",
            input.to_str().unwrap(),
            "-t",
            "2",
            "--out",
            "/dev/stdout",
        ])
        .stdout(to_file)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let plain_first = dir.join("plain-first.out");
    run(&plain_first, &[]);
    let (got, state) = (
        std::fs::read_to_string(&sent).unwrap(),
        std::fs::read_to_string(&plain_first).unwrap(),
    );
    assert!(got.contains(&state) && got.contains("wall time"), "{got}");
    // A link to a file: the file it names gets the state and the link stays a link.
    let plain = dir.join("plain.out");
    run(&plain, &[]);
    let real = dir.join("real.out");
    std::fs::write(&real, "old").unwrap();
    let link = dir.join("link.out");
    std::os::unix::fs::symlink(&real, &link).unwrap();
    run(&link, &[]);
    assert!(link.symlink_metadata().unwrap().file_type().is_symlink());
    assert_eq!(
        std::fs::read(&real).unwrap(),
        std::fs::read(&plain).unwrap()
    );
    // A named pipe: a reader gets the whole state, and the pipe stays a pipe.
    let fifo = dir.join("state.fifo");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: a system call on a NUL-terminated path this test owns; it keeps no pointer.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read(fifo).unwrap())
    };
    run(&fifo, &[]);
    assert_eq!(reader.join().unwrap(), std::fs::read(&plain).unwrap());
    assert!(fifo.metadata().unwrap().file_type().is_fifo());
}
