//! Every scene shortcut can be switched off, and switching it off changes nothing in the
//! result: the shortcuts only skip work that could not have changed anything.

mod common;
use collide::engine::{EngineKind, RunConfig, Shortcut, Shortcuts};
use collide::physics::scene::Scene;
use collide::physics::scenegen::{GenParams, generate};
use common::*;

const ALL: [Shortcut; 4] = [
    Shortcut::EdgeWalls,
    Shortcut::SizedGrid,
    Shortcut::ReuseBins,
    Shortcut::SkipQuiet,
];

/// Discs that barely move: most steps no disc changes cell, so the binning is reused.
fn creeping() -> Scene {
    generate(&GenParams {
        n: 3000,
        l: 600,
        r: 5,
        steps: 40,
        vmin: -0.002,
        vmax: 0.002,
        seed: 11,
    })
}

/// A box so sparse that the grid sized from N has far fewer cells than r allows.
fn sparse() -> Scene {
    generate(&GenParams {
        n: 300,
        l: 6000,
        r: 5,
        steps: 60,
        vmin: -5.0,
        vmax: 5.0,
        seed: 5,
    })
}

fn off(which: &[Shortcut], threads: usize) -> RunConfig {
    RunConfig {
        shortcuts: Shortcuts::without(which),
        ..cfg(threads)
    }
}

#[test]
fn switching_a_shortcut_off_leaves_the_result_bit_identical() {
    let scenes = [
        ("dense", dense()),
        ("creeping", creeping()),
        ("sparse", sparse()),
        ("random70", load(&data("small/random70.in"))),
        ("standard 0.9", load(&data("standard/10k_density_0.9.in"))),
    ];
    for (name, s) in &scenes {
        let base = run_checked(s, EngineKind::Pinned, &cfg(3));
        for sc in ALL {
            for (kind, t) in [(EngineKind::Pinned, 2), (EngineKind::Rayon, 3)] {
                let got = run_checked(s, kind, &off(&[sc], t));
                assert_same(&base, &got, &format!("{name}: {sc:?} off, {kind:?} x{t}"));
            }
        }
        let none = run_checked(s, EngineKind::Pinned, &off(&ALL, 5));
        assert_same(&base, &none, &format!("{name}: all off"));
    }
}

#[test]
fn the_binning_is_reused_only_when_no_disc_changed_cell() {
    let s = creeping();
    let mut a = s.clone();
    let out = collide::run::simulate(&mut a, EngineKind::Pinned, &cfg(2), None, true).unwrap();
    let reused = out.steps.iter().filter(|i| !i.rebinned).count();
    assert!(
        reused > 10 && reused < out.steps.len(),
        "reused {reused} of {}",
        out.steps.len()
    );
    assert!(out.steps[0].rebinned, "step 1 must sort");
    // Switched off, every step sorts.
    let mut b = s.clone();
    let out = collide::run::simulate(
        &mut b,
        EngineKind::Pinned,
        &off(&[Shortcut::ReuseBins], 2),
        None,
        false,
    )
    .unwrap();
    assert!(out.steps.iter().all(|i| i.rebinned));
    // A scene where discs cross cells every step never reuses it.
    let mut c = dense();
    let out = collide::run::simulate(&mut c, EngineKind::Rayon, &cfg(2), None, false).unwrap();
    assert!(out.steps.iter().all(|i| i.rebinned));
}

#[test]
fn without_the_sized_grid_a_huge_box_is_refused_not_allocated() {
    let mut s = Scene::new(1e9, 1.0, 5);
    s.push(10.0, 10.0, 1.0, 1.0);
    s.push(5e8, 5e8, -1.0, 0.0);
    let e = collide::run::simulate(
        &mut s.clone(),
        EngineKind::Pinned,
        &off(&[Shortcut::SizedGrid], 2),
        None,
        false,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("sized-grid") && e.contains("2^26"), "{e}");
    // With it, the same box runs in memory that scales with N.
    run_checked(&s, EngineKind::Pinned, &cfg(2));
}

#[test]
fn the_command_line_switches_shortcuts_off() {
    let input = data("small/random40.in");
    let input = input.to_str().unwrap();
    let dir = tmpdir("shortcut-cli");
    let (a, b) = (dir.join("a.out"), dir.join("b.out"));
    collide_ok(&["run", input, "-t", "2", "-q", "--out", a.to_str().unwrap()]);
    collide_ok(&[
        "run",
        input,
        "-t",
        "2",
        "-q",
        "--no-shortcut",
        "edge-walls,skip-quiet,reuse-bins,sized-grid",
        "--out",
        b.to_str().unwrap(),
    ]);
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let bad = collide(&["run", input, "--no-shortcut", "walls"]);
    assert_eq!(bad.status.code(), Some(2), "{}", stderr(&bad));
}
