//! Detection finds every overlapping pair and wall disc, whatever the crowding: the first
//! step's counts of every engine, at odd thread counts and with a skin, against a brute-force
//! count over all pairs at the moved positions. Crowded cells exercise detection's long
//! candidate runs (more than a disc's fixed slots) and its spill of candidates in pieces.

mod common;
use collide::engine::{EngineKind, StepInfo, StepObserver};
use collide::error::Result;
use collide::physics::model;
use collide::physics::scene::Scene;
use collide::state::config::SkinSize;
use common::*;

/// Keeps the first step's counts.
struct First(Option<(u64, u64)>);

impl StepObserver for First {
    fn after_step(&mut self, _: &Scene, info: &StepInfo) -> Result<()> {
        if info.step == 1 {
            self.0 = Some((info.pairs, info.wall_discs));
        }
        Ok(())
    }
}

fn first_step(s: &Scene, kind: EngineKind, threads: usize, skin: f64) -> (u64, u64) {
    let mut s = s.clone();
    s.steps = 1;
    let mut c = cfg(threads);
    c.skin = SkinSize::Radii(skin);
    let mut rec = First(None);
    collide::engine::make(kind, &c)
        .run(&mut s, &mut rec)
        .unwrap_or_else(|e| panic!("{kind:?} x{threads}: {e}"));
    rec.0.expect("one step")
}

/// Overlapping pairs and wall discs after the first move, over all pairs.
fn brute_force(s: &Scene) -> (u64, u64) {
    let n = s.n();
    let x: Vec<f64> = (0..n).map(|i| s.x[i] + s.vx[i]).collect();
    let y: Vec<f64> = (0..n).map(|i| s.y[i] + s.vy[i]).collect();
    let contact = model::contact_d2(s.r);
    let mut pairs = 0;
    for i in 0..n {
        for j in i + 1..n {
            let (dx, dy) = (x[j] - x[i], y[j] - y[i]);
            pairs += u64::from(dx * dx + dy * dy <= contact);
        }
    }
    let walls = (0..n)
        .filter(|&i| model::overlaps_wall(x[i], y[i], s.r, s.l))
        .count() as u64;
    (pairs, walls)
}

/// `n` discs at random in the square `[x0, x0 + side]^2`, speeds up to `v` (a fixed LCG, so the
/// scene is the same on every run).
fn blob(l: f64, r: f64, n: usize, x0: f64, side: f64, v: f64, seed: u64) -> Scene {
    let mut state = seed;
    let mut next = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut s = Scene::new(l, r, 1);
    for _ in 0..n {
        let (x, y) = (x0 + side * next(), x0 + side * next());
        let (vx, vy) = (v * (2.0 * next() - 1.0), v * (2.0 * next() - 1.0));
        s.push(x, y, vx, vy);
    }
    s
}

fn check(name: &str, s: &Scene) {
    let want = brute_force(s);
    assert!(want.0 > 0, "{name}: the scene should have overlaps");
    assert_eq!(
        first_step(s, EngineKind::Reference, 1, 0.0),
        want,
        "{name}: reference"
    );
    for t in [1, 2, 3, 5] {
        for skin in [0.0, 1.0] {
            let got = first_step(s, EngineKind::Pinned, t, skin);
            assert_eq!(got, want, "{name}: pinned x{t}, skin {skin} r");
        }
    }
    assert_eq!(
        first_step(s, EngineKind::Rayon, 3, 0.0),
        want,
        "{name}: rayon x3"
    );
}

#[test]
fn uniform_scenes_at_several_densities() {
    // 3000 discs of radius 1 over the box: area fractions about 0.1, 0.5 and 0.85.
    for (k, l) in [(0, 300.0), (1, 137.0), (2, 105.0)] {
        let s = blob(l, 1.0, 3000, 0.0, l, 0.4, 11 + k);
        check(&format!("uniform, L {l}"), &s);
    }
}

#[test]
fn crowded_cells_with_many_discs_each() {
    // 600 discs in a 12 x 12 corner of cells 2 wide: about 17 discs a cell, so a disc has
    // far more candidates than its fixed slots, and a supercell thousands.
    let s = blob(200.0, 1.0, 600, 20.0, 12.0, 0.3, 5);
    check("crowded", &s);
}

#[test]
fn one_huge_cell_in_a_sparse_box() {
    // The grid is capped at 4 cells a disc: cells about 22 000 wide, so the whole blob of 400
    // discs is one cell and each disc's run of candidates is the rest of it.
    let s = blob(1e6, 1.0, 400, 5e5, 40.0, 0.5, 9);
    check("one cell", &s);
}

#[test]
fn discs_on_the_walls() {
    // A blob straddling the corner at the origin, partly outside the box.
    let s = blob(100.0, 1.5, 500, -5.0, 20.0, 0.5, 3);
    check("corner", &s);
}
