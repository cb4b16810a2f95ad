//! Checkpoints: a run stopped after step K, by `--every` or by a signal, continues from its
//! checkpoint to exactly the bytes of the run that was never stopped (final state and the rest
//! of the trace), whatever thread count either part ran with, on every engine, in f32 too.

mod common;
use collide::physics::scenegen::{GenParams, generate, scene_text};
use common::*;
use std::path::Path;
use std::process::Command;

fn write(dir: &Path, name: &str, p: &GenParams) -> std::path::PathBuf {
    let f = dir.join(name);
    std::fs::write(&f, scene_text(&generate(p))).unwrap();
    f
}

/// The last `n` lines of `text`.
fn tail(text: &str, n: usize) -> String {
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len() - n..]
        .iter()
        .map(|l| format!("{l}\n"))
        .collect()
}

#[test]
fn a_run_continued_from_every_k_steps_matches_the_one_never_stopped() {
    let dir = tmpdir("checkpoint-k");
    let input = write(
        &dir,
        "rush.in",
        &GenParams {
            n: 3000,
            l: 3000,
            r: 25,
            steps: 25,
            vmin: 2.0,
            vmax: 5.0,
            seed: 8,
        },
    );
    let i = input.to_str().unwrap();
    // Under a skin the binning is part of the state: check that step 21 (the first after the
    // checkpoint) is one that keeps the list, so the checkpoint must carry it.
    let skin_cfg = collide::engine::RunConfig {
        skin: collide::state::config::SkinSize::Radii(4.0),
        ..cfg(2)
    };
    let mut scene = load(&input);
    let out = collide::run::simulate(
        &mut scene,
        collide::engine::EngineKind::Pinned,
        &skin_cfg,
        None,
        true,
    )
    .unwrap();
    assert!(
        !out.steps[20].rebinned,
        "step 21 keeps the list of an earlier step"
    );
    assert!(out.steps.iter().filter(|s| s.rebinned).count() < 10);
    for (engine, extra) in [
        ("pinned", vec![]),
        ("rayon", vec![]),
        ("reference", vec![]),
        ("pinned", vec!["--precision", "f32"]),
        ("pinned", vec!["--skin", "4"]),
        ("rayon", vec!["--skin", "4", "--precision", "f32"]),
    ] {
        let prec = extra;
        let (full, full_tr) = (dir.join("full.out"), dir.join("full.trace"));
        let mut args = vec![
            "run",
            i,
            "--engine",
            engine,
            "-t",
            "2",
            "-q",
            "--out",
            full.to_str().unwrap(),
            "--trace",
            full_tr.to_str().unwrap(),
        ];
        args.extend(&prec);
        collide_ok(&args);
        let want_out = std::fs::read_to_string(&full).unwrap();
        let want_tr = std::fs::read_to_string(&full_tr).unwrap();
        for (t1, t2) in [(1, 3), (3, 2), (2, 1)] {
            let ck = dir.join("run.ck");
            let _ = std::fs::remove_file(&ck);
            let (t1, t2) = (t1.to_string(), t2.to_string());
            let mut args = vec![
                "run",
                i,
                "--engine",
                engine,
                "-t",
                &t1,
                // Every worker in every step, so 3 workers on 2 cores run as 3.
                "--team",
                "fixed",
                "-q",
                "--checkpoint",
                ck.to_str().unwrap(),
                "--every",
                "10",
            ];
            args.extend(&prec);
            collide_ok(&args);
            // Due after steps 10 and 20: the file holds step 20.
            assert!(
                std::fs::read_to_string(&ck)
                    .unwrap()
                    .contains("\nstep 20\n")
            );
            let (out, tr) = (dir.join("cont.out"), dir.join("cont.trace"));
            collide_ok(&[
                "run",
                ck.to_str().unwrap(),
                "--engine",
                engine,
                "-t",
                &t2,
                "--team",
                "fixed",
                "-q",
                "--out",
                out.to_str().unwrap(),
                "--trace",
                tr.to_str().unwrap(),
            ]);
            assert_eq!(
                std::fs::read_to_string(&out).unwrap(),
                want_out,
                "{engine} {prec:?}: T = {t1} then {t2}"
            );
            let got_tr = std::fs::read_to_string(&tr).unwrap();
            assert_eq!(got_tr.lines().count(), 5 * 3000, "steps 21..25");
            assert_eq!(
                got_tr,
                tail(&want_tr, 5 * 3000),
                "{engine} {prec:?}: trace after the checkpoint"
            );
        }
    }
    // The binary trace of a continued run: its header counts the steps after the checkpoint
    // (it once counted the scene's all, and readers found the file cut short).
    let ck = dir.join("npy.ck");
    collide_ok(&[
        "run",
        i,
        "-t",
        "2",
        "-q",
        "--checkpoint",
        ck.to_str().unwrap(),
        "--every",
        "10",
    ]);
    let npy = dir.join("cont.npy");
    collide_ok(&[
        "run",
        ck.to_str().unwrap(),
        "-q",
        "--trace",
        npy.to_str().unwrap(),
    ]);
    let bytes = std::fs::read(&npy).unwrap();
    let arr = npyz::NpyFile::new(&bytes[..]).unwrap();
    assert_eq!(arr.shape(), &[5, 3000, 4], "steps 21..25");
    assert_eq!(arr.into_vec::<f64>().unwrap().len(), 5 * 3000 * 4);
}

