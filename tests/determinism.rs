//! Results do not depend on the number of threads, the pinning or the executor: the final state
//! is bit-for-bit the same for T = 1, 2, 3, 5, 8 (more threads than cores here), for every
//! pinning mode, and for the rayon baseline.

mod common;
use collide::engine::{EngineKind, RunConfig};
use collide::kernels::resolve::{RowSchedule, StrategyKind, SubpassSync, Sweep};
use collide::physics::scene::Scene;
use collide::team::Pinning;
use common::*;

/// Every row schedule of the pinned engine.
const ROW_SCHEDULES: [RowSchedule; 5] = [
    RowSchedule::Block,
    RowSchedule::Cyclic,
    RowSchedule::Dynamic,
    RowSchedule::Steal,
    RowSchedule::Rebalance,
];

#[test]
fn pinned_is_bit_identical_across_thread_counts() {
    for s in [dense(), load(&data("small/random70.in"))] {
        let base = run(&s, EngineKind::Pinned, &cfg(1));
        for t in [2, 3, 5, 8] {
            assert_same(
                &base,
                &run(&s, EngineKind::Pinned, &cfg(t)),
                &format!("T = {t}"),
            );
        }
        // `0,1,0`: two workers share core 0, so the static splits follow unequal shares of
        // the cores (`team::Shares`) on any machine, and must not change the bits.
        for pin in [
            Pinning::Compact,
            Pinning::Spread,
            Pinning::List(vec![0]),
            Pinning::List(vec![0, 1, 0]),
        ] {
            for t in [3, 5] {
                let c = RunConfig {
                    pin: pin.clone(),
                    ..cfg(t)
                };
                assert_same(
                    &base,
                    &run(&s, EngineKind::Pinned, &c),
                    &format!("pin {pin}, T = {t}"),
                );
            }
        }
    }
}

#[test]
fn rayon_baseline_gives_the_pinned_result() {
    let s = dense();
    let base = run(&s, EngineKind::Pinned, &cfg(2));
    for t in [1, 3, 5] {
        assert_same(
            &base,
            &run(&s, EngineKind::Rayon, &cfg(t)),
            &format!("rayon T = {t}"),
        );
    }
}

#[test]
fn every_setting_is_thread_count_independent_and_valid() {
    let s = dense();
    for (k, cell, sweep, streams) in [
        (1, 2.0, Sweep::Forward, 1),
        (3, 3.0, Sweep::Alternate, 3),
        (8, 2.0, Sweep::Backward, 7),
        (8, 2.0, Sweep::Forward, 1),
    ] {
        let c = |t| RunConfig {
            supercell: k,
            cell_radii: cell,
            sweep,
            pair_streams: streams,
            ..cfg(t)
        };
        let base = run_checked(&s, EngineKind::Pinned, &c(1));
        let what = format!("K {k} cell {cell} {sweep:?} streams {streams}");
        assert_same(&base, &run(&s, EngineKind::Pinned, &c(3)), &what);
        assert_same(&base, &run(&s, EngineKind::Rayon, &c(2)), &what);
    }
}

#[test]
fn pair_streams_change_the_order_of_resolution() {
    // The setting must reach the kernels: detection's order and four streams resolve the
    // dense scene to different (both valid) states.
    let s = dense();
    let one = run_checked(
        &s,
        EngineKind::Pinned,
        &RunConfig {
            pair_streams: 1,
            ..cfg(2)
        },
    );
    let four = run_checked(
        &s,
        EngineKind::Pinned,
        &RunConfig {
            pair_streams: 4,
            ..cfg(2)
        },
    );
    assert!(
        one.vx != four.vx || one.vy != four.vy,
        "1 and 4 pair streams gave the same velocities"
    );
}

#[test]
fn dense_scene_validates_with_every_engine() {
    let s = dense();
    for kind in [EngineKind::Reference, EngineKind::Pinned, EngineKind::Rayon] {
        run_checked(&s, kind, &cfg(3));
    }
}

#[test]
fn every_strategy_is_valid_and_thread_count_independent() {
    let s = dense();
    for (strategy, k) in [
        (StrategyKind::Cell, 1),
        (StrategyKind::Supercell, 5),
        (StrategyKind::Rows, 3),
    ] {
        let c = |t| RunConfig {
            strategy,
            supercell: k,
            ..cfg(t)
        };
        let base = run_checked(&s, EngineKind::Pinned, &c(1));
        for t in [2, 3, 5] {
            assert_same(
                &base,
                &run(&s, EngineKind::Pinned, &c(t)),
                &format!("{strategy:?} T = {t}"),
            );
        }
        assert_same(
            &base,
            &run(&s, EngineKind::Rayon, &c(3)),
            &format!("{strategy:?} rayon"),
        );
    }
}

