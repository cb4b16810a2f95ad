//! The step, written once: move, bin (count, prefix, scatter, gather), detect, prepare, the
//! resolution passes, write-back. Every parallel driver runs this function; what differs is
//! the [`Executor`] it passes, which says how a phase's work is cut into pieces, who runs
//! them, and how the threads wait for each other.
//!
//! The step is written in the style of one thread of a team (single program, many data):
//! the pinned team's workers each call [`run_step`] with their own executor and meet at its
//! [`Executor::sync`] calls; the rayon driver calls it once, from the thread that owns the
//! pool, and its executor runs every piece of a phase in parallel and returns when they are
//! all done (its `sync` has nothing left to wait for); an MPI rank's workers call it like the
//! pinned team's, and its executor's hooks exchange migrating discs, halos and edge rows with
//! the neighbouring ranks and sum the counters over them. So the order of phases, which
//! kernel runs in each and which counters decide the next one are here and nowhere else.
//!
//! What the observer does with the finished step is the driver's (`schedule::Lead`): the
//! pinned team runs it on its lead while the others wait, the rayon driver between two
//! steps, outside the pool.

use super::schedule::{groups, pass_end};
use super::{PassGovernor, RunConfig, StopReason};
use crate::engine::stats::Phase;
use crate::kernels::binning::{self, Counting};
use crate::kernels::detect::detect;
use crate::kernels::resolve::{Strategy, SubpassWork, WorkSum, subpass_stamp};
use crate::kernels::sums;
use crate::physics::real::Real;
use crate::state::world::{DiscSet, Order, World};
use std::ops::Range;
use std::sync::atomic::Ordering::Relaxed;

/// One sub-pass of a group, as the step hands it to [`Executor::run_group`].
#[derive(Clone, Copy, Debug)]
pub struct Subpass {
    /// Its place in the pass's run order.
    pub index: usize,
    /// The strategy's sub-pass (direction) it runs.
    pub sub: usize,
    /// Whether it runs its units backward (`--sweep alternate`).
    pub backward: bool,
    /// The stamp its units mark the supercells they changed with.
    pub stamp: u32,
    /// How many tasks it has (the strategy's, for this sub-pass).
    pub tasks: usize,
}

/// How a driver runs the phases of [`run_step`].
///
/// The streaming phases (move, prefix, scatter, write-back) cut their index space into
/// [`Self::pieces`] pieces by bounds the executor gives; every caller of the step (one per
/// thread of a team, or the one rayon caller) runs [`Self::mine`] of them, and the pieces of
/// all callers together are every piece once.
///
/// # Safety
/// The kernels the step calls write what their piece, row or task owns without a lock, so an
/// implementation must keep these promises, on which every `SAFETY` note in the step rests:
/// - across all callers of one step, [`Self::each`] runs every piece in `0..pieces()` exactly
///   once, [`Self::rows`] every supercell row exactly once, [`Self::gather`] every key exactly
///   once, and [`Self::run_group`] every task of each of the group's sub-passes exactly once;
///   [`Self::run_group`] keeps two tasks that share a supercell (`Strategy::run_task`'s
///   contract) apart: in sub-pass order, and never at once;
/// - [`Self::sync`] (and every hook documented as ending with a barrier) returns only once
///   every caller has finished the work before it: a barrier, or, for a single caller that
///   ran the phase in a fork-join, nothing;
/// - [`Self::lead`] is true for exactly one caller, the same one throughout the step;
/// - [`Self::alone`] is true only where one thread runs the whole step: the kernels then
///   count with plain loads and stores, which would race with any other thread;
/// - [`Self::disc_bounds`] and [`Self::key_bounds`] give `pieces() + 1` values, every caller
///   the same, non-decreasing and in range: the first 0 (or the executor's first key), the
///   last the moved set's number of discs (the number of keys this step bins), so the pieces
///   are disjoint and cover the whole range; [`Self::mine`] lies in `0..pieces()`;
/// - one step runs on a [`World`] at a time: no other step, and no reader of its sets, runs
///   on it until every caller has returned.
///
/// `run_step` asserts the bounds, `mine` and `alone` (against a single caller's `pieces`) in
/// debug builds, which the suite and Miri run.
pub unsafe trait Executor<R: Real> {
    /// How many pieces the streaming phases are cut into (over all callers).
    fn pieces(&self) -> usize;

