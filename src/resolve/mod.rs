//! Resolution strategies: how the passes of a step are split into sub-passes whose pieces share
//! no disc, so that workers can resolve them at the same time without locks.

pub mod supercell;

use crate::engine::world::{DiscSet, World};

/// What one worker did in one sub-pass.
#[derive(Clone, Copy, Debug, Default)]
pub struct SubpassWork {
    /// Collisions resolved.
    pub hits: u64,
    /// Candidates examined (pairs and wall discs), for load balancing and statistics.
    pub examined: u64,
}

/// The resolution strategies that can be chosen with `--strategy`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum StrategyKind {
    /// Directional passes over single cells (the seed's "grid" synchronisation).
    Cell,
    /// The same over K x K supercells (`--supercell K`; the seed's winner).
    Supercell,
    /// The same over groups of K whole rows of cells (the seed's row synchronisation).
    Rows,
}

impl StrategyKind {
    /// The group shape `(kx, ky)` in cells for supercell side `k` on a grid `dim` cells wide.
    pub fn group(self, k: usize, dim: usize) -> (usize, usize) {
        match self {
            StrategyKind::Cell => (1, 1),
            StrategyKind::Supercell => (k, k),
            StrategyKind::Rows => (dim, k),
        }
    }
}

/// Order of the sub-passes (and of the work inside them) from pass to pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Sweep {
    /// Every pass runs forward.
    Forward,
    /// Odd passes run backward (symmetric Gauss-Seidel): a push travelling against the
    /// forward order crosses a pile in a few passes instead of one disc per pass.
    Alternate,
    /// Every pass runs backward (from the top-right corner).
    Backward,
}

impl Sweep {
    /// The `i`-th sub-pass to run in pass `pass` of `n`, and whether it runs backward.
    #[inline]
    pub fn order(self, pass: usize, i: usize, n: usize) -> (usize, bool) {
        if self == Sweep::Backward || (self == Sweep::Alternate && pass % 2 == 1) {
            (n - 1 - i, true)
        } else {
            (i, false)
        }
    }
}

/// How the supercell rows of a sub-pass are shared among the workers. Any split is race-free
/// (the strategy makes units of one sub-pass disjoint) and gives the same result; they differ
/// in balance only.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum RowSchedule {
    /// One contiguous block per worker, balanced by the work each row cost the step before.
    Block,
    /// Row `r` belongs to worker `r mod T`: a busy front a few rows high is shared by all.
    Cyclic,
    /// Workers take the next row from an atomic counter (self-scheduling, no static owner).
    Dynamic,
}

/// A race-free schedule of sub-passes over supercell rows.
pub trait Strategy: Sync {
    /// Sub-passes in one pass; each is followed by a barrier.
    fn subpasses(&self) -> usize;

    /// Resolve sub-pass `sub` of the units filed under supercell row `row` on the discs of
    /// `set` (this step's sorted order), with `stamp`
    /// identifying this sub-pass within the step (strictly increasing, starting at 2). With
    /// `backward`, units and the candidates inside them are visited in reverse order.
    ///
    /// # Safety
    /// Resolve phase: the calling worker owns row `row` for this sub-pass, and every other row
    /// of the sub-pass is run by at most one worker.
    unsafe fn run_row(
        &self,
        w: &World,
        set: &DiscSet,
        row: usize,
        sub: usize,
        stamp: u32,
        backward: bool,
    ) -> SubpassWork;
}
