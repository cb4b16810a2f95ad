//! Supercell passes, as in the seed report (the OpenMP design in `../shared/seed/`): first every supercell resolves the pairs inside it
//! (and its wall discs), then the pairs between neighbouring supercells, one forward direction
//! at a time, in two parities so that the units running together share no supercell.
//!
//! For direction `(dc, dr)` the unit of supercell `S` is `{S, S + d}`. Taking parity on the
//! column (`dc != 0`) or the row (`dc == 0`), a supercell is the first member of a unit only at
//! one parity and the second only at the other, so within a sub-pass no disc is in two units.
//! The order of units inside a sub-pass then cannot change the result: the outcome is the same
//! for every number of threads and every split of rows.
//!
//! A unit is skipped when it was found quiet and none of its supercells has changed since:
//! examining it again could only find the same nothing. Dense scenes need hundreds of passes,
//! almost all of them touching a small active front, so this is most of the speed.

use super::{Distribution, ResolveView, Strategy, SubpassWork};
use crate::geometry::grid::FORWARD;
use crate::kernels::detect::{SPair, UNITS};
use crate::physics::model;
use crate::physics::real::Real;
use crate::state::world::{DiscSet, World};
use std::ops::Range;
use std::sync::atomic::Ordering::Relaxed;

/// See the module documentation.
#[derive(Clone, Copy, Debug, Default)]
pub struct Supercell;

/// Sub-passes per pass: inside, then the four forward directions in two parities.
pub const SUBPASSES: usize = crate::state::world::SUBPASSES;

/// Sub-passes `0..ROW_LOCAL` (inside, then +x in both parities) stay within a supercell row.
const ROW_LOCAL: usize = 3;
const _: () = assert!(
    FORWARD[0].0 == 1 && FORWARD[0].1 == 0,
    "FORWARD[0] must be +x"
);

impl<R: Real> Strategy<R> for Supercell {
    fn subpasses(&self) -> usize {
        SUBPASSES
    }

    fn tasks(&self, w: &World<R>, _sub: usize) -> usize {
        w.lay.tasks()
    }

    fn distribution(&self) -> Distribution {
        Distribution::Rows
    }

    /// The inside sub-pass and the two of direction +x touch only supercells of the task's own
    /// row, so a row's owner runs the three back to back: 7 barriers per pass instead of 9.
    /// Not so for tiles: a +x unit at a tile's edge reaches into the next tile.
    fn task_local(&self, w: &World<R>, a: usize, b: usize) -> bool {
        w.lay.tiles == 1 && a < ROW_LOCAL && b < ROW_LOCAL
    }

    /// Inside a supercell, then the four directions of [`FORWARD`], two parities each.
    fn unit_dir(&self, sub: usize) -> Option<(isize, isize)> {
        Some(if sub == 0 {
            (0, 0)
        } else {
            FORWARD[(sub - 1) / 2]
        })
    }

    unsafe fn run_task(
        &self,
        w: &ResolveView<R>,
        set: &DiscSet<R>,
        sub: usize,
        task: usize,
        stamp: u32,
        backward: bool,
    ) -> SubpassWork {
        // SAFETY: tasks are supercell rows or tiles of them; the caller's contract is
        // `run_row`'s.
        unsafe { self.run_row(w, set, task, sub, stamp, backward) }
    }
}

