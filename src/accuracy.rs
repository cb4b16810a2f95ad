//! Accuracy metrics of a state: how far it is from "nothing collides" and how far the
//! conserved quantities drifted. Computed on one thread from the state in id order (only with
//! `--stats`), so they cost nothing otherwise.

use crate::model;
use crate::scene::Scene;
use crate::validate::{definite_pair, definite_wall, for_each_near_pair};

/// Accuracy of one state.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Accuracy {
    /// Discs in a collision by the validator's definite test (tolerances 1e-4).
    pub colliding_definite: u64,
    /// Discs in a collision by the model's own test (approach below -tolerance, walls exact).
    pub colliding_tight: u64,
    /// Deepest overlap, `2r - distance`, over all pairs (0 if none overlap).
    pub deepest_overlap: f64,
    /// Energy relative to the initial: `E / E0 - 1`.
    pub energy_drift: f64,
    /// Momentum change against the initial, `|P - P0|` (walls change it legitimately).
    pub momentum_drift: f64,
}

/// Measure `s` against the initial energy and momentum `e0`, `p0`; `tol` is the approach
/// tolerance the run used.
pub fn measure(s: &Scene, e0: f64, p0: (f64, f64), tol: f64) -> Accuracy {
    let n = s.n();
    let (r, l) = (s.r, s.l);
    let mut definite: Vec<bool> = (0..n)
        .map(|i| definite_wall(s.x[i], s.y[i], s.vx[i], s.vy[i], r, l))
        .collect();
    let mut tight: Vec<bool> = (0..n)
        .map(|i| model::wall_collides(s.x[i], s.y[i], s.vx[i], s.vy[i], r, l))
        .collect();
    let mut deepest = 0.0f64;
    for_each_near_pair(s, |a, b, d2| {
        if !model::overlaps(d2, r) {
            return;
        }
        deepest = deepest.max(2.0 * r - d2.sqrt());
        let g = model::PairGeom::new(s.x[a], s.y[a], s.x[b], s.y[b]);
        let dot = model::approach(&g, s.vx[a], s.vy[a], s.vx[b], s.vy[b]);
        if definite_pair(d2, dot, r) {
            definite[a] = true;
            definite[b] = true;
        }
        if dot < -tol {
            tight[a] = true;
            tight[b] = true;
        }
    });
    let (px, py) = (s.vx.iter().sum::<f64>(), s.vy.iter().sum::<f64>());
    Accuracy {
        colliding_definite: definite.iter().filter(|&&c| c).count() as u64,
        colliding_tight: tight.iter().filter(|&&c| c).count() as u64,
        deepest_overlap: deepest,
        energy_drift: if e0 > 0.0 { s.energy() / e0 - 1.0 } else { 0.0 },
        momentum_drift: (px - p0.0).hypot(py - p0.1),
    }
}

/// The f64 spacing at the largest coordinate of a scene, against its radius: above 1e-3 the
/// positions can no longer be held to the validator's tolerance relative to a disc.
pub fn precision_warning(s: &Scene) -> Option<String> {
    let top =
        s.x.iter()
            .chain(&s.y)
            .map(|v| v.abs())
            .fold(s.l.abs(), f64::max);
    let spacing = f64::EPSILON * top;
    (spacing > 1e-3 * s.r).then(|| {
        format!(
            "warning: coordinates reach {top:e}, where doubles are {spacing:e} apart ({:.1e} of the radius {}): \
             positions and overlaps are only that precise",
            spacing / s.r,
            s.r
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_collisions_and_overlap() {
        let mut s = Scene::new(100.0, 1.0, 1);
        s.push(10.0, 10.0, 1.0, 0.0);
        s.push(11.5, 10.0, -1.0, 0.0); // overlapping by 0.5 and approaching
        s.push(50.0, 50.0, 0.0, 0.0);
        let a = measure(&s, s.energy(), (0.0, 0.0), 1e-7);
        assert_eq!((a.colliding_definite, a.colliding_tight), (2, 2));
        assert!((a.deepest_overlap - 0.5).abs() < 1e-12);
        assert_eq!(a.energy_drift, 0.0);
    }

    #[test]
    fn warns_near_1e15_only() {
        let mut s = Scene::new(1e15, 1.0, 1);
        s.push(1e15 - 10.0, 5.0, 0.0, 0.0);
        assert!(precision_warning(&s).is_some());
        let mut s = Scene::new(1e9, 1.0, 1);
        s.push(5e8, 5.0, 0.0, 0.0);
        assert!(precision_warning(&s).is_none());
    }
}
