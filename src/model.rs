//! The collision rules of `MODEL.md`, in one place.
//!
//! Every engine (reference, pinned, rayon) and the validator call these functions; no engine
//! carries its own copy of a formula, so a change to the model is a change to this file alone.

/// A pair "moves closer" only when its approach speed `dot` is below `-APPROACH_TOL`.
pub const APPROACH_TOL: f64 = 1e-7;

/// Geometry of an overlapping pair, fixed for a whole step because positions do not change while
/// resolving. `dx, dy` point from the first disc to the second.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairGeom {
    /// `x2 - x1`.
    pub dx: f64,
    /// `y2 - y1`.
    pub dy: f64,
    /// `1 / (dx*dx + dy*dy)` (0 for coincident centres, which can never collide), computed once per step so
    /// that the many resolutions of a dense pile multiply instead of divide.
    pub inv_d2: f64,
}

impl PairGeom {
    /// Geometry from the two centres.
    #[inline]
    pub fn new(x1: f64, y1: f64, x2: f64, y2: f64) -> Self {
        let dx = x2 - x1;
        let dy = y2 - y1;
        let d2 = dx * dx + dy * dy;
        PairGeom {
            dx,
            dy,
            inv_d2: inv_d2(d2),
        }
    }
}

/// `1 / d2`, or 0 for coincident centres (whose approach speed is 0, so they never collide).
#[inline]
pub fn inv_d2(d2: f64) -> f64 {
    if d2 > 0.0 { 1.0 / d2 } else { 0.0 }
}

/// The geometry of two discs if they overlap. Tests before it divides: detection looks at
/// many more candidates than it keeps.
#[inline]
pub fn overlap_geom(x1: f64, y1: f64, x2: f64, y2: f64, r: f64) -> Option<PairGeom> {
    let (dx, dy) = (x2 - x1, y2 - y1);
    let d2 = dx * dx + dy * dy;
    overlaps(d2, r).then(|| PairGeom::new(x1, y1, x2, y2))
}

/// `(2r)^2`, the squared distance at or below which two discs overlap.
#[inline]
pub fn contact_d2(r: f64) -> f64 {
    let d = 2.0 * r;
    d * d
}

/// Whether two discs whose centres are `d2` apart (squared) overlap.
#[inline]
pub fn overlaps(d2: f64, r: f64) -> bool {
    d2 <= contact_d2(r)
}

/// Whether a disc at `x` (one axis) overlaps either wall of the box `[0, l]`.
#[inline]
pub fn overlaps_wall_axis(x: f64, r: f64, l: f64) -> bool {
    x - r <= 0.0 || x + r >= l
}

/// Whether a disc at `(x, y)` overlaps any wall.
#[inline]
pub fn overlaps_wall(x: f64, y: f64, r: f64, l: f64) -> bool {
    overlaps_wall_axis(x, r, l) || overlaps_wall_axis(y, r, l)
}

/// One axis of the wall rule: returns the new velocity if the disc collides with a wall on this
/// axis (overlaps it and moves into it), `None` otherwise.
///
/// The left/bottom wall takes precedence, exactly as MODEL.md orders the cases; a disc wider
/// than the box therefore never stops colliding, which the resolve loop must detect.
#[inline]
pub fn wall_axis(x: f64, v: f64, r: f64, l: f64) -> Option<f64> {
    let low = x - r <= 0.0;
    let high = x + r >= l;
    if (low && v < 0.0) || (high && v > 0.0) {
        Some(if low { v.abs() } else { -v.abs() })
    } else {
        None
    }
}

/// The wall rule on both axes. Returns true if the disc collided (and its velocity changed).
#[inline]
pub fn resolve_wall(x: f64, y: f64, vx: &mut f64, vy: &mut f64, r: f64, l: f64) -> bool {
    let mut hit = false;
    if let Some(v) = wall_axis(x, *vx, r, l) {
        *vx = v;
        hit = true;
    }
    if let Some(v) = wall_axis(y, *vy, r, l) {
        *vy = v;
        hit = true;
    }
    hit
}

/// Whether a disc collides with a wall, without changing it.
#[inline]
pub fn wall_collides(x: f64, y: f64, vx: f64, vy: f64, r: f64, l: f64) -> bool {
    wall_axis(x, vx, r, l).is_some() || wall_axis(y, vy, r, l).is_some()
}

