//! Every shared input validates at every step with every engine, and the hand-made scenes move
//! exactly as worked out by hand.

mod common;
use collide::engine::{EngineKind, NoObserver, StepInfo, StepObserver};
use collide::error::Result;
use collide::physics::scene::Scene;
use common::*;

const ENGINES: [EngineKind; 3] = [EngineKind::Reference, EngineKind::Pinned, EngineKind::Rayon];

#[test]
fn correctness_inputs_validate_every_step() {
    for p in inputs("correctness") {
        let s = load(&p);
        for kind in ENGINES {
            for t in [1, 2, 3] {
                run_checked(&s, kind, &cfg(t));
            }
        }
    }
}

#[test]
fn small_inputs_validate_every_step() {
    for p in inputs("small") {
        let s = load(&p);
        for kind in ENGINES {
            run_checked(&s, kind, &cfg(2));
        }
    }
}

#[test]
fn standard_input_validates_every_step() {
    let s = load(&data("standard/10k_density_0.9.in"));
    run_checked(&s, EngineKind::Pinned, &cfg(2));
}

/// Records every step's state.
struct Recorder(Vec<Scene>);

impl StepObserver for Recorder {
    fn after_step(&mut self, s: &Scene, _: &StepInfo) -> Result<()> {
        self.0.push(s.clone());
        Ok(())
    }
}

fn trace(s: &Scene, kind: EngineKind) -> Vec<Scene> {
    let mut s = s.clone();
    let mut rec = Recorder(Vec::new());
    collide::engine::make(kind, &cfg(2))
        .run(&mut s, &mut rec)
        .unwrap();
    rec.0
}

#[test]
fn corner_disc_bounces_as_worked_out_by_hand() {
    // r = 1, L = 10, from (4, 4) with velocity (-1, -1). It reaches (1, 1) at step 3, where
    // x - r = 0 and it moves into both walls: both components flip. It then climbs by 1 per step
    // and reaches (9, 9) at step 11 (x + r = 10): both flip again; back at (1, 1) at step 19;
    // by step 25 it is at (7, 7) moving (1, 1).
    let s = load(&data("correctness/corner.in"));
    for kind in ENGINES {
        let steps = trace(&s, kind);
        assert_eq!(steps.len(), 25);
        for (k, st) in steps.iter().enumerate() {
            let t = k as i64 + 1;
            let (pos, v) = match t {
                1..=2 => (4 - t, -1),
                3..=10 => (1 + (t - 3), 1),
                11..=18 => (9 - (t - 11), -1),
                _ => (1 + (t - 19), 1),
            };
            let want = [pos as f64, pos as f64, v as f64, v as f64];
            assert_eq!(
                [st.x[0], st.y[0], st.vx[0], st.vy[0]],
                want,
                "{kind:?} step {t}"
            );
        }
    }
}

#[test]
fn two_discs_collide_as_worked_out_by_hand() {
    // r = 1, L = 10. Disc 0 from (8, 6) moving (-1, 0); disc 1 from (2, 2) moving (0, 1).
    // Step 4: (4, 6) and (2, 6) touch (distance 2 = 2r): d = (-2, 0), dv = (1, 1), dot = -2,
    //   s = -2/4: disc 0 stops, disc 1 takes (-1, 1).
    // Step 5: disc 1 at (1, 7) touches the left wall moving left: (1, 1).
    // Step 7: disc 1 at (3, 9) touches the top wall: (1, -1).
    // Step 8: disc 1 at (4, 8) touches disc 0 at (4, 6): d = (0, 2), dv = (1, -1), dot = -2:
    //   disc 0 takes (0, -1), disc 1 keeps (1, 0).
    // Step 13: disc 0 at (4, 1) reflects off the floor: (0, 1); disc 1 at (9, 8) off the right
    //   wall: (-1, 0).
    // Step 18: disc 0 at (4, 6), disc 1 at (4, 8): d = (0, 2), dv = (-1, -1), dot = -2:
    //   disc 0 stops, disc 1 takes (-1, 1).
    // Step 19: disc 1 at (3, 9) off the top wall: (-1, -1). Step 21: at (1, 7) off the left
    //   wall: (1, -1). Step 22: at (2, 6) touching disc 0 at (4, 6): d = (-2, 0), dv = (1, -1),
    //   dot = -2: disc 0 takes (1, 0), disc 1 (0, -1).
    let expect: &[(usize, [f64; 8])] = &[
        (3, [5., 6., -1., 0., 2., 5., 0., 1.]),
        (4, [4., 6., 0., 0., 2., 6., -1., 1.]),
        (5, [4., 6., 0., 0., 1., 7., 1., 1.]),
        (7, [4., 6., 0., 0., 3., 9., 1., -1.]),
        (8, [4., 6., 0., -1., 4., 8., 1., 0.]),
        (13, [4., 1., 0., 1., 9., 8., -1., 0.]),
        (18, [4., 6., 0., 0., 4., 8., -1., 1.]),
        (19, [4., 6., 0., 0., 3., 9., -1., -1.]),
        (21, [4., 6., 0., 0., 1., 7., 1., -1.]),
        (22, [4., 6., 1., 0., 2., 6., 0., -1.]),
    ];
    let s = load(&data("correctness/patterns.in"));
    for kind in ENGINES {
        let steps = trace(&s, kind);
        for &(t, want) in expect {
            let st = &steps[t - 1];
            let got = [
                st.x[0], st.y[0], st.vx[0], st.vy[0], st.x[1], st.y[1], st.vx[1], st.vy[1],
            ];
            assert_eq!(got, want, "{kind:?} step {t}");
        }
    }
}

