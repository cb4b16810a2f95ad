//! Exact sums of f64s. The exact engine's impulses (virial, approach speeds, wall momentum)
//! are added event by event, and its regions run their events on different threads, so the
//! order of the additions depends on the team; the time-stepped engines add each resolve
//! task's impulses, and which worker ran which tasks depends on the split and the timing. A
//! sum kept exactly has no order: any team, any split, and the serial engine give the same
//! bits, and a region that rolls an event back subtracts its terms exactly. [`AtomicSum`]
//! lets the workers add theirs into one shared sum without a lock, in any order.
//!
//! Every finite f64 is an integer multiple of 2^-1074 below 2^1024, so a sum of them is an
//! integer of about 2100 bits: it is held in 32-bit limbs of i64, which take 2^31 additions
//! before a carry must move up (done every 2^30). Reading it rounds once, to nearest.

/// Limbs of 32 bits: 2^-1074 to 2^1024 plus room for the carries of 2^62 additions.
const LIMBS: usize = 68;

/// Additions between carries: each adds less than 2^32 to a limb of 63 bits.
const CARRY_EVERY: u32 = 1 << 30;

/// See the module documentation.
#[derive(Clone, Debug, PartialEq)]
pub struct ExactSum {
    limbs: [i64; LIMBS],
    adds: u32,
    /// Infinities and NaNs, which have no place in the limbs: added as floats (in any order
    /// they give the same infinity or NaN).
    special: f64,
}

impl Default for ExactSum {
    fn default() -> Self {
        ExactSum {
            limbs: [0; LIMBS],
            adds: 0,
            special: 0.0,
        }
    }
}

impl ExactSum {
    /// Add `v` exactly.
    #[inline]
    pub fn add(&mut self, v: f64) {
        self.put(v, false);
    }

    /// Subtract `v` exactly (an added term taken back).
    #[inline]
    pub fn sub(&mut self, v: f64) {
        self.put(v, true);
    }

    #[inline]
    fn put(&mut self, v: f64, negate: bool) {
        if !v.is_finite() {
            self.special += if negate { -v } else { v };
            return;
        }
        let bits = v.to_bits();
        let exp = ((bits >> 52) & 0x7ff) as usize;
        let frac = bits & ((1 << 52) - 1);
        if exp == 0 && frac == 0 {
            return;
        }
        // v = m 2^(p - 1074) with m < 2^53.
        let (m, p) = if exp == 0 {
            (frac, 0)
        } else {
            (frac | 1 << 52, exp - 1)
        };
        let wide = (m as u128) << (p % 32);
        let k = p / 32;
        let sign = (bits >> 63 == 1) != negate;
        for (s, limb) in self.limbs[k..k + 3].iter_mut().enumerate() {
            let part = ((wide >> (32 * s)) & 0xffff_ffff) as i64;
            *limb += if sign { -part } else { part };
        }
        self.adds += 1;
        if self.adds == CARRY_EVERY {
            self.carry();
        }
    }

    /// Move every limb's excess over 32 bits up: all limbs but the top then lie in
    /// `[0, 2^32)`, and the top holds the sign.
    fn carry(&mut self) {
        for k in 0..LIMBS - 1 {
            let c = self.limbs[k] >> 32;
            self.limbs[k] -= c << 32;
            self.limbs[k + 1] += c;
        }
        self.adds = 0;
    }

    /// Minus this sum, exactly.
    pub fn negated(&self) -> ExactSum {
        let mut s = self.clone();
        s.limbs.iter_mut().for_each(|l| *l = -*l);
        s.special = -s.special;
        s
    }

    /// Add another sum into this one.
    pub fn merge(&mut self, other: &ExactSum) {
        self.carry();
        let mut o = other.clone();
        o.carry();
        for (a, b) in self.limbs.iter_mut().zip(o.limbs) {
            *a += b;
        }
        self.special += o.special;
        self.carry();
    }

    /// How many limbs [`ExactSum::to_words`] gives.
    pub const WORDS: usize = LIMBS;

    /// The sum as words another process can add ([`ExactSum::from_words`]): the limbs,
    /// carried, and the float of its infinities and NaNs.
    pub fn to_words(&self) -> ([i64; LIMBS], f64) {
        let mut s = self.clone();
        s.carry();
        (s.limbs, s.special)
    }

    /// The sum [`ExactSum::to_words`] gave.
    pub fn from_words(limbs: [i64; LIMBS], special: f64) -> Self {
        let mut s = ExactSum {
            limbs,
            adds: 0,
            special,
        };
        s.carry();
        s
    }

    /// The sum, rounded to the nearest f64 (ties to even; a subnormal result may round twice).
    pub fn value(&self) -> f64 {
        if self.special != 0.0 || self.special.is_nan() {
            return self.special;
        }
        let mut s = self.clone();
        s.carry();
        let negative = s.limbs[LIMBS - 1] < 0;
        if negative {
            for l in &mut s.limbs {
                *l = -*l;
            }
            s.carry();
        }
        let Some(h) = s.limbs.iter().rposition(|&l| l != 0) else {
            return 0.0;
        };
        // The top three limbs (96 bits, the top one non-zero: at least 65 significant) and a
        // sticky bit for everything below, which lies under the rounding position.
        let lo = h.saturating_sub(2);
        let mut top: u128 = 0;
        for k in (lo..=h).rev() {
            top = top << 32 | s.limbs[k] as u128;
        }
        if s.limbs[..lo].iter().any(|&l| l != 0) {
            top |= 1;
        }
        let v = scale(top as f64, 32 * lo as i32 - 1074);
        if negative { -v } else { v }
    }
}

