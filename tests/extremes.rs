//! The extremes MODEL.md allows: every engine stays valid (or says clearly why it stops), never
//! produces NaN, and memory follows N, not L^2.

mod common;
use collide::engine::EngineKind;
use collide::physics::scene::Scene;
use common::*;

const ENGINES: [EngineKind; 3] = [EngineKind::Reference, EngineKind::Pinned, EngineKind::Rayon];

fn scene(l: f64, r: f64, steps: u64, discs: &[[f64; 4]]) -> Scene {
    let mut s = Scene::new(l, r, steps);
    for d in discs {
        s.push(d[0], d[1], d[2], d[3]);
    }
    s
}

fn all_valid(s: &Scene) -> Vec<Scene> {
    ENGINES
        .iter()
        .map(|&k| run_checked(s, k, &cfg(3)))
        .collect()
}

#[test]
fn two_discs_on_one_point_never_make_nan() {
    let s = scene(10.0, 1.0, 5, &[[5.0, 5.0, 0.3, 0.1], [5.0, 5.0, -0.2, 0.4]]);
    for e in all_valid(&s) {
        assert!(e.vx.iter().chain(&e.vy).chain(&e.x).all(|v| v.is_finite()));
    }
}

#[test]
fn exactly_touching_discs_collide() {
    // Distance exactly 2r = 2 and approaching: an overlap by the model's "<=".
    let s = scene(
        10.0,
        1.0,
        1,
        &[[3.0, 5.0, 0.0, 0.0], [5.0 + 0.5, 5.0, -0.5, 0.0]],
    );
    for e in all_valid(&s) {
        assert_eq!((e.vx[0], e.vx[1]), (-0.5, 0.0), "head-on exchange");
    }
}

#[test]
fn velocities_far_larger_than_the_box() {
    // Leaves the square by 1e6 in one step, is turned round, and comes back.
    let s = scene(
        100.0,
        1.0,
        3,
        &[[50.0, 50.0, 1e6, 0.0], [52.0, 50.0, 0.0, 0.0]],
    );
    for e in all_valid(&s) {
        assert_eq!(e.vx[0].abs(), 1e6);
        assert!(e.x[0].is_finite());
    }
}

#[test]
fn discs_that_start_outside_the_square() {
    let s = scene(
        100.0,
        2.0,
        10,
        &[
            [-50.0, 50.0, 1.0, 0.0],
            [150.0, 150.0, -1.0, -1.0],
            [50.0, -10.0, 0.0, 3.0],
            [-49.0, 51.0, 0.0, 0.0],
        ],
    );
    for e in all_valid(&s) {
        // Walls only ever turn a disc back towards the box.
        assert!(e.vx[0] > 0.0 && e.vy[2] > 0.0);
    }
}

#[test]
fn huge_sparse_box_stays_small() {
    // L = 1e9, N = 10, r = 1: a grid of 2r cells would be 2.5e17 cells.
    let mut s = Scene::new(1e9, 1.0, 20);
    for i in 0..10 {
        s.push(1e8 * i as f64 + 0.5, 1e8 * i as f64 + 0.5, 1.0, -1.0);
    }
    s.push(1.5, 1.5, 0.0, 0.0);
    let lay = collide::state::layout::Layout::new(&s, &cfg(2)).unwrap();
    assert!(lay.keys() <= 256, "{} keys for 11 discs", lay.keys());
    all_valid(&s);
}

#[test]
fn many_discs_of_tiny_radius() {
    let s = collide::physics::scenegen::generate(&collide::physics::scenegen::GenParams {
        n: 20_000,
        l: 1000,
        r: 1,
        steps: 10,
        vmin: -1.0,
        vmax: 1.0,
        seed: 9,
    });
    all_valid(&s);
}

#[test]
fn coordinates_near_1e15_run_and_warn() {
    let s = scene(
        1e15,
        1.0,
        3,
        &[[1e15 - 10.0, 5.0, 1.0, 0.0], [1e15 - 8.0, 5.0, -1.0, 0.0]],
    );
    let warnings =
        collide::measure::accuracy::precision_check(&s, collide::physics::real::Precision::F64)
            .unwrap();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    all_valid(&s);
    let dir = tmpdir("e15");
    let p = dir.join("e15.in");
    std::fs::write(&p, collide::physics::scenegen::scene_text(&s)).unwrap();
    let o = collide_ok(&["run", p.to_str().unwrap(), "-q"]);
    assert!(stderr(&o).contains("f64 values are"), "{}", stderr(&o));
}

#[test]
fn substeps_keep_energy_and_approach_finer_dynamics() {
    let s = load(&data("small/random40.in"));
    let mut one = s.clone();
    let c = collide::engine::RunConfig {
        accuracy: true,
        ..cfg(2)
    };
    let a = collide::run::simulate(&mut one, EngineKind::Pinned, &c, None, false).unwrap();
    for k in [2, 8] {
        let mut e = s.clone();
        let ck = collide::engine::RunConfig {
            substeps: k,
            ..c.clone()
        };
        let o = collide::run::simulate(&mut e, EngineKind::Pinned, &ck, None, false).unwrap();
        assert_eq!(o.steps.len() as u64, s.steps);
        let drift = o
            .accuracy
            .iter()
            .map(|x| x.energy_drift.abs())
            .fold(0.0, f64::max);
        assert!(drift < 1e-12, "k = {k}: energy drift {drift}");
        let deep = |acc: &[collide::measure::accuracy::Accuracy]| {
            acc.iter().map(|x| x.deepest_overlap).fold(0.0, f64::max)
        };
        assert!(
            deep(&o.accuracy) <= deep(&a.accuracy),
            "k = {k}: sub-steps must not deepen overlaps"
        );
    }
}

/// A long run keeps records of its first steps only, and totals of all: the per-step record
/// must not grow with S (72 bytes a step would be gigabytes at 10^8 steps).
#[test]
fn a_long_run_keeps_bounded_step_records_and_exact_totals() {
    use collide::run::KEPT_STEPS;
    let steps = KEPT_STEPS as u64 + 1000;
    // Two discs bouncing between the walls and off each other, for many steps.
    let s = scene(
        20.0,
        1.0,
        steps,
        &[[5.0, 10.0, 0.7, 0.0], [15.0, 10.0, -0.3, 0.0]],
    );
    for kind in [EngineKind::Reference, EngineKind::Pinned] {
        let mut e = s.clone();
        let o = collide::run::simulate(&mut e, kind, &cfg(2), None, false).unwrap();
        assert_eq!(o.steps.len(), KEPT_STEPS, "{kind:?}");
        assert_eq!(o.totals.steps, steps, "{kind:?}");
        // The totals count the steps past the kept records too.
        let kept: u64 = o.steps.iter().map(|i| i.collisions).sum();
        assert!(o.totals.collisions > kept, "{kind:?}");
        let text =
            collide::run::summary(&collide::physics::scene::Frame::of(&e), kind, &cfg(2), &o);
        assert!(text.contains(&format!("{steps} steps")), "{text}");
    }
}