/// Also checks the ways sub-passes are kept apart. Under barrier sync, static schedules
/// (block, cyclic, steal, rebalance) run a row's inside and +x sub-passes back to back, and the
/// self-scheduled one keeps a barrier after each sub-pass. Under neighbour sync (the default)
/// a row waits only for the rows next to it, with one barrier per pass. Under steal, rows of
/// gathering and detection go to whoever claims them first; with 8 threads on a small machine
/// that is often not the owner. Under rebalance, every pass splits the rows anew by the work
/// of the pass before, so rows change hands between passes.
#[test]
fn every_row_schedule_gives_the_same_result() {
    let s = dense();
    let base = run(&s, EngineKind::Pinned, &cfg(1));
    for sync in [SubpassSync::Barrier, SubpassSync::Neighbours] {
        for rows in ROW_SCHEDULES {
            for (t, chunk) in [(2, 1), (3, 4), (5, 2), (8, 1)] {
                let c = RunConfig {
                    rows,
                    row_chunk: chunk,
                    subpass_sync: sync,
                    ..cfg(t)
                };
                assert_same(
                    &base,
                    &run(&s, EngineKind::Pinned, &c),
                    &format!("{sync:?} {rows:?} chunk {chunk} T = {t}"),
                );
            }
        }
    }
}

/// The team changes size between steps (`--team`, as it does beside a busy process): workers
/// left out sleep and rejoin later, each team size with its own barrier and progress counters.
/// Every pattern of sizes, with every strategy, row schedule and sync, must give the bits of
/// one thread and never hang (the sizes run from 1 to more threads than cores).
#[test]
fn a_team_that_changes_size_between_steps_gives_the_same_result() {
    use collide::state::config::TeamPolicy;
    let s = dense();
    let forward = run(&s, EngineKind::Pinned, &cfg(1));
    let patterns: [&[usize]; 4] = [&[1, 2], &[2, 1, 1, 3], &[5, 1, 3, 2], &[3, 5, 5, 1, 8]];
    let mut settings: Vec<(String, RunConfig)> = Vec::new();
    for rows in ROW_SCHEDULES {
        for sync in [SubpassSync::Barrier, SubpassSync::Neighbours] {
            settings.push((
                format!("{rows:?} {sync:?}"),
                RunConfig {
                    rows,
                    subpass_sync: sync,
                    ..cfg(1)
                },
            ));
        }
    }
    for sweep in [Sweep::Alternate, Sweep::Backward] {
        settings.push((format!("{sweep:?}"), RunConfig { sweep, ..cfg(1) }));
    }
    // The sweep changes the bits; the row schedule and the sync do not.
    let sweeps: Vec<Scene> = [Sweep::Alternate, Sweep::Backward]
        .into_iter()
        .map(|sweep| run(&s, EngineKind::Pinned, &RunConfig { sweep, ..cfg(1) }))
        .collect();
    for (i, pattern) in patterns.iter().enumerate() {
        for (name, c) in &settings {
            let base = match c.sweep {
                Sweep::Forward => &forward,
                Sweep::Alternate => &sweeps[0],
                Sweep::Backward => &sweeps[1],
            };
            // Every pattern on a few settings, every setting on some pattern.
            if (name.len() + i) % 2 == 1 && i > 0 {
                continue;
            }
            let threads = *pattern.iter().max().unwrap();
            let c = RunConfig {
                threads,
                team: TeamPolicy::Pattern(pattern.to_vec()),
                ..c.clone()
            };
            let mut got = s.clone();
            let out = collide::run::simulate(&mut got, EngineKind::Pinned, &c, None, false)
                .unwrap_or_else(|e| panic!("{name}, {pattern:?}: {e}"));
            assert_same(base, &got, &format!("{name}, team sizes {pattern:?}"));
            assert_eq!(
                out.stats.team_steps.iter().filter(|&&n| n > 0).count(),
                pattern
                    .iter()
                    .collect::<std::collections::BTreeSet<_>>()
                    .len(),
                "{name}, {pattern:?}: every size in the pattern ran"
            );
        }
    }
    // The strategies that are not by rows.
    for strategy in [
        StrategyKind::Cell,
        StrategyKind::Components,
        StrategyKind::GraphColor,
    ] {
        let c = RunConfig { strategy, ..cfg(1) };
        let base = run(&s, EngineKind::Pinned, &c);
        let c = RunConfig {
            threads: 3,
            team: TeamPolicy::Pattern(vec![3, 1, 2]),
            ..c
        };
        assert_same(
            &base,
            &run(&s, EngineKind::Pinned, &c),
            &format!("{strategy:?}, team sizes 3,1,2"),
        );
    }
}