/// Approach speed of an overlapping pair: negative when the discs move closer.
#[inline]
pub fn approach(g: &PairGeom, vx1: f64, vy1: f64, vx2: f64, vy2: f64) -> f64 {
    (vx2 - vx1) * g.dx + (vy2 - vy1) * g.dy
}

/// Whether an overlapping pair collides (moves closer than the model's tolerance).
#[inline]
pub fn pair_collides(g: &PairGeom, vx1: f64, vy1: f64, vx2: f64, vy2: f64, tol: f64) -> bool {
    approach(g, vx1, vy1, vx2, vy2) < -tol
}

/// The pair rule: if the pair collides, exchange the normal components of the velocities and
/// return true. `tol` is the approach tolerance ([`APPROACH_TOL`] in the exact model).
///
/// Branch-free: about half the pairs examined in a dense pile collide, so a branch on the test
/// mispredicts often. A pair that does not collide gets `s = 0`, which leaves its velocities
/// equal (a zero's sign may flip, `-0.0 + 0.0 = 0.0`, which nothing in the model can see).
#[inline]
pub fn resolve_pair(
    g: &PairGeom,
    v1: (&mut f64, &mut f64),
    v2: (&mut f64, &mut f64),
    tol: f64,
) -> bool {
    let dot = approach(g, *v1.0, *v1.1, *v2.0, *v2.1);
    let hit = dot < -tol;
    // s = min(dot, 0) / d2; dot < 0 when it collides, and d2 > 0 because dot != 0 needs dx or
    // dy != 0.
    let s = if hit { dot.min(0.0) * g.inv_d2 } else { 0.0 };
    *v1.0 += s * g.dx;
    *v1.1 += s * g.dy;
    *v2.0 -= s * g.dx;
    *v2.1 -= s * g.dy;
    hit
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn head_on_pair_exchanges_velocities() {
        let g = PairGeom::new(0.0, 0.0, 1.5, 0.0);
        let (mut a, mut b, mut c, mut d) = (1.0, 0.0, -1.0, 0.0);
        assert!(resolve_pair(
            &g,
            (&mut a, &mut b),
            (&mut c, &mut d),
            APPROACH_TOL
        ));
        assert_eq!((a, b, c, d), (-1.0, 0.0, 1.0, 0.0));
        // Now separating: nothing more happens.
        assert!(!resolve_pair(
            &g,
            (&mut a, &mut b),
            (&mut c, &mut d),
            APPROACH_TOL
        ));
    }

    #[test]
    fn coincident_discs_never_produce_nan() {
        let g = PairGeom::new(3.0, 3.0, 3.0, 3.0);
        let (mut a, mut b, mut c, mut d) = (1.0, 2.0, -1.0, 5.0);
        assert!(!resolve_pair(
            &g,
            (&mut a, &mut b),
            (&mut c, &mut d),
            APPROACH_TOL
        ));
        assert!(a.is_finite() && d.is_finite());
    }

    #[test]
    fn wall_rule_follows_model_order() {
        // Overlaps left wall, moving left: reflected.
        assert_eq!(wall_axis(0.5, -2.0, 1.0, 10.0), Some(2.0));
        // Overlaps left wall, moving right: not a collision.
        assert_eq!(wall_axis(0.5, 2.0, 1.0, 10.0), None);
        // Overlaps right wall, moving right.
        assert_eq!(wall_axis(9.5, 2.0, 1.0, 10.0), Some(-2.0));
        // Wider than the box, moving right: collides but the left rule wins, so it never ends.
        assert_eq!(wall_axis(5.0, 1.0, 6.0, 10.0), Some(1.0));
        // Exactly touching counts as overlapping.
        assert_eq!(wall_axis(1.0, -1.0, 1.0, 10.0), Some(1.0));
    }

    #[test]
    fn tolerance_is_strict() {
        let g = PairGeom::new(0.0, 0.0, 1.0, 0.0);
        assert!(!pair_collides(&g, 0.0, 0.0, -1e-7, 0.0, APPROACH_TOL));
        assert!(pair_collides(&g, 0.0, 0.0, -2e-7, 0.0, APPROACH_TOL));
    }
}
