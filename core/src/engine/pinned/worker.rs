//! One worker of the pinned team: what it keeps from step to step, and the step it walks in
//! lock step with the others, phase by phase (the resolution passes are in `passes.rs`).
//! Every worker runs this same control flow and takes the same decisions from the same
//! shared counters, read after the same barrier, so no one has to broadcast them.

use super::{Ctx, Part, ROW_FLOOR, View, pattern_team};
use crate::engine::flow::Flow;
use crate::engine::schedule::{Lead, StepEnd};
use crate::engine::stats::{Clock, Phase, TaskRecord};
use crate::engine::step::{Executor, StepIn, StepOut, Subpass, run_step, scan_over_team};
use crate::kernels::resolve::{Distribution, RowSchedule, SubpassWork, WorkSum};
use crate::physics::real::Real;
use crate::state::config::{SharesMode, TeamPolicy};
use crate::state::control::{RowPhase, claim_tag};
use crate::state::world::{DiscSet, Order, World};
use crate::team::adapt::{Adapt, Rejoin, RunDelay};
use crate::team::{self, Class};
use std::ops::Range;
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
    /// `--task-log`: one record per task run.
    pub(super) task_log: Vec<TaskRecord>,
    /// Whether rows are claimed in gathering and detection (`steal`, `rebalance`).
    claims: bool,
    /// Whether a worker gets the same tasks in every sub-pass (not so when self-scheduled).
    pub(super) static_tasks: bool,
    /// Whether the resolve blocks are split anew every pass (`rebalance`).
    pub(super) rebalance: bool,
    /// What a task costs beyond its candidates (visiting its supercells in every sub-pass),
    /// in candidates examined: a task with nothing to do still takes a share of a pass. A
    /// tile visits its share of the row's supercells (a whole row's floor in every tile made
    /// the split of many small tiles nearly even, whatever their work).
    pub(super) row_floor: u64,
    /// The resolution's work this step, in candidates examined plus a floor a task: the
    /// compute-bound class's units (`team::speed`).
    pub(super) resolve_units: u64,
    /// The run-queue wait of this thread (only where the team adapts).
    pub(super) delay: Option<RunDelay>,
    /// The team size decisions (worker 0, where the team adapts).
    adapt: Option<Adapt>,
    /// When the lead started the step (for the adaptive team's decision).
    step_start: Instant,
}

/// The step a worker is in, and the team it runs it with.
#[derive(Clone, Copy)]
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
    lead: Option<&mut Lead>,
) -> Clock {
    let (w, full, roster) = (ctx.w, ctx.threads, &ctx.roster);
    // Every worker's core, once all have published theirs (the barrier inside).
    team::shares_after(&ctx.cores, wid, core, &ctx.views[full - 1].barrier);
    let got = team::cores_in(&ctx.cores);
    let by_rows = ctx.strategy.distribution() == Distribution::Rows;
    // This worker's part in a team of each size it can be in (`parts[k - 1]`, for k > wid).
    let parts: Vec<Option<Part>> = (1..=full)
        .map(|k| (wid < k).then(|| Part::new(w, ctx.cfg, by_rows, got[..k].to_vec(), wid, k)))
        .collect();
    let speed_shares = ctx.cfg.shares == SharesMode::Speed;
    if let Some(order) = ctx.fill {
        // The first step's movers first write their blocks of its disc set, so that Linux
        // puts each page on its mover's node; the barrier orders the fill before every move.
        let first = roster.next().team;
        if let Some(p) = parts[first - 1].as_ref().filter(|_| wid < first) {
            let b = &p.disc_bounds;
            // SAFETY: before the first step; the blocks of a team's split are disjoint, and
            // the barrier below ends the fill before any worker's first move.
            unsafe { w.fill_first(b[wid]..b[wid + 1], order) };
        }
        ctx.views[full - 1].barrier.wait();
    }
    // This worker's side of the neighbour sync, for each team size it can be in.
    let flows: Vec<Option<Flow>> = (0..=full)
        .map(|k| (k > wid).then(|| Flow::new(k, ctx.strategy.subpasses(), w.lay.tasks())))
        .collect();
    let mut steps = TeamSteps {
        ctx,
        me: Worker::new(ctx, wid, by_rows),
        lead,
        parts,
        flows,
        speed_shares,
        next: roster.next(),
        // The wake-up epoch as of the barrier that ended this worker's last step.
        seen: roster.epoch(),
    };
    crate::engine::step::drive(&mut steps);
    let mut me = steps.me;
    if wid == 0 {
        // Whatever ended the run, no sleeper may wait for a step that will not come.
        roster.finish();
    }
    me.clock.tasks = std::mem::take(&mut me.task_log);
    me.clock.end_run();
    me.clock
}