    /// The pieces this caller runs, as indices into the bounds.
    fn mine(&self) -> Range<usize>;

    /// Whether a single thread runs the whole step (plain counting, no atomics needed).
    fn alone(&self) -> bool;

    /// The bounds of the pieces over the disc indices of the moved set (`pieces() + 1`
    /// values, the last the number of discs): piece `j` is `b[j]..b[j + 1]`.
    fn disc_bounds(&self) -> Vec<usize>;

    /// The bounds of the pieces over the keys this step bins (`pieces() + 1` values; the
    /// last is the end marker the prefix sum writes).
    fn key_bounds(&self) -> Vec<usize>;

    /// Whether this caller keeps the step's shared counters and runs the one-thread parts.
    fn lead(&self) -> bool;

    /// Run `f(j)` for every piece `j` of [`Self::mine`]; the results, in piece order.
    fn each<T: Send, F: Fn(usize) -> T + Sync + Send>(&mut self, f: F) -> Vec<T>;

    /// Wait until every caller has finished the work before this call, counted to `phase`.
    fn sync(&mut self, phase: Phase);

    /// The exclusive prefix sum of the per-piece `totals` of every caller's pieces: this
    /// caller's bases, in piece order. Ends with a barrier.
    fn scan(&mut self, totals: Vec<u64>) -> Vec<u64>;

    /// The start of a step: clocks, and what the executor keeps per step.
    fn begin(&mut self, step: u64);

    /// Whether discs may leave the executor's part of the box in the move (MPI strips): the
    /// move then runs apart from the count, with [`Self::migrate`] in between.
    fn migrates(&self) -> bool {
        false
    }

    /// After the move of a migrating executor: hand the discs that left to their new owners
    /// and take the arrivals into `src`, then wait at a barrier. Returns whether the indices
    /// of `src` no longer match the previous order (discs arrived or left).
    ///
    /// # Safety
    /// Between the move barrier and the count, with every caller here.
    unsafe fn migrate(&mut self, _src: &DiscSet<R>) -> bool {
        false
    }

    /// Whether the step sorts, from this caller's `must_sort`, as all callers (and ranks)
    /// agree on it. Ends with a barrier where it has to combine anything.
    fn agree_sort(&mut self, sorted: bool) -> bool {
        sorted
    }

    /// The gather: `f(keys)` for disjoint ranges of keys covering `key_bounds()` once over
    /// all callers. By default each caller gathers its pieces of keys.
    fn gather<F: Fn(Range<usize>) + Sync + Send>(&mut self, keys: &[usize], f: F) {
        self.each(|j| f(keys[j]..keys[j + 1]));
    }

    /// After the gather barrier: the discs of the neighbours' edge rows into `dst` (MPI's
    /// halo), then a barrier. Nothing elsewhere.
    ///
    /// # Safety
    /// After the gather barrier, with every caller here.
    unsafe fn after_gather(&mut self, _dst: &DiscSet<R>) {}

    /// Run `f(row)` on this caller's supercell rows of detection; their sum.
    fn rows<F: Fn(usize) -> u64 + Sync + Send>(&mut self, f: F) -> u64;

    /// After detection: the step's candidates over all callers (and ranks), or None if the
    /// step found more pairs than its budget. Ends with a barrier.
    fn detected(&mut self, candidates: u64) -> Option<u64>;

    /// Whether a group may hold several sub-passes (run back to back by one task with no
    /// barrier in between): the executor gives a task the same units in each sub-pass.
    fn fuses(&self) -> bool;

    /// The start of pass `pass`.
    fn begin_pass(&mut self, _pass: usize) {}