#[test]
fn cradle_passes_its_motion_down_the_line() {
    // Disc 0 moves left, bounces off the wall, and comes back: its motion must reach disc 3 at
    // the far end (which starts at rest), and each disc must have moved at some step.
    let s = load(&data("correctness/cradle.in"));
    for kind in ENGINES {
        let steps = trace(&s, kind);
        let mut moved = [false; 4];
        let mut order = Vec::new();
        for st in &steps {
            for (i, m) in moved.iter_mut().enumerate() {
                if st.vx[i] != 0.0 && !*m {
                    *m = true;
                    order.push(i);
                }
            }
        }
        assert_eq!(
            order,
            vec![0, 1, 2, 3],
            "{kind:?}: the push must travel down the line in order"
        );
        // Energy stays that of one disc at speed 0.01.
        let last = steps.last().unwrap();
        assert!(
            (last.energy() - 1e-4).abs() < 1e-12,
            "{kind:?}: energy {}",
            last.energy()
        );
    }
}

#[test]
fn empty_and_single_disc_scenes() {
    let mut s = Scene::new(10.0, 1.0, 5);
    for kind in ENGINES {
        let mut e = s.clone();
        collide::engine::make(kind, &cfg(3))
            .run(&mut e, &mut NoObserver)
            .unwrap();
        assert_eq!(e.n(), 0);
    }
    // From (5, 5) at (1, 0.5): x reaches 9 at step 4 (x + r = L) and reflects, so after step 5
    // the disc is at (8, 7.5) moving (-1, 0.5).
    s.push(5.0, 5.0, 1.0, 0.5);
    for kind in ENGINES {
        let e = run_checked(&s, kind, &cfg(3));
        assert_eq!(
            [e.x[0], e.y[0], e.vx[0], e.vy[0]],
            [8.0, 7.5, -1.0, 0.5],
            "{kind:?}"
        );
    }
}

#[test]
fn every_strategy_validates_every_shared_input() {
    use collide::kernels::resolve::StrategyKind;
    let strategies = [
        StrategyKind::Cell,
        StrategyKind::Supercell,
        StrategyKind::Rows,
        StrategyKind::Components,
        StrategyKind::GraphColor,
    ];
    let mut inputs = inputs("correctness");
    inputs.extend(common::inputs("small"));
    for p in &inputs {
        let s = load(p);
        for strategy in strategies {
            let base = run_checked(
                &s,
                EngineKind::Pinned,
                &collide::engine::RunConfig { strategy, ..cfg(1) },
            );
            for t in [2, 3] {
                let c = collide::engine::RunConfig { strategy, ..cfg(t) };
                assert_same(
                    &base,
                    &run_checked(&s, EngineKind::Pinned, &c),
                    &format!("{strategy:?} T = {t} on {}", p.display()),
                );
            }
        }
    }
    // The 10k standard inputs, every strategy at 3 threads.
    for p in common::inputs("standard") {
        let s = load(&p);
        for strategy in strategies {
            run_checked(
                &s,
                EngineKind::Pinned,
                &collide::engine::RunConfig { strategy, ..cfg(3) },
            );
        }
    }
}
