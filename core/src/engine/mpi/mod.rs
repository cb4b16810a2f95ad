//! The distributed engine: `mpirun -n P collide run INPUT --engine mpi -t T`. The box is cut
//! into strips of whole supercell rows ([`crate::geometry::decompose`]), one per rank, and each rank runs
//! a pinned team of T workers over its strip with the same kernels as the pinned engine. It is
//! a driver like the others: the kernels never call MPI; this file orders the phases and the
//! messages around them (the schedule), `setup.rs` starts the job and shares the scene,
//! `wire.rs` packs and checks the messages, `exchange.rs` runs the exchanges between
//! neighbouring ranks and `observe.rs` the end of a step across the ranks.
//!
//! A step, per rank (worker 0 sends and receives while the others wait at a barrier):
//! 1. **move** the discs of the strip (in parallel);
//! 2. **migrate** the discs whose new position lies in another strip (any strip: the model
//!    bounds no velocity, and a disc outside the box belongs to the strip of its edge cell),
//!    one all-to-all. The moved set is rebuilt as [arrivals from ranks below | discs that
//!    stayed | arrivals from ranks above], each part in its sender's order: that is the order
//!    of the previous step's global cell order, so the in-cell sort that follows gives exactly
//!    the order one process would have (the result depends on it);
//! 3. **bin** (count, prefix, scatter, gather) over the strip's keys; whether any disc changed
//!    cell is a global OR, so every rank reuses the binning in the same steps as one process;
//! 4. **halo**: each rank sends the bottom cells of its first row, sorted, to the rank below,
//!    which appends them after its own discs as the row above its strip (a unit reaches only
//!    the border cells of the supercell above, so one row of cells is the whole halo);
//! 5. **detect** the strip's rows (in parallel); candidates and pairs are summed globally;
//! 6. **resolve** in the pinned engine's sub-pass schedule. In every group of sub-passes (the
//!    barrier points of `--subpass-sync barrier`) a rank runs its interior rows first, then
//!    takes what its neighbours changed in the shared edge rows in the group before, runs its
//!    edge rows, and posts what it changed there (velocities of the halo cells and change
//!    stamps of the supercells stamped in the group) without waiting for delivery: a
//!    neighbour that is behind costs a wait only when its message is due. A sub-pass never lets both sides touch one supercell (the parities of
//!    `resolve::supercell`), so the merge is a plain overwrite. A pass ends on a global sum
//!    of its collisions, so every rank runs the same passes;
//! 7. **observe**: when a trace, a check or the last step needs the state, it is gathered on
//!    rank 0, which runs the observer and writes every file.
//!
//! Every order that decides a result is the one-process order, so the final state and the
//! trace are byte-identical to `--engine pinned` for any P and T (`tests/mpi.rs`). The
//! strategies `supercell`, `cell` and `rows` are supported (all three are the supercell
//! schedule on different layouts); `components` and `graph-color` build a global graph of the
//! step before resolving and are refused.

mod comm;
mod exchange;
pub mod input;
mod observe;
pub mod output;
mod setup;
mod wire;

use exchange::{halo, migrate, post_edges, take_edges};
use observe::{gather_reports, rank_report};
use setup::JOB;
pub use setup::{
    Io, agree, crowded, init, library_version, online_cpus, stage, unstage, with_comm,
};

pub use comm::{Comm, CommStats};

use super::Start;
use super::schedule::Setup;
use super::step::{Driver, Executor, StepIn, StepOut, Subpass, drive, run_step, scan_over_team};
use super::{Engine, RunConfig, RunStats, StepObserver};
use crate::engine::stats::{Clock, Phase, PhaseReport};
use crate::error::{Error, Result};
use crate::geometry::decompose::{StripPolicy, Strips};
use crate::kernels::resolve::{Strategy, StrategyKind, SubpassWork, WorkSum};
use crate::physics::real::{Precision, Real};
use crate::physics::scene::Scene;
use crate::state::world::{DiscSet, Order, World};
use crate::team::{self, Barrier};
use std::ops::Range;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize};

/// See the module documentation.
pub struct MpiEngine {
    cfg: RunConfig,
    start: crate::state::start::Start,
}

