//! The box cut into strips of whole supercell rows, one strip per MPI rank (the distributed
//! engine's domain decomposition), and the balancing that moves the cuts.
//!
//! A strip is a contiguous block of supercell rows. Units of a row reach the row above at
//! most, so a rank needs one halo row: the first row of the strip above. Strips are never
//! empty while there are rows for them; with more ranks than rows the last ranks stay idle
//! (they hold no discs and take part in the collectives only).
//!
//! Balancing follows LAMMPS's `balance shift`: the cuts move along one dimension until the
//! load per rank (here the discs of each row plus what resolving the row cost in the step
//! before) evens out. Every rank computes the same cuts from the same all-reduced row loads,
//! so no cut is ever broadcast, and the cuts change only which rank does the work, never the
//! result.

use std::ops::Range;

/// When the strips move.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum StripMode {
    /// Equal rows per rank for the whole run (for measurement: the decomposition is fixed).
    Fixed,
    /// Cuts moved by load whenever the imbalance drifts past the threshold (default).
    Balance,
}

/// How the strips are kept (`--strips`, `--balance-every`, `--balance-threshold`).
#[derive(Clone, Copy, Debug)]
pub struct StripPolicy {
    /// Fixed or balanced.
    pub mode: StripMode,
    /// Steps between balance checks.
    pub every: u64,
    /// Largest strip load over the mean above which the cuts move.
    pub threshold: f64,
}

impl Default for StripPolicy {
    fn default() -> Self {
        StripPolicy {
            mode: StripMode::Balance,
            every: 10,
            threshold: 1.05,
        }
    }
}

/// Cuts of `rows` supercell rows into one strip per rank: rank `p` owns rows
/// `cuts[p]..cuts[p + 1]`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Strips {
    cuts: Vec<usize>,
}

impl Strips {
    /// Rows split as evenly as whole rows allow over `ranks` ranks (each active rank gets at
    /// least one row; ranks past the number of rows get none).
    pub fn equal(rows: usize, ranks: usize) -> Self {
        Self::by_load(&vec![1; rows], ranks)
    }

    /// Contiguous strips whose loads come as close to equal as whole rows allow: cut `p` is
    /// placed where the running load first reaches `p / active` of the total, and then kept
    /// so that every active strip has at least one row.
    pub fn by_load(load: &[u64], ranks: usize) -> Self {
        let rows = load.len();
        let ranks = ranks.max(1);
        let active = ranks.min(rows).max(1);
        let total: u128 = load.iter().map(|&w| w as u128).sum::<u128>().max(1);
        let mut cuts = vec![0usize; ranks + 1];
        let mut acc = 0u128;
        let mut row = 0usize;
        for (p, cut) in cuts.iter_mut().enumerate().take(active).skip(1) {
            let target = total * p as u128;
            while row < rows && (acc + load[row] as u128) * active as u128 <= target {
                acc += load[row] as u128;
                row += 1;
            }
            // Take the row that crosses the target when that lands nearer to it.
            if row < rows {
                let over = (acc + load[row] as u128) * active as u128 - target;
                let under = target - acc * active as u128;
                if over < under {
                    acc += load[row] as u128;
                    row += 1;
                }
            }
            // At least one row for this strip and for each strip still to come.
            let lo = p;
            let hi = rows.saturating_sub(active - p);
            let c = row.clamp(lo, hi.max(lo));
            while row < c {
                acc += load[row] as u128;
                row += 1;
            }
            while row > c {
                row -= 1;
                acc -= load[row] as u128;
            }
            *cut = c;
        }
        for cut in cuts.iter_mut().skip(active) {
            *cut = rows;
        }
        Strips { cuts }
    }

    /// Number of ranks.
    pub fn ranks(&self) -> usize {
        self.cuts.len() - 1
    }

    /// Ranks that own at least one row.
    pub fn active(&self) -> usize {
        (0..self.ranks())
            .filter(|&p| !self.rows(p).is_empty())
            .count()
    }

    /// The rows of rank `p`.
    pub fn rows(&self, p: usize) -> Range<usize> {
        self.cuts[p]..self.cuts[p + 1]
    }

    /// The rank owning `row` (rows past the last belong to the last active rank).
    pub fn owner(&self, row: usize) -> usize {
        let active = self.active().max(1);
        // The first cut above `row`, among the active strips.
        self.cuts[1..=active]
            .partition_point(|&c| c <= row)
            .min(active - 1)
    }

    /// The rank above `p` (owning the row after `p`'s strip), if `p` is active and not last.
    pub fn above(&self, p: usize) -> Option<usize> {
        (p + 1 < self.active()).then_some(p + 1)
    }

    /// The rank below `p`, if `p` is active and not first.
    pub fn below(&self, p: usize) -> Option<usize> {
        (p > 0 && p < self.active()).then(|| p - 1)
    }

    /// The largest strip load over the mean strip load, among the active ranks (1: even).
    pub fn imbalance(&self, load: &[u64]) -> f64 {
        let active = self.active().max(1);
        let sums: Vec<u128> = (0..active)
            .map(|p| self.rows(p).map(|r| load[r] as u128).sum())
            .collect();
        let total: u128 = sums.iter().sum();
        if total == 0 {
            return 1.0;
        }
        let max = *sums.iter().max().unwrap_or(&0) as f64;
        max * active as f64 / total as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(s: &Strips, rows: usize) {
        let active = s.active();
        assert_eq!(active, s.ranks().min(rows));
        for p in 0..s.ranks() {
            let r = s.rows(p);
            assert_eq!(r.is_empty(), p >= active, "{s:?}");
            for row in r {
                assert_eq!(s.owner(row), p);
            }
        }
        assert_eq!(s.rows(active - 1).end, rows);
    }

    #[test]
    fn every_row_has_one_owner_and_no_active_strip_is_empty() {
        for rows in [1, 2, 3, 7, 37] {
            for ranks in [1, 2, 3, 4, 5, 9, 64] {
                check(&Strips::equal(rows, ranks), rows);
                // A load piled on one end still leaves a row for every active rank.
                let mut load = vec![0u64; rows];
                load[rows - 1] = 1000;
                check(&Strips::by_load(&load, ranks), rows);
                let load: Vec<u64> = (0..rows as u64).map(|r| r * r).collect();
                check(&Strips::by_load(&load, ranks), rows);
            }
        }
    }

    #[test]
    fn balanced_cuts_even_the_load() {
        // Rows 0..10 light, 10..20 ten times heavier: an equal split of rows leaves the upper
        // rank ten times the work, the balanced one nearly halves it.
        let load: Vec<u64> = (0..20).map(|r| if r < 10 { 10 } else { 100 }).collect();
        let eq = Strips::equal(20, 2);
        assert!(eq.imbalance(&load) > 1.8);
        let b = Strips::by_load(&load, 2);
        assert!(b.imbalance(&load) < 1.1, "{b:?}");
        assert_eq!(b.rows(0), 0..14);
    }

    #[test]
    fn neighbours_and_idle_ranks() {
        let s = Strips::equal(3, 5);
        assert_eq!(s.active(), 3);
        assert_eq!(s.above(0), Some(1));
        assert_eq!(s.above(2), None);
        assert_eq!(s.below(2), Some(1));
        assert_eq!(s.below(3), None);
        assert_eq!(s.above(4), None);
        assert_eq!(s.owner(2), 2);
        assert!(s.rows(4).is_empty());
    }
}
