//! Resolution strategies: how the passes of a step are split into sub-passes whose pieces share
//! no disc, so that workers can resolve them at the same time without locks.

pub mod color;
pub mod components;
pub mod supercell;

pub use crate::config::{RowSchedule, StrategyKind, SubpassSync, Sweep};
use crate::real::Real;
use crate::world::{DiscSet, World};

/// What one worker did in one sub-pass.
#[derive(Clone, Copy, Debug, Default)]
pub struct SubpassWork {
    /// Collisions resolved.
    pub hits: u64,
    /// Candidates examined (pairs and wall discs), for load balancing and statistics.
    pub examined: u64,
}

impl std::ops::Add for SubpassWork {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        SubpassWork {
            hits: self.hits + o.hits,
            examined: self.examined + o.examined,
        }
    }
}

/// The stamp of the `i`-th sub-pass of pass `pass` (of `subs` per pass): strictly increasing
/// within a step, starting at 2 (0 and 1 mean "never clean" and "detected").
#[inline]
pub fn subpass_stamp(pass: usize, i: usize, subs: usize) -> u32 {
    (pass * subs + i + 2) as u32
}

/// Whether the `i`-th sub-pass of pass `pass` (in `sweep` order) runs straight on into the next
/// without a barrier, because the two are [task-local](Strategy::task_local). Both engines cut
/// a pass into barrier-separated groups with this, so they run the same schedule. (The pinned
/// engine also needs a static distribution of tasks for it.)
pub fn runs_on<R: Real>(
    strategy: &dyn Strategy<R>,
    sweep: Sweep,
    pass: usize,
    i: usize,
    subs: usize,
) -> bool {
    i + 1 < subs
        && strategy.task_local(
            sweep.order(pass, i, subs).0,
            sweep.order(pass, i + 1, subs).0,
        )
}

/// The strategy for `cfg` and `n` discs.
pub fn make<R: Real>(cfg: &crate::config::RunConfig, n: usize) -> Box<dyn Strategy<R>> {
    match cfg.strategy {
        StrategyKind::Cell | StrategyKind::Supercell | StrategyKind::Rows => {
            Box::new(supercell::Supercell)
        }
        StrategyKind::Components => Box::new(components::Components::new(cfg, n)),
        StrategyKind::GraphColor => Box::new(color::GraphColor::new(cfg, n)),
    }
}

/// How the tasks of a sub-pass are handed to workers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Distribution {
    /// Tasks are supercell rows: use the configured [`RowSchedule`].
    Rows,
    /// Workers take the next task from an atomic counter (tasks of very unequal size).
    Dynamic,
    /// Task `i` belongs to worker `i mod T` (many tasks of equal size).
    Cyclic,
}

/// What a strategy reports about a step, beyond the counters.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepNote {
    /// Pairs in the largest independent group the strategy resolves serially (components:
    /// the largest connected component), or 0.
    pub largest_group: u64,
    /// Sub-passes in one pass this step (varies for graph colouring).
    pub subpasses: u64,
}

/// A race-free schedule of the resolution of a step: a pass is a fixed sequence of sub-passes,
/// separated by barriers; a sub-pass is a set of tasks that share no disc, so workers run them
/// at the same time without locks, and the order of tasks inside a sub-pass cannot change the
/// result. Every strategy is therefore deterministic for any number of threads.
pub trait Strategy<R: Real>: Sync {
    /// Work for the worker that detected supercell rows `rows`, right after detecting them
    /// (before the detection barrier).
    ///
    /// # Safety
    /// Detection phase: the calling worker owns `rows` of the arenas.
    unsafe fn after_detect(&self, _w: &World<R>, _set: &DiscSet<R>, _rows: std::ops::Range<usize>) {
    }

    /// Work for one thread after the detection barrier, before the first pass (followed by a
    /// barrier when [`Self::has_prepare`]).
    ///
    /// # Safety
    /// Only one thread runs it, while the others wait at a barrier.
    unsafe fn prepare(&self, _w: &World<R>, _set: &DiscSet<R>) {}

    /// Whether [`Self::prepare`] does anything (so drivers can skip its barrier).
    fn has_prepare(&self) -> bool {
        false
    }

    /// Sub-passes in one pass; each is followed by a barrier. Fixed for a step once prepared.
    fn subpasses(&self) -> usize;

    /// Tasks in sub-pass `sub`.
    fn tasks(&self, w: &World<R>, sub: usize) -> usize;

    /// How the tasks are handed out.
    fn distribution(&self) -> Distribution;

    /// Whether sub-passes `a` and `b` are task-local to each other: they have the same tasks,
    /// and task `k` of either touches only discs that no other task of either touches. A
    /// worker that runs task `k` of `a` and then of `b` needs no barrier in between, as long
    /// as the same worker gets task `k` in both (a static distribution), and the result is
    /// bit-for-bit that of the barrier. Default: no.
    fn task_local(&self, _a: usize, _b: usize) -> bool {
        false
    }

    /// For strategies whose tasks are supercell rows ([`Distribution::Rows`]): how many rows
    /// above its own a task of sub-pass `sub` touches, 0 or 1. Task `k` then touches rows `k`
    /// and `k + reach` only, so it conflicts with no task more than one row away, and a driver
    /// may order a pass by each row's progress instead of a barrier after every sub-pass (see
    /// `engine::pinned`). None (the default): keep the barriers.
    fn row_reach(&self, _sub: usize) -> Option<usize> {
        None
    }

    /// Run task `task` of sub-pass `sub` on the discs of `set` (this step's sorted order), with
    /// `stamp` identifying this sub-pass within the step (strictly increasing, starting at 2).
    /// With `backward`, the work inside the task is visited in reverse order.
    ///
    /// # Safety
    /// Resolve phase: the calling worker alone runs `task` in this sub-pass.
    unsafe fn run_task(
        &self,
        w: &World<R>,
        set: &DiscSet<R>,
        sub: usize,
        task: usize,
        stamp: u32,
        backward: bool,
    ) -> SubpassWork;

    /// A stop the strategy decided inside a task (a component that did not converge).
    fn stopped(&self) -> Option<crate::governor::StopReason> {
        None
    }

    /// What to report about this step.
    fn note(&self) -> StepNote {
        StepNote {
            largest_group: 0,
            subpasses: self.subpasses() as u64,
        }
    }
}