#[test]
fn rows_cut_into_tiles_give_the_same_bits_at_every_thread_count() {
    use collide::state::config::Tiles;
    // A dense rush (the jam in a corner: tiles that wait on each other for hundreds of
    // passes), a wide sparse one, and the course's random scene.
    let wide = collide::physics::scenegen::generate(&collide::physics::scenegen::GenParams {
        n: 6000,
        l: 6000,
        r: 20,
        steps: 25,
        vmin: 2.0,
        vmax: 5.0,
        seed: 12,
    });
    for (name, s) in [
        ("dense", dense()),
        ("wide", wide),
        (
            "random70",
            collide::format::read_scene(&data("small/random70.in")).unwrap(),
        ),
    ] {
        // Supercells 6 cells wide: rows of 6 or more of them, room for 3 tiles or more.
        let cfg = |t: usize| RunConfig {
            group_width: Some(6),
            ..cfg(t)
        };
        let lay = |tiles: usize| {
            let c = RunConfig {
                tiles: Tiles::Fixed(tiles),
                ..cfg(2)
            };
            collide::state::layout::Layout::new(&s, &c).unwrap().tiles
        };
        assert!(
            lay(2) == 2 && lay(99) >= 3,
            "{name}: {} and {} tiles",
            lay(2),
            lay(99)
        );
        let base = run(&s, EngineKind::Pinned, &cfg(1));
        let sweeps: Vec<Scene> = [Sweep::Alternate, Sweep::Backward]
            .into_iter()
            .map(|sweep| run(&s, EngineKind::Pinned, &RunConfig { sweep, ..cfg(1) }))
            .collect();
        for (t, tiles) in [(1, 3), (2, 2), (3, 3), (5, 5), (8, 4), (3, 99)] {
            for sync in [SubpassSync::Neighbours, SubpassSync::Barrier] {
                let c = RunConfig {
                    tiles: Tiles::Fixed(tiles),
                    subpass_sync: sync,
                    ..cfg(t)
                };
                let got = run_checked(&s, EngineKind::Pinned, &c);
                assert_same(
                    &base,
                    &got,
                    &format!("{name}: T = {t}, {tiles} tiles, {sync:?}"),
                );
            }
        }
        for (k, sweep) in [Sweep::Alternate, Sweep::Backward].into_iter().enumerate() {
            let c = RunConfig {
                tiles: Tiles::Fixed(3),
                sweep,
                ..cfg(3)
            };
            let got = run(&s, EngineKind::Pinned, &c);
            assert_same(&sweeps[k], &got, &format!("{name}: {sweep:?}, 3 tiles"));
        }
        let c = RunConfig {
            tiles: Tiles::Fixed(4),
            rows: RowSchedule::Dynamic,
            ..cfg(3)
        };
        assert_same(
            &base,
            &run(&s, EngineKind::Pinned, &c),
            &format!("{name}: dynamic"),
        );
        let c = RunConfig {
            tiles: Tiles::Fixed(3),
            ..cfg(3)
        };
        assert_same(
            &base,
            &run(&s, EngineKind::Rayon, &c),
            &format!("{name}: rayon"),
        );
    }
}

#[test]
fn tiles_follow_the_team_and_the_row() {
    use collide::state::config::{RowSchedule as R, Tiles};
    // Whole rows for small teams, for teams larger than the machine, and for schedules that
    // own whole rows; never tiles narrower than two supercells.
    assert_eq!(Tiles::Auto.count(4, 64, 13, R::Rebalance), 1);
    assert_eq!(Tiles::Auto.count(8, 64, 13, R::Rebalance), 1);
    assert_eq!(Tiles::Auto.count(16, 8, 13, R::Rebalance), 1);
    assert_eq!(Tiles::Auto.count(16, 64, 13, R::Rebalance), 2);
    assert_eq!(Tiles::Auto.count(32, 64, 13, R::Rebalance), 3);
    assert_eq!(Tiles::Auto.count(64, 64, 13, R::Rebalance), 3);
    assert_eq!(Tiles::Auto.count(32, 64, 5, R::Rebalance), 2);
    assert_eq!(Tiles::Auto.count(16, 64, 13, R::Cyclic), 1);
    assert_eq!(Tiles::Fixed(99).count(2, 2, 13, R::Rebalance), 6);
    assert_eq!(Tiles::Fixed(5).count(2, 2, 3, R::Dynamic), 1);
}

