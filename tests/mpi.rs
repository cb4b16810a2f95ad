//! The MPI engine under `mpirun`: byte-identical to the pinned engine at every P and T, on
//! scenes made to stress the decomposition, and every failure ends every rank, never hangs.
//!
//! Built only with `--features mpi`; `.ci/run` runs it as
//! `cargo test --release --features mpi --test mpi`. Each `mpirun` is bounded by `timeout`, so
//! a hang fails the test instead of stalling CI.
#![cfg(feature = "mpi")]

mod common;
use collide::physics::scene::Scene;
use collide::physics::scenegen::{GenParams, generate, scene_text};
use common::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// `mpirun -n ranks collide args...`, oversubscribed (this machine has 2 cores), as root if
/// need be, and killed after 120 s.
fn mpirun(ranks: usize, args: &[&str]) -> Output {
    Command::new("timeout")
        .args(["-s", "KILL", "120", "mpirun", "--oversubscribe", "-n"])
        .arg(ranks.to_string())
        .arg(env!("CARGO_BIN_EXE_collide"))
        .args(args)
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .output()
        .expect("mpirun runs (install openmpi-bin)")
}

fn write_scene(dir: &Path, name: &str, s: &Scene) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, scene_text(s)).unwrap();
    p
}

/// The pinned engine's final state and trace, then the MPI engine's at each (P, T): all must
/// be the same bytes.
fn same_bits(dir: &Path, input: &Path, extra: &[&str], runs: &[(usize, usize)]) {
    let i = input.to_str().unwrap();
    let (out, trace) = (dir.join("pinned.out"), dir.join("pinned.trace"));
    let mut args = vec![
        "run",
        i,
        "-t",
        "2",
        "-q",
        "--out",
        out.to_str().unwrap(),
        "--trace",
        trace.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    collide_ok(&args);
    let want = (std::fs::read(&out).unwrap(), std::fs::read(&trace).unwrap());
    for &(p, t) in runs {
        let (mo, mt) = (
            dir.join(format!("mpi-{p}x{t}.out")),
            dir.join(format!("mpi-{p}x{t}.tr")),
        );
        let ts = t.to_string();
        let mut args = vec![
            "run",
            i,
            "--engine",
            "mpi",
            "-t",
            &ts,
            "-q",
            "--out",
            mo.to_str().unwrap(),
            "--trace",
            mt.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = mpirun(p, &args);
        assert!(o.status.success(), "P = {p}, T = {t}: {}", stderr(&o));
        assert!(
            std::fs::read(&mo).unwrap() == want.0,
            "{}: final state differs at P = {p}, T = {t}",
            i
        );
        assert!(
            std::fs::read(&mt).unwrap() == want.1,
            "{}: trace differs at P = {p}, T = {t}",
            i
        );
    }
}

const ALL: [(usize, usize); 8] = [
    (1, 1),
    (1, 2),
    (2, 1),
    (2, 2),
    (3, 1),
    (3, 2),
    (4, 1),
    (4, 2),
];

#[test]
fn corner_rush_is_byte_identical_at_every_rank_and_thread_count() {
    // Discs pile into the top-right corner: they cross strips every step, and the pile's
    // collisions run across strip edges.
    let dir = tmpdir("mpi-rush");
    let s = generate(&GenParams {
        n: 3000,
        l: 3000,
        r: 25,
        steps: 40,
        vmin: 2.0,
        vmax: 5.0,
        seed: 3,
    });
    let input = write_scene(&dir, "rush.in", &s);
    same_bits(&dir, &input, &[], &ALL);
}

#[test]
fn discs_crossing_several_strips_in_one_step_and_leaving_the_box() {
    // Velocities up to a third of the box per step: a disc may skip every strip between its
    // old and its new one, or land outside the box (it then belongs to its edge cell's strip).
    let dir = tmpdir("mpi-fast");
    let s = generate(&GenParams {
        n: 1500,
        l: 2000,
        r: 10,
        steps: 30,
        vmin: -700.0,
        vmax: 700.0,
        seed: 5,
    });
    let input = write_scene(&dir, "fast.in", &s);
    same_bits(&dir, &input, &[], &[(2, 1), (3, 2), (4, 1)]);
}

#[test]
fn empty_strips_walls_at_strip_edges_and_idle_ranks() {
    // Discs only in a band along the left wall, low in the box: most strips hold nothing,
    // and the wall discs sit in every edge row between strips.
    let dir = tmpdir("mpi-band");
    let mut s = Scene::new(4000.0, 20.0, 30);
    for k in 0..600 {
        let (col, row) = ((k % 6) as f64, (k / 6) as f64);
        s.push(
            21.0 + 41.0 * col,
            21.0 + 41.0 * row,
            -1.5 + 0.01 * (k % 7) as f64,
            0.5 - 0.02 * (k % 5) as f64,
        );
    }
    let input = write_scene(&dir, "band.in", &s);
    same_bits(&dir, &input, &[], &[(2, 1), (3, 1), (4, 2)]);
    // A box of two supercell rows on four ranks: two ranks stay idle, and say so.
    let small = generate(&GenParams {
        n: 200,
        l: 400,
        r: 5,
        steps: 20,
        vmin: -2.0,
        vmax: 2.0,
        seed: 9,
    });
    let input = write_scene(&dir, "small.in", &small);
    same_bits(&dir, &input, &["--supercell", "16"], &[(4, 1)]);
    let o = mpirun(
        4,
        &[
            "run",
            input.to_str().unwrap(),
            "--engine",
            "mpi",
            "-t",
            "1",
            "--supercell",
            "16",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("stay idle"), "{}", stderr(&o));
}

#[test]
fn precision_strategies_sweeps_and_fixed_strips_keep_the_bits() {
    let dir = tmpdir("mpi-options");
    let s = generate(&GenParams {
        n: 2000,
        l: 2400,
        r: 25,
        steps: 25,
        vmin: 2.0,
        vmax: 5.0,
        seed: 11,
    });
    let input = write_scene(&dir, "rush.in", &s);
    for extra in [
        &["--precision", "f32"][..],
        &["--strategy", "cell"][..],
        &["--strategy", "rows", "--supercell", "4"][..],
        &["--sweep", "alternate"][..],
        &["--strips", "fixed"][..],
        &[
            "--strips",
            "balance",
            "--balance-every",
            "1",
            "--balance-threshold",
            "1.0",
        ][..],
        &["--no-shortcut", "reuse-bins,skip-quiet,edge-walls"][..],
    ] {
        same_bits(&dir, &input, extra, &[(3, 1), (2, 2)]);
    }
}

#[test]
fn check_and_stats_run_on_rank_0_and_report_every_rank() {
    let dir = tmpdir("mpi-stats");
    let s = generate(&GenParams {
        n: 2000,
        l: 2400,
        r: 25,
        steps: 20,
        vmin: 2.0,
        vmax: 5.0,
        seed: 2,
    });
    let input = write_scene(&dir, "rush.in", &s);
    let json = dir.join("stats.json");
    let o = mpirun(
        3,
        &[
            "run",
            input.to_str().unwrap(),
            "--engine",
            "mpi",
            "-t",
            "1",
            "--check",
            "--stats-json",
            json.to_str().unwrap(),
            "--show-pinning",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("validation: every step valid"), "{text}");
    for r in 0..3 {
        assert!(text.contains(&format!("rank {r}: rows")), "{text}");
    }
    assert!(
        text.contains("neighbour exchanges:") && text.contains("CPU set"),
        "{text}"
    );
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let ranks = doc["summary"]["ranks"].as_array().unwrap();
    assert_eq!(ranks.len(), 3);
    // The middle rank has two neighbours, the outer ones one: it sends the most messages.
    let msgs: Vec<f64> = ranks
        .iter()
        .map(|r| r["messages_per_step"].as_f64().unwrap())
        .collect();
    assert!(
        msgs.iter().all(|&m| m > 0.0) && msgs[1] > msgs[0],
        "{msgs:?}"
    );
    assert!(ranks[1]["exchange"]["p99_us"].as_f64().unwrap() > 0.0);
    // Rank 0 keeps the lead's per-step records, over every rank: the pinned engine's passes,
    // pairs, collisions and candidates examined, step for step.
    let pinned_json = dir.join("pinned.json");
    collide_ok(&[
        "run",
        input.to_str().unwrap(),
        "-t",
        "2",
        "-q",
        "--stats-json",
        pinned_json.to_str().unwrap(),
    ]);
    let pinned: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&pinned_json).unwrap()).unwrap();
    let (mine, theirs) = (
        doc["steps"].as_array().unwrap(),
        pinned["steps"].as_array().unwrap(),
    );
    assert_eq!(mine.len(), 20);
    for (m, p) in mine.iter().zip(theirs) {
        for k in ["step", "passes", "pairs", "collisions", "examined"] {
            assert_eq!(m[k], p[k], "{k}: {m} against {p}");
        }
        let (em, ep) = (m["energy"].as_f64().unwrap(), p["energy"].as_f64().unwrap());
        assert!((em - ep).abs() <= 1e-9 * ep, "energy {em} against {ep}");
    }
}

/// `--stats` under MPI counts what the pinned engine counts, step for step, with more than one
/// thread a rank too: the lead runs the edge rows of every worker's block, and their work
/// counts (it was lost at `-t 2` and more, and the strips' balance weighed those rows empty).
#[test]
fn stats_equal_the_pinned_engines_at_every_thread_count() {
    let dir = tmpdir("mpi-stats-threads");
    let s = generate(&GenParams {
        n: 3000,
        l: 2600,
        r: 22,
        steps: 12,
        vmin: 2.0,
        vmax: 5.0,
        seed: 5,
    });
    let input = write_scene(&dir, "rush.in", &s);
    let steps = |json: &Path| -> Vec<serde_json::Value> {
        let doc: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap();
        doc["steps"].as_array().unwrap().clone()
    };
    let pinned_json = dir.join("pinned.json");
    collide_ok(&[
        "run",
        input.to_str().unwrap(),
        "-t",
        "1",
        "-q",
        "--stats-json",
        pinned_json.to_str().unwrap(),
    ]);
    let theirs = steps(&pinned_json);
    for ranks in [2, 3] {
        for threads in ["1", "2", "3"] {
            let json = dir.join(format!("mpi-{ranks}-{threads}.json"));
            let o = mpirun(
                ranks,
                &[
                    "run",
                    input.to_str().unwrap(),
                    "--engine",
                    "mpi",
                    "-t",
                    threads,
                    "-q",
                    "--stats-json",
                    json.to_str().unwrap(),
                ],
            );
            assert!(o.status.success(), "{}", stderr(&o));
            let mine = steps(&json);
            assert_eq!(mine.len(), theirs.len());
            for (m, p) in mine.iter().zip(&theirs) {
                for k in [
                    "step",
                    "passes",
                    "pairs",
                    "collisions",
                    "examined",
                    "energy",
                    "max_speed",
                ] {
                    assert_eq!(
                        m[k], p[k],
                        "P = {ranks} x T = {threads}, {k}: {m} against {p}"
                    );
                }
            }
        }
    }
}

#[test]
fn every_failure_ends_every_rank_with_the_same_message_and_code() {
    let dir = tmpdir("mpi-faults");
    // Bad input: exit 2 with the file and line, from rank 0's reading, on every rank.
    let bad = dir.join("bad.in");
    std::fs::write(&bad, "2\n10\n1\n5\n0 1 2 3 4\n0 5 6 7 8\n").unwrap();
    let o = mpirun(
        3,
        &["run", bad.to_str().unwrap(), "--engine", "mpi", "-t", "1"],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("bad.in:6: id 0 appears twice"),
        "{}",
        stderr(&o)
    );
    // Each rank's line is written whole: ranks' pieces once interleaved into
    // "collide: error: collide: error: ...".
    assert!(
        !stderr(&o).contains("error: collide: error"),
        "{}",
        stderr(&o)
    );
    // An output that cannot be written: refused before any rank starts (exit 1).
    let s = generate(&GenParams {
        n: 500,
        l: 800,
        r: 10,
        steps: 5,
        vmin: 2.0,
        vmax: 5.0,
        seed: 1,
    });
    let input = write_scene(&dir, "ok.in", &s);
    let nowhere = dir.join("no/such/dir/out.txt");
    let o = mpirun(
        2,
        &[
            "run",
            input.to_str().unwrap(),
            "--engine",
            "mpi",
            "-t",
            "1",
            "--out",
            nowhere.to_str().unwrap(),
        ],
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("out.txt"), "{}", stderr(&o));
    // A jammed step: every rank's governor sees the same global counts and stops (exit 3).
    let jam = generate(&GenParams {
        n: 300,
        l: 10,
        r: 2,
        steps: 5,
        vmin: -0.5,
        vmax: 0.5,
        seed: 1,
    });
    let input = write_scene(&dir, "jam.in", &jam);
    let o = mpirun(
        2,
        &[
            "run",
            input.to_str().unwrap(),
            "--engine",
            "mpi",
            "-t",
            "1",
            "--supercell",
            "1",
        ],
    );
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert!(stderr(&o).contains("did not converge"), "{}", stderr(&o));
    // A strategy the strips cannot hold: a usage error on every rank.
    let o = mpirun(
        2,
        &[
            "run",
            input.to_str().unwrap(),
            "--engine",
            "mpi",
            "--strategy",
            "components",
        ],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        dir.read_dir()
            .unwrap()
            .all(|e| !e.unwrap().file_name().to_string_lossy().contains(".tmp"))
    );
}

#[test]
fn an_interrupt_ends_the_job_without_leaving_output() {
    let dir = tmpdir("mpi-interrupt");
    let s = generate(&GenParams {
        n: 20_000,
        l: 6000,
        r: 18,
        steps: 100_000,
        vmin: 2.0,
        vmax: 5.0,
        seed: 4,
    });
    let input = write_scene(&dir, "long.in", &s);
    let trace = dir.join("long.trace");
    // mpirun turns the SIGINT into SIGTERM for the ranks, then SIGKILL after a grace period
    // (1 s by default); a loaded machine (the other tests run beside this one) can take longer
    // than that to schedule a rank's handler, so the test gives it 10 s.
    let mut child = Command::new("mpirun")
        .args([
            "--oversubscribe",
            "--mca",
            "odls_base_sigkill_timeout",
            "10",
            "-n",
            "2",
        ])
        .arg(env!("CARGO_BIN_EXE_collide"))
        .args([
            "run",
            input.to_str().unwrap(),
            "--engine",
            "mpi",
            "-t",
            "1",
            "--trace",
            trace.to_str().unwrap(),
        ])
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Interrupted once rank 0 has traced a step: the job is under way.
    let name = trace.file_name().unwrap().to_string_lossy().into_owned();
    wait_for_output(&dir, &name, 1, 60, "the MPI job traced no step within 60 s");
    // SIGINT to this job's mpirun (as Ctrl-C would); it passes it on to the ranks.
    let _ = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
    let status = wait_within(
        &mut child,
        60,
        "the interrupted job did not end within 60 s",
    );
    assert!(
        !status.success(),
        "an interrupted job must not report success"
    );
    assert!(
        !trace.exists(),
        "an interrupted run leaves no trace under the asked-for name"
    );
    assert!(
        dir.read_dir()
            .unwrap()
            .all(|e| !e.unwrap().file_name().to_string_lossy().contains(".tmp"))
    );
}

#[test]
fn a_sweep_launches_mpirun_for_each_rank_count_and_records_it() {
    let dir = tmpdir("mpi-sweep");
    let study = dir.join("study.toml");
    std::fs::write(
        &study,
        "name = \"mpi-quick\"\ninputs = [\"preset:random-1k\"]\nsteps = 10\nengines = [\"pinned\", \"mpi\"]\n\
         ranks = [1, 2, 3]\nthreads = [1]\nreps = 1\nwarmup = 0\nmpirun_args = [\"--oversubscribe\"]\n",
    )
    .unwrap();
    let out = dir.join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_collide"))
        .args([
            "sweep",
            study.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ])
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let head: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    let mpi: Vec<&Vec<&str>> = rows.iter().filter(|r| r[col("engine")] == "mpi").collect();
    let ranks: Vec<&str> = mpi.iter().map(|r| r[col("ranks")]).collect();
    assert_eq!(ranks, ["1", "2", "3"], "{csv}");
    assert!(
        mpi.iter().all(|r| r[col("mpi_library")].contains("MPI")),
        "{csv}"
    );
    assert_eq!(rows.len(), 4, "{csv}");
}

#[test]
fn a_checkpoint_of_one_rank_count_continues_on_another() {
    let dir = tmpdir("mpi-checkpoint");
    let s = generate(&GenParams {
        n: 2500,
        l: 2600,
        r: 24,
        steps: 24,
        vmin: 2.0,
        vmax: 5.0,
        seed: 21,
    });
    let input = write_scene(&dir, "rush.in", &s);
    let i = input.to_str().unwrap();
    let full = dir.join("full.out");
    collide_ok(&["run", i, "-t", "2", "-q", "--out", full.to_str().unwrap()]);
    let want = std::fs::read(&full).unwrap();
    // Saved by 2 ranks after step 16 (the only multiple of 16 up to 24), continued by 3 ranks
    // x 2 threads, and by the pinned engine; and saved by the pinned engine, continued by 4.
    let ck = dir.join("mpi.ck");
    let o = mpirun(
        2,
        &[
            "run",
            i,
            "--engine",
            "mpi",
            "-t",
            "1",
            "-q",
            "--checkpoint",
            ck.to_str().unwrap(),
            "--every",
            "16",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let out = dir.join("cont.out");
    let o = mpirun(
        3,
        &[
            "run",
            ck.to_str().unwrap(),
            "--engine",
            "mpi",
            "-t",
            "2",
            "-q",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        std::fs::read(&out).unwrap() == want,
        "mpi 2 ranks, then 3 ranks"
    );
    collide_ok(&[
        "run",
        ck.to_str().unwrap(),
        "-t",
        "3",
        "-q",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        std::fs::read(&out).unwrap() == want,
        "mpi 2 ranks, then pinned"
    );
    let ck2 = dir.join("pinned.ck");
    collide_ok(&[
        "run",
        i,
        "-t",
        "2",
        "-q",
        "--checkpoint",
        ck2.to_str().unwrap(),
        "--every",
        "10",
    ]);
    let o = mpirun(
        4,
        &[
            "run",
            ck2.to_str().unwrap(),
            "--engine",
            "mpi",
            "-t",
            "1",
            "-q",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        std::fs::read(&out).unwrap() == want,
        "pinned, then mpi 4 ranks"
    );
}

#[test]
fn the_mpi_engine_runs_without_a_skin_and_refuses_to_continue_one() {
    let dir = tmpdir("mpi-skin");
    let s = generate(&GenParams {
        n: 2000,
        l: 2400,
        r: 24,
        steps: 20,
        vmin: 2.0,
        vmax: 5.0,
        seed: 5,
    });
    let input = write_scene(&dir, "rush.in", &s);
    let i = input.to_str().unwrap();
    // The strips detect afresh every step: `--skin` is refused, with the engines that take it,
    // and the run without it is the pinned engine's bits.
    let full = dir.join("full.out");
    collide_ok(&["run", i, "-t", "2", "-q", "--out", full.to_str().unwrap()]);
    let out = dir.join("mpi.out");
    let o = mpirun(
        2,
        &[
            "run",
            i,
            "--engine",
            "mpi",
            "-q",
            "--skin",
            "2",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        error_line(&o).contains("--skin") && error_line(&o).contains("pinned, rayon"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists());
    let o = mpirun(
        2,
        &[
            "run",
            i,
            "--engine",
            "mpi",
            "-t",
            "1",
            "-q",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::read(&out).unwrap() == std::fs::read(&full).unwrap());
    // A checkpoint with a skin carries its binning, which the strips cannot take over.
    let ck = dir.join("skin.ck");
    collide_ok(&[
        "run",
        i,
        "-t",
        "2",
        "-q",
        "--skin",
        "2",
        "--checkpoint",
        ck.to_str().unwrap(),
        "--every",
        "10",
    ]);
    let o = mpirun(2, &["run", ck.to_str().unwrap(), "--engine", "mpi", "-q"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("Verlet skin"), "{}", stderr(&o));
}

/// The first `collide: error:` line of a run's stderr (mpirun adds its own lines after it).
fn error_line(o: &Output) -> String {
    stderr(o)
        .lines()
        .find(|l| l.starts_with("collide: error:"))
        .unwrap_or("")
        .to_string()
}

/// Every rank parses its own byte range: a file read by P ranks gives the pinned engine's
/// result, and a bad file the message and exit code one process gives, naming the right
/// line wherever it falls (line numbers come from the ranges before).
#[test]
fn every_rank_reads_its_range_and_a_bad_line_anywhere_is_named_right() {
    let dir = tmpdir("mpi-read");
    let s = generate(&GenParams {
        n: 3000,
        l: 3000,
        r: 10,
        steps: 3,
        vmin: -3.0,
        vmax: 3.0,
        seed: 5,
    });
    let text = scene_text(&s);
    let lines: Vec<&str> = text.lines().collect();
    let (head, body) = lines.split_at(4);
    // Ids out of file order; CRLF ends; a blank line inside: valid, but not the plain case.
    let mut shuffled: Vec<&str> = body.to_vec();
    shuffled.reverse();
    let join = |h: &[&str], b: &[String], end: &str| {
        let mut t = h.join(end);
        t += end;
        for l in b {
            t += l;
            t += end;
        }
        t
    };
    let owned = |v: &[&str]| v.iter().map(|l| l.to_string()).collect::<Vec<_>>();
    let mut with_blank = owned(body);
    with_blank.insert(2000, String::new());
    let good = [
        ("reversed.in", join(head, &owned(&shuffled), "\n")),
        ("crlf.in", join(head, &owned(body), "\r\n")),
        ("blank.in", join(head, &with_blank, "\n")),
    ];
    let mut bad_value = owned(body);
    bad_value[2400] = bad_value[2400].replacen(' ', " x", 2);
    let mut repeat = owned(body);
    repeat[2900] = repeat[100].clone();
    let mut extra = owned(body);
    extra.push("7 1 1 1 1".into());
    let missing = owned(&body[..2999]);
    let mut few = owned(body);
    few[1700] = "1700 5 5 5".into();
    let bad = [
        ("value.in", join(head, &bad_value, "\n")),
        ("repeat.in", join(head, &repeat, "\n")),
        ("extra.in", join(head, &extra, "\n")),
        ("missing.in", join(head, &missing, "\n")),
        ("few.in", join(head, &few, "\n")),
    ];
    for (name, t) in good.iter().chain(&bad) {
        let path = dir.join(name);
        std::fs::write(&path, t).unwrap();
        let p = path.to_str().unwrap();
        let want_out = dir.join(format!("{name}.pinned"));
        let pinned = collide(&[
            "run",
            p,
            "-t",
            "2",
            "-q",
            "--out",
            want_out.to_str().unwrap(),
        ]);
        for ranks in [2, 3, 4] {
            let got_out = dir.join(format!("{name}.{ranks}"));
            let o = mpirun(
                ranks,
                &[
                    "run",
                    p,
                    "--engine",
                    "mpi",
                    "-t",
                    "1",
                    "-q",
                    "--out",
                    got_out.to_str().unwrap(),
                ],
            );
            assert_eq!(
                o.status.code(),
                pinned.status.code(),
                "{name}, P = {ranks}: {}",
                stderr(&o)
            );
            if pinned.status.success() {
                assert!(
                    std::fs::read(&got_out).unwrap() == std::fs::read(&want_out).unwrap(),
                    "{name}: P = {ranks} differs from pinned"
                );
            } else {
                // The job says what one process says (the ranks' lines may interleave, and
                // mpirun may end the others once the first has exited).
                let want = error_line(&pinned);
                let msg = want.trim_start_matches("collide: error: ");
                assert!(msg.contains(name), "{want}");
                assert!(
                    stderr(&o).contains(msg),
                    "{name}, P = {ranks}: {}",
                    stderr(&o)
                );
                assert!(!got_out.exists(), "{name}: no output after a bad input");
            }
        }
    }
    assert!(
        dir.read_dir()
            .unwrap()
            .all(|e| !e.unwrap().file_name().to_string_lossy().contains(".tmp"))
    );
}

/// Output without a gather: traces in every format, a sub-stepped run, a checked run (the
/// whole state on rank 0 for the validator), a preset (read on rank 0 and handed out) and a
/// checkpoint are the pinned engine's bytes.
#[test]
fn every_file_every_rank_writes_is_the_pinned_engines_bytes() {
    let dir = tmpdir("mpi-files");
    let s = generate(&GenParams {
        n: 2000,
        l: 2200,
        r: 20,
        steps: 6,
        vmin: 2.0,
        vmax: 5.0,
        seed: 9,
    });
    let input = write_scene(&dir, "rush.in", &s);
    let i = input.to_str().unwrap();
    for (ext, extra) in [
        ("npy", &[][..]),
        ("xyz", &[][..]),
        ("txt", &["--substeps", "2"][..]),
        ("txt", &["--check"][..]),
    ] {
        let (po, pt) = (dir.join("p.out"), dir.join(format!("p.{ext}")));
        let mut args = vec!["run", i, "-t", "2", "-q", "--out", po.to_str().unwrap()];
        args.extend(["--trace", pt.to_str().unwrap()]);
        args.extend_from_slice(extra);
        collide_ok(&args);
        for ranks in [2, 3] {
            let (mo, mt) = (dir.join("m.out"), dir.join(format!("m.{ext}")));
            let mut args = vec!["run", i, "--engine", "mpi", "-t", "1", "-q"];
            args.extend([
                "--out",
                mo.to_str().unwrap(),
                "--trace",
                mt.to_str().unwrap(),
            ]);
            args.extend_from_slice(extra);
            let o = mpirun(ranks, &args);
            assert!(
                o.status.success(),
                "{ext} {extra:?} P = {ranks}: {}",
                stderr(&o)
            );
            assert!(
                std::fs::read(&mo).unwrap() == std::fs::read(&po).unwrap(),
                "{ext} {extra:?}: state"
            );
            assert!(
                std::fs::read(&mt).unwrap() == std::fs::read(&pt).unwrap(),
                "{ext} {extra:?}: trace"
            );
        }
    }
    // A preset, generated on rank 0 and handed out.
    let (po, mo) = (dir.join("preset.p"), dir.join("preset.m"));
    collide_ok(&[
        "run",
        "--preset",
        "random-1k",
        "-t",
        "2",
        "-q",
        "--out",
        po.to_str().unwrap(),
    ]);
    let o = mpirun(
        3,
        &[
            "run",
            "--preset",
            "random-1k",
            "--engine",
            "mpi",
            "-t",
            "1",
            "-q",
            "--out",
            mo.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        std::fs::read(&mo).unwrap() == std::fs::read(&po).unwrap(),
        "preset"
    );
    // A checkpoint written by 3 ranks at once holds what the pinned engine's holds.
    let (pc, mc) = (dir.join("p.ck"), dir.join("m.ck"));
    collide_ok(&[
        "run",
        i,
        "-t",
        "2",
        "-q",
        "--checkpoint",
        pc.to_str().unwrap(),
        "--every",
        "4",
    ]);
    let o = mpirun(
        3,
        &[
            "run",
            i,
            "--engine",
            "mpi",
            "-t",
            "1",
            "-q",
            "--checkpoint",
            mc.to_str().unwrap(),
            "--every",
            "4",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    // ... but for the engine it names, which a continuation without --engine runs under.
    let mpi = String::from_utf8(std::fs::read(&mc).unwrap()).unwrap();
    let pinned = String::from_utf8(std::fs::read(&pc).unwrap()).unwrap();
    assert!(mpi.contains("\nengine mpi\n") && pinned.contains("\nengine pinned\n"));
    assert!(
        mpi.replacen("\nengine mpi\n", "\nengine pinned\n", 1) == pinned,
        "checkpoint"
    );
}

/// A write that fails on one rank only (rank 1 may write no file beyond 100 blocks, and
/// ignores the signal that would kill it): every rank ends with its message and exit 1, and no
/// output is left, under its name or a temporary one.
#[test]
fn a_failed_write_on_one_rank_leaves_nothing_and_every_rank_exits_1() {
    let dir = tmpdir("mpi-write-fails");
    let s = generate(&GenParams {
        n: 10_000,
        l: 8000,
        r: 10,
        steps: 2,
        vmin: -1.0,
        vmax: 1.0,
        seed: 3,
    });
    let input = write_scene(&dir, "s.in", &s);
    let wrap = dir.join("limit.sh");
    std::fs::write(
        &wrap,
        "#!/bin/sh\nif [ \"$OMPI_COMM_WORLD_RANK\" = 1 ]; then trap '' XFSZ; ulimit -f 100; fi\nexec \"$@\"\n",
    )
    .unwrap();
    let out = dir.join("state.out");
    // Shared memory files would meet the limit too: the ranks talk over TCP here.
    let o = Command::new("timeout")
        .args([
            "-s",
            "KILL",
            "120",
            "mpirun",
            "--oversubscribe",
            "--mca",
            "btl",
            "self,tcp",
            "-n",
            "2",
        ])
        .args(["sh", wrap.to_str().unwrap(), env!("CARGO_BIN_EXE_collide")])
        .args([
            "run",
            input.to_str().unwrap(),
            "--engine",
            "mpi",
            "-t",
            "1",
            "-q",
        ])
        .args(["--out", out.to_str().unwrap()])
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("state.out: File too large"),
        "the job names the file: {}",
        stderr(&o)
    );
    assert!(!out.exists());
    assert!(
        dir.read_dir()
            .unwrap()
            .all(|e| !e.unwrap().file_name().to_string_lossy().contains(".tmp"))
    );
}

/// A one-process engine under `mpirun -n 2`: rank 0 warns once and runs the scene alone, rank 1
/// runs nothing and writes nothing, and the files are the one-process run's bytes.
#[test]
fn a_one_process_engine_under_mpirun_runs_once_on_rank_0() {
    let dir = tmpdir("mpi-one-process");
    let gas = dir.join("gas.in");
    collide_ok(&[
        "gen",
        "--preset",
        "gas-1k-0.5",
        "--steps",
        "5",
        "--out",
        gas.to_str().unwrap(),
    ]);
    let g = gas.to_str().unwrap();
    for engine in ["pinned", "exact"] {
        let (alone, launched) = (
            dir.join(format!("{engine}-alone.out")),
            dir.join(format!("{engine}-mpirun.out")),
        );
        let args = |out: &Path| {
            ["run", g, "--engine", engine, "-t", "1", "--out"]
                .map(String::from)
                .into_iter()
                .chain([out.to_str().unwrap().to_string()])
                .collect::<Vec<String>>()
        };
        let (a, b) = (args(&alone), args(&launched));
        collide_ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
        let o = mpirun(2, &b.iter().map(String::as_str).collect::<Vec<_>>());
        let (out, err) = (String::from_utf8_lossy(&o.stdout), stderr(&o));
        assert!(o.status.success(), "{engine}: {err}");
        assert_eq!(
            err.matches("started as one of 2 ranks").count(),
            1,
            "{engine}: one warning, from rank 0: {err}"
        );
        assert!(
            err.contains(&format!("the {engine} engine runs in one process"))
                && err.contains("--engine mpi"),
            "{engine}: {err}"
        );
        assert_eq!(
            out.matches("wall time").count(),
            1,
            "{engine}: one summary, one run: {out}"
        );
        assert!(
            std::fs::read(&launched).unwrap() == std::fs::read(&alone).unwrap(),
            "{engine}: the launched run's state is the one-process run's"
        );
    }
    // The course's form prints the final state once.
    let o = mpirun(2, &[g, "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let lines = String::from_utf8_lossy(&o.stdout).lines().count();
    assert_eq!(lines, 1000, "the course form's state, once");
}

/// `--observe` under MPI measures every rank's impulses and writes the pinned engine's file
/// byte for byte (each rank's exact sums added on rank 0), run after run, with and without
/// sub-steps, at P = 2 x T = 2 and 3 x 1 and others.
#[test]
fn observables_are_the_pinned_engines_bytes_at_every_rank_count() {
    let dir = tmpdir("mpi-observe");
    for (name, s, extra) in [
        (
            "rush",
            generate(&GenParams {
                n: 3000,
                l: 2600,
                r: 22,
                steps: 10,
                vmin: 2.0,
                vmax: 5.0,
                seed: 11,
            }),
            vec![],
        ),
        (
            "gas",
            generate(&GenParams {
                n: 2000,
                l: 4000,
                r: 25,
                steps: 8,
                vmin: 20.0,
                vmax: 60.0,
                seed: 12,
            }),
            vec!["--substeps", "3"],
        ),
    ] {
        let input = write_scene(&dir, &format!("{name}.in"), &s);
        let i = input.to_str().unwrap();
        let want_path = dir.join(format!("{name}-pinned.csv"));
        let mut args = vec!["run", i, "-t", "1", "-q", "--observe"];
        args.push(want_path.to_str().unwrap());
        args.extend(extra.iter().copied());
        collide_ok(&args);
        let want = std::fs::read(&want_path).unwrap();
        let text = String::from_utf8_lossy(&want).into_owned();
        let row = text.lines().nth(1).expect("a step's row");
        assert!(
            !row.split(',').any(|f| f.is_empty()),
            "pinned measures every column: {row}"
        );
        for (p, t, runs) in [(2, 2, 5), (3, 1, 5), (2, 3, 1), (4, 1, 1)] {
            for k in 0..runs {
                let got_path = dir.join(format!("{name}-{p}x{t}-{k}.csv"));
                let ts = t.to_string();
                let mut args = vec!["run", i, "--engine", "mpi", "-t", &ts, "-q", "--observe"];
                args.push(got_path.to_str().unwrap());
                args.extend(extra.iter().copied());
                let o = mpirun(p, &args);
                assert!(o.status.success(), "P = {p}, T = {t}: {}", stderr(&o));
                assert!(
                    !stderr(&o).contains("does not measure"),
                    "P = {p}, T = {t}: {}",
                    stderr(&o)
                );
                let got = std::fs::read(&got_path).unwrap();
                assert!(
                    got == want,
                    "{name}: observables differ at P = {p}, T = {t}, run {k}:\n{}\nagainst\n{}",
                    String::from_utf8_lossy(&got),
                    text
                );
            }
        }
    }
}
