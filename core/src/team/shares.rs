//! How much of a core each worker gets, for the static splits of the pinned engine.
//!
//! With more workers than cores, pinning wraps round: 3 workers on 2 cores put workers 0 and 2
//! on core 0. A split into equal blocks then gives core 0 two thirds of every phase while core
//! 1 idles half the time, so the team can never beat 1.5x one thread. Splitting in proportion
//! to each worker's share of its core (1/2, 1, 1/2 here) gives each core half. The shares
//! come from the cores the workers actually got, not from the plan, since the system may
//! refuse a pin. Unpinned workers float, and the scheduler gives each a fair slice, so they
//! count as one share each. The split never changes a result: every engine schedule gives
//! the same bits whatever rows a worker is handed (`tests/determinism.rs`).

use std::ops::Range;

/// One whole core: divisible by every count of workers on one core up to 16, so shares of up to
/// 16 workers per core are exact.
const WHOLE: u64 = 720_720;

/// Cumulative shares of the workers of a team: worker `k` owns the fraction
/// `(cum[k + 1] - cum[k]) / cum[parts]` of every static split.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Shares {
    cum: Vec<u64>,
}

impl Shares {
    /// Shares from the core each worker runs on (None: not pinned, a whole share).
    pub fn from_cores(cores: &[Option<usize>]) -> Self {
        let weights: Vec<u64> = sharing(cores)
            .into_iter()
            .map(|k| WHOLE / k as u64)
            .collect();
        Self::from_weights(&weights)
    }

    /// Shares from the core each worker runs on and its speed (relative, 1.0 for the fastest):
    /// a worker's share of every static split is its share of its core times its speed. Equal
    /// speeds give exactly [`Shares::from_cores`].
    pub fn weighted(cores: &[Option<usize>], speeds: &[f64]) -> Self {
        let weights: Vec<u64> = sharing(cores)
            .into_iter()
            .zip(speeds)
            .map(|(k, &s)| {
                ((WHOLE / k as u64) as f64 * s.clamp(0.0, 1.0))
                    .round()
                    .max(1.0) as u64
            })
            .collect();
        Self::from_weights(&weights)
    }

    fn from_weights(w: &[u64]) -> Self {
        let mut cum = Vec::with_capacity(w.len() + 1);
        cum.push(0);
        for &x in w {
            cum.push(cum.last().unwrap() + x);
        }
        Shares { cum }
    }

    /// How many workers.
    pub fn parts(&self) -> usize {
        self.cum.len() - 1
    }

    /// Whether every worker has the same share (the splits are then the plain equal ones).
    pub fn is_equal(&self) -> bool {
        let first = self.cum[1];
        self.cum.windows(2).all(|p| p[1] - p[0] == first)
    }

    /// Worker `k`'s block of `0..len`. With equal shares this is `team::block(len, parts, k)`.
    pub fn range(&self, len: usize, k: usize) -> Range<usize> {
        let total = *self.cum.last().unwrap() as u128;
        let at = |c: u64| (len as u128 * c as u128 / total) as usize;
        at(self.cum[k])..at(self.cum[k + 1])
    }

    /// The bounds of every worker's block of `0..len` ([`Self::range`]): `parts() + 1` values,
    /// worker `k`'s block `b[k]..b[k + 1]`.
    pub fn bounds(&self, len: usize) -> Vec<usize> {
        let mut b: Vec<usize> = (0..self.parts())
            .map(|k| self.range(len, k).start)
            .collect();
        b.push(len);
        b
    }

    /// Boundaries `b[0] = 0 <= b[1] <= ... <= b[parts] = len` splitting `weight` into blocks
    /// whose sums follow the shares: worker `k` gets `weight[b[k]..b[k + 1]]`.
    pub fn split(&self, weight: &[u64]) -> Vec<usize> {
        let parts = self.parts();
        let total = weight.iter().sum::<u64>().max(1) as u128;
        let whole = *self.cum.last().unwrap() as u128;
        let mut bounds = vec![0usize; parts + 1];
        let mut acc = 0u128;
        let mut part = 1;
        for (i, &w) in weight.iter().enumerate() {
            acc += w as u128;
            // Close block `part - 1` once the rows so far carry its cumulative share.
            while part < parts && acc * whole >= total * self.cum[part] as u128 {
                bounds[part] = i + 1;
                part += 1;
            }
        }
        for b in bounds.iter_mut().skip(part) {
            *b = weight.len();
        }
        bounds[parts] = weight.len();
        bounds
    }
}

/// For each worker, how many workers run on its core (1 for an unpinned worker): its share of
/// the core is one over that.
pub fn sharing(cores: &[Option<usize>]) -> Vec<usize> {
    cores
        .iter()
        .map(|c| match c {
            Some(_) => cores.iter().filter(|o| *o == c).count(),
            None => 1,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::team::block;

    impl Shares {
        /// `parts` workers with a whole core each.
        fn equal(parts: usize) -> Self {
            Self::from_weights(&vec![WHOLE; parts.max(1)])
        }
    }

    #[test]
    fn equal_shares_split_as_before() {
        let s = Shares::equal(2);
        assert_eq!(s.split(&[1, 1, 1, 1]), vec![0, 2, 4]);
        assert_eq!(s.split(&[0, 0, 0, 10]), vec![0, 4, 4]);
        assert_eq!(s.split(&[5, 1, 1, 1, 1, 1]), vec![0, 1, 6]);
        let b = Shares::equal(5).split(&[3; 7]);
        assert_eq!((b[0], b[5]), (0, 7));
        assert!(b.windows(2).all(|w| w[0] <= w[1]));
        assert_eq!(Shares::equal(3).split(&[]), vec![0, 0, 0, 0]);
        for parts in [1, 2, 3, 5, 8] {
            let s = Shares::equal(parts);
            assert!(s.is_equal());
            for len in [0, 1, 7, 100_003] {
                for k in 0..parts {
                    assert_eq!(s.range(len, k), block(len, parts, k));
                }
            }
        }
    }

    #[test]
    fn workers_sharing_a_core_get_half_each() {
        // Compact pinning of 3 workers on 2 cores: 0 and 2 share core 0.
        let s = Shares::from_cores(&[Some(0), Some(1), Some(0)]);
        assert!(!s.is_equal());
        assert_eq!(s.range(100, 0), 0..25);
        assert_eq!(s.range(100, 1), 25..75);
        assert_eq!(s.range(100, 2), 75..100);
        assert_eq!(s.split(&[1; 8]), vec![0, 2, 6, 8]);
        // Unpinned workers (or refused pins) are a whole share each.
        assert!(Shares::from_cores(&[None, None, None]).is_equal());
        // One worker per core: equal.
        assert!(Shares::from_cores(&[Some(0), Some(1), Some(2)]).is_equal());
        // Ranges always cover 0..len in order, whatever the shares.
        let s = Shares::from_cores(&[Some(0), Some(0), Some(0), Some(1), Some(2)]);
        for len in [0, 1, 5, 99] {
            let mut end = 0;
            for k in 0..5 {
                let r = s.range(len, k);
                assert_eq!(r.start, end);
                end = r.end;
            }
            assert_eq!(end, len);
        }
    }
}
