//! Scenes whose resolution never ends are noticed and reported, never hung on.

mod common;
use collide::engine::{EngineKind, OnCap, RunConfig, StopReason};
use collide::error::Error;
use collide::physics::scenegen::{GenParams, generate};
use common::*;

/// 300 discs of radius 2 in a 10 x 10 box: far beyond the packing limit, every pair overlaps.
fn stacked() -> collide::physics::scene::Scene {
    generate(&GenParams {
        n: 300,
        l: 10,
        r: 2,
        steps: 10,
        vmin: -0.5,
        vmax: 0.5,
        seed: 1,
    })
}

#[test]
fn jammed_box_ends_quickly_with_a_clear_report() {
    for kind in [EngineKind::Reference, EngineKind::Pinned, EngineKind::Rayon] {
        let mut s = stacked();
        let err = collide::run::simulate(&mut s, kind, &cfg(2), None, false).unwrap_err();
        match &err {
            Error::NonConvergence(nc) => {
                assert_eq!(nc.step, 1);
                assert_eq!(nc.reason, StopReason::Stall);
                // "Quickly" in passes, not seconds (the machine is shared): the stall rule
                // ends the step within a few windows, a tiny fraction of the 1 000 000 cap.
                assert!(nc.passes < 20_000, "{kind:?}: {} passes", nc.passes);
                assert!(nc.colliding_discs > 0);
            }
            e => panic!("{kind:?}: expected non-convergence, got {e}"),
        }
        let msg = err.to_string();
        assert!(
            msg.contains("step 1") && msg.contains("discs still collide"),
            "{msg}"
        );
        assert_eq!(err.exit_code(), 3);
    }
}

#[test]
fn command_line_reports_the_jam_and_exits_non_zero() {
    let dir = tmpdir("jam");
    let input = jammed_input(&dir, 10);
    let o = collide(&["run", input.to_str().unwrap(), "-t", "2"]);
    assert_eq!(o.status.code(), Some(3));
    assert!(stderr(&o).contains("did not converge"), "{}", stderr(&o));
}

#[test]
fn on_cap_continue_finishes_and_counts_what_is_left() {
    for kind in [EngineKind::Reference, EngineKind::Pinned] {
        let mut s = stacked();
        s.steps = 3;
        let c = RunConfig {
            max_passes: 20,
            on_cap: OnCap::Continue,
            ..cfg(2)
        };
        let out = collide::run::simulate(&mut s, kind, &c, None, false).unwrap();
        assert_eq!(out.steps.len(), 3);
        assert!(
            out.steps.iter().all(|i| i.passes == 20 && i.unresolved > 0),
            "{kind:?}: {:?}",
            out.steps
        );
        assert!(s.x.iter().chain(&s.vx).all(|v| v.is_finite()));
    }
}

#[test]
fn discs_on_one_spot_beyond_the_pair_budget_are_refused_not_swallowed() {
    // 20 000 discs on one point would need 2e8 pairs; the budget (64 per disc + 4 000 000) stops
    // detection early with a message, in every engine, without taking the memory.
    let mut s = collide::physics::scene::Scene::new(100.0, 1.0, 3);
    for i in 0..20_000 {
        s.push(50.0, 50.0, 1e-3 * (i % 7) as f64, -1e-3 * (i % 5) as f64);
    }
    for kind in [EngineKind::Reference, EngineKind::Pinned, EngineKind::Rayon] {
        let mut sc = s.clone();
        let err = collide::run::simulate(&mut sc, kind, &cfg(3), None, false).unwrap_err();
        assert!(matches!(err, Error::TooDense(_)), "{kind:?}: {err}");
        assert!(
            err.to_string()
                .contains("more than 5280000 overlapping pairs"),
            "{err}"
        );
        assert_eq!(err.exit_code(), 3);
    }
    // With a budget large enough it runs, and stays valid.
    let mut small = collide::physics::scene::Scene::new(100.0, 1.0, 3);
    for i in 0..300 {
        small.push(50.0, 50.0, 1e-3 * (i % 7) as f64, -1e-3 * (i % 5) as f64);
    }
    let c = RunConfig {
        max_pairs: Some(50_000),
        ..cfg(2)
    };
    collide::run::simulate(&mut small, EngineKind::Pinned, &c, None, true).unwrap();
}

#[test]
fn every_strategy_reports_the_jam() {
    use collide::kernels::resolve::StrategyKind;
    for strategy in [
        StrategyKind::Cell,
        StrategyKind::Rows,
        StrategyKind::Components,
        StrategyKind::GraphColor,
    ] {
        let mut s = stacked();
        s.steps = 2;
        let c = RunConfig { strategy, ..cfg(2) };
        let err = collide::run::simulate(&mut s, EngineKind::Pinned, &c, None, false).unwrap_err();
        assert!(
            matches!(err, Error::NonConvergence(_)),
            "{strategy:?}: {err}"
        );
    }
}

/// A run that fails while part of the team sleeps (`--team 1,2`: step 1 runs with one worker
/// and jams) wakes nobody into a step that never runs: it ends with the error, never hangs.
#[test]
fn a_jam_with_sleeping_workers_ends_and_does_not_hang() {
    let dir = tmpdir("jam-team");
    let input = jammed_input(&dir, 10);
    for team in ["1,2", "1,3", "2,3,1"] {
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_collide"))
            .args([
                "run",
                input.to_str().unwrap(),
                "-t",
                "3",
                "--team",
                team,
                "-q",
            ])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let status = wait_within(
            &mut child,
            60,
            &format!("--team {team}: the failing run hung"),
        );
        assert_eq!(status.code(), Some(3), "--team {team}");
    }
}
