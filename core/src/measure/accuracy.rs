//! Accuracy metrics of a state: how far it is from "nothing collides" and how far the
//! conserved quantities drifted. Computed on one thread from the state in id order (only with
//! `--stats`), so they cost nothing otherwise.

use crate::measure::validate::{definite_pair, definite_wall, for_each_near_pair};
use crate::physics::model;
use crate::physics::real::Precision;
use crate::physics::scene::Scene;

/// Accuracy of one state.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Accuracy {
    /// Discs in a collision by the validator's definite test (tolerances 1e-4).
    pub colliding_definite: u64,
    /// Discs in a collision by the model's own test (approach below -1e-7, walls exact), whatever
    /// tolerance the run resolved with.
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

/// What the engine's floating-point type can hold of a scene, decided before the run.
///
/// The coordinates' spacing is compared with the radius: above 1e-3 of it, positions and
/// overlaps are only that precise. In f64 that is a warning (near 1e15 for r = 1; there is no
/// wider type to offer). In f32 it is a refusal (near 8e3 for r = 1, 2e5 for r = 30), because
/// f64 holds the scene.
///
/// For f32 it also bounds the rounding of the two quantities the validator tests with fixed
/// margins: a squared distance near contact (about `3/2 eps 4r^2`, against the validator's
/// overlap margin of 1e-7) and an approach speed (about `2 eps (2r)(2 vmax)`, against its margin
/// of 1e-4). Above them, the validator (which reads the state in f64) can find a definite
/// collision that the f32 engine could not see, so the run warns with both figures.
///
/// Returns the warnings, or the refusal.
pub fn precision_check(s: &Scene, p: Precision) -> std::result::Result<Vec<String>, String> {
    use crate::physics::scene::max_abs;
    let top = max_abs(&s.y, max_abs(&s.x, s.l.abs()));
    precision_check_of(s.r, top, s.max_speed(), p)
}

/// [`precision_check`] of a scene of radius `r` whose largest coordinate (or side) is `top`
/// and largest speed `vmax`: what the distributed engine's ranks find together.
pub fn precision_check_of(
    r: f64,
    top: f64,
    vmax: f64,
    p: Precision,
) -> std::result::Result<Vec<String>, String> {
    let eps = p.spacing(1.0);
    let name = p.name();
    let spacing = p.spacing(top);
    // f32 also overflows to infinity beyond 3.4e38; treat that as no spacing at all.
    let fine = spacing <= 1e-3 * r && (p == Precision::F64 || top <= f32::MAX as f64);
    let coarse = !fine;
    use crate::format::decimal::human;
    let what = format!(
        "coordinates reach {}, where {name} values are {} apart ({} of the radius {})",
        human(top),
        human(spacing),
        human(spacing / r),
        human(r)
    );
    if coarse && p == Precision::F32 {
        return Err(format!(
            "--precision f32 cannot hold this scene: {what}; positions and overlaps would be no \
             more precise than that. Run it in f64 (the default)"
        ));
    }
    let mut warnings = Vec::new();
    if coarse {
        warnings.push(format!(
            "warning: {what}: positions and overlaps are only that precise"
        ));
    }
    if p == Precision::F32 {
        let d2_err = 1.5 * eps * 4.0 * r * r;
        let dot_err = 2.0 * eps * (2.0 * r) * (2.0 * vmax);
        if d2_err > 1e-7 || dot_err > 1e-4 {
            warnings.push(format!(
                "warning: --precision f32 rounds squared distances near contact by up to {d2_err:.1e} \
                 (the validator's overlap margin is 1e-7) and approach speeds by up to {dot_err:.1e} \
                 (its margin is 1e-4), so the validator, reading the state in f64, may find collisions \
                 the engine could not see; --accuracy counts them"
            ));
        }
    }
    Ok(warnings)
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
    fn f64_warns_near_1e15_only() {
        let mut s = Scene::new(1e15, 1.0, 1);
        s.push(1e15 - 10.0, 5.0, 0.0, 0.0);
        assert_eq!(precision_check(&s, Precision::F64).unwrap().len(), 1);
        let mut s = Scene::new(1e9, 1.0, 1);
        s.push(5e8, 5.0, 0.0, 0.0);
        assert!(precision_check(&s, Precision::F64).unwrap().is_empty());
    }

    #[test]
    fn f32_refuses_a_huge_box_and_warns_on_a_course_scene() {
        let mut s = Scene::new(1e9, 1.0, 1);
        s.push(5e8, 5.0, 0.0, 0.0);
        let e = precision_check(&s, Precision::F32).unwrap_err();
        assert!(e.contains("cannot hold") && e.contains("f64"), "{e}");
        let mut s = Scene::new(20000.0, 34.0, 1);
        s.push(10.0, 19990.0, 5.0, 5.0);
        let w = precision_check(&s, Precision::F32).unwrap();
        assert_eq!(w.len(), 1);
        assert!(w[0].contains("1e-4"), "{}", w[0]);
        // A tiny slow scene is within both margins.
        let mut s = Scene::new(10.0, 0.1, 1);
        s.push(5.0, 5.0, 0.01, 0.0);
        assert!(precision_check(&s, Precision::F32).unwrap().is_empty());
    }
}