impl MpiEngine {
    /// An engine with these settings (the strips' policy is `cfg.strips`); [`init`] must have
    /// run.
    pub fn new(mut cfg: RunConfig, start: crate::state::start::Start) -> Self {
        // The strips detect afresh every step: the Verlet skin would keep discs binned (and
        // owned) where they were, across strip borders the halo exchange does not follow.
        cfg.shortcuts.skin = false;
        // Ranks own whole rows, and their halo exchange follows rows: no tiles (which change
        // no bits).
        cfg.tiles = crate::state::config::Tiles::Fixed(1);
        MpiEngine { cfg, start }
    }
}

impl Engine for MpiEngine {
    fn run(&mut self, scene: &mut Scene, obs: &mut dyn StepObserver) -> Result<RunStats> {
        if !self.cfg.strategy.caps().strip_local {
            let local: Vec<&str> = <StrategyKind as clap::ValueEnum>::value_variants()
                .iter()
                .filter(|s| s.caps().strip_local)
                .map(|s| s.name())
                .collect();
            return Err(Error::Usage(format!(
                "--engine mpi resolves each strip of rows on its own rank (strategies {}); \
                 {} builds a graph of the whole step before resolving, which no strip holds",
                local.join(", "),
                self.cfg.strategy.name()
            )));
        }
        let (cfg, policy, start) = (self.cfg.clone(), self.cfg.strips, &self.start);
        let staged = setup::take_stage();
        JOB.with(|job| {
            let mut job = job.borrow_mut();
            let Some((_, comm)) = job.as_mut() else {
                return Err(Error::Usage(
                    "--engine mpi: MPI is not initialised in this process".into(),
                ));
            };
            // Without a staged start (a caller in this process that gave every rank the whole
            // scene), each rank takes its block of ids from the scene and writes no file.
            let (holding, mut io) = staged.unwrap_or_else(|| {
                let ids = input::Blocks::new(scene.n(), comm.size).ids(comm.rank);
                let discs = ids
                    .map(|i| (i as u32, [scene.x[i], scene.y[i], scene.vx[i], scene.vy[i]]))
                    .collect();
                let n = scene.n();
                let h = input::Holding::new(comm, (scene.l, scene.r, scene.steps), n, discs);
                (h, Io::default())
            });
            let run = match cfg.precision {
                Precision::F64 => {
                    run_in::<f64>(&cfg, start, policy, comm, scene, obs, holding, &mut io)
                }
                Precision::F32 => {
                    run_in::<f32>(&cfg, start, policy, comm, scene, obs, holding, &mut io)
                }
            };
            setup::stage_io(io);
            run
        })
    }
}

/// What worker 0 publishes for the team after its messages; read after the next barrier.
struct Published {
    /// Discs of the strip in the set being moved.
    own: AtomicUsize,
    /// The moved set was rebuilt by the migration (its indices no longer follow the previous
    /// order, so every disc counts as having changed cell).
    fresh: AtomicBool,
    /// The step sorts (some disc in the box changed cell).
    sorted: AtomicBool,
    /// The strip's rows, `lo..hi`.
    lo: AtomicUsize,
    hi: AtomicUsize,
    /// Whether a rank shares the edge row above / below.
    above: AtomicBool,
    below: AtomicBool,
    /// Global candidates, pairs and wall discs of the step.
    candidates: AtomicU64,
    pairs: AtomicU64,
    walls: AtomicU64,
    too_dense: AtomicBool,
    /// Global collisions of the pass.
    hits: AtomicU64,
    /// The run must stop (an observer failed on rank 0, or a step did not converge).
    abort: AtomicBool,
}