    /// Run this caller's tasks of the group's sub-passes `subs` of pass `pass`, `run(s,
    /// task)` for each, adding the work they did to `done` (this caller's work in the step so
    /// far) in the order they ran: the impulses are floating-point sums, so the order of
    /// adding them is part of the result.
    fn run_group<F: Fn(&Subpass, usize) -> SubpassWork + Sync + Send>(
        &mut self,
        pass: usize,
        subs: &[Subpass],
        dst: &DiscSet<R>,
        run: F,
        done: &mut WorkSum,
    );

    /// After a group: `last` if it ended the pass, `hits` the pass's collisions on this
    /// caller so far. Waits for the others where the next group needs it.
    fn end_group(&mut self, pass: usize, last: bool, hits: u64);

    /// The pass's collisions over all callers (and ranks), from this caller's `hits`.
    fn pass_total(&mut self, pass: usize, hits: u64, dst: &DiscSet<R>) -> u64;

    /// After the last pass, before the write-back.
    fn end_resolve(&mut self) {}

    /// Whether the step writes the state back in id order (`stopped`: it stopped early).
    fn writes_back(&self, stopped: bool) -> bool;

    /// Before the write-back barrier.
    fn end_step(&mut self) {}
}

/// [`Executor::scan`] for a team whose worker `wid` runs the one piece `wid`: each worker
/// publishes its piece's `total` in the world's chunk sums, waits at `sync` (a barrier), and
/// adds up the totals of the workers before it.
pub fn scan_over_team<R: Real>(
    w: &World<R>,
    wid: usize,
    total: u64,
    sync: impl FnOnce(),
) -> Vec<u64> {
    w.chunk_sum[wid].store(total, Relaxed);
    sync();
    vec![(0..wid).map(|j| w.chunk_sum[j].load(Relaxed)).sum()]
}

/// What a step needs besides its executor.
pub struct StepIn<'s, R: Real> {
    /// The world the step runs on.
    pub w: &'s World<'s, R>,
    /// The resolution strategy.
    pub strategy: &'s dyn Strategy<R>,
    /// The run's settings.
    pub cfg: &'s RunConfig,
    /// The step (1-based).
    pub step: u64,
    /// Which disc set holds the current order.
    pub order: Order,
}

/// How a step ended, as every caller saw it.
pub struct StepOut {
    /// The step's governor (passes, collisions).
    pub gov: PassGovernor,
    /// Why it stopped early, if it did.
    pub stop: Option<StopReason>,
    /// Whether the step sorted the discs (the caller advances its [`Order`] by it).
    pub sorted: bool,
}

/// One engine's way through a run's steps, which [`drive`] walks: where each step comes
/// from (a range of steps, or the roster of an adaptive team), how the step is run (by
/// [`run_step`] on the engine's executor), and how it is closed (the observe phase). The
/// loop itself, with the order it carries from step to step and its end on a step too dense
/// to run, is written once, in [`drive`].
pub trait Driver {
    /// The next step to run and the order its discs start in; `None` once the run is over.
    fn next(&mut self) -> Option<(u64, Order)>;
    /// Run `step` from `order`; `None` if it could not (too dense: more pairs than the
    /// arenas hold, which `run_step` reports to every worker alike).
    fn run(&mut self, step: u64, order: Order) -> Option<StepOut>;
    /// Close `step`, whose discs are now in `order`: false ends the run (an error, an abort).
    fn end(&mut self, step: u64, out: StepOut, order: Order) -> bool;
    /// `step` could not run: what the run says (the lead's error), before the loop ends.
    fn too_dense(&mut self, step: u64);
}

/// The run's steps as `d` gives them: each run, its order advanced by its sort, and closed;
/// until `d` has no step left, a step is too dense, or closing one says stop.
pub fn drive(d: &mut impl Driver) {
    while let Some((step, mut order)) = d.next() {
        let Some(out) = d.run(step, order) else {
            d.too_dense(step);
            return;
        };
        order.advance(out.sorted);
        if !d.end(step, out, order) {
            return;
        }
    }
}

