//! The floating-point type the engines store and compute in (`--precision f64|f32`).
//!
//! Every kernel of the parallel engines (move, binning, detection, every resolution strategy)
//! and the collision rules in [`crate::physics::model`] are written once, generic over [`Real`], and
//! compiled for both types; single precision is not a copy of the engine. The scene, the file
//! formats and the validator stay in f64: the engine converts at its edges (once when it starts,
//! and when it writes the state back in id order).

use std::fmt::Debug;
use std::ops::{Add, AddAssign, Div, Mul, Neg, Sub, SubAssign};

/// A floating-point type an engine can run in.
pub trait Real:
    Copy
    + Send
    + Sync
    + Default
    + PartialOrd
    + Debug
    + 'static
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
{
    /// 0.
    const ZERO: Self;
    /// 1.
    const ONE: Self;
    /// 2.
    const TWO: Self;
    /// The spacing of values at 1 (machine epsilon), as an f64.
    const EPSILON: f64;
    /// The name used on the command line.
    const NAME: &'static str;
    /// Whether a collision whose resolution leaves every velocity unchanged counts as quiet.
    /// In f32 a pair can approach at `-1e-7` while the correction `s (dx, dy)` is below half
    /// the spacing of its velocities: the rule then changes nothing, and counting it as a
    /// collision would keep the pass loop going for ever (measured: rush-100k-0.9 jammed at
    /// step 56). f64 keeps the model's rule to the letter.
    const NOOP_IS_QUIET: bool;
    /// The nearest value of this type.
    fn from_f64(v: f64) -> Self;
    /// The exact f64 value.
    fn to_f64(self) -> f64;
    /// Absolute value.
    fn abs(self) -> Self;
    /// The smaller of two values.
    fn min(self, other: Self) -> Self;
    /// The larger of two values.
    fn max(self, other: Self) -> Self;
    /// `self * m` if `self < bound`, else +0.0, with a compare mask rather than a jump.
    ///
    /// About half the pairs examined in a dense pile collide, so a jump on the test mispredicts
    /// about as often as it is taken. Written as an `if`, or even as an integer bit mask,
    /// LLVM turns the select back into a jump; the SSE compare-and-mask keeps it branch-free,
    /// and made the dense 100k scene's resolution 1.4x faster (`notes/design.md`).
    fn mul_if_below(self, m: Self, bound: Self) -> Self;
}

#[cfg(target_arch = "x86_64")]
macro_rules! select_below {
    (f64, $x:expr, $m:expr, $b:expr) => {{
        use std::arch::x86_64::*;
        // SAFETY: SSE2 is part of the x86_64 baseline.
        unsafe {
            let mask = _mm_cmplt_sd(_mm_set_sd($x), _mm_set_sd($b));
            _mm_cvtsd_f64(_mm_and_pd(mask, _mm_set_sd($x * $m)))
        }
    }};
    (f32, $x:expr, $m:expr, $b:expr) => {{
        use std::arch::x86_64::*;
        // SAFETY: SSE is part of the x86_64 baseline.
        unsafe {
            let mask = _mm_cmplt_ss(_mm_set_ss($x), _mm_set_ss($b));
            _mm_cvtss_f32(_mm_and_ps(mask, _mm_set_ss($x * $m)))
        }
    }};
}
#[cfg(not(target_arch = "x86_64"))]
macro_rules! select_below {
    ($t:ty, $x:expr, $m:expr, $b:expr) => {
        if $x < $b { $x * $m } else { 0.0 }
    };
}

