//! The collision rules of `MODEL.md`, in one place.
//!
//! Every engine (reference, pinned, rayon) and the validator call these functions; no engine
//! carries its own copy of a formula, so a change to the model is a change to this file alone.
//! The rules are generic over the engine's [`Real`] type, so `--precision f32` runs these same
//! functions in single precision.

use crate::physics::real::Real;

/// A pair "moves closer" only when its approach speed `dot` is below `-APPROACH_TOL`.
pub const APPROACH_TOL: f64 = 1e-7;

/// Geometry of an overlapping pair, fixed for a whole step because positions do not change while
/// resolving. `dx, dy` point from the first disc to the second.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairGeom<R = f64> {
    /// `x2 - x1`.
    pub dx: R,
    /// `y2 - y1`.
    pub dy: R,
    /// `1 / (dx*dx + dy*dy)` (0 for coincident centres, which can never collide), computed once per step so
    /// that the many resolutions of a dense pile multiply instead of divide.
    pub inv_d2: R,
}

impl<R: Real> PairGeom<R> {
    /// Geometry from the two centres.
    #[inline]
    pub fn new(x1: R, y1: R, x2: R, y2: R) -> Self {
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
pub fn inv_d2<R: Real>(d2: R) -> R {
    if d2 > R::ZERO { R::ONE / d2 } else { R::ZERO }
}

/// The geometry of two discs if they overlap. Tests before it divides: detection looks at
/// many more candidates than it keeps.
#[inline]
pub fn overlap_geom<R: Real>(x1: R, y1: R, x2: R, y2: R, r: R) -> Option<PairGeom<R>> {
    let (dx, dy) = (x2 - x1, y2 - y1);
    let d2 = dx * dx + dy * dy;
    overlaps(d2, r).then(|| PairGeom::new(x1, y1, x2, y2))
}

/// `(2r)^2`, the squared distance at or below which two discs overlap.
#[inline]
pub fn contact_d2<R: Real>(r: R) -> R {
    let d = R::TWO * r;
    d * d
}

/// Whether two discs whose centres are `d2` apart (squared) overlap.
#[inline]
pub fn overlaps<R: Real>(d2: R, r: R) -> bool {
    d2 <= contact_d2(r)
}

/// Whether a disc at `x` (one axis) overlaps either wall of the box `[0, l]`.
#[inline]
pub fn overlaps_wall_axis<R: Real>(x: R, r: R, l: R) -> bool {
    x - r <= R::ZERO || x + r >= l
}

/// Whether a disc at `(x, y)` overlaps any wall.
#[inline]
pub fn overlaps_wall<R: Real>(x: R, y: R, r: R, l: R) -> bool {
    overlaps_wall_axis(x, r, l) || overlaps_wall_axis(y, r, l)
}

/// One axis of the wall rule: returns the new velocity if the disc collides with a wall on this
/// axis (overlaps it and moves into it), `None` otherwise.
///
/// The left/bottom wall takes precedence, exactly as MODEL.md orders the cases; a disc wider
/// than the box therefore never stops colliding, which the resolve loop must detect.
#[inline]
pub fn wall_axis<R: Real>(x: R, v: R, r: R, l: R) -> Option<R> {
    let low = x - r <= R::ZERO;
    let high = x + r >= l;
    if (low && v < R::ZERO) || (high && v > R::ZERO) {
        Some(if low { v.abs() } else { -v.abs() })
    } else {
        None
    }
}

/// The wall rule on both axes. Returns true if the disc collided (and its velocity changed).
#[inline]
pub fn resolve_wall<R: Real>(x: R, y: R, vx: &mut R, vy: &mut R, r: R, l: R) -> bool {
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
pub fn wall_collides<R: Real>(x: R, y: R, vx: R, vy: R, r: R, l: R) -> bool {
    wall_axis(x, vx, r, l).is_some() || wall_axis(y, vy, r, l).is_some()
}

/// Approach speed of an overlapping pair: negative when the discs move closer.
#[inline]
pub fn approach<R: Real>(g: &PairGeom<R>, vx1: R, vy1: R, vx2: R, vy2: R) -> R {
    (vx2 - vx1) * g.dx + (vy2 - vy1) * g.dy
}

/// Whether an overlapping pair collides (moves closer than the model's tolerance).
#[inline]
pub fn pair_collides<R: Real>(g: &PairGeom<R>, vx1: R, vy1: R, vx2: R, vy2: R, tol: R) -> bool {
    approach(g, vx1, vy1, vx2, vy2) < -tol
}

/// The pair rule: if the pair collides, exchange the normal components of the velocities and
/// return true. `tol` is the approach tolerance ([`APPROACH_TOL`] in the exact model).
///
/// Branch-free ([`resolve_pair_as`] with `MASKED`): about half the pairs examined in a dense
/// pile collide, so a jump on the test mispredicts often.
#[inline]
pub fn resolve_pair<R: Real>(
    g: &PairGeom<R>,
    v1: (&mut R, &mut R),
    v2: (&mut R, &mut R),
    tol: R,
) -> bool {
    resolve_pair_as::<R, true>(g, v1, v2, tol)
}

/// The pair rule in one of two codings with bit-identical results.
///
/// `MASKED` computes the impulse with a compare mask, so there is no jump to mispredict, but
/// every pair's stored velocities then wait on its whole approach test. The other coding jumps
/// on the test: when few pairs collide the jump is predicted and a quiet pair's stores wait on
/// nothing but its loads, which is faster (a jammed pile where 1 pair in 20 collides runs 2x
/// faster this way). Either way a pair that does not collide gets `s = +0.0`, which leaves its
/// velocities equal (a zero's sign may flip, `-0.0 + 0.0 = 0.0`, which nothing in the model
/// can see), and stores them: both codings write the same bits.
#[inline(always)]
pub fn resolve_pair_as<R: Real, const MASKED: bool>(
    g: &PairGeom<R>,
    v1: (&mut R, &mut R),
    v2: (&mut R, &mut R),
    tol: R,
) -> bool {
    pair_rule::<R, MASKED>(g, v1, v2, tol).0
}

/// [`resolve_pair_as`], and for the observers the pair's approach speed along `d` times `|d|`
/// (`dot`, before the rule) and the rule's factor `s` (`dot / d^2` where it collides, +0.0
/// where not).
#[inline(always)]
fn pair_rule<R: Real, const MASKED: bool>(
    g: &PairGeom<R>,
    v1: (&mut R, &mut R),
    v2: (&mut R, &mut R),
    tol: R,
) -> (bool, R, R) {
    let dot = approach(g, *v1.0, *v1.1, *v2.0, *v2.1);
    let hit = dot < -tol;
    // s = dot / d2 where it collides (dot < -tol <= 0), else 0; d2 > 0 there because dot != 0
    // needs dx or dy != 0.
    let s = if MASKED {
        dot.mul_if_below(g.inv_d2, -tol)
    } else if hit {
        dot * g.inv_d2
    } else {
        R::ZERO
    };
    let (a0, a1) = (*v1.0 + s * g.dx, *v1.1 + s * g.dy);
    let (b0, b1) = (*v2.0 - s * g.dx, *v2.1 - s * g.dy);
    // Compiled out in f64; see `Real::NOOP_IS_QUIET`.
    let hit =
        hit && (!R::NOOP_IS_QUIET || a0 != *v1.0 || a1 != *v1.1 || b0 != *v2.0 || b1 != *v2.1);
    (*v1.0, *v1.1, *v2.0, *v2.1) = (a0, a1, b0, b1);
    (hit, dot, s)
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

/// The impulses of collisions, summed: what pressure and collision statistics are made of
/// (`crate::measure::observe`). Every engine measures them when `RunConfig::observe` asks,
/// with the same bits at every thread and rank count (exact sums); the exact engine always
/// does.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Impulses {
    /// Whether the engine measured the fields below (false: they are zero, not measured).
    pub measured: bool,
    /// Pair collisions resolved (in a time-stepped engine a pair may count more than once).
    pub pair_hits: u64,
    /// Wall bounces (a disc bouncing off two walls at once counts twice).
    pub wall_hits: u64,
    /// The collisional virial, the sum over pair collisions of `r_ij . dp_i` with
    /// `r_ij = r_i - r_j` (unit mass): `sigma` times the normal approach speed for the exact
    /// engine's contacts. The time-stepped engines take it from the discs' own velocity
    /// changes, `sum_i (r_i - c) . dv_i` over the step less the walls' part
    /// ([`resolve_wall_observed`] subtracts it; `c` the box's centre): the same sum, since a
    /// pair's two impulses are opposite, paid once a disc a step instead of at every
    /// examination of a pair. A resolve kernel's own `virial` holds the walls' part alone.
    pub virial: f64,
    /// Normal momentum given to the walls (`2 |v_n|` a bounce).
    pub wall_momentum: f64,
    /// Normal approach speeds of the colliding pairs, summed.
    pub approach: f64,
}

/// [`Impulses`] summed exactly ([`super::sum::ExactSum`]): what a worker adds its resolve
/// tasks' impulses into, task by task, so that the step's total has the same bits whatever
/// tasks each worker ran and in whatever order (a task's own impulses, summed in its fixed
/// order of collisions, are the same at every split).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImpulseSum {
    /// See [`Impulses::measured`].
    pub measured: bool,
    /// See [`Impulses::pair_hits`].
    pub pair_hits: u64,
    /// See [`Impulses::wall_hits`].
    pub wall_hits: u64,
    /// The virial, wall momentum and approach speeds, in that order.
    pub sums: [super::sum::ExactSum; 3],
}

impl ImpulseSum {
    /// Add one task's impulses.
    #[inline]
    pub fn add(&mut self, o: &Impulses) {
        self.measured |= o.measured;
        self.pair_hits += o.pair_hits;
        self.wall_hits += o.wall_hits;
        for (s, v) in self
            .sums
            .iter_mut()
            .zip([o.virial, o.wall_momentum, o.approach])
        {
            if v != 0.0 {
                s.add(v);
            }
        }
    }

    /// Add another worker's (or chunk's) sums.
    pub fn merge(&mut self, o: &ImpulseSum) {
        self.measured |= o.measured;
        self.pair_hits += o.pair_hits;
        self.wall_hits += o.wall_hits;
        for (s, t) in self.sums.iter_mut().zip(&o.sums) {
            s.merge(t);
        }
    }

    /// The sums, each rounded once.
    pub fn value(&self) -> Impulses {
        Impulses {
            measured: self.measured,
            pair_hits: self.pair_hits,
            wall_hits: self.wall_hits,
            virial: self.sums[0].value(),
            wall_momentum: self.sums[1].value(),
            approach: self.sums[2].value(),
        }
    }
}

impl std::ops::AddAssign for Impulses {
    fn add_assign(&mut self, o: Self) {
        self.measured |= o.measured;
        self.pair_hits += o.pair_hits;
        self.wall_hits += o.wall_hits;
        self.virial += o.virial;
        self.wall_momentum += o.wall_momentum;
        self.approach += o.approach;
    }
}

/// [`resolve_pair`] with the collision's approach speed and count added to `imp`: the same
/// bits in the velocities (the jumping coding, which [`resolve_pair_as`] makes
/// bit-identical). The virial comes from the discs ([`Impulses::virial`]).
#[inline]
pub fn resolve_pair_observed<R: Real>(
    g: &PairGeom<R>,
    v1: (&mut R, &mut R),
    v2: (&mut R, &mut R),
    tol: R,
    imp: &mut Impulses,
) -> bool {
    let mut acc = PairAcc::from(&*imp);
    let hit = resolve_pair_observed_as::<R, false>(g, v1, v2, tol, || distance(g), &mut acc);
    acc.store(imp, hit as u64);
    hit
}

/// A sweep's approach speeds in a register, taken from an [`Impulses`] and stored back into
/// it after the sweep, so that a sweep adds exactly what adding each collision to the
/// [`Impulses`] in turn would. The count of collisions is the sweep's own (the rule's verdicts
/// it adds up anyway).
#[derive(Clone, Copy, Debug)]
pub struct PairAcc {
    approach: f64,
}

impl From<&Impulses> for PairAcc {
    fn from(imp: &Impulses) -> Self {
        PairAcc {
            approach: imp.approach,
        }
    }
}

impl PairAcc {
    /// Write the sum back, with the `hits` pair collisions the sweep counted.
    pub fn store(self, imp: &mut Impulses, hits: u64) {
        imp.approach = self.approach;
        imp.pair_hits += hits;
    }
}

/// [`resolve_pair_as`] with the collision's approach speed added to `acc`, in either coding,
/// with the same bits in the velocities and in the sum. The approach speed `-dot / |d|` is
/// `-s |d|` with the rule's own `s = dot / d^2`, which is +0.0 for a pair that does not
/// collide in either coding (`x - 0.0` is `x`, sign of a zero included): the `MASKED` coding
/// pays for it with no jump to mispredict (an `if` there cost 1.9x the run without
/// `--observe` on rush-10k-0.9) and no select. `dist` is the pair's [`distance`]: its root
/// taken once a step in detection where the caller has it (a root at every examination cost
/// 2.9 ms a step on rush-100k-0.9), off the velocities' dependency chain where not. The
/// virial is not summed here: see [`Impulses::virial`]. In f32 a collision the rule leaves
/// quiet ([`Real::NOOP_IS_QUIET`]) is not counted, so that coding jumps on the rule's verdict.
#[inline(always)]
pub fn resolve_pair_observed_as<R: Real, const MASKED: bool>(
    g: &PairGeom<R>,
    v1: (&mut R, &mut R),
    v2: (&mut R, &mut R),
    tol: R,
    dist: impl FnOnce() -> f64,
    acc: &mut PairAcc,
) -> bool {
    let (hit, _, s) = pair_rule::<R, MASKED>(g, v1, v2, tol);
    if (MASKED && !R::NOOP_IS_QUIET) || hit {
        acc.approach -= s.to_f64() * dist();
    }
    hit
}

/// The centre of a box of side `l` in f64 (both coordinates): the origin of the discs'
/// `(r - c) . v`, where those sums are smallest.
#[inline]
pub fn centre<R: Real>(l: R) -> f64 {
    l.to_f64() * 0.5
}

/// `|d|` of a pair, in f64: the factor that makes the rule's `s = dot / d^2` the normal
/// approach speed `dot / |d|`.
#[inline]
pub fn distance<R: Real>(g: &PairGeom<R>) -> f64 {
    distance2(g).sqrt()
}

/// `|d|^2` of a pair, in f64 ([`distance`] before its root).
#[inline]
pub fn distance2<R: Real>(g: &PairGeom<R>) -> f64 {
    let (dx, dy) = (g.dx.to_f64(), g.dy.to_f64());
    dx * dx + dy * dy
}

/// [`resolve_wall`] with the momentum given to the walls added to `imp`, and the walls' part
/// of the discs' `(r - c) . dv` taken from its virial (see [`Impulses::virial`]; `c` the
/// centre of the box).
#[inline]
pub fn resolve_wall_observed<R: Real>(
    x: R,
    y: R,
    vx: &mut R,
    vy: &mut R,
    r: R,
    l: R,
    imp: &mut Impulses,
) -> bool {
    let (ox, oy) = (*vx, *vy);
    let hit = resolve_wall(x, y, vx, vy, r, l);
    if hit {
        let c = centre(l);
        for (new, old, at) in [(*vx, ox, x), (*vy, oy, y)] {
            if new != old {
                let dv = new.to_f64() - old.to_f64();
                // A flipped component gives the wall twice its normal momentum.
                imp.wall_momentum += dv.abs();
                imp.virial -= (at.to_f64() - c) * dv;
                imp.wall_hits += 1;
            }
        }
    }
    hit
}
