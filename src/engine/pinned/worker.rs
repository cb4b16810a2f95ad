//! One worker of the pinned team: what it keeps from step to step, and the step it walks in
//! lock step with the others, phase by phase (the resolution passes are in `passes.rs`).
//! Every worker runs this same control flow and takes the same decisions from the same
//! shared counters, read after the same barrier, so no one has to broadcast them.

use super::{Ctx, Part, ROW_FLOOR, View, pattern_team};
use crate::binning;
use crate::config::TeamPolicy;
use crate::detect::detect;
use crate::engine::flow::Flow;
use crate::engine::schedule::{Lead, StepEnd};
use crate::model::Impulses;
use crate::real::Real;
use crate::resolve::{Distribution, RowSchedule};
use crate::stats::{Clock, Phase, TaskRecord};
use crate::team::adapt::{Adapt, Rejoin, RunDelay};
use crate::team::{self, Shares};
use crate::world::{DiscSet, Order, RowPhase, World, claim_tag};
use std::sync::atomic::Ordering::Relaxed;
use std::time::Instant;

/// What one worker keeps from step to step.
pub(super) struct Worker<'c, 'w, 'a, R: Real> {
    pub(super) ctx: &'c Ctx<'w, 'a, R>,
    pub(super) w: &'w World<'a, R>,
    pub(super) wid: usize,
    pub(super) clock: Clock,
    /// Candidates examined per resolve task in this step (tasks of rows).
    pub(super) row_work: Vec<u64>,
    /// Under `RowSchedule::Rebalance`, the work of each task in the current pass.
    pub(super) pass_row_work: Vec<u64>,
    /// Candidates examined in this step by tasks that are not rows.
    pub(super) other_work: u64,
    /// This step's collision impulses (`--observe`), added to the shared sums once a step.
    pub(super) imp: Impulses,
    /// `--task-log`: one record per task run.
    pub(super) task_log: Vec<TaskRecord>,
    /// Whether rows are claimed in gathering and detection (`steal`, `rebalance`).
    claims: bool,
    /// Whether the resolve blocks are split anew every pass (`rebalance`).
    pub(super) rebalance: bool,
    /// What a task costs beyond its candidates (visiting its supercells in every sub-pass),
    /// in candidates examined: a task with nothing to do still takes a share of a pass. A
    /// tile visits its share of the row's supercells (a whole row's floor in every tile made
    /// the split of many small tiles nearly even, whatever their work).
    pub(super) row_floor: u64,
    /// The run-queue wait of this thread (only where the team adapts).
    delay: Option<RunDelay>,
    /// The team size decisions (worker 0, where the team adapts).
    adapt: Option<Adapt>,
    /// When the lead started the step (for the adaptive team's decision).
    step_start: Instant,
}

/// The step a worker is in, and the team it runs it with.
pub(super) struct Turn<'v> {
    pub(super) step: u64,
    /// The team size of this step.
    pub(super) t: usize,
    /// The slot of this step's per-step counters (`step % 2`).
    pub(super) cur: usize,
    /// This worker's share of the static splits in a team of `t`.
    pub(super) part: &'v Part,
    /// The barrier and counters of a team of `t`.
    pub(super) view: &'v View,
}