/// One worker's way through the run's steps ([`crate::engine::step::Driver`]): the steps the
/// roster puts it in, each with the team the lead chose for it; left out of a step's team, a
/// worker sleeps (giving its core up) until one needs it.
struct TeamSteps<'c, 'w, 'a, 'l, 'o, R: Real> {
    ctx: &'c Ctx<'w, 'a, R>,
    me: Worker<'c, 'w, 'a, R>,
    lead: Option<&'l mut Lead<'o>>,
    /// This worker's part in a team of each size it can be in (`parts[k - 1]`, for k > wid).
    parts: Vec<Option<Part>>,
    /// This worker's side of the neighbour sync, for each team size it can be in.
    flows: Vec<Option<Flow>>,
    speed_shares: bool,
    /// The roster's word on the next step (its number, team and disc set).
    next: Rejoin,
    /// The wake-up epoch as of the barrier that ended this worker's last step.
    seen: u32,
}

/// The turn of `step` in a team of `t`, from this worker's parts and the teams' views.
fn turn_of<'v>(parts: &'v [Option<Part>], views: &'v [View], step: u64, t: usize) -> Turn<'v> {
    Turn {
        step,
        t,
        cur: (step % 2) as usize,
        part: parts[t - 1]
            .as_ref()
            .expect("a worker has a part in every team it is in"),
        view: &views[t - 1],
    }
}

impl<R: Real> crate::engine::step::Driver for TeamSteps<'_, '_, '_, '_, '_, R> {
    fn next(&mut self) -> Option<(u64, Order)> {
        let ctx = self.ctx;
        let n = ctx
            .roster
            .turn(self.me.wid, self.next, self.seen)
            .filter(|n| n.step <= ctx.steps)?;
        self.next = n;
        Some((n.step, Order::at(n.set)))
    }

    fn run(&mut self, step: u64, order: Order) -> Option<StepOut> {
        let (ctx, t) = (self.ctx, self.next.team);
        if self.speed_shares {
            // The speeds the lead learned at the end of the last step, before its barrier.
            if let Some(p) = self.parts[t - 1].as_mut() {
                p.reweigh(ctx.w, &ctx.speeds);
            }
        }
        let turn = turn_of(&self.parts, &ctx.views, step, t);
        let input = StepIn {
            w: ctx.w,
            strategy: ctx.strategy,
            cfg: ctx.cfg,
            step,
            order,
        };
        run_step(
            &mut Stepper::new(&mut self.me, turn, self.flows[t].as_mut()),
            &input,
        )
    }

    fn end(&mut self, step: u64, out: StepOut, order: Order) -> bool {
        let (ctx, w) = (self.ctx, self.ctx.w);
        let turn = turn_of(&self.parts, &ctx.views, step, self.next.team);
        match self.lead.as_deref_mut() {
            Some(lead) => {
                let end = StepEnd {
                    gov: &out.gov,
                    stop: out.stop,
                    examined: w.ctl.examined.load(Relaxed),
                    note: ctx.strategy.note(),
                    set: order.moved(),
                    sorted: out.sorted,
                };
                self.me.lead(lead, &turn, end);
            }
            None => self.seen = ctx.roster.epoch(),
        }
        self.me.sync(&turn, Phase::Observe);
        self.me.clock.end_step();
        if w.ctl.abort.load(Relaxed) {
            return false;
        }
        self.next = ctx.roster.next();
        true
    }

    fn too_dense(&mut self, step: u64) {
        // Every worker sees the flag after the same barrier and leaves; no one waits again.
        if let Some(lead) = self.lead.as_deref_mut() {
            lead.error = Some(crate::engine::too_dense(step, self.ctx.w.max_pairs));
        }
    }
}

/// One worker's executor of one step ([`run_step`]): the worker, the step's team, and what
/// the step decides as it goes (the blocks of rows, the neighbour sync of its passes).
pub(super) struct Stepper<'x, 'c, 'w, 'a, R: Real> {
    pub(super) me: &'x mut Worker<'c, 'w, 'a, R>,
    pub(super) turn: Turn<'x>,
    /// This worker's side of the neighbour sync in a team of this size (None until the
    /// first pass finds the sync applies, and where it does not).
    pub(super) flow: Option<&'x mut Flow>,
    /// The step's split of the rows into blocks (one per worker), from the balance in
    /// detection.
    pub(super) bounds: Vec<usize>,
    /// Under `RowSchedule::Rebalance`, this pass's blocks.
    pub(super) pass_bounds: Vec<usize>,
    /// Under neighbour sync, what each sub-pass's tasks wait for, for even and odd passes.
    pub(super) deps: Option<[Vec<[Option<usize>; 8]>; 2]>,
}

