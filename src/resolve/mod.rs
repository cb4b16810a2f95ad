//! Resolution strategies: how the passes of a step are split into sub-passes whose pieces share
//! no disc, so that workers can resolve them at the same time without locks.

pub mod supercell;

use crate::engine::world::World;

/// What one worker did in one sub-pass.
#[derive(Clone, Copy, Debug, Default)]
pub struct SubpassWork {
    /// Collisions resolved.
    pub hits: u64,
    /// Candidates examined (pairs and wall discs), for load balancing and statistics.
    pub examined: u64,
}

/// A race-free schedule of sub-passes over supercell rows.
pub trait Strategy: Sync {
    /// Sub-passes in one pass; each is followed by a barrier.
    fn subpasses(&self) -> usize;

    /// Resolve sub-pass `sub` of the units filed under supercell row `row`, with `stamp`
    /// identifying this sub-pass within the step (strictly increasing, starting at 2).
    ///
    /// # Safety
    /// Resolve phase: the calling worker owns row `row` for this sub-pass, and every other row
    /// of the sub-pass is run by at most one worker.
    unsafe fn run_row(&self, w: &World, row: usize, sub: usize, stamp: u32) -> SubpassWork;
}