/// An exact sum the workers of a team add their [`ExactSum`]s into concurrently (one
/// `fetch_add` a limb, in any order: integer additions commute), and one of them takes out.
pub struct AtomicSum {
    limbs: [std::sync::atomic::AtomicI64; LIMBS],
    /// Infinities and NaNs (as f64 bits): any order of adding them gives the same value.
    special: std::sync::atomic::AtomicU64,
}

impl Default for AtomicSum {
    fn default() -> Self {
        AtomicSum {
            limbs: std::array::from_fn(|_| std::sync::atomic::AtomicI64::new(0)),
            special: std::sync::atomic::AtomicU64::new(0f64.to_bits()),
        }
    }
}

impl AtomicSum {
    /// Add `s` (its limbs carried first, so each adds less than 2^32 but the top's sign: a
    /// team of up to 2^30 workers cannot overflow a limb).
    pub fn add(&self, s: &ExactSum) {
        use std::sync::atomic::Ordering::Relaxed;
        let mut s = s.clone();
        s.carry();
        for (a, &b) in self.limbs.iter().zip(&s.limbs) {
            if b != 0 {
                a.fetch_add(b, Relaxed);
            }
        }
        if s.special != 0.0 || s.special.is_nan() {
            let _ = self.special.fetch_update(Relaxed, Relaxed, |bits| {
                Some((f64::from_bits(bits) + s.special).to_bits())
            });
        }
    }

    /// The sum so far, and zero for the next round. Only where nobody adds meanwhile (after
    /// the barrier that follows the last add).
    pub fn take(&self) -> ExactSum {
        use std::sync::atomic::Ordering::Relaxed;
        let mut s = ExactSum::default();
        for (l, a) in s.limbs.iter_mut().zip(&self.limbs) {
            *l = a.swap(0, Relaxed);
        }
        s.special = f64::from_bits(self.special.swap(0f64.to_bits(), Relaxed));
        s
    }
}

/// `x 2^e`, exact unless the result is subnormal or overflows.
fn scale(mut x: f64, mut e: i32) -> f64 {
    let pow = |e: i32| f64::from_bits(((e + 1023) as u64) << 52);
    while e > 1000 {
        x *= pow(1000);
        e -= 1000;
    }
    while e < -1000 {
        x *= pow(-1000);
        e += 1000;
    }
    x * pow(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sum(vs: &[f64]) -> f64 {
        let mut s = ExactSum::default();
        for &v in vs {
            s.add(v);
        }
        s.value()
    }

    #[test]
    fn sums_are_exact_and_rounded_once() {
        assert_eq!(sum(&[]), 0.0);
        assert_eq!(sum(&[1.5, 2.25]), 3.75);
        assert_eq!(sum(&[1e300, 1.0, -1e300]), 1.0);
        assert_eq!(sum(&[0.1, 0.2]), 0.30000000000000004);
        assert_eq!(sum(&[-3.0, 1.0]), -2.0);
        assert_eq!(
            sum(&[f64::MIN_POSITIVE / 4.0, f64::MIN_POSITIVE / 4.0]),
            f64::MIN_POSITIVE / 2.0
        );
        assert_eq!(sum(&[f64::MAX, -f64::MAX, 2.0]), 2.0);
        // 1 + 2^-53 + 2^-53 is 1 + 2^-52 exactly; added as floats it is 1.
        let u = 2f64.powi(-53);
        assert_eq!(sum(&[1.0, u, u]), 1.0 + 2.0 * u);
        assert!(sum(&[1.0, f64::NAN]).is_nan());
        assert_eq!(sum(&[1.0, f64::INFINITY]), f64::INFINITY);
    }

    #[test]
    fn an_atomic_sum_adds_in_any_order_to_the_same_bits() {
        let vs: Vec<f64> = (1..3000)
            .map(|k| (k as f64).sin() * 10f64.powi(k % 9 - 4))
            .collect();
        let whole = sum(&vs);
        let shared = AtomicSum::default();
        std::thread::scope(|sc| {
            for part in vs.chunks(700) {
                let shared = &shared;
                sc.spawn(move || {
                    let mut s = ExactSum::default();
                    part.iter().for_each(|&v| s.add(v));
                    shared.add(&s);
                });
            }
        });
        assert_eq!(shared.take().value().to_bits(), whole.to_bits());
        assert_eq!(shared.take().value(), 0.0);
    }

    #[test]
    fn order_merges_and_subtractions_change_no_bit() {
        let mut x = 0.7f64;
        let vs: Vec<f64> = (0..5000)
            .map(|k| {
                x = (x * 3.9 * (1.0 - x)).abs();
                (x - 0.4) * 10f64.powi(k % 13 - 6)
            })
            .collect();
        let forward = sum(&vs);
        let mut rev = vs.clone();
        rev.reverse();
        assert_eq!(forward.to_bits(), sum(&rev).to_bits());
        let (mut a, mut b) = (ExactSum::default(), ExactSum::default());
        for (k, &v) in vs.iter().enumerate() {
            if k % 3 == 0 { a.add(v) } else { b.add(v) }
        }
        a.merge(&b);
        assert_eq!(a.value().to_bits(), forward.to_bits());
        // A term taken back leaves the limbs as they were without it.
        b.add(123.456);
        b.sub(123.456);
        let mut c = ExactSum::default();
        for (k, &v) in vs.iter().enumerate() {
            if k % 3 != 0 {
                c.add(v);
            }
        }
        b.carry();
        c.carry();
        assert_eq!(b.limbs, c.limbs);
    }
}