impl Supercell {
    /// Resolve sub-pass `sub` of the units filed under task `task`: a supercell row, or a tile
    /// of one.
    ///
    /// # Safety
    /// Resolve phase: the calling worker owns task `task` for this sub-pass, and every other
    /// task of the sub-pass is run by at most one worker.
    unsafe fn run_row<R: Real>(
        &self,
        w: &ResolveView<R>,
        set: &DiscSet<R>,
        task: usize,
        sub: usize,
        stamp: u32,
        backward: bool,
    ) -> SubpassWork {
        let (sdx, sdy) = (w.lay.sdx, w.lay.sdy);
        let (row, cols) = (task / w.lay.tiles, w.lay.tile_cols(task % w.lay.tiles));
        // SAFETY: the caller owns this task's arena in this sub-pass.
        let arena = unsafe { &mut w.rows.slice_mut(task..task + 1)[0] };
        let mut work = SubpassWork::default();
        let (unit, dc, dr, parity) = if sub == 0 {
            (0, 0, 0, None)
        } else {
            let (dc, dr) = FORWARD[(sub - 1) / 2];
            (1 + (sub - 1) / 2, dc, dr, Some((sub - 1) % 2))
        };
        if let (Some(p), 0) = (parity, dc)
            && row % 2 != p
        {
            return work;
        }
        // The units of this row reach rows `row` and `row + dr`; if neither changed since the
        // row was last found quiet in this sub-pass, there is nothing to look at.
        let reach = w.row_changed[row]
            .load(Relaxed)
            .max(if dr > 0 && row + 1 < sdy {
                w.row_changed[row + 1].load(Relaxed)
            } else {
                0
            });
        let skip = w.shortcuts.skip_quiet;
        if skip && arena.row_clean[sub] >= reach {
            return work;
        }
        let mut jobs = Batch::new();
        // SAFETY: the caller's contract (this row, this sub-pass), passed on to each batch.
        let run = |arena: &mut crate::kernels::detect::RowArena<R>,
                   jobs: &mut [Job],
                   work: &mut SubpassWork| unsafe {
            flush(w, set, arena, jobs, row, sub, stamp, backward, work)
        };
        let width = cols.len();
        for i in 0..width {
            let local = if backward { width - 1 - i } else { i };
            let sc = cols.start + local;
            if let (Some(p), true) = (parity, dc != 0)
                && sc % 2 != p
            {
                continue;
            }
            let pairs = arena.unit(local, unit);
            let walls = if unit == 0 {
                arena.walls_of(local)
            } else {
                0..0
            };
            if pairs.is_empty() && walls.is_empty() {
                continue;
            }
            let s = row * sdx + sc;
            // A unit with pairs towards `d` has a neighbour there, so `t` is inside the grid.
            let t = ((row as isize + dr) as usize) * sdx + (sc as isize + dc) as usize;
            let ci = local * UNITS + unit;
            let last_change = w.changed[s].load(Relaxed).max(w.changed[t].load(Relaxed));
            if skip && arena.clean[ci] >= last_change {
                continue;
            }
            if jobs.push(Job {
                ci,
                s,
                t,
                pairs,
                walls,
                hits: 0,
            }) {
                run(arena, jobs.take(), &mut work);
            }
        }
        run(arena, jobs.take(), &mut work);
        arena.row_clean[sub] = if work.hits == 0 { stamp } else { 0 };
        // The coding only changes speed, never bits, so any rule is deterministic; this one
        // follows the row's own last hit rate.
        arena.sparse[sub] = work.hits * SPARSE_BELOW < work.examined;
        work
    }
}

/// A row whose last run collided on fewer than one examined pair in this many resolves its
/// pairs with a jump instead of a mask (measured in `notes/design.md`, "Pair rule coding").
const SPARSE_BELOW: u64 = 6;

/// Units collected before they are resolved together.
const BATCH: usize = 32;

/// Up to [`BATCH`] dirty units of one task visit. Its slots start uninitialised: a tile task
/// is visited thousands of times a step, mostly to find one or two dirty units, and writing
/// out all 32 empty jobs first cost about 70 instructions a visit.
struct Batch {
    jobs: [std::mem::MaybeUninit<Job>; BATCH],
    n: usize,
}

impl Batch {
    fn new() -> Self {
        Batch {
            jobs: [const { std::mem::MaybeUninit::uninit() }; BATCH],
            n: 0,
        }
    }

    /// Add a job; true when the batch is full.
    #[inline]
    fn push(&mut self, job: Job) -> bool {
        self.jobs[self.n].write(job);
        self.n += 1;
        self.n == BATCH
    }

    /// The jobs added since the last take, to resolve; the batch is empty again after.
    #[inline]
    fn take(&mut self) -> &mut [Job] {
        let n = std::mem::take(&mut self.n);
        // SAFETY: `push` wrote slots `0..n` since the last take (n never exceeds BATCH, as
        // a full batch is taken at once), and a `Job` has no drop glue, so slots written over
        // later need no dropping.
        unsafe { &mut *(&mut self.jobs[..n] as *mut [std::mem::MaybeUninit<Job>] as *mut [Job]) }
    }
}

