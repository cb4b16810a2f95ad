//! The Verlet skin (`--skin`): detection from a list kept over steps finds every overlapping
//! pair (every step validates), rebuilds exactly when some disc has moved half the skin, and
//! gives the same bits at every thread count, team size and on rayon.

mod common;
use collide::engine::{EngineKind, RunConfig, Shortcut, Shortcuts};
use collide::physics::scene::Scene;
use collide::physics::scenegen::{GenParams, generate};
use collide::run::simulate;
use collide::state::config::TeamPolicy;
use common::*;

fn skin(radii: f64, threads: usize) -> RunConfig {
    RunConfig {
        skin: collide::state::config::SkinSize::Radii(radii),
        ..cfg(threads)
    }
}

/// A rush into a corner, fast against the radius (0.2 r a step), so lists last a few steps.
fn rush() -> Scene {
    generate(&GenParams {
        n: 2500,
        l: 2400,
        r: 20,
        steps: 40,
        vmin: 2.0,
        vmax: 5.0,
        seed: 21,
    })
}

/// Slow discs in every direction: one list lasts many steps.
fn drift() -> Scene {
    generate(&GenParams {
        n: 3000,
        l: 700,
        r: 5,
        steps: 60,
        vmin: -0.3,
        vmax: 0.3,
        seed: 4,
    })
}

#[test]
fn a_skin_gives_the_same_bits_at_every_thread_count_and_on_rayon() {
    for (name, s, radii) in [
        ("rush", rush(), 2.0),
        ("drift", drift(), 1.0),
        ("dense", dense(), 0.5),
    ] {
        let base = run_checked(&s, EngineKind::Pinned, &skin(radii, 1));
        for t in [2, 3, 5, 8] {
            let got = run_checked(&s, EngineKind::Pinned, &skin(radii, t));
            assert_same(&base, &got, &format!("{name}: pinned x{t}"));
        }
        for t in [1, 3] {
            let got = run_checked(&s, EngineKind::Rayon, &skin(radii, t));
            assert_same(&base, &got, &format!("{name}: rayon x{t}"));
        }
        let team = RunConfig {
            team: TeamPolicy::Pattern(vec![3, 1, 2]),
            ..skin(radii, 3)
        };
        let got = run_checked(&s, EngineKind::Pinned, &team);
        assert_same(&base, &got, &format!("{name}: team 3,1,2"));
        let f32 = RunConfig {
            precision: collide::physics::real::Precision::F32,
            ..skin(radii, 1)
        };
        let a = run_checked(&s, EngineKind::Pinned, &f32);
        let b = run_checked(&s, EngineKind::Pinned, &RunConfig { threads: 3, ..f32 });
        assert_same(&a, &b, &format!("{name}: f32 x3"));
    }
}

#[test]
fn the_list_is_rebuilt_exactly_when_a_disc_has_moved_half_the_skin() {
    let s = drift();
    let radii = 1.0;
    let mut a = s.clone();
    let out = simulate(&mut a, EngineKind::Pinned, &skin(radii, 2), None, true).unwrap();
    let rebuilt: Vec<bool> = out.steps.iter().map(|i| i.rebinned).collect();
    assert!(rebuilt[0], "step 1 bins");
    let count = rebuilt.iter().filter(|&&b| b).count();
    assert!(
        count > 1 && count < rebuilt.len() / 3,
        "rebuilt in {count} of {} steps",
        rebuilt.len()
    );
    // Replay the run step by step with the reference engine's positions is not possible (the
    // order differs), so replay this run itself: its trace gives every step's positions, and a
    // step must rebuild iff some disc is farther than s / 2 from where the last rebuild put it.
    let dir = tmpdir("skin-replay");
    let tr = dir.join("t.trace");
    let mut b = s.clone();
    simulate(
        &mut b,
        EngineKind::Pinned,
        &skin(radii, 2),
        Some(&tr),
        false,
    )
    .unwrap();
    let text = std::fs::read_to_string(&tr).unwrap();
    let n = s.n();
    let steps: Vec<Vec<(f64, f64)>> = text
        .lines()
        .collect::<Vec<_>>()
        .chunks(n)
        .map(|c| {
            c.iter()
                .map(|l| {
                    let f: Vec<f64> = l.split_whitespace().map(|v| v.parse().unwrap()).collect();
                    (f[2], f[3])
                })
                .collect()
        })
        .collect();
    // Positions right after each move: the state after step k minus nothing (collisions
    // change velocities only), so the trace's positions are the moved ones.
    let half = radii * s.r / 2.0;
    let mut home = steps[0].clone();
    for (k, pos) in steps.iter().enumerate().skip(1) {
        let far = pos
            .iter()
            .zip(&home)
            .map(|(p, h)| ((p.0 - h.0).powi(2) + (p.1 - h.1).powi(2)).sqrt())
            .fold(0.0f64, f64::max);
        // The trace rounds to 8 decimals: leave a margin of 1e-6 either side.
        if (far - half).abs() > 1e-6 {
            assert_eq!(
                rebuilt[k],
                far > half,
                "step {}: farthest {far}, half skin {half}",
                k + 1
            );
        }
        if rebuilt[k] {
            home = pos.clone();
        }
    }
}

