//! Resolution strategies: how the passes of a step are split into sub-passes whose pieces share
//! no disc, so that workers can resolve them at the same time without locks.

pub(crate) mod color;
pub(crate) mod components;
pub(crate) mod supercell;

use crate::kernels::detect::RowArena;
use crate::physics::real::Real;
pub use crate::state::config::{RowSchedule, Shortcuts, StrategyKind, SubpassSync, Sweep};
use crate::state::layout::Layout;
use crate::state::world::{DiscSet, World};
use crate::team::SharedSlice;
use std::sync::atomic::AtomicU32;

/// Resolution's view of the world: the layout, the box and the discs' radius, the tolerance,
/// the pair arenas and the supercells' stamps. Nothing of the binning's scratch or the scene:
/// a strategy's task cannot reach them.
pub struct ResolveView<'w, R: Real> {
    /// Cells, supercells, tiles.
    pub lay: &'w Layout,
    /// Radius.
    pub r: R,
    /// Side of the box.
    pub l: R,
    /// Approach tolerance.
    pub tol: R,
    /// Whether the tasks add up the collisions' impulses.
    pub observe: bool,
    /// The shortcuts in force.
    pub shortcuts: Shortcuts,
    /// One pair arena per resolve task.
    pub rows: &'w SharedSlice<'w, RowArena<R>>,
    /// Stamp of the last sub-pass that changed a velocity in each supercell.
    pub changed: &'w [AtomicU32],
    /// Largest `changed` stamp in each supercell row.
    pub row_changed: &'w [AtomicU32],
}

impl<'a, R: Real> World<'a, R> {
    /// Resolution's view ([`ResolveView`]).
    pub fn resolve_view(&self) -> ResolveView<'_, R> {
        ResolveView {
            lay: self.lay,
            r: self.r,
            l: self.l,
            tol: self.tol,
            observe: self.observe,
            shortcuts: self.shortcuts,
            rows: &self.rows,
            changed: self.changed,
            row_changed: self.row_changed,
        }
    }
}

/// What one worker did in one sub-pass.
#[derive(Clone, Copy, Debug, Default)]
pub struct SubpassWork {
    /// Collisions resolved.
    pub hits: u64,
    /// Candidates examined (pairs and wall discs), for load balancing and statistics.
    pub examined: u64,
    /// The collisions' impulses, when the world observes them (`World::observe`).
    pub imp: crate::physics::model::Impulses,
}

impl std::ops::AddAssign for SubpassWork {
    fn add_assign(&mut self, o: Self) {
        self.hits += o.hits;
        self.examined += o.examined;
        self.imp += o.imp;
    }
}

impl std::ops::Add for SubpassWork {
    type Output = Self;
    fn add(mut self, o: Self) -> Self {
        self += o;
        self
    }
}

/// What one worker (or one chunk of a pool) did over many tasks: the counts, and the tasks'
/// impulses summed exactly ([`ImpulseSum`](crate::physics::model::ImpulseSum)), so that the
/// total does not depend on which tasks it ran or in what order.
#[derive(Clone, Debug, Default)]
pub struct WorkSum {
    /// Collisions resolved.
    pub hits: u64,
    /// Candidates examined.
    pub examined: u64,
    /// The impulses, when the world observes them.
    pub imp: crate::physics::model::ImpulseSum,
}

impl std::ops::AddAssign<SubpassWork> for WorkSum {
    #[inline]
    fn add_assign(&mut self, o: SubpassWork) {
        self.hits += o.hits;
        self.examined += o.examined;
        // Zero impulses (a run that does not observe, a task with no collision) add nothing.
        self.imp.add(&o.imp);
    }
}