/// A dirty unit waiting to be resolved.
#[derive(Clone, Debug, Default)]
struct Job {
    /// Index of the unit in the row's `clean` table.
    ci: usize,
    /// Its two supercells (equal for the inside unit).
    s: usize,
    t: usize,
    pairs: Range<usize>,
    walls: Range<usize>,
    hits: u64,
}

/// Resolve a batch of dirty units of one row and one sub-pass, then update their stamps.
///
/// Each unit's pairs run in a plain loop over their contiguous geometry. The core's
/// out-of-order window overlaps pairs that share no disc, so detection stores a unit's pairs
/// already interleaved ([`crate::kernels::detect::stream_order`]); interleaving units here instead
/// cost a third more instructions per pair for the bookkeeping (`notes/design.md`).
///
/// # Safety
/// As [`Strategy::run_row`]: the caller owns this row for the sub-pass.
#[allow(clippy::too_many_arguments)]
unsafe fn flush<R: Real>(
    w: &ResolveView<R>,
    set: &DiscSet<R>,
    arena: &mut crate::kernels::detect::RowArena<R>,
    jobs: &mut [Job],
    row: usize,
    sub: usize,
    stamp: u32,
    backward: bool,
    work: &mut SubpassWork,
) {
    if jobs.is_empty() {
        return;
    }
    let (r, l, tol) = (w.r, w.l, w.tol);
    let sdx = w.lay.sdx;
    // SAFETY: every access to `set` below: resolve phase, this sub-pass: the discs of a job's
    // supercells `s` and `t` belong to that job alone (see the module documentation), so no
    // other worker, and no other job, reads or writes their velocities; positions are
    // read-only while resolving.
    let observe = w.observe;
    let mut imp = crate::physics::model::Impulses::default();
    // SAFETY: resolve phase, as the paragraph above says: disc `a` is a wall disc of this
    // job's supercells, which no other job touches in this sub-pass.
    let mut wall = |a: u32| unsafe {
        let a = a as usize;
        let [mut vx, mut vy] = set.v.get(a);
        let (x, y) = (set.x.get(a), set.y.get(a));
        let hit = if observe {
            model::resolve_wall_observed(x, y, &mut vx, &mut vy, r, l, &mut imp)
        } else {
            model::resolve_wall(x, y, &mut vx, &mut vy, r, l)
        };
        if hit {
            set.v.set(a, [vx, vy]);
        }
        hit as u64
    };
    let pairs = &arena.pairs;
    let sparse = arena.sparse[sub];
    // Walls come first in a forward unit and last in a backward one.
    let mut walls = |jobs: &mut [Job]| {
        for j in jobs.iter_mut() {
            let ws = &arena.walls[j.walls.clone()];
            j.hits += if backward {
                ws.iter().rev().map(|&a| wall(a)).sum::<u64>()
            } else {
                ws.iter().map(|&a| wall(a)).sum::<u64>()
            };
        }
    };
    if !backward {
        walls(jobs);
    }
    // The pair impulses in registers for the batch (`model::PairAcc`), each collision's
    // approach speed through its pair's `|d|` from detection (`RowArena::dist`). The
    // walls add only to the wall sums, so the pairs' start from zero.
    let mut acc = model::PairAcc::from(&model::Impulses::default());
    let dist = &arena.dist;
    let mut pair_hits = 0;
    for j in jobs.iter_mut() {
        let ps = &pairs[j.pairs.clone()];
        // SAFETY: as for `set` above: these pairs' discs belong to this job alone.
        let hits = unsafe {
            if observe {
                let ds = dist[j.pairs.clone()].iter().copied();
                let acc = &mut acc;
                match (sparse, backward) {
                    (false, false) => sweep_observed::<R, true>(set, ps.iter().zip(ds), tol, acc),
                    (false, true) => {
                        sweep_observed::<R, true>(set, ps.iter().zip(ds).rev(), tol, acc)
                    }
                    (true, false) => sweep_observed::<R, false>(set, ps.iter().zip(ds), tol, acc),
                    (true, true) => {
                        sweep_observed::<R, false>(set, ps.iter().zip(ds).rev(), tol, acc)
                    }
                }
            } else {
                match (sparse, backward) {
                    (false, false) => sweep::<R, true>(set, ps.iter(), tol),
                    (false, true) => sweep::<R, true>(set, ps.iter().rev(), tol),
                    (true, false) => sweep::<R, false>(set, ps.iter(), tol),
                    (true, true) => sweep::<R, false>(set, ps.iter().rev(), tol),
                }
            }
        };
        j.hits += hits;
        pair_hits += hits;
    }
    if backward {
        walls(jobs);
    }
    if observe {
        acc.store(&mut imp, pair_hits);
        imp.measured = true;
    }
    work.imp += imp;
    for j in jobs.iter() {
        work.examined += (j.pairs.len() + j.walls.len()) as u64;
        if j.hits > 0 {
            // Only this job touches `s` and `t` in this sub-pass, so these stores race with
            // nothing; the barrier publishes them to the next sub-pass.
            w.changed[j.s].store(stamp, Relaxed);
            w.changed[j.t].store(stamp, Relaxed);
            w.row_changed[row].fetch_max(stamp, Relaxed);
            if j.t / sdx != row {
                w.row_changed[j.t / sdx].fetch_max(stamp, Relaxed);
            }
            arena.clean[j.ci] = 0;
            work.hits += j.hits;
        } else {
            arena.clean[j.ci] = stamp;
        }
    }
}