/// The executor's promise on a piece's bounds (its `# Safety`): `pieces + 1` values, non-
/// decreasing, the last at most `limit`. Checked in debug builds, where the suite and Miri run.
#[inline]
fn debug_bounds(b: &[usize], pieces: usize, limit: usize, what: &str) {
    debug_assert_eq!(
        b.len(),
        pieces + 1,
        "{what} bounds: {} values for {pieces}",
        b.len()
    );
    debug_assert!(
        b.windows(2).all(|w| w[0] <= w[1]) && b.last().is_none_or(|&e| e <= limit),
        "{what} bounds not monotone and in range: {b:?} (limit {limit})"
    );
}

/// One step of the schedule on executor `ex`. None if the step found more pairs than its
/// budget (every caller sees it after the same barrier and leaves). After it the shared
/// counters hold the step's examined candidates, impulses and (`--stats`) sums, for the lead.
pub fn run_step<R: Real, E: Executor<R>>(ex: &mut E, s: &StepIn<R>) -> Option<StepOut> {
    let (w, strategy, cfg, step) = (s.w, s.strategy, s.cfg, s.step);
    ex.begin(step);
    if ex.lead() {
        // Nobody reads them until after the move barrier; last step's values were read before
        // the observe barrier.
        w.begin_step(step);
    }
    let (pieces, mine, alone) = (ex.pieces(), ex.mine(), ex.alone());
    let keys = ex.key_bounds();
    debug_assert!(
        mine.start <= mine.end && mine.end <= pieces,
        "mine {mine:?} of {pieces}"
    );
    debug_assert!(
        !alone || mine == (0..pieces),
        "alone, yet running {mine:?} of {pieces}"
    );
    debug_bounds(&keys, pieces, usize::MAX, "key");
    // Each binning phase gets its view of the world, and reaches nothing else.
    let (mv, sv, ov) = (&w.move_view(), &w.sort_view(), &w.out_view());
    let key = |j: usize| keys[j]..keys[j + 1];

    // Move, and count into keys.
    let src = w.set(s.order.moved());
    let mut discs = ex.disc_bounds();
    debug_bounds(&discs, pieces, w.n, "disc");
    let counting: Vec<Counting> = if ex.migrates() {
        // SAFETY: move phase: the pieces of discs are disjoint over the callers (the
        // executor's contract), and the barrier below ends the phase.
        ex.each(|j| unsafe { binning::move_discs(src, discs[j]..discs[j + 1]) });
        ex.sync(Phase::Move);
        // SAFETY: after the move barrier, every caller here (the hook's contract).
        let fresh = unsafe { ex.migrate(src) };
        discs = ex.disc_bounds();
        debug_bounds(&discs, pieces, usize::MAX, "disc");
        let d = &discs;
        // SAFETY: count phase, after the migration's barrier: disjoint pieces of discs, and
        // `alone` only where one thread runs the step.
        ex.each(|j| unsafe { binning::count_keys(mv, src, d[j]..d[j + 1], step, alone, fresh) });
        ex.sync(Phase::Move);
        vec![
            if alone {
                Counting::Alone
            } else {
                Counting::Atomic
            };
            pieces
        ]
    } else {
        let d = &discs;
        let counting: Vec<Counting> = (0..pieces)
            // SAFETY: before the move: `counting` reads the cells' keys (`cell_key`), which
            // only the gather phase writes, and every caller is here or still before it.
            .map(|j| unsafe { binning::counting(mv, |j| d[j], j, pieces, alone) })
            .collect();
        let c = &counting;
        // SAFETY: move phase: disjoint pieces of discs, each counted as its own `counting`
        // says (its zone is its own: `binning::zone`); the barrier below ends the phase.
        ex.each(|j| unsafe { binning::move_step(mv, src, d[j]..d[j + 1], step, &c[j]) });
        ex.sync(Phase::Move);
        counting
    };
    let disc = |j: usize| discs[j]..discs[j + 1];
    let moved = binning::must_sort(mv, step);
    if ex.lead() {
        // The flag of the next step; every caller reads this step's, in the other slot.
        binning::reset_moved(mv, step);
    }
    let sorted = ex.agree_sort(moved);
    let dst = w.set(s.order.resolved(sorted));
    if sorted && w.skin > 0.0 {
        // Under a skin the move counts nothing; a step that bins counts now.
        // SAFETY: count phase, after the move barrier: disjoint pieces of discs.
        ex.each(|j| unsafe { binning::count_keys(mv, src, disc(j), step, alone, false) });
        ex.sync(Phase::Move);
    }

    // The counting sort's other three phases, or nothing if no disc changed cell.
    if sorted {
        let starts = |j: usize| discs[j];
        // SAFETY: after the move and count barriers. Under zoned counting piece `j` counts
        // the strays whose key lies in its zone, and writes their ranks: discs of other
        // pieces, but each key lies in exactly one zone, so each stray's rank (and each key's
        // counter) is written by one piece alone; the move's writes of keys, ranks and strays
        // are done, and nothing else writes them this step.
        let parts =
            ex.each(|j| unsafe { binning::prefix_part(mv, &counting[j], starts, pieces, key(j)) });
        let bases = ex.scan(parts.iter().map(|p| p.1).collect());
        let end = keys[pieces];
        let (parts, bases) = (&parts, &bases);
        ex.each(|j| {
            let at = j - mine.start;
            let last = (j + 1 == pieces).then_some(end);
            // SAFETY: prefix phase: the pieces' blocks of keys are disjoint (zones or static
            // blocks), only the last piece writes the end marker, and nobody reads `start`
            // before the barrier below.
            unsafe { binning::write_starts(sv, parts[at].0.clone(), bases[at], last) }
        });
        ex.sync(Phase::Prefix);
        // SAFETY: scatter phase, after the prefix barrier: disjoint pieces of discs; every
        // disc's slot is distinct.
        ex.each(|j| unsafe { binning::scatter(sv, disc(j)) });
        ex.sync(Phase::Scatter);
        // SAFETY: gather phase, after the scatter barrier: the executor gathers every key
        // once, so the sorted positions of one range are one caller's.
        ex.gather(&keys, |k| unsafe {
            binning::sort_and_gather(sv, src, dst, k)
        });
        ex.sync(Phase::Gather);
    } else {
        // The sort would be the identity. The counts are zeroed before the detection
        // barrier, long before the next move adds to them.
        ex.each(|j| binning::clear_counts(sv, key(j)));
    }
    // SAFETY: after the gather barrier, every caller here (the hook's contract).
    unsafe { ex.after_gather(dst) };
    // The discs' `(r - c) . v` before resolution, for the virial (`Impulses::virial`): on
    // the run's first step; after it, from the step before (`Control::rv_next`).
    let c = crate::physics::model::centre(w.l);
    if w.observe && step == w.first_step {
        let rows = |j| sums::rows_of(w.lay, key(j));
        // SAFETY: after the gather and halo barriers: detection reads only positions, and
        // nobody writes a velocity before the detection barrier.
        let sums = ex.each(|j| unsafe { sums::observe_rows(ov, w.lay, dst, rows(j), c, None) });
        for (rv, _, _) in sums {
            w.ctl.impulse[0].add(&rv.negated());
        }
    }

    // Detection: the overlapping pairs, once per step.
    let rebinned = binning::relists(mv, step, sorted);
    // Detection gets its view of the world (the strategy's hook after it, the world).
    let dv = &w.detect_view();
    let found = ex.rows(|row| {
        // SAFETY: detection phase: the executor gives every row to exactly one caller.
        unsafe {
            let c = detect(dv, dst, row, rebinned);
            strategy.after_detect(w, dst, row..row + 1);
            c
        }
    });
    let candidates = ex.detected(found)?;
    if strategy.has_prepare() {
        if ex.lead() {
            // SAFETY: prepare phase: only the lead runs it; the others wait at the barrier
            // below.
            unsafe { strategy.prepare(w, dst) };
        }
        ex.sync(Phase::Prepare);
    }

    // Resolution passes, until a pass resolves nothing (or the governor or strategy stops).
    let mut gov = PassGovernor::new(cfg, candidates);
    let (subs, fuse) = (strategy.subpasses(), ex.fuses());
    // A strategy's tasks get resolution's view of the world, and reach nothing else.
    let rv = &w.resolve_view();
    // A group's sub-passes, kept from group to group (a group holds at most every sub-pass).
    let mut plan: Vec<Subpass> = Vec::with_capacity(subs);
    // This caller's work over the step's passes (collisions, candidates examined, impulses).
    let mut done = WorkSum::default();
    let stop = 'passes: {
        for pass in 0usize.. {
            if ex.lead() {
                // Slot (pass + 1) % 3 was last read after pass - 2, two barriers ago at least.
                w.ctl.pass_hits[(pass + 1) % 3].store(0, Relaxed);
            }
            ex.begin_pass(pass);
            let before = done.hits;
            // Every caller takes the same groups from the same settings.
            for group in groups(strategy, w, cfg.sweep, pass, fuse) {
                plan.clear();
                plan.extend(group.clone().map(|index| {
                    let (sub, backward) = cfg.sweep.order(pass, index, subs);
                    Subpass {
                        index,
                        sub,
                        backward,
                        stamp: subpass_stamp(pass, index, subs),
                        tasks: strategy.tasks(w, sub),
                    }
                }));
                let run = |p: &Subpass, task| {
                    // SAFETY: resolve phase: the executor runs each task of a sub-pass once
                    // and keeps tasks that share a supercell apart; the strategy makes the
                    // tasks of one sub-pass disjoint.
                    unsafe { strategy.run_task(rv, dst, p.sub, task, p.stamp, p.backward) }
                };
                ex.run_group(pass, &plan, dst, run, &mut done);
                ex.end_group(pass, group.end == subs, done.hits - before);
            }
            let total = ex.pass_total(pass, done.hits - before, dst);
            if let Some(end) = pass_end(strategy, &mut gov, total) {
                break 'passes end;
            }
        }
        unreachable!("the pass loop ends only by its break")
    };
    ex.end_resolve();

    // The step's counters, and the state in id order where it is needed.
    w.ctl.examined.fetch_add(done.examined, Relaxed);
    if w.observe {
        // Once a step a caller; the lead reads them after the write-back barrier.
        w.ctl.add_impulses(&done.imp);
        // The virial's other half, and the kinetic sums where the workers add them: each
        // exact, so that the split shows in no bit.
        let kinetic = w.kinetic_due(step).then_some(w.kinetic_every as f64);
        let rows = |j| sums::rows_of(w.lay, key(j));
        let sums = ex.each(|j| {
            // SAFETY: write-back phase, after the last pass's barrier: nobody writes `dst`
            // until the next step's move.
            unsafe { sums::observe_rows(ov, w.lay, dst, rows(j), c, kinetic) }
        });
        for (rv, next, k) in sums {
            w.ctl.impulse[0].add(&rv);
            w.ctl.rv_next.add(&next);
            for (a, e) in w.ctl.kinetic.iter().zip(k.iter().flatten()) {
                a.add(e);
            }
        }
    }
    if ex.writes_back(stop.is_some()) {
        // SAFETY: write-back phase, after the last pass's barrier: disjoint pieces of keys;
        // nobody writes `dst` until the next step's move.
        ex.each(|j| unsafe { binning::write_back(ov, dst, key(j)) });
    }
    if cfg.stats {
        // SAFETY: after the last pass's barrier the velocities are only read.
        for (e, vmax) in ex.each(|j| unsafe { sums::velocity_sums(ov, dst, key(j)) }) {
            w.ctl.energy.add(&e);
            w.ctl.max_speed.fetch_max(vmax, Relaxed);
        }
    }
    ex.end_step();
    ex.sync(Phase::WriteBack);
    Some(StepOut { gov, stop, sorted })
}