/// Worker `wid` of the team, on `core` (None: not pinned), worker 0 with the lead's
/// bookkeeping: walks every step it is in and returns its clock.
pub(super) fn worker<R: Real>(
    ctx: &Ctx<R>,
    wid: usize,
    core: Option<usize>,
    mut lead: Option<&mut Lead>,
) -> Clock {
    let (w, full, roster) = (ctx.w, ctx.threads, &ctx.roster);
    let shares_all = team::shares_after(&ctx.cores, wid, core, &ctx.views[full - 1].barrier);
    let got = team::cores_in(&ctx.cores);
    let by_rows = ctx.strategy.distribution() == Distribution::Rows;
    // This worker's part in a team of each size it can be in (`parts[k - 1]`, for k > wid).
    let parts: Vec<Option<Part>> = (1..=full)
        .map(|k| {
            (wid < k).then(|| {
                let shares = if k == full {
                    shares_all.clone()
                } else {
                    Shares::from_cores(&got[..k])
                };
                Part::new(w, ctx.cfg, by_rows, shares, wid, k)
            })
        })
        .collect();
    // This worker's side of the neighbour sync, for each team size it can be in.
    let mut flows: Vec<Option<Flow>> = (0..=full)
        .map(|k| (k > wid).then(|| Flow::new(k, ctx.strategy.subpasses(), w.lay.tasks())))
        .collect();
    let mut me = Worker::new(ctx, wid, by_rows);
    let mut next = roster.next();
    // The wake-up epoch as of the barrier that ended this worker's last step.
    let mut seen = roster.epoch();
    while next.step <= ctx.steps {
        if wid >= next.team {
            // Left out: sleep (giving the core up) until a step needs this worker again.
            match roster.sleep(wid, seen) {
                Some(r) => {
                    next = r;
                    continue;
                }
                None => break,
            }
        }
        let t = next.team;
        let turn = Turn {
            step: next.step,
            t,
            cur: (next.step % 2) as usize,
            part: parts[t - 1]
                .as_ref()
                .expect("a worker has a part in every team it is in"),
            view: &ctx.views[t - 1],
        };
        let mut order = Order::at(next.set);
        me.begin(&turn);
        let (dst, sorted, rebinned) = me.bin(&turn, order);
        order.advance(sorted);
        let Some(bounds) = me.detect(&turn, dst, rebinned) else {
            // Every worker sees the flag after the same barrier and leaves; no one waits again.
            if let Some(lead) = lead.as_deref_mut() {
                lead.error = Some(crate::engine::too_dense(turn.step, w.max_pairs));
            }
            break;
        };
        me.prepare(&turn, dst);
        let (gov, stop) = me.resolve(&turn, dst, &bounds, flows[t].as_mut());
        me.write_back(&turn, dst, stop.is_some());
        match lead.as_deref_mut() {
            Some(lead) => {
                let end = StepEnd {
                    gov: &gov,
                    stop,
                    examined: w.ctl.examined.load(Relaxed),
                    note: ctx.strategy.note(),
                    set: order.moved(),
                    sorted,
                };
                me.lead(lead, &turn, end);
            }
            None => seen = roster.epoch(),
        }
        me.sync(&turn, Phase::Observe);
        me.clock.end_step();
        if w.ctl.abort.load(Relaxed) {
            break;
        }
        next = roster.next();
    }
    if wid == 0 {
        // Whatever ended the run, no sleeper may wait for a step that will not come.
        roster.finish();
    }
    me.clock.tasks = std::mem::take(&mut me.task_log);
    me.clock.end_run();
    me.clock
}

impl<'c, 'w, 'a, R: Real> Worker<'c, 'w, 'a, R> {
    fn new(ctx: &'c Ctx<'w, 'a, R>, wid: usize, by_rows: bool) -> Self {
        let (w, cfg) = (ctx.w, ctx.cfg);
        let ntasks = w.lay.tasks();
        // `machine_cores` is set only where the workers of the team's largest step (no more
        // than the cores) have a whole core each: workers sharing a core wait on a run queue
        // for each other, which says nothing about other programs.
        let adapting = ctx.machine_cores.is_some();
        Worker {
            ctx,
            w,
            wid,
            clock: Clock::new(cfg.stats),
            row_work: vec![0; ntasks],
            pass_row_work: vec![0; ntasks],
            other_work: 0,
            imp: Impulses::default(),
            task_log: Vec::new(),
            // Under the cyclic row schedules a worker gathers and detects the rows it
            // resolves, so each row's discs and pairs are written where they are used.
            claims: by_rows && matches!(cfg.rows, RowSchedule::Steal | RowSchedule::Rebalance),
            rebalance: by_rows && cfg.rows == RowSchedule::Rebalance,
            row_floor: (ROW_FLOOR * ctx.strategy.subpasses() as u64 / w.lay.tiles as u64).max(1),
            delay: adapting.then(RunDelay::open),
            adapt: ctx
                .machine_cores
                .filter(|_| wid == 0)
                .map(|cores| Adapt::new(ctx.threads, cores)),
            step_start: Instant::now(),
        }
    }

    /// Wait at the barrier of this step's team, the wait counted against `phase`.
    pub(super) fn sync(&mut self, turn: &Turn, phase: Phase) {
        self.clock.arrive(phase);
        turn.view.barrier.wait();
        self.clock.depart(phase);
    }

    /// The start of a step: the clocks, and (the lead) the step's counters.
    fn begin(&mut self, turn: &Turn) {
        if self.wid == 0 {
            self.step_start = Instant::now();
        }
        if let Some(d) = self.delay.as_mut() {
            // The observe phase is left out: while the lead writes a trace or validates on the
            // rayon pool, the other workers waiting at its barrier give their cores to those
            // threads of our own, which is no sign of another program.
            d.take();
        }
        self.clock.restart();
        if self.wid == 0 {
            // Nobody reads them until after the move barrier; last step's values were read
            // before the observe barrier.
            self.w.begin_step(turn.step);
        }
    }