#[test]
fn an_interrupted_run_saves_its_step_and_continues_to_the_same_bytes() {
    let dir = tmpdir("checkpoint-signal");
    let input = write(
        &dir,
        "long.in",
        &GenParams {
            n: 4000,
            l: 4000,
            r: 28,
            steps: 400,
            vmin: 2.0,
            vmax: 5.0,
            seed: 12,
        },
    );
    let i = input.to_str().unwrap();
    let full = dir.join("full.out");
    collide_ok(&["run", i, "-t", "2", "-q", "--out", full.to_str().unwrap()]);
    let ck = dir.join("stop.ck");
    let out = dir.join("never.out");
    let child = Command::new(env!("CARGO_BIN_EXE_collide"))
        .args([
            "run",
            i,
            "-t",
            "3",
            "-q",
            "--checkpoint",
            ck.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--trace",
            dir.join("t.trace").to_str().unwrap(),
        ])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Interrupted once its first step is traced: under way, far from its 400 steps.
    wait_for_output(&dir, "t.trace", 1, 60, "the run traced no step within 60 s");
    let _ = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{err}");
    assert!(err.contains("interrupted: the state after step"), "{err}");
    assert!(!out.exists(), "an interrupted run writes no final state");
    let text = std::fs::read_to_string(&ck).unwrap();
    let step: u64 = text
        .lines()
        .nth(2)
        .unwrap()
        .strip_prefix("step ")
        .unwrap()
        .parse()
        .unwrap();
    assert!((1..5000).contains(&step), "stopped after step {step}");
    let cont = dir.join("cont.out");
    collide_ok(&[
        "run",
        ck.to_str().unwrap(),
        "-t",
        "1",
        "-q",
        "--out",
        cont.to_str().unwrap(),
    ]);
    assert_eq!(
        std::fs::read(&cont).unwrap(),
        std::fs::read(&full).unwrap(),
        "continued after step {step}"
    );
}

#[test]
fn bad_checkpoints_and_options_are_clear_errors() {
    let dir = tmpdir("checkpoint-bad");
    let ck = dir.join("x.ck");
    std::fs::write(&ck, "collide-checkpoint 1\n2 10 1 5\nstep 9\ntolerance 0\n").unwrap();
    let o = collide(&["run", ck.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("x.ck:3: expected 'step K' with K at most S = 5"),
        "{}",
        stderr(&o)
    );
    std::fs::write(
        &ck,
        "collide-checkpoint 1\n1 10 1 5\nstep 2\ntolerance 3e7ad7f29abcaf48\nprecision f64\n0 4014 4014 0 zz\n",
    )
    .unwrap();
    let o = collide(&["run", ck.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("x.ck:6:"), "{}", stderr(&o));
    let input = dir.join("s.in");
    std::fs::write(&input, "1\n10\n1\n5\n0 5 5 0 0\n").unwrap();
    let o = collide(&["run", input.to_str().unwrap(), "--every", "3"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("--every K needs --checkpoint"),
        "{}",
        stderr(&o)
    );
    let o = collide(&[
        "run",
        input.to_str().unwrap(),
        "--checkpoint",
        ck.to_str().unwrap(),
        "--substeps",
        "4",
    ]);
    assert_eq!(o.status.code(), Some(2));
}