impl std::ops::AddAssign<&WorkSum> for WorkSum {
    fn add_assign(&mut self, o: &WorkSum) {
        self.hits += o.hits;
        self.examined += o.examined;
        self.imp.merge(&o.imp);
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
    w: &World<R>,
    sweep: Sweep,
    pass: usize,
    i: usize,
    subs: usize,
) -> bool {
    i + 1 < subs
        && strategy.task_local(
            w,
            sweep.order(pass, i, subs).0,
            sweep.order(pass, i + 1, subs).0,
        )
}

/// The strategy for `cfg` and `n` discs.
pub fn make<R: Real>(cfg: &crate::state::config::RunConfig, n: usize) -> Box<dyn Strategy<R>> {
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
    fn task_local(&self, _w: &World<R>, _a: usize, _b: usize) -> bool {
        false
    }

    /// For strategies whose tasks are supercell rows ([`Distribution::Rows`]), or tiles of
    /// them ([`crate::state::layout::Layout::tiles`]): the direction `(dc, dr)` of the units of
    /// sub-pass `sub` ((0, 0): inside a supercell). A task then touches its own row and, when
    /// `dr = 1`, the row above, and in them at most one supercell column beyond its tile on
    /// either side, so it conflicts with no task more than one row or one tile away, and a
    /// driver may order a pass by each task's progress instead of a barrier after every
    /// sub-pass ([`neighbour_deps`], `engine::pinned`). None (the default): keep the barriers.
    fn unit_dir(&self, _sub: usize) -> Option<(isize, isize)> {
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
        w: &ResolveView<R>,
        set: &DiscSet<R>,
        sub: usize,
        task: usize,
        stamp: u32,
        backward: bool,
    ) -> SubpassWork;

    /// A stop the strategy decided inside a task (a component that did not converge).
    fn stopped(&self) -> Option<crate::state::governor::StopReason> {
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

/// What a task of each sub-pass of a pass must wait for under neighbour sync, when supercell
/// rows are cut into tiles ([`crate::state::layout::Layout::tiles`]; whole rows are one tile each):
/// `table[i][n]` is the latest earlier sub-pass (index in the pass) whose task at neighbour
/// offset `NEIGHBOURS[n]` (row, tile) shares a supercell with this one's, if any. `dirs[i]`
/// is the unit direction `(dc, dr)` of the pass's `i`-th sub-pass ((0, 0): inside a
/// supercell). Waiting for exactly these orders every two conflicting tasks as the sub-passes
/// are ordered, so the bits are the barriers' bits.
pub fn neighbour_deps(dirs: &[(isize, isize)]) -> Vec<[Option<usize>; 8]> {
    (0..dirs.len())
        .map(|i| {
            NEIGHBOURS.map(|(drow, dk)| {
                (0..i)
                    .rev()
                    .find(|&j| tiles_conflict(dirs[j], dirs[i], drow, dk))
            })
        })
        .collect()
}

/// The (row, tile) offsets of a task's neighbours, in the order of [`neighbour_deps`].
pub const NEIGHBOURS: [(isize, isize); 8] = [
    (-1, -1),
    (-1, 0),
    (-1, 1),
    (0, -1),
    (0, 1),
    (1, -1),
    (1, 0),
    (1, 1),
];

/// The supercells a task of a tile `0..width` touches with units of direction `d`: per row
/// offset (0, or 1 for the row above), a half-open range of supercell columns.
fn touched(d: (isize, isize), width: isize) -> [(isize, std::ops::Range<isize>); 2] {
    let (dc, dr) = d;
    if dr == 0 {
        // Units {S, S + (dc, 0)}: the tile's columns and, for +x, one past its end.
        [(0, 0..width + dc.max(0)), (0, 0..0)]
    } else {
        [(0, 0..width), (dr, dc..width + dc)]
    }
}

/// Whether a task of direction `dx` at offset (`drow`, `dk`) from a task of direction `dy`
/// shares a supercell with it. Tiles are at least two supercells wide, and a task reaches at
/// most one column past its tile, so widths 2 and 3 cover every case.
fn tiles_conflict(dx: (isize, isize), dy: (isize, isize), drow: isize, dk: isize) -> bool {
    (2..=3).any(|width| {
        let ty = touched(dy, width);
        touched(dx, width).iter().any(|(rx, cx)| {
            let (rx, cx) = (rx + drow, cx.start + dk * width..cx.end + dk * width);
            ty.iter()
                .any(|(ry, cy)| *ry == rx && cx.start.max(cy.start) < cx.end.min(cy.end))
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The supercell sub-passes in forward order: inside, then +x, (-1, 1), (0, 1), (1, 1) in
    /// two parities each.
    fn forward_dirs() -> Vec<(isize, isize)> {
        let mut d = vec![(0, 0)];
        for f in crate::geometry::grid::FORWARD {
            d.extend([f, f]);
        }
        d
    }

    /// Worked out by hand (and by `experiments/schedsim.py`'s `dep_table`): e.g. the first
    /// diagonal sub-pass (-1, 1) waits for the tile on its left (its +x units reached into
    /// this tile) and for the tiles above (this one reaches up into them), nothing below.
    #[test]
    fn tile_dependencies_are_the_conflicting_sub_passes() {
        let want: [&[((isize, isize), usize)]; 9] = [
            &[],
            &[((0, 1), 0)],
            &[((0, -1), 1), ((0, 1), 1)],
            &[((0, -1), 2), ((1, -1), 2), ((1, 0), 2)],
            &[
                ((-1, 0), 3),
                ((-1, 1), 3),
                ((0, -1), 2),
                ((1, -1), 3),
                ((1, 0), 3),
            ],
            &[
                ((-1, 0), 4),
                ((-1, 1), 4),
                ((0, -1), 2),
                ((0, 1), 4),
                ((1, -1), 2),
                ((1, 0), 4),
            ],
            &[
                ((-1, 0), 5),
                ((-1, 1), 4),
                ((0, -1), 2),
                ((0, 1), 4),
                ((1, -1), 2),
                ((1, 0), 5),
            ],
            &[
                ((-1, 0), 6),
                ((-1, 1), 4),
                ((0, -1), 2),
                ((0, 1), 6),
                ((1, 0), 6),
                ((1, 1), 6),
            ],
            &[
                ((-1, -1), 7),
                ((-1, 0), 7),
                ((-1, 1), 4),
                ((0, -1), 2),
                ((0, 1), 6),
                ((1, 0), 7),
                ((1, 1), 7),
            ],
        ];
        let got = neighbour_deps(&forward_dirs());
        for (i, w) in want.iter().enumerate() {
            let got: Vec<_> = NEIGHBOURS
                .iter()
                .zip(got[i])
                .filter_map(|(&n, j)| j.map(|j| (n, j)))
                .collect();
            assert_eq!(got, w.to_vec(), "sub-pass {i}");
        }
    }

    /// With whole rows (the column offset 0 only) the table is the row rule it generalises: a
    /// row waits for the row below's last sub-pass that reached up, and, when it reaches up
    /// itself, for the row above's sub-pass just before.
    #[test]
    fn whole_rows_wait_for_the_rows_next_to_them_as_before() {
        for dirs in [forward_dirs(), forward_dirs().into_iter().rev().collect()] {
            let t = neighbour_deps(&dirs);
            for i in 0..dirs.len() {
                let last_wide = (0..i).rev().find(|&j| dirs[j].1 > 0);
                let above = (dirs[i].1 > 0 && i > 0).then(|| i - 1);
                assert_eq!(t[i][1], last_wide, "below, sub-pass {i}");
                assert_eq!(t[i][6], above, "above, sub-pass {i}");
            }
        }
    }
}