    /// Move the discs of set `order.moved()` and, if some disc changed cell, sort them into
    /// the other set by cell: count, prefix sum, scatter, gather. Returns the set detection
    /// and resolution use, whether the step sorted, and whether the pair lists are rebuilt.
    fn bin(&mut self, turn: &Turn, order: Order) -> (&'w DiscSet<'a, R>, bool, bool) {
        let (w, wid, t, step, part) = (self.w, self.wid, turn.t, turn.step, turn.part);
        let src = w.set(order.moved());
        let starts = |j: usize| part.shares.range(w.n, j).start;
        // SAFETY: move phase, before its barrier: `counting` reads the cells' keys
        // (`cell_key`), which only the gather phase writes, and every worker is here or
        // still before the gather of this step.
        let counting = unsafe { binning::counting(w, starts, wid, t, t == 1) };
        binning::move_step(w, src, part.ids.clone(), step, &counting);
        self.sync(turn, Phase::Move);
        let sorted = binning::must_sort(w, step);
        if wid == 0 {
            binning::reset_moved(w, step);
        }
        let dst = w.set(order.resolved(sorted));
        if binning::count_deferred(w, src, part.ids.clone(), step, t == 1, sorted) {
            self.sync(turn, Phase::Move);
        }
        if sorted {
            // Under zoned counting each worker's prefix block is its zone, whose counts it
            // alone has written (the strays it counts now included): no barrier in between.
            let (block, total) = binning::prefix_part(w, &counting, starts, t, part.keys.clone());
            w.chunk_sum[wid].store(total, Relaxed);
            self.sync(turn, Phase::Prefix);
            let base: u64 = (0..wid).map(|j| w.chunk_sum[j].load(Relaxed)).sum();
            binning::write_starts(w, block, base, (wid == t - 1).then(|| w.lay.keys()));
            self.sync(turn, Phase::Prefix);
            binning::scatter(w, part.ids.clone());
            self.sync(turn, Phase::Scatter);
            if let Some(rows) = &part.local_rows {
                // The keys of a supercell row are contiguous, so gather by the rows this
                // worker detects and resolves: their discs land in its own cache.
                let per_row = w.lay.group() * w.lay.sdx;
                let tag = claim_tag(step, RowPhase::Gather);
                own_then_unclaimed(w, self.claims, rows, tag, &mut |row| {
                    binning::sort_and_gather(w, src, dst, row * per_row..(row + 1) * per_row)
                });
            } else {
                binning::sort_and_gather(w, src, dst, part.keys.clone());
            }
            self.sync(turn, Phase::Gather);
        } else {
            // No disc changed cell: the sort would be the identity. The counts are zeroed
            // before the detection barrier, long before the next move adds to them.
            binning::clear_counts(w, part.keys.clone());
        }
        (dst, sorted, binning::relists(w, step, sorted))
    }

    /// Find the overlapping pairs of this worker's rows. Returns the step's split of the rows
    /// into blocks (one per worker), or None if the step found more pairs than the budget.
    fn detect(
        &mut self,
        turn: &Turn,
        dst: &'w DiscSet<'a, R>,
        rebinned: bool,
    ) -> Option<Vec<usize>> {
        let (w, wid, step, strategy) = (self.w, self.wid, turn.step, self.ctx.strategy);
        // SAFETY: detect phase, after the prefix and scatter barriers: `balance` reads the
        // cells' `start`, which the prefix phase wrote and nobody writes again until the
        // next step's prefix, behind the barriers to come.
        let bounds = unsafe { w.balance(step, &turn.part.shares) };
        let block = [(bounds[wid], bounds[wid + 1])];
        let rows: &[(usize, usize)] = turn.part.local_rows.as_deref().unwrap_or(&block);
        let (tiles, rebalance, row_floor) = (w.lay.tiles, self.rebalance, self.row_floor);
        let mut cand = 0;
        let tag = claim_tag(step, RowPhase::Detect);
        own_then_unclaimed(w, self.claims, rows, tag, &mut |row| {
            // SAFETY: detection phase: `balance`, the cyclic schedule or the claim gives every
            // row to exactly one worker.
            cand += unsafe { detect(w, dst, row, rebinned) };
            if rebalance {
                // Pass 0 examines every candidate of the row once.
                for task in row * tiles..(row + 1) * tiles {
                    // SAFETY: detection phase: this worker owns row `row`, and its arenas.
                    let a = unsafe { &w.rows.slice(task..task + 1)[0] };
                    let found = (a.pairs.len() + a.walls.len()) as u64;
                    w.pass_work[task].store(found + row_floor, Relaxed);
                }
            }
            // SAFETY: detection phase: as above, this worker owns row `row`.
            unsafe { strategy.after_detect(w, dst, row..row + 1) };
        });
        w.ctl.candidates[turn.cur].fetch_add(cand, Relaxed);
        self.sync(turn, Phase::Detect);
        (!w.ctl.too_dense.load(Relaxed)).then_some(bounds)
    }