/// What every worker of this rank's team reads during a run: the rank's world and settings,
/// the values the lead publishes each step, and the rows' costs (the MPI engine's own
/// context; the pinned team's is `pinned::Ctx`).
struct RankCtx<'w, 'a, R: Real> {
    w: &'w World<'a, R>,
    barrier: Barrier,
    strategy: &'w dyn Strategy<R>,
    cfg: &'w RunConfig,
    threads: usize,
    steps: u64,
    /// Rank 0's observer needs the whole state every step (a check, accuracy or
    /// observables): the state is gathered there. Nothing else gathers.
    need_state: bool,
    /// Discs in the scene.
    n: usize,
    /// The box's side and the discs' radius.
    box_: (f64, f64),
    /// Substeps per step (`--substeps`): the files get every k-th step, velocities times k.
    k: u64,
    /// This rank.
    rank: usize,
    pub_: Published,
    /// The work each row cost in the step (examined candidates), for the strips' balance.
    row_work: Vec<AtomicU64>,
    /// The core each worker got, published before the first barrier.
    cores: Vec<AtomicUsize>,
    /// Each id's place in the order the run starts from, when that is a checkpoint's (None:
    /// id order).
    start_rank: Option<Vec<u32>>,
    /// The run's first step (1, or the step after the checkpoint it continues).
    first_step: u64,
}

/// What this rank's worker 0 keeps across steps, and its messages (the MPI engine's lead;
/// one-process engines use `schedule::Lead`).
struct RankLead<'o, 'c> {
    comm: &'c mut Comm,
    obs: Option<&'o mut dyn StepObserver>,
    strips: Strips,
    policy: StripPolicy,
    error: Option<Error>,
    /// Steps whose strips were moved.
    rebalanced: u64,
    /// Sum of the strips' imbalance at every check, and checks made.
    imbalance: (f64, u64),
    /// Rank 0, with `--stats`: the record of every step (`schedule::record_step`).
    records: Vec<crate::engine::stats::StepRecord>,
    /// The files every rank writes its part of.
    io: &'c mut Io,
}