macro_rules! real {
    ($t:tt, $name:literal, $noop:literal) => {
        impl Real for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const TWO: Self = 2.0;
            const EPSILON: f64 = <$t>::EPSILON as f64;
            const NAME: &'static str = $name;
            const NOOP_IS_QUIET: bool = $noop;
            #[inline(always)]
            fn from_f64(v: f64) -> Self {
                v as $t
            }
            #[inline(always)]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline(always)]
            fn abs(self) -> Self {
                <$t>::abs(self)
            }
            #[inline(always)]
            fn min(self, other: Self) -> Self {
                <$t>::min(self, other)
            }
            #[inline(always)]
            fn max(self, other: Self) -> Self {
                <$t>::max(self, other)
            }
            #[inline(always)]
            fn mul_if_below(self, m: Self, bound: Self) -> Self {
                select_below!($t, self, m, bound)
            }
        }
    };
}

real!(f64, "f64", false);
real!(f32, "f32", true);

/// The precision chosen with `--precision`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Precision {
    /// Double precision: the exact model (default).
    #[default]
    F64,
    /// Single precision storage and arithmetic: half the memory traffic, coarser results.
    F32,
}

impl Precision {
    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F64 => f64::NAME,
            Precision::F32 => f32::NAME,
        }
    }

    /// Spacing of values of this precision near `x`.
    pub fn spacing(self, x: f64) -> f64 {
        match self {
            Precision::F64 => spacing::<f64>(x),
            Precision::F32 => spacing::<f32>(x),
        }
    }
}

/// The approach tolerance an engine in `R` uses for a scene, given the asked-for `tol`.
///
/// In f32 a velocity is only held to about `eps |v|`, so an approach speed `dot = dv . d` is
/// only settled to about `eps |v| r` (measured on rush-100k-0.9: at the model's 1e-7 the pass
/// loop never settles and the jam detector ends the run at step 80; from 1e-6 up it converges).
/// The floor `eps * r * vmax` (vmax: the scene's largest initial speed) is 2.9e-5 there. f64
/// keeps the asked-for tolerance: the exact model.
pub fn engine_tolerance<R: Real>(tol: f64, scene: &crate::physics::scene::Scene) -> f64 {
    engine_tolerance_of::<R>(tol, scene.r, scene.max_speed())
}

/// [`engine_tolerance`] of a scene of radius `r` whose largest speed is `vmax`.
pub fn engine_tolerance_of<R: Real>(tol: f64, r: f64, vmax: f64) -> f64 {
    if !R::NOOP_IS_QUIET {
        return tol;
    }
    let floor = R::EPSILON * r * vmax;
    if floor.is_finite() {
        tol.max(floor)
    } else {
        tol
    }
}

/// Spacing of `T` values near `x` (the size of one step of the last bit), as an f64.
pub fn spacing<T: Real>(x: f64) -> f64 {
    x.abs() * T::EPSILON
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversions_round_to_nearest() {
        assert_eq!(f32::from_f64(0.1).to_f64(), 0.1f32 as f64);
        assert_eq!(f64::from_f64(0.1), 0.1);
        assert!(spacing::<f32>(20000.0) > 1e-3 && spacing::<f64>(20000.0) < 1e-11);
    }

    /// The masked select is exactly `if x < b { x * m } else { 0 }`, including its edges.
    fn select_matches_the_if<R: Real + std::fmt::Debug>() {
        let v = |x: f64| R::from_f64(x);
        for (x, m, b) in [
            (-2.0, 0.25, -1e-7),
            (-1e-7, 3.0, -1e-7),
            (0.0, 3.0, -1e-7),
            (5.0, 3.0, -1e-7),
            (-3.0, 0.0, 0.0),
            (f64::NAN, 1.0, 0.0),
            (-1e300, 1e-300, 0.0),
        ] {
            let (x, m, b) = (v(x), v(m), v(b));
            let want = if x < b { x * m } else { R::ZERO };
            assert_eq!(
                x.mul_if_below(m, b).to_f64().to_bits(),
                want.to_f64().to_bits(),
                "{x:?}"
            );
        }
    }

    #[test]
    fn masked_select_is_the_plain_select() {
        select_matches_the_if::<f64>();
        select_matches_the_if::<f32>();
    }
}