/// Splits weighed by learned speeds move every static block between steps, and a handicapped
/// worker drives them far from equal: the bits stay those of one thread, for every row
/// schedule, at odd team sizes and past the cores, run after run.
#[test]
fn speed_shares_and_handicaps_give_the_same_bits() {
    use collide::state::config::{SharesMode, TeamPolicy};
    let s = dense();
    let base = run(&s, EngineKind::Pinned, &cfg(1));
    for rows in ROW_SCHEDULES {
        for (t, handicap) in [
            (2, vec![(1, 0.3)]),
            (3, vec![(0, 0.5)]),
            (5, vec![(1, 0.4), (3, 0.7)]),
        ] {
            for shares in [SharesMode::Speed, SharesMode::Equal] {
                let c = RunConfig {
                    rows,
                    shares,
                    handicap: handicap.clone(),
                    team: TeamPolicy::Fixed,
                    ..cfg(t)
                };
                for rep in 0..2 {
                    assert_same(
                        &base,
                        &run(&s, EngineKind::Pinned, &c),
                        &format!("{rows:?}, T = {t}, {shares:?}, handicap {handicap:?}, run {rep}"),
                    );
                }
            }
        }
    }
    // The first step's disc set filled by one thread instead of by each block's mover.
    for t in [3, 5] {
        let c = RunConfig {
            numa: false,
            ..cfg(t)
        };
        assert_same(
            &base,
            &run(&s, EngineKind::Pinned, &c),
            &format!("--numa off, T = {t}"),
        );
    }
    // A team that changes size keeps each worker's speed between its steps.
    let c = RunConfig {
        handicap: vec![(2, 0.5)],
        team: TeamPolicy::Pattern(vec![3, 1, 2, 3]),
        ..cfg(3)
    };
    assert_same(
        &base,
        &run(&s, EngineKind::Pinned, &c),
        "team sizes 3,1,2,3 with a handicap",
    );
}

/// `--observe` writes a function of the scene and the options alone: each task's impulses are
/// added exactly, so the file has the same bytes run after run, at every team size and
/// schedule, under speed shares and handicaps, and in the rayon baseline, as at one thread.
#[test]
fn observables_have_the_same_bits_run_after_run_at_every_team() {
    let dir = tmpdir("observe-bits");
    let gas = dir.join("gas.in");
    collide_ok(&[
        "gen",
        "--preset",
        "gas-2000-0.5",
        "--out",
        gas.to_str().unwrap(),
    ]);
    let rush = dir.join("rush.in");
    collide_ok(&[
        "gen",
        "--preset",
        "rush-10k-0.9",
        "--steps",
        "40",
        "--out",
        rush.to_str().unwrap(),
    ]);
    for scene in [&gas, &rush] {
        let (obs, json) = (dir.join("o.csv"), dir.join("s.json"));
        // The observables file, and the figures of --stats-json that are the scene's and the
        // options' (every step's record: collisions, candidates, energy, top speed; the
        // summary's means and observables), leaving out the times, the places and the learned
        // speeds.
        let observe = |args: &[&str]| -> (Vec<u8>, serde_json::Value) {
            let mut all = vec![
                "run",
                scene.to_str().unwrap(),
                "-q",
                "--observe",
                obs.to_str().unwrap(),
                "--stats-json",
                json.to_str().unwrap(),
            ];
            all.extend(args);
            collide_ok(&all);
            let doc: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
            let sm = &doc["summary"];
            let means = [
                "collisions_mean",
                "pairs_mean",
                "passes_mean",
                "passes_max",
                "unresolved_steps",
                "reused_bins_steps",
            ]
            .map(|k| sm[k].clone());
            let figures = serde_json::json!({
                "steps": doc["steps"],
                "observables": sm["observables"],
                "means": means,
            });
            (std::fs::read(&obs).unwrap(), figures)
        };
        let base = observe(&["-t", "1"]);
        assert!(base.0.len() > 100);
        assert!(base.1["steps"][3]["energy"].as_f64().unwrap() > 0.0);
        let settings: [&[&str]; 7] = [
            &["-t", "3", "--team", "fixed"],
            &["-t", "5", "--team", "fixed"],
            &["-t", "2"],
            &["-t", "3", "--team", "2,1,3"],
            &["-t", "3", "--team", "fixed", "--handicap", "1:0.4"],
            &["-t", "2", "--shares", "equal", "--rows", "dynamic"],
            &["--engine", "rayon", "-t", "3"],
        ];
        for args in settings {
            for rep in 0..5 {
                let got = observe(args);
                assert!(
                    got.0 == base.0,
                    "{}: {args:?}, run {rep}: the observables differ from -t 1",
                    scene.display()
                );
                assert_eq!(
                    got.1,
                    base.1,
                    "{}: {args:?}, run {rep}: --stats-json's figures differ from -t 1",
                    scene.display()
                );
            }
        }
    }
    let _ = std::fs::remove_dir_all(dir);
}