#[allow(clippy::too_many_arguments)]
fn run_in<R: Real>(
    cfg: &RunConfig,
    start: &Start,
    policy: StripPolicy,
    comm: &mut Comm,
    scene: &mut Scene,
    obs: &mut dyn StepObserver,
    holding: input::Holding,
    io: &mut Io,
) -> Result<RunStats> {
    let threads = cfg.threads.max(1);
    let n = holding.n;
    let k = cfg.substeps.max(1);
    let mut holding = holding;
    if k > 1 {
        // The sub-stepped scene (`run::simulate_from`): velocities divided by k, and its
        // largest speed found again (the tolerance follows it).
        let kf = k as f64;
        for (_, v) in &mut holding.discs {
            (v[2], v[3]) = (v[2] / kf, v[3] / kf);
        }
        holding = input::Holding::new(
            comm,
            (holding.l, holding.r, holding.steps),
            n,
            holding.discs,
        );
    }
    let tol = match start.resume() {
        Some(r) => r.tolerance,
        None => {
            crate::physics::real::engine_tolerance_of::<R>(cfg.tolerance, holding.r, holding.vmax)
        }
    };
    let mut setup = Setup::<R>::of_box((holding.l, holding.r, n, scene.steps), tol, cfg, threads)?;
    let steps = setup.steps;
    // Rank 0 decides whether the state is needed every step (its observer); the others follow.
    let mut flag = vec![u8::from(obs.needs_state())];
    if comm.rank != 0 {
        flag[0] = 0;
    }
    comm.max_u8(&mut flag);
    let need_state = flag[0] != 0;
    let strips = Strips::equal(setup.lay.sdy, comm.size);
    let me = comm.rank;
    // Each disc to its strip's owner, by the cell of its position in the engine's type.
    let per_row = setup.lay.group() * setup.lay.sdx;
    let discs = holding.discs;
    let bytes = {
        let lay = &setup.lay;
        input::route(
            comm,
            discs,
            input::DISC,
            |(_, v)| strips.owner(lay.key_of(R::from_f64(v[0]), R::from_f64(v[1])) / per_row),
            input::put_disc,
        )
    };
    // The order one process starts from (id order, or a checkpoint's), restricted to the strip.
    let start_rank = start.resume().map(|r| {
        let mut rank = vec![0u32; n];
        for (k, &id) in r.order.iter().enumerate() {
            rank[id as usize] = k as u32;
        }
        rank
    });
    let rec = |k: usize| input::disc_of(&bytes[k * input::DISC..(k + 1) * input::DISC]);
    let mut order: Vec<(u32, u32)> = (0..bytes.len() / input::DISC)
        .map(|k| {
            let id = rec(k).0;
            let key = start_rank.as_ref().map_or(id, |r| r[id as usize]);
            (key, k as u32)
        })
        .collect();
    order.sort_unstable();
    let (world, strategy) = setup.world_over(scene, n, cfg, start);
    let lay = world.lay;
    let own = order.len();
    {
        let set = world.set(0);
        for (i, &(_, k)) in order.iter().enumerate() {
            let (id, [x, y, vx, vy]) = rec(k as usize);
            // SAFETY: no worker runs yet; this thread alone touches the world.
            unsafe {
                set.x.set(i, R::from_f64(x));
                set.y.set(i, R::from_f64(y));
                set.v.set(i, [R::from_f64(vx), R::from_f64(vy)]);
                set.id.set(i, id);
                if !set.origin.is_empty() {
                    set.origin.set(i, [x, y]);
                }
            }
        }
    }
    drop((order, bytes));
    let rows = strips.rows(me);
    let ctx = RankCtx {
        w: &world,
        barrier: Barrier::for_load(threads, crowded(comm.node_ranks, threads)),
        strategy: &*strategy,
        cfg,
        threads,
        steps,
        need_state,
        n,
        box_: (holding.l, holding.r),
        k,
        rank: me,
        pub_: Published {
            own: AtomicUsize::new(own),
            fresh: AtomicBool::new(false),
            sorted: AtomicBool::new(false),
            lo: AtomicUsize::new(rows.start),
            hi: AtomicUsize::new(rows.end),
            above: AtomicBool::new(strips.above(me).is_some()),
            below: AtomicBool::new(strips.below(me).is_some()),
            candidates: AtomicU64::new(0),
            pairs: AtomicU64::new(0),
            walls: AtomicU64::new(0),
            too_dense: AtomicBool::new(false),
            hits: AtomicU64::new(0),
            abort: AtomicBool::new(false),
        },
        row_work: (0..lay.sdy).map(|_| AtomicU64::new(0)).collect(),
        cores: (0..threads)
            .map(|_| AtomicUsize::new(team::NO_CORE))
            .collect(),
        first_step: start.first_step(),
        start_rank,
    };
    let mut lead = RankLead {
        comm,
        obs: (me == 0).then_some(obs),
        strips,
        policy,
        error: None,
        rebalanced: 0,
        imbalance: (0.0, 0),
        records: Vec::new(),
        io,
    };
    // Ranks started unbound on one node all see every CPU: each team starts after the teams
    // of the node's ranks before it, so that they do not all pin to the first cores.
    let unbound = team::usable_cpus() >= online_cpus() && lead.comm.node_ranks > 1;
    let skip = if unbound {
        lead.comm.node_rank * threads
    } else {
        0
    };
    let pin_plan = team::plan_from(&cfg.pin, threads, skip);
    let (c0, rest, pinned) = team::run(
        &pin_plan,
        |core| worker(&ctx, 0, core, Some(&mut lead)),
        |w, core| worker(&ctx, w, core, None),
    );
    if let Some(e) = lead.error.take() {
        return Err(e);
    }
    let mut clocks = vec![c0];
    clocks.extend(rest);
    let phases = cfg
        .stats
        .then(|| PhaseReport::merge(&clocks, std::mem::take(&mut lead.records)));
    let report = rank_report(&ctx, &lead, &pinned, steps);
    let reports = gather_reports(lead.comm, &report);
    Ok(RunStats {
        phases,
        pinned_to: pinned,
        pin_plan,
        tasks: Vec::new(),
        ranks: reports,
        team_steps: Vec::new(),
        skin: 0.0,
        events: None,
        exact_team: None,
        // The ranks' teams split equally (speed shares are the pinned engine's).
        speeds: Vec::new(),
    })
}

fn worker<R: Real>(
    ctx: &RankCtx<R>,
    wid: usize,
    core: Option<usize>,
    lead: Option<&mut RankLead>,
) -> Clock {
    let (w, cfg) = (ctx.w, ctx.cfg);
    let shares = team::shares_after(&ctx.cores, wid, core, &ctx.barrier);
    let mut ex = Rank {
        ctx,
        wid,
        lead,
        shares,
        clock: Clock::new(cfg.stats),
        my_work: vec![0u64; w.lay.sdy],
        step: 0,
        cur: 0,
        strip: 0..0,
        my_rows: 0..0,
        edges: (false, false),
        group: 0,
        next: ctx.first_step,
        order: Order::default(),
    };
    drive(&mut ex);
    ex.clock.end_run();
    ex.clock
}