/// Resolve `pairs` in order with the chosen coding of the pair rule; the number that collided.
///
/// # Safety
/// Resolve phase: no other thread touches the velocities of these pairs' discs.
#[inline(always)]
unsafe fn sweep<'p, R: Real, const MASKED: bool>(
    set: &DiscSet<R>,
    pairs: impl Iterator<Item = &'p SPair<R>>,
    tol: R,
) -> u64 {
    // SAFETY: the caller's contract.
    unsafe {
        sweep_with(set, pairs.map(|p| (p, ())), |g, va, vb, ()| {
            model::resolve_pair_as::<R, MASKED>(g, va, vb, tol)
        })
    }
}

/// [`sweep`] under `--observe`: each collision's virial and approach speed added to `acc`
/// in the sweep's order, the pairs' `|d|` beside them, in the same coding as the plain
/// sweep (both give the same velocities).
///
/// # Safety
/// As [`sweep`].
#[inline(always)]
unsafe fn sweep_observed<'p, R: Real, const MASKED: bool>(
    set: &DiscSet<R>,
    pairs: impl Iterator<Item = (&'p SPair<R>, f64)>,
    tol: R,
    acc: &mut model::PairAcc,
) -> u64 {
    // SAFETY: the caller's contract.
    unsafe {
        sweep_with(set, pairs, |g, va, vb, d| {
            model::resolve_pair_observed_as::<R, MASKED>(g, va, vb, tol, || d, acc)
        })
    }
}

/// The loop of both sweeps: each pair's velocities through `rule` (with the pair's own item
/// `T`), stored back either way, so that both codings write the same bits.
///
/// # Safety
/// As [`sweep`].
#[inline(always)]
unsafe fn sweep_with<'p, R: Real, T>(
    set: &DiscSet<R>,
    pairs: impl Iterator<Item = (&'p SPair<R>, T)>,
    mut rule: impl FnMut(&model::PairGeom<R>, (&mut R, &mut R), (&mut R, &mut R), T) -> bool,
) -> u64 {
    let mut hits = 0;
    for (p, extra) in pairs {
        let (a, b) = (p.a as usize, p.b as usize);
        // SAFETY: the caller's contract.
        unsafe {
            let ([mut ax, mut ay], [mut bx, mut by]) = (set.v.get(a), set.v.get(b));
            let (va, vb) = ((&mut ax, &mut ay), (&mut bx, &mut by));
            hits += rule(&p.g, va, vb, extra) as u64;
            set.v.set(a, [ax, ay]);
            set.v.set(b, [bx, by]);
        }
    }
    hits
}