    /// The strategy's step-wide preparation (its conflict graph), on worker 0.
    fn prepare(&mut self, turn: &Turn, dst: &'w DiscSet<'a, R>) {
        let strategy = self.ctx.strategy;
        if strategy.has_prepare() {
            if self.wid == 0 {
                // SAFETY: prepare phase: only worker 0 runs it; the others wait at the barrier
                // below.
                unsafe { strategy.prepare(self.w, dst) };
            }
            self.sync(turn, Phase::Prepare);
        }
    }

    /// The end of the step's work: the counters of what it examined and resolved, the state
    /// written back in id order where it is needed, and the diagnostics.
    fn write_back(&mut self, turn: &Turn, dst: &'w DiscSet<'a, R>, stopped: bool) {
        let (w, ctx, keys) = (self.w, self.ctx, turn.part.keys.clone());
        let (tiles, sd) = (w.lay.tiles, w.lay.sdy);
        let mut examined = std::mem::take(&mut self.other_work);
        for (task, work) in self.row_work.iter_mut().enumerate() {
            if *work > 0 {
                w.work[turn.cur * sd + task / tiles].fetch_add(*work, Relaxed);
                examined += std::mem::take(work);
            }
        }
        w.ctl.examined.fetch_add(examined, Relaxed);
        let imp = std::mem::take(&mut self.imp);
        if w.observe {
            // Once a step a worker; the lead reads them after the write-back barrier.
            w.ctl.add_impulses(&imp);
        }
        // Every worker takes the same decision: `stopped` comes from the shared pass counters.
        if ctx.need_state || turn.step == ctx.steps || stopped {
            binning::write_back(w, dst, keys.clone());
        }
        if ctx.cfg.stats {
            let (e, vmax) = binning::velocity_sums(w, dst, keys);
            w.ctl.energy.fetch_add(e, Relaxed);
            w.ctl.max_speed.fetch_max(vmax, Relaxed);
        }
        if let Some(d) = self.delay.as_mut() {
            ctx.waits[self.wid].store(d.take(), Relaxed);
        }
        self.sync(turn, Phase::WriteBack);
    }

    /// Worker 0, with every other worker of the step waiting at the observe barrier: the
    /// lead's bookkeeping for the step, and who runs the next one.
    fn lead(&mut self, lead: &mut Lead, turn: &Turn, end: StepEnd) {
        let (w, ctx, cfg, step, t) = (self.w, self.ctx, self.ctx.cfg, turn.step, turn.t);
        let set = end.set;
        // SAFETY: observe phase: every other worker waits at the barrier after this call.
        unsafe { lead.finish_step(w, cfg, step, end) };
        lead.team_steps[t - 1] += 1;
        // A run that ends here (an error, the last step) wakes no one: a sleeper woken into a
        // step that never runs would wait at its barrier for ever.
        let ends = w.ctl.abort.load(Relaxed) || step == ctx.steps;
        let team = match &cfg.team {
            _ if ends => t,
            TeamPolicy::Pattern(sizes) => pattern_team(sizes, step + 1, ctx.threads),
            _ => match self.adapt.as_mut() {
                Some(a) => {
                    let taken: Vec<u64> = ctx.waits[..t].iter().map(|x| x.load(Relaxed)).collect();
                    let wall = self.step_start.elapsed().as_nanos() as u64;
                    a.next(t, wall, &taken, team::adapt::others_runnable)
                }
                None => ctx.threads,
            },
        };
        // Read after the barrier below by every worker of this step; a worker left out of
        // the next one sleeps, one let back in is woken.
        let next = Rejoin {
            step: step + 1,
            set,
            team,
        };
        ctx.roster.set(next, team > t);
    }
}

/// Visit this worker's rows `own` and then, when claiming, every row nobody has claimed under
/// `tag` yet, from the far end (where the other owners get to last).
fn own_then_unclaimed<R: Real>(
    w: &World<R>,
    claims: bool,
    own: &[(usize, usize)],
    tag: u64,
    f: &mut dyn FnMut(usize),
) {
    let own = own.iter().flat_map(|&(r0, r1)| r0..r1);
    if claims {
        // A worker's own rows are its to claim first, so what it wins afterwards is help.
        own.filter(|&row| w.claim_row(row, tag)).for_each(&mut *f);
        let mut helped = 0;
        for row in (0..w.lay.sdy).rev() {
            if w.claim_row(row, tag) {
                f(row);
                helped += 1;
            }
        }
        if helped > 0 {
            w.ctl.helped.fetch_add(helped, Relaxed);
        }
    } else {
        own.for_each(f);
    }
}