/// One worker's executor of a rank's steps ([`run_step`]): the rank's pinned team over its
/// strip of rows, with worker 0 (the lead) exchanging discs and counters with the other
/// ranks between the phases.
struct Rank<'x, 'w, 'a, 'o, 'c, R: Real> {
    ctx: &'x RankCtx<'w, 'a, R>,
    wid: usize,
    lead: Option<&'x mut RankLead<'o, 'c>>,
    shares: team::Shares,
    clock: Clock,
    /// Candidates this worker examined per row in the step (the strips' balance).
    my_work: Vec<u64>,
    /// The step being run.
    step: u64,
    /// The slot of this step's per-step counters.
    cur: usize,
    /// The rank's strip of supercell rows in this step.
    strip: Range<usize>,
    /// This worker's rows of the strip in this step's detection and resolution.
    my_rows: Range<usize>,
    /// Whether a rank lies above, and below.
    edges: (bool, bool),
    /// The group of the pass being run.
    group: usize,
    /// The next step to run, and the order its discs start in.
    next: u64,
    order: Order,
}

/// A rank's worker walks `first_step..=steps`; worker 0 closes each step across the ranks
/// (`observe`) while the others wait at the observe barrier.
impl<R: Real> Driver for Rank<'_, '_, '_, '_, '_, R> {
    fn next(&mut self) -> Option<(u64, Order)> {
        (self.next <= self.ctx.steps).then_some((self.next, self.order))
    }

    fn run(&mut self, step: u64, order: Order) -> Option<StepOut> {
        let ctx = self.ctx;
        let input = StepIn {
            w: ctx.w,
            strategy: ctx.strategy,
            cfg: ctx.cfg,
            step,
            order,
        };
        run_step(self, &input)
    }

    fn end(&mut self, step: u64, out: StepOut, order: Order) -> bool {
        let ctx = self.ctx;
        if let Some(lead) = self.lead.as_deref_mut() {
            // SAFETY: observe phase: every other worker waits at the barrier below.
            unsafe {
                observe::observe(
                    ctx,
                    lead,
                    ctx.w.set(order.moved()),
                    step,
                    &out.gov,
                    out.stop,
                )
            };
        }
        self.sync(Phase::Observe);
        self.clock.end_step();
        (self.next, self.order) = (step + 1, order);
        !ctx.pub_.abort.load(Relaxed)
    }

    fn too_dense(&mut self, _step: u64) {
        // The executor's candidate count said so, and its lead recorded the error, before
        // every worker saw it.
    }
}

/// Whether `row` is an edge row of `strip`, with a rank above and below as `edges` says: the
/// first row when a rank lies below (its units share row `lo` with that rank's), the last when
/// one lies above (its units reach the halo row).
fn is_edge((above, below): (bool, bool), strip: &Range<usize>, row: usize) -> bool {
    (below && row == strip.start) || (above && row + 1 == strip.end)
}