impl<'x, 'c, 'w, 'a, R: Real> Stepper<'x, 'c, 'w, 'a, R> {
    fn new(me: &'x mut Worker<'c, 'w, 'a, R>, turn: Turn<'x>, flow: Option<&'x mut Flow>) -> Self {
        Stepper {
            me,
            turn,
            flow,
            bounds: Vec::new(),
            pass_bounds: Vec::new(),
            deps: None,
        }
    }
}

// SAFETY: a worker's pieces are its own shares of the static splits (`Part`), which cover
// every index once over the team; its rows are its block of the step's balance, its cyclic
// chunks, or rows it won a claim on (each claimed once a phase); `sync` is the team's
// barrier; worker 0 alone is the lead. The resolve tasks are handed out in `passes.rs`.
unsafe impl<R: Real> Executor<R> for Stepper<'_, '_, '_, '_, R> {
    fn pieces(&self) -> usize {
        self.turn.t
    }

    fn mine(&self) -> Range<usize> {
        self.me.wid..self.me.wid + 1
    }

    fn alone(&self) -> bool {
        self.turn.t == 1
    }

    fn disc_bounds(&self) -> Vec<usize> {
        self.turn.part.disc_bounds.clone()
    }

    fn key_bounds(&self) -> Vec<usize> {
        self.turn.part.key_bounds.clone()
    }

    fn lead(&self) -> bool {
        self.me.wid == 0
    }

    fn each<T: Send, F: Fn(usize) -> T + Sync + Send>(&mut self, f: F) -> Vec<T> {
        vec![f(self.me.wid)]
    }

    fn sync(&mut self, phase: Phase) {
        self.me.sync(&self.turn, phase);
    }

    fn scan(&mut self, totals: Vec<u64>) -> Vec<u64> {
        let (w, wid) = (self.me.w, self.me.wid);
        scan_over_team(w, wid, totals[0], || self.sync(Phase::Prefix))
    }

    fn begin(&mut self, _step: u64) {
        self.me.begin();
    }

    fn gather<F: Fn(Range<usize>) + Sync + Send>(&mut self, keys: &[usize], f: F) {
        let (w, wid) = (self.me.w, self.me.wid);
        if let Some(rows) = &self.turn.part.local_rows {
            // The keys of a supercell row are contiguous, so gather by the rows this worker
            // detects and resolves: their discs land in its own cache.
            let per_row = w.lay.group() * w.lay.sdx;
            let tag = claim_tag(self.turn.step, RowPhase::Gather);
            let clock = &mut self.me.clock;
            own_then_unclaimed(w, self.me.claims, rows, tag, &mut |row| {
                f(row * per_row..(row + 1) * per_row);
                clock.task_done();
            });
        } else {
            f(keys[wid]..keys[wid + 1]);
        }
    }

    fn rows<F: Fn(usize) -> u64 + Sync + Send>(&mut self, f: F) -> u64 {
        let (w, wid, step) = (self.me.w, self.me.wid, self.turn.step);
        // SAFETY: detect phase, after the prefix and scatter barriers: `balance` reads the
        // cells' `start`, which the prefix phase wrote and nobody writes again until the
        // next step's prefix, behind the barriers to come.
        self.bounds = unsafe { w.balance(step, &self.turn.part.compute) };
        let block = [(self.bounds[wid], self.bounds[wid + 1])];
        let rows: &[(usize, usize)] = self.turn.part.local_rows.as_deref().unwrap_or(&block);
        let (tiles, rebalance, row_floor) = (w.lay.tiles, self.me.rebalance, self.me.row_floor);
        let mut cand = 0;
        let tag = claim_tag(step, RowPhase::Detect);
        let clock = &mut self.me.clock;
        own_then_unclaimed(w, self.me.claims, rows, tag, &mut |row| {
            cand += f(row);
            clock.task_done();
            if rebalance {
                // Pass 0 examines every candidate of the row once.
                for task in row * tiles..(row + 1) * tiles {
                    // SAFETY: detection phase: this worker owns row `row`, and its arenas.
                    let a = unsafe { &w.rows.slice(task..task + 1)[0] };
                    let found = (a.pairs.len() + a.walls.len()) as u64;
                    w.pass_work[task].store(found + row_floor, Relaxed);
                }
            }
        });
        cand
    }

    fn detected(&mut self, candidates: u64) -> Option<u64> {
        let (w, cur) = (self.me.w, self.turn.cur);
        w.ctl.candidates[cur].fetch_add(candidates, Relaxed);
        self.sync(Phase::Detect);
        (!w.ctl.too_dense.load(Relaxed)).then(|| w.ctl.candidates[cur].load(Relaxed))
    }