#[test]
fn the_skin_finds_the_pairs_detection_afresh_finds() {
    // Step 1 starts from the same positions either way; every later step validates, which
    // fails on a missing overlapping pair that approaches (as in `tests/validator.rs`).
    for s in [rush(), drift(), dense()] {
        let mut a = s.clone();
        let mut b = s.clone();
        let with = simulate(&mut a, EngineKind::Pinned, &skin(1.5, 2), None, true).unwrap();
        let without = simulate(&mut b, EngineKind::Pinned, &cfg(2), None, true).unwrap();
        assert_eq!(with.steps[0].pairs, without.steps[0].pairs);
        assert_eq!(with.steps[0].wall_discs, without.steps[0].wall_discs);
        assert!(
            with.steps.iter().any(|i| !i.rebinned),
            "some step keeps its list"
        );
    }
}

#[test]
fn the_skin_can_be_switched_off() {
    let s = rush();
    let base = run_checked(&s, EngineKind::Pinned, &cfg(2));
    let off = RunConfig {
        shortcuts: Shortcuts::without(&[Shortcut::Skin]),
        ..skin(2.0, 3)
    };
    assert_same(
        &base,
        &run_checked(&s, EngineKind::Pinned, &off),
        "--no-shortcut skin",
    );
    assert_same(
        &base,
        &run_checked(&s, EngineKind::Pinned, &skin(0.0, 3)),
        "--skin 0",
    );
    // The command line names it in its summary.
    let dir = tmpdir("skin-cli");
    let input = dir.join("rush.in");
    std::fs::write(&input, collide::physics::scenegen::scene_text(&s)).unwrap();
    let o = collide_ok(&["run", input.to_str().unwrap(), "-t", "2", "--skin", "2"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("skin 40.000 (2.00 r): discs binned and listed in"),
        "{text}"
    );
    let bad = collide(&["run", input.to_str().unwrap(), "--skin=-1"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--skin"));
}

#[test]
fn an_automatic_skin_follows_the_fastest_disc_and_stays_off_for_fast_scenes() {
    // Slow discs (at most 0.3 sqrt 2 a step, r = 5): 8 x 0.42 = 3.4, under one radius.
    let s = drift();
    let v = (0..s.n())
        .map(|i| s.vx[i] * s.vx[i] + s.vy[i] * s.vy[i])
        .fold(0.0f64, f64::max)
        .sqrt();
    let auto = RunConfig {
        skin: collide::state::config::SkinSize::Auto,
        ..cfg(2)
    };
    assert_eq!(auto.skin(&s), (8.0 * v).max(0.25 * s.r));
    let mut a = s.clone();
    let out = simulate(&mut a, EngineKind::Pinned, &auto, None, true).unwrap();
    assert_eq!(out.stats.skin, auto.skin(&s));
    assert!(out.steps.iter().any(|i| !i.rebinned));
    // A rush moves 0.35 r a step at the start: a skin lasting 4 steps would be 2.8 r.
    assert_eq!(auto.skin(&rush()), 0.0);
}