// SAFETY: a worker's pieces are its shares of the rank's discs and of its strip's keys, which
// cover them once over the team; its rows are its block of the strip's split; `sync` is the
// rank's barrier; worker 0 alone is the lead, and alone runs the edge rows, which within a
// group share no supercell with the interior rows the others run.
unsafe impl<R: Real> Executor<R> for Rank<'_, '_, '_, '_, '_, R> {
    fn pieces(&self) -> usize {
        self.ctx.threads
    }

    fn mine(&self) -> Range<usize> {
        self.wid..self.wid + 1
    }

    fn alone(&self) -> bool {
        self.ctx.threads == 1
    }

    fn disc_bounds(&self) -> Vec<usize> {
        self.shares.bounds(self.ctx.pub_.own.load(Relaxed))
    }

    fn key_bounds(&self) -> Vec<usize> {
        let per_row = self.ctx.w.lay.group() * self.ctx.w.lay.sdx;
        let (lo, hi) = (self.strip.start * per_row, self.strip.end * per_row);
        self.shares.bounds(hi - lo).iter().map(|k| lo + k).collect()
    }

    fn lead(&self) -> bool {
        self.wid == 0
    }

    fn each<T: Send, F: Fn(usize) -> T + Sync + Send>(&mut self, f: F) -> Vec<T> {
        vec![f(self.wid)]
    }

    fn sync(&mut self, phase: Phase) {
        self.clock.at_barrier(phase, &self.ctx.barrier);
    }

    fn scan(&mut self, totals: Vec<u64>) -> Vec<u64> {
        let (w, wid) = (self.ctx.w, self.wid);
        scan_over_team(w, wid, totals[0], || self.sync(Phase::Prefix))
    }

    fn begin(&mut self, step: u64) {
        self.clock.restart();
        self.step = step;
        self.cur = (step % 2) as usize;
        let p = &self.ctx.pub_;
        self.strip = p.lo.load(Relaxed)..p.hi.load(Relaxed);
        self.edges = (p.above.load(Relaxed), p.below.load(Relaxed));
    }

    fn migrates(&self) -> bool {
        true
    }

    unsafe fn migrate(&mut self, src: &DiscSet<R>) -> bool {
        let (ctx, first) = (self.ctx, self.step == self.ctx.first_step);
        if let Some(lead) = self.lead.as_deref_mut() {
            // SAFETY: migrate phase: every other worker waits at the barrier below.
            unsafe { migrate(ctx, lead, src, first) };
        }
        self.sync(Phase::Move);
        ctx.pub_.fresh.load(Relaxed)
    }

    fn agree_sort(&mut self, sorted: bool) -> bool {
        let p = &self.ctx.pub_;
        if let Some(lead) = self.lead.as_deref_mut() {
            let mut moved = vec![u8::from(sorted)];
            lead.comm.max_u8(&mut moved);
            p.sorted.store(moved[0] != 0, Relaxed);
        }
        self.sync(Phase::Move);
        p.sorted.load(Relaxed)
    }

    unsafe fn after_gather(&mut self, dst: &DiscSet<R>) {
        let ctx = self.ctx;
        if let Some(lead) = self.lead.as_deref_mut() {
            // SAFETY: halo phase: every other worker waits at the barrier below.
            unsafe { halo(ctx, lead, dst) };
        }
        self.sync(Phase::Gather);
    }

    fn rows<F: Fn(usize) -> u64 + Sync + Send>(&mut self, f: F) -> u64 {
        // Detection and resolution share one split of the strip's rows per step, by the discs
        // of each row and what it cost to resolve in the step before.
        let (w, lo) = (self.ctx.w, self.strip.start);
        let weight: Vec<u64> = self
            .strip
            .clone()
            // SAFETY: after the prefix phase `start` is stable.
            .map(|row| unsafe { w.row_weight(row, self.ctx.row_work[row].load(Relaxed)) })
            .collect();
        let bounds = self.shares.split(&weight);
        self.my_rows = lo + bounds[self.wid]..lo + bounds[self.wid + 1];
        self.my_rows.clone().map(f).sum()
    }

    fn detected(&mut self, candidates: u64) -> Option<u64> {
        let (w, p, cur) = (self.ctx.w, &self.ctx.pub_, self.cur);
        w.ctl.candidates[cur].fetch_add(candidates, Relaxed);
        self.sync(Phase::Detect);
        let strip = self.strip.clone();
        if let Some(lead) = self.lead.as_deref_mut() {
            // SAFETY: between the two detection barriers: the pair and wall lists are written
            // only in detection, which is over, and resolution (which writes the arenas'
            // flags) starts only after the barrier below; the other workers wait at it.
            let rows = unsafe { w.rows.slice(strip) };
            let mut v = [
                w.ctl.candidates[cur].load(Relaxed),
                rows.iter().map(|a| a.pairs.len() as u64).sum(),
                rows.iter().map(|a| a.walls.len() as u64).sum(),
                u64::from(w.ctl.too_dense.load(Relaxed)),
            ];
            lead.comm.sum(&mut v);
            p.candidates.store(v[0], Relaxed);
            p.pairs.store(v[1], Relaxed);
            p.walls.store(v[2], Relaxed);
            let dense = v[3] > 0 || v[1] > w.max_pairs;
            p.too_dense.store(dense, Relaxed);
            if dense {
                lead.error = Some(super::too_dense(self.step, w.max_pairs));
            }
        }
        self.sync(Phase::Detect);
        (!p.too_dense.load(Relaxed)).then(|| p.candidates.load(Relaxed))
    }

    fn fuses(&self) -> bool {
        true
    }

    fn begin_pass(&mut self, _pass: usize) {
        self.group = 0;
    }

    fn run_group<F: Fn(&Subpass, usize) -> SubpassWork + Sync + Send>(
        &mut self,
        _pass: usize,
        subs: &[Subpass],
        dst: &DiscSet<R>,
        run: F,
        done: &mut WorkSum,
    ) {
        let first = self.group == 0;
        self.group += 1;
        let (edges, strip) = (self.edges, self.strip.clone());
        let edge = |row: usize| is_edge(edges, &strip, row);
        let my_work = &mut self.my_work;
        let mut run_row = |row: usize| {
            for s in subs {
                let work = run(s, row);
                my_work[row] += work.examined;
                *done += work;
            }
        };
        // The interior rows first: they need nothing from the neighbours, so a neighbour
        // still busy with the previous group costs no wait here. (Rows of one sub-pass are
        // independent, so their order changes no bit.)
        for row in self.my_rows.clone().filter(|&r| !edge(r)) {
            run_row(row);
        }
        // No barrier before the edge rows: within one group they share no supercell with the
        // interior rows, and the messages touch the edge rows' alone.
        let (above, below) = edges;
        let ctx = self.ctx;
        if let Some(lead) = self.lead.as_deref_mut()
            && (above || below)
        {
            // SAFETY: exchange phase: the other workers run interior rows only, which share
            // no supercell with the edge rows (see above).
            unsafe {
                if !first {
                    take_edges(ctx, lead, dst);
                }
                for row in strip.clone().filter(|&r| edge(r)) {
                    run_row(row);
                }
                post_edges(ctx, lead, dst, subs[0].stamp);
            }
        }
    }

    fn end_group(&mut self, _pass: usize, _last: bool, _hits: u64) {
        self.sync(Phase::Resolve);
    }

    fn pass_total(&mut self, pass: usize, hits: u64, dst: &DiscSet<R>) -> u64 {
        let (ctx, (above, below)) = (self.ctx, self.edges);
        if let Some(lead) = self.lead.as_deref_mut()
            && (above || below)
        {
            // SAFETY: as in the groups; the pass's last group's messages complete here.
            unsafe { take_edges(ctx, lead, dst) };
        }
        let w = ctx.w;
        w.ctl.pass_hits[pass % 3].fetch_add(hits, Relaxed);
        self.sync(Phase::Resolve);
        if let Some(lead) = self.lead.as_deref_mut() {
            let mut v = [w.ctl.pass_hits[pass % 3].load(Relaxed)];
            lead.comm.sum(&mut v);
            ctx.pub_.hits.store(v[0], Relaxed);
        }
        self.sync(Phase::Resolve);
        ctx.pub_.hits.load(Relaxed)
    }

    fn end_resolve(&mut self) {
        // Each row's work is stored by the worker that ran it: the interior rows of a block by
        // its owner, the edge rows (whoever's block they are in) by the lead, which alone
        // runs them. Storing a block's edge rows from its owner lost their work, which the
        // strips' balance then weighed as empty.
        let (edges, strip) = (self.edges, self.strip.clone());
        let lead = self.lead.is_some() && (edges.0 || edges.1);
        let mine = self.my_rows.clone().filter(|&r| !is_edge(edges, &strip, r));
        let edge_rows = strip.clone().filter(|&r| lead && is_edge(edges, &strip, r));
        for row in mine.chain(edge_rows) {
            self.ctx.row_work[row].store(std::mem::take(&mut self.my_work[row]), Relaxed);
        }
    }

    fn writes_back(&self, _stopped: bool) -> bool {
        // Rank 0's own discs go straight to its whole scene; the others' come in the gather.
        self.ctx.rank == 0 && self.ctx.need_state
    }
}