    fn fuses(&self) -> bool {
        self.me.static_tasks
    }

    fn begin_pass(&mut self, pass: usize) {
        self.start_pass(pass);
    }

    fn run_group<F: Fn(&Subpass, usize) -> SubpassWork + Sync + Send>(
        &mut self,
        pass: usize,
        subs: &[Subpass],
        _dst: &DiscSet<R>,
        run: F,
        done: &mut WorkSum,
    ) {
        self.group(pass, subs, &run, done);
    }

    fn end_group(&mut self, pass: usize, last: bool, hits: u64) {
        if last && hits > 0 {
            self.me.w.ctl.pass_hits[pass % 3].fetch_add(hits, Relaxed);
        }
        // Under neighbour sync the tasks wait for their neighbours, and only the pass ends
        // with a barrier.
        if self.flow.is_none() || last {
            self.sync(Phase::Resolve);
        }
    }

    fn pass_total(&mut self, pass: usize, _hits: u64, _dst: &DiscSet<R>) -> u64 {
        self.me.w.ctl.pass_hits[pass % 3].load(Relaxed)
    }

    fn end_resolve(&mut self) {
        let (w, cur) = (self.me.w, self.turn.cur);
        let (tiles, sd) = (w.lay.tiles, w.lay.sdy);
        for (task, work) in self.me.row_work.iter_mut().enumerate() {
            if *work > 0 {
                w.work[cur * sd + task / tiles].fetch_add(std::mem::take(work), Relaxed);
            }
        }
    }

    fn writes_back(&self, stopped: bool) -> bool {
        // Every worker takes the same decision: `stopped` comes from the shared pass counters.
        let ctx = self.me.ctx;
        ctx.need_state || self.turn.step == ctx.steps || stopped
    }

    fn end_step(&mut self) {
        let wid = self.me.wid;
        let me = &mut *self.me;
        if let Some(d) = me.delay.as_mut() {
            me.ctx.waits[wid].store(d.take(), Relaxed);
        }
        if me.ctx.cfg.shares == SharesMode::Speed {
            // Before the write-back barrier, after which the lead reads every worker's.
            let b = &self.turn.part.disc_bounds;
            let discs = (b[wid + 1] - b[wid]) as u64;
            let speeds = &me.ctx.speeds;
            speeds.publish(wid, Class::Memory, discs, me.clock.busy_in(Phase::Move));
            let units = std::mem::take(&mut me.resolve_units);
            speeds.publish(wid, Class::Compute, units, me.clock.busy_in(Phase::Resolve));
        }
    }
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
            // The speed shares need each phase's busy time whether or not `--stats` records it.
            clock: Clock::timing(
                cfg.shares == SharesMode::Speed,
                cfg.stats,
                cfg.handicap
                    .iter()
                    .rev()
                    .find(|(w, _)| *w == wid)
                    .map_or(0.0, |(_, f)| 1.0 / f - 1.0),
            ),
            resolve_units: 0,
            row_work: vec![0; ntasks],
            pass_row_work: vec![0; ntasks],
            task_log: Vec::new(),
            // Under the cyclic row schedules a worker gathers and detects the rows it
            // resolves, so each row's discs and pairs are written where they are used.
            claims: by_rows && matches!(cfg.rows, RowSchedule::Steal | RowSchedule::Rebalance),
            rebalance: by_rows && cfg.rows == RowSchedule::Rebalance,
            static_tasks: match (ctx.strategy.distribution(), cfg.rows) {
                (Distribution::Rows, RowSchedule::Dynamic) | (Distribution::Dynamic, _) => false,
                (Distribution::Rows, _) | (Distribution::Cyclic, _) => true,
            },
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
        self.clock.at_barrier(phase, &turn.view.barrier);
    }

    /// The start of a step: the clocks.
    fn begin(&mut self) {
        self.resolve_units = 0;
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
    }

    /// Worker 0, with every other worker of the step waiting at the observe barrier: the
    /// lead's bookkeeping for the step, and who runs the next one.
    fn lead(&mut self, lead: &mut Lead, turn: &Turn, end: StepEnd) {
        let (w, ctx, cfg, step, t) = (self.w, self.ctx, self.ctx.cfg, turn.step, turn.t);
        let set = end.set;
        // SAFETY: observe phase: every other worker waits at the barrier after this call.
        unsafe { lead.finish_step(w, cfg, step, end) };
        if cfg.shares == SharesMode::Speed {
            // Every worker of the step published before the write-back barrier; all read the
            // speeds after the observe barrier, at the next step's start.
            ctx.speeds.learn(t);
        }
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
