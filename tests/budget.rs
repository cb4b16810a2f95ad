//! The error budget from outside (`collide run --max-error E`): its refusals (exit 2, before
//! any output exists), its record in the summary and `--stats-json`, and that the run it
//! chooses is the bytes of that setting run alone.

mod common;
use common::*;

/// A small hard-disc gas of `n` discs at packing fraction `eta`, at temperature `kt`.
fn gas(dir: &std::path::Path, n: u32, eta: f64, kt: f64, steps: u64) -> std::path::PathBuf {
    let p = dir.join(format!("gas-{n}-{eta}-{kt}.in"));
    collide_ok(&[
        "gen",
        "--preset",
        &format!("gas-{n}-{eta}"),
        "--seed",
        "7",
        "--kt",
        &kt.to_string(),
        "--steps",
        &steps.to_string(),
        "--speeds",
        "maxwell",
        "--out",
        p.to_str().unwrap(),
    ]);
    p
}

fn summary(path: &std::path::Path) -> serde_json::Value {
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    doc["summary"].clone()
}

#[test]
fn bad_budgets_and_overlapping_scenes_are_refused_before_any_output() {
    let dir = tmpdir("budget-refusals");
    let g = gas(&dir, 400, 0.3, 1.0, 5);
    let out = dir.join("final.txt");
    for (bad, says) in [
        ("0", "above 0 and below 1"),
        ("1", "above 0 and below 1"),
        ("150%", "above 0 and below 1"),
        ("-0.1", "above 0 and below 1"),
        ("nan", "above 0 and below 1"),
        ("abc", "not a number"),
    ] {
        let o = collide(&[
            "run",
            g.to_str().unwrap(),
            "--max-error",
            bad,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{bad}: {}", stderr(&o));
        assert!(stderr(&o).contains(says), "{bad}: {}", stderr(&o));
        assert!(!out.exists(), "{bad} left an output");
    }
    // The course's inputs overlap: hard-disc dynamics is undefined there.
    let rush = dir.join("rush.in");
    collide_ok(&[
        "gen",
        "--preset",
        "rush-10k-0.9",
        "--out",
        rush.to_str().unwrap(),
    ]);
    let o = collide(&[
        "run",
        rush.to_str().unwrap(),
        "--max-error",
        "3%",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("hard-disc dynamics") && stderr(&o).contains("without --max-error"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists());
    // The budget chooses the sub-steps: not with --substeps.
    let o = collide(&[
        "run",
        g.to_str().unwrap(),
        "--max-error",
        "3%",
        "--substeps",
        "2",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    // A checkpoint continues the setting that wrote it.
    let ck = dir.join("run.ckpt");
    collide_ok(&[
        "run",
        g.to_str().unwrap(),
        "--engine",
        "exact",
        "--checkpoint",
        ck.to_str().unwrap(),
        "--every",
        "2",
        "-q",
    ]);
    let o = collide(&["run", ck.to_str().unwrap(), "--max-error", "3%"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("checkpoint continues"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn the_choice_is_recorded_and_runs_as_that_setting_alone() {
    let dir = tmpdir("budget-choice");
    // Fast discs: about a collision per disc per step, so a tight budget needs sub-steps.
    let g = gas(&dir, 1500, 0.4, 40.0, 12);
    let gs = g.to_str().unwrap();
    for budget in ["20%", "0.05"] {
        let (out, js) = (dir.join("b.txt"), dir.join("b.json"));
        let o = collide_ok(&[
            "run",
            gs,
            "-t",
            "2",
            "--max-error",
            budget,
            "--out",
            out.to_str().unwrap(),
            "--stats-json",
            js.to_str().unwrap(),
        ]);
        let text = String::from_utf8_lossy(&o.stdout).into_owned();
        assert!(text.contains("budget "), "{text}");
        let s = summary(&js);
        let b = &s["budget"];
        for field in [
            "max_error",
            "chosen",
            "predicted_error",
            "predicted_seconds",
            "candidates",
        ] {
            assert!(!b[field].is_null(), "{field} missing: {b}");
        }
        let e = b["max_error"].as_f64().unwrap();
        assert!(b["predicted_error"].as_f64().unwrap() <= e, "{b}");
        // What ran is what the record says.
        let engine = b["chosen"]["engine"].as_str().unwrap();
        let k = b["chosen"]["substeps"].as_u64().unwrap();
        assert_eq!(s["engine"].as_str(), Some(engine), "{s}");
        assert_eq!(s["substeps"].as_u64(), Some(k), "{s}");
        // ... and the bytes of that setting run alone.
        let alone = dir.join("alone.txt");
        let ks = k.to_string();
        let mut args = vec!["run", gs, "-t", "2", "--engine", engine];
        if engine != "exact" {
            args.extend(["--substeps", ks.as_str()]);
        }
        args.extend(["--out", alone.to_str().unwrap(), "-q"]);
        collide_ok(&args);
        assert_eq!(
            std::fs::read(&out).unwrap(),
            std::fs::read(&alone).unwrap(),
            "{budget}: {engine} k={k}"
        );
    }
    // A tight budget on this gas: the time-stepped engine needs many sub-steps.
    let js = dir.join("tight.json");
    collide_ok(&[
        "run",
        gs,
        "-t",
        "2",
        "--max-error",
        "2%",
        "--stats-json",
        js.to_str().unwrap(),
        "-q",
    ]);
    let b = summary(&js)["budget"].clone();
    let chosen = &b["chosen"];
    assert!(
        chosen["engine"] == "exact" || chosen["substeps"].as_u64().unwrap() > 1,
        "{b}"
    );
    // Within a named engine only; the exact engine meets any budget.
    let js = dir.join("exact.json");
    collide_ok(&[
        "run",
        gs,
        "--engine",
        "exact",
        "--max-error",
        "1%",
        "--stats-json",
        js.to_str().unwrap(),
        "-q",
    ]);
    let b = summary(&js)["budget"].clone();
    assert_eq!(b["chosen"]["engine"], "exact", "{b}");
    assert_eq!(b["candidates"].as_array().unwrap().len(), 1, "{b}");
}

#[test]
fn with_check_only_one_substep_is_weighed() {
    let dir = tmpdir("budget-check");
    // About 0.2 collisions per disc per step: one sub-step is off by about a tenth.
    let g = gas(&dir, 800, 0.3, 0.1, 6);
    // Loose enough for one sub-step: it runs, validated, and says why it chose so.
    let o = collide_ok(&["run", g.to_str().unwrap(), "--max-error", "25%", "--check"]);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        text.contains("--check validates the course model"),
        "{text}"
    );
    // Too tight for one sub-step: refused with the best it could predict.
    let o = collide(&["run", g.to_str().unwrap(), "--max-error", "0.5%", "--check"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("the best predicted"), "{}", stderr(&o));
}
