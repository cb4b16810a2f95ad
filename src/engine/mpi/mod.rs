//! The distributed engine: `mpirun -n P collide run INPUT --engine mpi -t T`. The box is cut
//! into strips of whole supercell rows ([`crate::decompose`]), one per rank, and each rank runs
//! a pinned team of T workers over its strip with the same kernels as the pinned engine. It is
//! a driver like the others: the kernels never call MPI; this file orders the phases and the
//! messages around them.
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

pub use comm::{Comm, CommStats};

use super::{Engine, PassGovernor, RunConfig, RunStats, StepInfo, StepObserver, StopReason};
use super::{OnCap, Verdict};
use crate::binning;
use crate::decompose::{StripMode, StripPolicy, Strips};
use crate::detect::detect_row;
use crate::error::{Error, Result};
use crate::format::checkpoint::Resume;
use crate::real::{Precision, Real};
use crate::resolve::{Strategy, StrategyKind, runs_on, subpass_stamp};
use crate::scene::Scene;
use crate::stats::{Clock, Phase, PhaseReport};
use crate::team::{self, Barrier};
use crate::world::{Buffers, DiscSet, Layout, Order, World};
use std::cell::RefCell;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize};

thread_local! {
    /// The MPI job of this process: initialised once, on the main thread, which is the thread
    /// that runs worker 0 of every team (MPI is initialised `Funneled`).
    static JOB: RefCell<Option<(mpi::environment::Universe, Comm)>> = const { RefCell::new(None) };
}

/// Initialise MPI for this process (once; later calls do nothing) for a team of `threads`
/// per rank, with latency histograms if `timed`. Returns (rank, ranks).
pub fn init(timed: bool, threads: usize) -> Result<(usize, usize)> {
    JOB.with(|job| {
        let mut job = job.borrow_mut();
        if job.is_none() {
            quiet_waits_if_crowded(threads);
            let (universe, _level) = mpi::initialize_with_threading(mpi::Threading::Funneled)
                .ok_or_else(|| Error::Usage("MPI could not be initialised".into()))?;
            let comm = Comm::new(universe.world(), timed);
            *job = Some((universe, comm));
        }
        let (_, c) = job.as_ref().expect("initialised above");
        Ok((c.rank, c.size))
    })
}

/// CPUs online on this machine (all of them, whatever this process's CPU set).
pub fn online_cpus() -> usize {
    let count = |list: &str| -> Option<usize> {
        let mut n = 0;
        for part in list.trim().split(',') {
            let (a, b) = part.split_once('-').unwrap_or((part, part));
            n += b.trim().parse::<usize>().ok()? + 1 - a.trim().parse::<usize>().ok()?;
        }
        Some(n)
    };
    std::fs::read_to_string("/sys/devices/system/cpu/online")
        .ok()
        .and_then(|t| count(&t))
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |c| c.get()))
}

/// Whether the job's threads on this node outnumber its CPUs: `node_ranks` ranks of
/// `threads` workers each, or a team larger than its own CPU set.
pub fn crowded(node_ranks: usize, threads: usize) -> bool {
    node_ranks * threads > online_cpus() || team::oversubscribed(threads)
}

/// Open MPI busy-polls inside a blocking call. When the job's threads on this node outnumber
/// its CPUs (`mpirun` reports the ranks on the node in `OMPI_COMM_WORLD_LOCAL_SIZE` before MPI
/// starts), that spin takes the core that a thread being waited for needs: ask Open MPI to
/// yield instead, unless the user chose.
fn quiet_waits_if_crowded(threads: usize) {
    let local: usize = std::env::var("OMPI_COMM_WORLD_LOCAL_SIZE")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1);
    if crowded(local, threads) && std::env::var_os("OMPI_MCA_mpi_yield_when_idle").is_none() {
        // SAFETY: called once, before MPI starts and before this process spawns any thread.
        unsafe { std::env::set_var("OMPI_MCA_mpi_yield_when_idle", "1") };
    }
}

/// Run `f` with this process's MPI job ([`init`] first).
pub fn with_comm<T>(f: impl FnOnce(&mut Comm) -> T) -> Result<T> {
    JOB.with(|job| {
        let mut job = job.borrow_mut();
        match job.as_mut() {
            Some((_, c)) => Ok(f(c)),
            None => Err(Error::Usage(
                "--engine mpi: MPI is not initialised in this process".into(),
            )),
        }
    })
}

/// The MPI library's version string (for the sweep's CSV).
pub fn library_version() -> String {
    mpi::environment::library_version()
        // "Open MPI v4.1.4  package: ..." : the name and version come before the first gap.
        .map(|v| v.split("  ").next().unwrap_or("").trim().to_string())
        .unwrap_or_else(|_| "unknown".into())
}

/// Make every rank end with rank 0's verdict: rank 0 sends its error (exit code and message),
/// or none, and every other rank returns the same error. Call at the points where only rank 0
/// can have failed (reading the input, writing files).
pub fn agree(result: Result<()>) -> Result<()> {
    with_comm(|c| {
        let mut buf = Vec::new();
        if c.rank == 0
            && let Err(e) = &result
        {
            buf.extend_from_slice(&e.exit_code().to_le_bytes());
            buf.extend_from_slice(e.to_string().as_bytes());
        }
        c.broadcast(&mut buf);
        if c.rank == 0 || buf.len() < 4 {
            return result;
        }
        let code = i32::from_le_bytes(buf[..4].try_into().expect("4 bytes"));
        Err(Error::Rank {
            code,
            msg: String::from_utf8_lossy(&buf[4..]).into_owned(),
        })
    })?
}

/// Rank 0's scene (and the checkpoint it resumes, if any) on every rank: rank 0 reads it with
/// `load`; a failure there is every rank's failure, with the same message and exit code.
pub fn share_scene(
    load: impl FnOnce() -> Result<(Scene, Option<Resume>)>,
) -> Result<(Scene, Option<Resume>)> {
    let rank = with_comm(|c| c.rank)?;
    let mut loaded = None;
    let read = if rank == 0 {
        load()
            .and_then(|(s, resume)| match resume {
                // Refused here, on rank 0 before the others learn the scene, so that every
                // rank fails alike.
                Some(r) if r.skin > 0.0 => Err(Error::Usage(
                    "--engine mpi: this checkpoint was written by a run with a Verlet skin, \
                     which the MPI engine does not keep; continue it with --engine pinned or \
                     rayon"
                        .into(),
                )),
                resume => Ok((s, resume)),
            })
            .map(|s| loaded = Some(s))
    } else {
        Ok(())
    };
    agree(read)?;
    with_comm(|c| {
        let mut buf = Vec::new();
        if let Some((s, resume)) = &loaded {
            let mut p = Pack::default();
            p.u64(s.n() as u64);
            p.f64(s.l);
            p.f64(s.r);
            p.u64(s.steps);
            for i in 0..s.n() {
                p.f64(s.x[i]);
                p.f64(s.y[i]);
                p.f64(s.vx[i]);
                p.f64(s.vy[i]);
            }
            if let Some(r) = resume {
                p.u64(r.step);
                p.f64(r.tolerance);
                p.u32(u32::from(r.precision == crate::real::Precision::F32));
                for &id in &r.order {
                    p.u32(id);
                }
            }
            buf = p.0;
        }
        c.broadcast(&mut buf);
        if let Some(s) = loaded {
            return s;
        }
        let mut u = Unpack::new(&buf);
        let n = u.u64() as usize;
        let (l, r, steps) = (u.f64(), u.f64(), u.u64());
        let mut s = Scene::new(l, r, steps);
        for _ in 0..n {
            let (x, y, vx, vy) = (u.f64(), u.f64(), u.f64(), u.f64());
            s.push(x, y, vx, vy);
        }
        let resume = (!u.done()).then(|| Resume {
            step: u.u64(),
            tolerance: u.f64(),
            precision: if u.u32() == 1 {
                crate::real::Precision::F32
            } else {
                crate::real::Precision::F64
            },
            order: (0..n).map(|_| u.u32()).collect(),
            // Rank 0 refused a checkpoint with a skin (see `MpiEngine::new`).
            skin: 0.0,
            home: Vec::new(),
        });
        (s, resume)
    })
}

/// See the module documentation.
pub struct MpiEngine {
    cfg: RunConfig,
}

impl MpiEngine {
    /// An engine with these settings (the strips' policy is `cfg.strips`); [`init`] must have
    /// run.
    pub fn new(mut cfg: RunConfig) -> Self {
        // The strips detect afresh every step: the Verlet skin would keep discs binned (and
        // owned) where they were, across strip borders the halo exchange does not follow.
        cfg.shortcuts.skin = false;
        // Ranks own whole rows, and their halo exchange follows rows: no tiles (which change
        // no bits).
        cfg.tiles = crate::config::Tiles::Fixed(1);
        MpiEngine { cfg }
    }
}

impl Engine for MpiEngine {
    fn run(&mut self, scene: &mut Scene, obs: &mut dyn StepObserver) -> Result<RunStats> {
        if matches!(
            self.cfg.strategy,
            StrategyKind::Components | StrategyKind::GraphColor
        ) {
            return Err(Error::Usage(format!(
                "--engine mpi runs the supercell schedule (strategies supercell, cell, rows); \
                 {:?} builds a graph of the whole step before resolving, which no strip holds",
                self.cfg.strategy
            )));
        }
        let (cfg, policy) = (self.cfg.clone(), self.cfg.strips);
        JOB.with(|job| {
            let mut job = job.borrow_mut();
            let Some((_, comm)) = job.as_mut() else {
                return Err(Error::Usage(
                    "--engine mpi: MPI is not initialised in this process".into(),
                ));
            };
            match cfg.precision {
                Precision::F64 => run_in::<f64>(&cfg, policy, comm, scene, obs),
                Precision::F32 => run_in::<f32>(&cfg, policy, comm, scene, obs),
            }
        })
    }
}

/// Little-endian packing of the messages.
#[derive(Default)]
struct Pack(Vec<u8>);

impl Pack {
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
}

struct Unpack<'b> {
    b: &'b [u8],
    at: usize,
}

impl<'b> Unpack<'b> {
    fn new(b: &'b [u8]) -> Self {
        Unpack { b, at: 0 }
    }
    fn done(&self) -> bool {
        self.at >= self.b.len()
    }
    fn take<const K: usize>(&mut self) -> [u8; K] {
        let v: [u8; K] = self.b[self.at..self.at + K]
            .try_into()
            .expect("a message holds whole records");
        self.at += K;
        v
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take())
    }
    /// A u32 the receiver will index with, checked against `len` in every build: the unsafe
    /// writes it feeds check bounds only in debug builds, and a message is data from another
    /// process (a short message already ends the run in `take`).
    fn index(&mut self, what: &str, len: usize) -> usize {
        let v = self.u32() as usize;
        assert!(
            v < len,
            "a message between ranks holds {what} {v}, past the {len} there are (a bug in the wire format)"
        );
        v
    }
}

/// Check, in every build, that a received disc goes to a slot of `set`.
fn check_slot<R: Real>(set: &DiscSet<R>, i: usize) {
    assert!(
        i < set.id.len(),
        "messages between ranks hold more discs than the {} slots of the set they fill (a bug in the wire format)",
        set.id.len()
    );
}

/// Bytes of one migrating or gathered disc: id, x, y, vx, vy.
const DISC_BYTES: usize = 4 + 4 * 8;

/// One disc of a set, packed.
///
/// # Safety
/// No other thread writes index `i` of `set` now.
unsafe fn pack_disc<R: Real>(p: &mut Pack, set: &DiscSet<R>, i: usize) {
    // SAFETY: the caller's contract.
    unsafe {
        let [vx, vy] = set.v.get(i);
        p.u32(set.id.get(i));
        p.f64(set.x.get(i).to_f64());
        p.f64(set.y.get(i).to_f64());
        p.f64(vx.to_f64());
        p.f64(vy.to_f64());
    }
}

/// Unpack one disc into index `i` of `set`.
///
/// # Safety
/// No other thread touches index `i` of `set` now.
unsafe fn unpack_disc<R: Real>(u: &mut Unpack, set: &DiscSet<R>, i: usize) {
    check_slot(set, i);
    let (id, x, y, vx, vy) = (u.u32(), u.f64(), u.f64(), u.f64(), u.f64());
    // SAFETY: the caller's contract. The f64 values were exact copies of `R` values.
    unsafe {
        set.id.set(i, id);
        set.x.set(i, R::from_f64(x));
        set.y.set(i, R::from_f64(y));
        set.v.set(i, [R::from_f64(vx), R::from_f64(vy)]);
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

struct Ctx<'w, 'a, R: Real> {
    w: &'w World<'a, R>,
    barrier: Barrier,
    strategy: &'w dyn Strategy<R>,
    cfg: &'w RunConfig,
    threads: usize,
    steps: u64,
    need_state: bool,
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
}

/// What rank 0's worker 0 keeps across steps, and its messages.
struct Lead<'o, 'c> {
    comm: &'c mut Comm,
    obs: Option<&'o mut dyn StepObserver>,
    strips: Strips,
    policy: StripPolicy,
    error: Option<Error>,
    /// Steps whose strips were moved.
    rebalanced: u64,
    /// Sum of the strips' imbalance at every check, and checks made.
    imbalance: (f64, u64),
}

fn run_in<R: Real>(
    cfg: &RunConfig,
    policy: StripPolicy,
    comm: &mut Comm,
    scene: &mut Scene,
    obs: &mut dyn StepObserver,
) -> Result<RunStats> {
    let threads = cfg.threads.max(1);
    let lay = Layout::new(scene, cfg)?;
    let n = scene.n();
    let mut buf = Buffers::<R>::new(n, &lay, threads);
    let steps = scene.steps;
    let tol = cfg.engine_tolerance::<R>(scene);
    // Rank 0 decides whether the state is needed every step (its observer, or checkpoints);
    // the others follow.
    let mut flag = vec![u8::from(obs.needs_state() || cfg.checkpoint.is_some())];
    if comm.rank != 0 {
        flag[0] = 0;
    }
    comm.max_u8(&mut flag);
    let need_state = flag[0] != 0;
    let strips = Strips::equal(lay.sdy, comm.size);
    let world = World::new(scene, &mut buf, &lay, cfg, tol);
    let strategy = crate::resolve::make::<R>(cfg, n);
    // Set 0 holds the whole scene in the order one process starts from (id order, or a
    // checkpoint's); keep this strip's discs, in that order.
    let me = comm.rank;
    let per_row = lay.group() * lay.sdx;
    let mut own = 0;
    {
        let set = world.set(0);
        for i in 0..n {
            // SAFETY: no worker runs yet; this thread alone touches the world.
            unsafe {
                let row = lay.key_of(set.x.get(i), set.y.get(i)) / per_row;
                if strips.owner(row) == me {
                    set.x.set(own, set.x.get(i));
                    set.y.set(own, set.y.get(i));
                    set.v.set(own, set.v.get(i));
                    set.id.set(own, set.id.get(i));
                    own += 1;
                }
            }
        }
    }
    let rows = strips.rows(me);
    let ctx = Ctx {
        w: &world,
        barrier: Barrier::for_load(threads, crowded(comm.node_ranks, threads)),
        strategy: &*strategy,
        cfg,
        threads,
        steps,
        need_state,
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
        start_rank: cfg.resume.as_ref().map(|r| {
            let mut rank = vec![0u32; n];
            for (k, &id) in r.order.iter().enumerate() {
                rank[id as usize] = k as u32;
            }
            rank
        }),
    };
    let mut lead = Lead {
        comm,
        obs: (me == 0).then_some(obs),
        strips,
        policy,
        error: None,
        rebalanced: 0,
        imbalance: (0.0, 0),
    };
    let pin_plan = team::plan(&cfg.pin, threads);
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
    let phases = cfg.stats.then(|| PhaseReport::merge(&clocks, Vec::new()));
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
    })
}

/// What one rank reports at the end (gathered on rank 0 for the summary and `--stats-json`).
fn rank_report<R: Real>(
    ctx: &Ctx<R>,
    lead: &Lead,
    pinned: &[Option<usize>],
    steps: u64,
) -> serde_json::Value {
    let s = &lead.comm.stats;
    let per_step = |v: u64| v as f64 / steps.max(1) as f64;
    let pct = |h: &Option<hdrhistogram::Histogram<u64>>| {
        h.as_ref().filter(|h| !h.is_empty()).map(|h| {
            serde_json::json!({
                "calls": h.len(),
                "p50_us": h.value_at_quantile(0.5) as f64 / 1e3,
                "p99_us": h.value_at_quantile(0.99) as f64 / 1e3,
                "max_us": h.max() as f64 / 1e3,
                "total_ms": h.mean() * h.len() as f64 / 1e6,
            })
        })
    };
    let cpus: Vec<usize> = team::topology().iter().map(|c| c.cpu).collect();
    let p = &ctx.pub_;
    serde_json::json!({
        "rank": lead.comm.rank,
        "ranks": lead.comm.size,
        "mpi_library": library_version(),
        "cpus": cpus,
        "pinned_to": pinned,
        "rows": [p.lo.load(Relaxed), p.hi.load(Relaxed)],
        "discs": p.own.load(Relaxed),
        "messages_per_step": per_step(s.messages),
        "bytes_per_step": per_step(s.bytes),
        "exchange": pct(&s.exchange_ns),
        "global_count": pct(&s.count_ns),
        "migrate_gather": pct(&s.move_ns),
        "rebalanced_steps": lead.rebalanced,
        "imbalance_mean": if lead.imbalance.1 > 0 { lead.imbalance.0 / lead.imbalance.1 as f64 } else { 1.0 },
    })
}

fn gather_reports(comm: &mut Comm, mine: &serde_json::Value) -> Vec<serde_json::Value> {
    let text = mine.to_string();
    match comm.gather(text.as_bytes()) {
        Some(all) => all
            .iter()
            .filter_map(|b| serde_json::from_slice(b).ok())
            .collect(),
        None => Vec::new(),
    }
}

fn worker<R: Real>(
    ctx: &Ctx<R>,
    wid: usize,
    core: Option<usize>,
    mut lead: Option<&mut Lead>,
) -> Clock {
    let Ctx {
        w,
        barrier,
        strategy,
        cfg,
        threads: t,
        steps,
        need_state,
        rank,
        pub_: p,
        row_work,
        cores,
        ..
    } = ctx;
    let (t, lay) = (*t, w.lay);
    let per_row = lay.group() * lay.sdx;
    let shares = team::shares_after(cores, wid, core, barrier);
    let mut clock = Clock::new(cfg.stats);
    let sync = |clock: &mut Clock, phase: Phase| {
        clock.arrive(phase);
        barrier.wait();
        clock.depart(phase);
    };
    let subs = strategy.subpasses();
    let mut order = Order::default();
    let mut my_work = vec![0u64; lay.sdy];
    for step in cfg.first_step()..=*steps {
        clock.restart();
        let src = w.set(order.moved());
        let (lo, hi) = (p.lo.load(Relaxed), p.hi.load(Relaxed));
        let own_keys = lo * per_row..hi * per_row;
        let keys = {
            let r = shares.range(own_keys.len(), wid);
            own_keys.start + r.start..own_keys.start + r.end
        };
        binning::move_discs(src, shares.range(p.own.load(Relaxed), wid));
        sync(&mut clock, Phase::Move);
        if let Some(lead) = lead.as_deref_mut() {
            // SAFETY: migrate phase: every other worker waits at the barrier below.
            unsafe { migrate(ctx, lead, src, step == cfg.first_step()) };
        }
        sync(&mut clock, Phase::Move);
        let own = p.own.load(Relaxed);
        let ids = shares.range(own, wid);
        binning::count_keys(w, src, ids.clone(), step, t == 1, p.fresh.load(Relaxed));
        sync(&mut clock, Phase::Move);
        if let Some(lead) = lead.as_deref_mut() {
            let mut moved = vec![u8::from(binning::must_sort(w, step))];
            lead.comm.max_u8(&mut moved);
            p.sorted.store(moved[0] != 0, Relaxed);
            binning::reset_moved(w, step);
            // Nobody reads these until the detection barrier.
            for slot in &w.ctl.pass_hits {
                slot.store(0, Relaxed);
            }
            w.ctl.pairs_total.store(0, Relaxed);
            w.ctl.candidates[0].store(0, Relaxed);
        }
        sync(&mut clock, Phase::Move);
        let sorted = p.sorted.load(Relaxed);
        let dst = w.set(order.resolved(sorted));
        if sorted {
            w.chunk_sum[wid].store(binning::count_sum(w, keys.clone()), Relaxed);
            sync(&mut clock, Phase::Prefix);
            let base: u64 = (0..wid).map(|j| w.chunk_sum[j].load(Relaxed)).sum();
            binning::write_starts(
                w,
                keys.clone(),
                base,
                (wid == t - 1).then_some(own_keys.end),
            );
            sync(&mut clock, Phase::Prefix);
            binning::scatter(w, ids.clone());
            sync(&mut clock, Phase::Scatter);
            binning::sort_and_gather(w, src, dst, keys.clone());
            sync(&mut clock, Phase::Gather);
        } else {
            binning::clear_counts(w, keys.clone());
        }
        order.advance(sorted);
        if let Some(lead) = lead.as_deref_mut() {
            // SAFETY: halo phase: every other worker waits at the barrier below.
            unsafe { halo(ctx, lead, dst) };
        }
        sync(&mut clock, Phase::Gather);

        // Detection and resolution share one split of the strip's rows per step, by the discs
        // of each row and what it cost to resolve in the step before.
        let weight: Vec<u64> = (lo..hi)
            .map(|row| {
                // SAFETY: after the prefix phase `start` is stable.
                let discs =
                    unsafe { w.sorted_range(row * per_row..(row + 1) * per_row) }.len() as u64;
                discs + row_work[row].load(Relaxed)
            })
            .collect();
        let bounds = shares.split(&weight);
        let my_rows = lo + bounds[wid]..lo + bounds[wid + 1];
        let mut cand = 0;
        for row in my_rows.clone() {
            // SAFETY: detection phase: the split gives every row of the strip to one worker.
            cand += unsafe { detect_row(w, dst, row) };
        }
        w.ctl.candidates[0].fetch_add(cand, Relaxed);
        sync(&mut clock, Phase::Detect);
        if let Some(lead) = lead.as_deref_mut() {
            // SAFETY: after detection the arenas are only read.
            let rows = unsafe { w.rows.slice(lo..hi) };
            let mut v = [
                w.ctl.candidates[0].load(Relaxed),
                rows.iter().map(|a| a.pairs.len() as u64).sum(),
                rows.iter().map(|a| a.walls.len() as u64).sum(),
                u64::from(w.ctl.too_dense.load(Relaxed)),
            ];
            lead.comm.sum(&mut v);
            p.candidates.store(v[0], Relaxed);
            p.pairs.store(v[1], Relaxed);
            p.walls.store(v[2], Relaxed);
            p.too_dense.store(v[3] > 0 || v[1] > w.max_pairs, Relaxed);
            if v[3] > 0 || v[1] > w.max_pairs {
                lead.error = Some(super::too_dense(step, w.max_pairs));
            }
        }
        sync(&mut clock, Phase::Detect);
        if p.too_dense.load(Relaxed) {
            break;
        }

        let (above, below) = (p.above.load(Relaxed), p.below.load(Relaxed));
        // The strip's edge rows: the first when a rank lies below (its units share row `lo`
        // with that rank's), the last when one lies above (its units reach the halo row).
        let edge = |row: usize| (below && row == lo) || (above && row + 1 == hi);
        let mut gov = PassGovernor::new(cfg, p.candidates.load(Relaxed));
        let mut stop = None;
        for pass in 0usize.. {
            if wid == 0 {
                // Slot (pass + 1) % 3 was last read after pass - 2, two barriers ago at least.
                w.ctl.pass_hits[(pass + 1) % 3].store(0, Relaxed);
            }
            let mut hits = 0;
            let mut i = 0;
            let mut first = true;
            while i < subs {
                // The groups of the pinned engine's barrier schedule: sub-passes `i..j` run
                // back to back, with no barrier between them.
                let mut j = i + 1;
                while runs_on(*strategy, w, cfg.sweep, pass, j - 1, subs) {
                    j += 1;
                }
                let mut run = |row: usize, hits: &mut u64| {
                    for k in i..j {
                        let (sub, backward) = cfg.sweep.order(pass, k, subs);
                        let stamp = subpass_stamp(pass, k, subs);
                        // SAFETY: resolve phase: one worker runs a row in a sub-pass; the
                        // strategy makes the units of one sub-pass disjoint, and the edge rows'
                        // other units run on the neighbouring rank, on other supercells.
                        let work = unsafe { strategy.run_task(w, dst, sub, row, stamp, backward) };
                        *hits += work.hits;
                        my_work[row] += work.examined;
                    }
                };
                // The interior rows first: they need nothing from the neighbours, so a
                // neighbour still busy with the previous group costs no wait here. (Rows of
                // one sub-pass are independent, so their order changes no bit.)
                for row in my_rows.clone().filter(|&r| !edge(r)) {
                    run(row, &mut hits);
                }
                // No barrier before the edge rows: within one group they share no supercell
                // with the interior rows, and the messages touch the edge rows' alone.
                if let Some(lead) = lead.as_deref_mut()
                    && (above || below)
                {
                    // SAFETY: exchange phase: the other workers run interior rows only, which
                    // share no supercell with the edge rows (see above).
                    unsafe {
                        if !first {
                            take_edges(ctx, lead, dst);
                        }
                        for row in (lo..hi).filter(|&r| edge(r)) {
                            run(row, &mut hits);
                        }
                        post_edges(ctx, lead, dst, subpass_stamp(pass, i, subs));
                    }
                }
                sync(&mut clock, Phase::Resolve);
                first = false;
                i = j;
            }
            if let Some(lead) = lead.as_deref_mut()
                && (above || below)
            {
                // SAFETY: as above; the pass's last group's messages complete here.
                unsafe { take_edges(ctx, lead, dst) };
            }
            w.ctl.pass_hits[pass % 3].fetch_add(hits, Relaxed);
            sync(&mut clock, Phase::Resolve);
            if let Some(lead) = lead.as_deref_mut() {
                let mut v = [w.ctl.pass_hits[pass % 3].load(Relaxed)];
                lead.comm.sum(&mut v);
                p.hits.store(v[0], Relaxed);
            }
            sync(&mut clock, Phase::Resolve);
            match gov.after_pass(p.hits.load(Relaxed)) {
                Verdict::Again => {}
                Verdict::Done => break,
                Verdict::Stop(reason) => {
                    stop = Some(reason);
                    break;
                }
            }
        }
        for row in my_rows.clone() {
            row_work[row].store(std::mem::take(&mut my_work[row]), Relaxed);
        }
        // Rank 0's own discs go straight to the scene; the others' come in the gather.
        if *rank == 0 && (*need_state || step == *steps || stop.is_some()) {
            binning::write_back(w, dst, keys.clone());
        }
        sync(&mut clock, Phase::WriteBack);
        if let Some(lead) = lead.as_deref_mut() {
            // SAFETY: observe phase: every other worker waits at the barrier below.
            unsafe { observe(ctx, lead, dst, step, &gov, stop) };
        }
        sync(&mut clock, Phase::Observe);
        clock.end_step();
        if p.abort.load(Relaxed) {
            break;
        }
    }
    clock.end_run();
    clock
}

/// Send the discs that left the strip to their new ranks and rebuild the moved set as
/// [arrivals from below | stayers | arrivals from above]. `first`: the moved set is in the
/// order the run starts from (id order, or a checkpoint's), not a cell order, so the rebuilt
/// set is put in that order too.
///
/// # Safety
/// Worker 0, while every other worker waits at a barrier.
unsafe fn migrate<R: Real>(ctx: &Ctx<R>, lead: &mut Lead, src: &DiscSet<R>, first: bool) {
    let (w, p) = (ctx.w, &ctx.pub_);
    let lay = w.lay;
    let me = lead.comm.rank;
    let own = p.own.load(Relaxed);
    let mut parts: Vec<Pack> = (0..lead.comm.size).map(|_| Pack::default()).collect();
    // The strip in rows of cells: a disc stays when its cell row is in `ys` (the common case,
    // decided without a division or a look-up of the owner).
    let (lo, hi) = (p.lo.load(Relaxed), p.hi.load(Relaxed));
    let ys = lo * lay.ky..hi * lay.ky;
    let mut kept = 0;
    // SAFETY: the whole function: this thread alone touches the world now.
    unsafe {
        // Stayers slide down over the holes the leavers left, a run at a time.
        let mut run_start = 0;
        let slide = |from: usize, to: usize, at: usize| {
            if from != at && to > from {
                src.x.slice_mut(0..to).copy_within(from..to, at);
                src.y.slice_mut(0..to).copy_within(from..to, at);
                src.v.slice_mut(0..to).copy_within(from..to, at);
                src.id.slice_mut(0..to).copy_within(from..to, at);
            }
        };
        for i in 0..own {
            let row = lay.grid.coord(src.y.get(i).to_f64());
            if ys.contains(&row) {
                continue;
            }
            let to = lead.strips.owner(row / lay.ky);
            if to == me {
                continue;
            }
            slide(run_start, i, kept);
            kept += i - run_start;
            run_start = i + 1;
            pack_disc(&mut parts[to], src, i);
        }
        slide(run_start, own, kept);
        kept += own - run_start;
        let parts: Vec<Vec<u8>> = parts.into_iter().map(|p| p.0).collect();
        let got = lead.comm.all_to_all(&parts);
        let count = |q: usize| got[q].len() / DISC_BYTES;
        let below: usize = (0..me).map(count).sum();
        let above: usize = (me + 1..lead.comm.size).map(count).sum();
        let fresh = kept != own || below + above > 0;
        if below > 0 {
            src.x.slice_mut(0..kept + below).copy_within(0..kept, below);
            src.y.slice_mut(0..kept + below).copy_within(0..kept, below);
            src.v.slice_mut(0..kept + below).copy_within(0..kept, below);
            src.id
                .slice_mut(0..kept + below)
                .copy_within(0..kept, below);
        }
        let mut at = 0;
        for (q, bytes) in got.iter().enumerate() {
            if q == me {
                at += kept;
                continue;
            }
            let mut u = Unpack::new(bytes);
            while !u.done() {
                unpack_disc(&mut u, src, at);
                at += 1;
            }
        }
        if first && fresh {
            // One process starts from that order, and each part above is in it, so the whole
            // set must be too before the in-cell sort ranks discs by their index.
            let start = |id: u32| ctx.start_rank.as_ref().map_or(id, |r| r[id as usize]);
            let mut by_id: Vec<(u32, u32, usize)> = (0..at)
                .map(|i| (start(src.id.get(i)), src.id.get(i), i))
                .collect();
            by_id.sort_unstable();
            let x: Vec<R> = by_id.iter().map(|&(_, _, i)| src.x.get(i)).collect();
            let y: Vec<R> = by_id.iter().map(|&(_, _, i)| src.y.get(i)).collect();
            let v: Vec<[R; 2]> = by_id.iter().map(|&(_, _, i)| src.v.get(i)).collect();
            for (k, &(_, id, _)) in by_id.iter().enumerate() {
                src.x.set(k, x[k]);
                src.y.set(k, y[k]);
                src.v.set(k, v[k]);
                src.id.set(k, id);
            }
        }
        p.own.store(at, Relaxed);
        p.fresh.store(fresh, Relaxed);
    }
}

/// The keys of the bottom row of cells of supercell `s`: the only cells of a supercell that a
/// unit of the supercell row below reaches (units pair border cells only). The halo holds
/// these cells alone, and the edge exchanges carry their discs alone.
fn edge_keys<R: Real>(w: &World<R>, s: usize) -> std::ops::Range<usize> {
    let kk = w.lay.group();
    s * kk..s * kk + w.lay.kx
}

/// Send the bottom cells of this strip's first row, sorted, to the rank below; append the
/// bottom cells of the row above the strip (sent by the rank above) after the strip's own
/// discs in `dst`, as its keys' only discs.
///
/// # Safety
/// Worker 0, while every other worker waits at a barrier, after the gather.
unsafe fn halo<R: Real>(ctx: &Ctx<R>, lead: &mut Lead, dst: &DiscSet<R>) {
    let (w, p) = (ctx.w, &ctx.pub_);
    let (sdx, kk) = (w.lay.sdx, w.lay.group());
    let per_row = kk * sdx;
    let (lo, hi) = (p.lo.load(Relaxed), p.hi.load(Relaxed));
    let me = lead.comm.rank;
    let (above, below) = (lead.strips.above(me), lead.strips.below(me));
    // SAFETY: the whole function: this thread alone touches the world now.
    unsafe {
        let mut down = Pack::default();
        if below.is_some() {
            let row = lo * sdx..(lo + 1) * sdx;
            for s in row.clone() {
                for k in edge_keys(w, s) {
                    down.u32(w.sorted_range(k..k + 1).len() as u32);
                }
            }
            for s in row {
                for i in w.sorted_range(edge_keys(w, s)) {
                    pack_disc(&mut down, dst, i);
                }
            }
        }
        let (from_above, _) = lead.comm.neighbours(above, below, &[], &down.0);
        let own = w.start.get(hi * per_row) as usize;
        if above.is_some() {
            let mut u = Unpack::new(&from_above);
            let mut at = own;
            for s in hi * sdx..(hi + 1) * sdx {
                let edge = edge_keys(w, s);
                for k in s * kk..(s + 1) * kk {
                    w.start.set(k, at as u32);
                    if edge.contains(&k) {
                        at += u.u32() as usize;
                    }
                }
            }
            w.start.set((hi + 1) * per_row, at as u32);
            for i in own..at {
                unpack_disc(&mut u, dst, i);
            }
            // Detection marks its own rows' supercells changed; the halo row's are marked here.
            for s in hi * sdx..(hi + 1) * sdx {
                w.changed[s].store(1, Relaxed);
            }
            w.row_changed[hi].store(1, Relaxed);
        }
    }
}

/// Velocities and stamps of the supercells of edge row `row` stamped at `from` or later (the
/// discs of their bottom cells: the only ones the other side holds).
///
/// # Safety
/// Worker 0, while no other thread touches the supercells of row `row`.
unsafe fn pack_changes<R: Real>(w: &World<R>, dst: &DiscSet<R>, row: usize, from: u32) -> Vec<u8> {
    let sdx = w.lay.sdx;
    let mut out = Pack::default();
    for sc in 0..sdx {
        let s = row * sdx + sc;
        let c = w.changed[s].load(Relaxed);
        if c >= from {
            out.u32(sc as u32);
            out.u32(c);
            // SAFETY: the caller's contract.
            for i in unsafe { w.sorted_range(edge_keys(w, s)) } {
                // SAFETY: the caller's contract: the edge rows are this thread's alone now.
                let [vx, vy] = unsafe { dst.v.get(i) };
                out.f64(vx.to_f64());
                out.f64(vy.to_f64());
            }
        }
    }
    out.0
}

/// Apply a neighbour's changes to edge row `row`.
///
/// # Safety
/// Worker 0, while no other thread touches the supercells of row `row`.
unsafe fn apply_changes<R: Real>(w: &World<R>, dst: &DiscSet<R>, row: usize, msg: &[u8]) {
    let sdx = w.lay.sdx;
    let mut u = Unpack::new(msg);
    while !u.done() {
        let s = row * sdx + u.index("supercell column", sdx);
        let c = u.u32();
        // SAFETY: the caller's contract.
        for i in unsafe { w.sorted_range(edge_keys(w, s)) } {
            let (vx, vy) = (u.f64(), u.f64());
            // SAFETY: the caller's contract: the halo rows are this thread's alone now.
            unsafe { dst.v.set(i, [R::from_f64(vx), R::from_f64(vy)]) };
        }
        w.changed[s].fetch_max(c, Relaxed);
        w.row_changed[row].fetch_max(c, Relaxed);
    }
}

/// After a group of sub-passes that began with stamp `from`, once the edge rows are done:
/// post to each neighbour what this rank changed in the row they share.
///
/// # Safety
/// Worker 0, while no other worker touches the edge rows (they run interior rows or wait).
unsafe fn post_edges<R: Real>(ctx: &Ctx<R>, lead: &mut Lead, dst: &DiscSet<R>, from: u32) {
    let (w, p) = (ctx.w, &ctx.pub_);
    let (lo, hi) = (p.lo.load(Relaxed), p.hi.load(Relaxed));
    let me = lead.comm.rank;
    let (above, below) = (lead.strips.above(me), lead.strips.below(me));
    // SAFETY: the whole function: the edge rows' supercells, and with them the halo cells
    // that `pack_changes` reads and `apply_changes` writes, are this thread's alone now.
    unsafe {
        let up = if above.is_some() {
            pack_changes(w, dst, hi, from)
        } else {
            Vec::new()
        };
        let down = if below.is_some() {
            pack_changes(w, dst, lo, from)
        } else {
            Vec::new()
        };
        lead.comm.post(above, below, &up, &down);
    }
}

/// Receive and apply what the neighbours posted for the previous group, before this rank's
/// edge rows run the next one.
///
/// # Safety
/// Worker 0, while no other worker touches the edge rows (they run interior rows or wait).
unsafe fn take_edges<R: Real>(ctx: &Ctx<R>, lead: &mut Lead, dst: &DiscSet<R>) {
    let (w, p) = (ctx.w, &ctx.pub_);
    let (lo, hi) = (p.lo.load(Relaxed), p.hi.load(Relaxed));
    let me = lead.comm.rank;
    let (above, below) = (lead.strips.above(me), lead.strips.below(me));
    let (from_above, from_below) = lead.comm.collect(above, below);
    // SAFETY: the whole function: the edge rows' supercells, and with them the halo cells
    // that `pack_changes` reads and `apply_changes` writes, are this thread's alone now.
    unsafe {
        if above.is_some() {
            apply_changes(w, dst, hi, &from_above);
        }
        if below.is_some() {
            apply_changes(w, dst, lo, &from_below);
        }
    }
}

/// The end of a step on worker 0: gather the state on rank 0 if it is needed, run the
/// observer there, agree on whether to go on, and move the strips if the balance drifted.
///
/// # Safety
/// Worker 0, while every other worker waits at a barrier; after the write-back.
unsafe fn observe<R: Real>(
    ctx: &Ctx<R>,
    lead: &mut Lead,
    dst: &DiscSet<R>,
    step: u64,
    gov: &PassGovernor,
    stop: Option<StopReason>,
) {
    let (w, p) = (ctx.w, &ctx.pub_);
    let me = lead.comm.rank;
    let own = p.own.load(Relaxed);
    let last = step == ctx.steps;
    let gathered = ctx.need_state || last || stop.is_some();
    if gathered {
        let mut mine = Pack::default();
        if me != 0 {
            for i in 0..own {
                // SAFETY: the function's contract.
                unsafe { pack_disc(&mut mine, dst, i) };
            }
        }
        if let Some(all) = lead.comm.gather(&mine.0) {
            // SAFETY: observe phase: no worker writes the scene now.
            for bytes in all.iter().skip(1) {
                let mut u = Unpack::new(bytes);
                while !u.done() {
                    let id = u.index("disc id", w.n);
                    let (x, y, vx, vy) = (u.f64(), u.f64(), u.f64(), u.f64());
                    // SAFETY: observe phase: the other workers wait at its barrier, so this
                    // thread alone writes the scene's columns.
                    unsafe {
                        w.x.set(id, x);
                        w.y.set(id, y);
                        w.vx.set(id, vx);
                        w.vy.set(id, vy);
                    }
                }
            }
        }
    }
    let mut unresolved = 0;
    let mut failed = None;
    if let Some(reason) = stop {
        let left = colliding_left(ctx, lead, dst);
        if ctx.cfg.on_cap == OnCap::Fail {
            failed = Some(Error::NonConvergence(gov.failure(step, reason, left)));
        }
        unresolved = left as u64;
    }
    // Rank 0 observes; its verdict (go on or stop) is every rank's.
    let mut verdict = vec![0u8];
    if let Some(e) = failed {
        lead.error = Some(e);
        verdict[0] = 1;
    } else if let Some(obs) = lead.obs.as_deref_mut() {
        let info = StepInfo {
            step,
            passes: gov.passes(),
            pairs: p.pairs.load(Relaxed),
            wall_discs: p.walls.load(Relaxed),
            collisions: gov.collisions(),
            unresolved,
            largest_group: 0,
            helped: 0,
            rebinned: p.sorted.load(Relaxed),
            impulses: Default::default(),
        };
        // SAFETY: observe phase: the scene is complete (when needed) and nobody writes it.
        let scene = unsafe { w.scene() };
        if let Err(e) = obs.after_step(scene, &info) {
            lead.error = Some(e);
            verdict[0] = 2;
        }
    }
    if let Some(plan) = &ctx.cfg.checkpoint
        && verdict[0] == 0
    {
        // An interrupt may reach only some ranks: any rank's is every rank's.
        let mut asked = vec![u8::from(crate::interrupt::requested())];
        lead.comm.max_u8(&mut asked);
        if plan.every.is_some_and(|k| step.is_multiple_of(k)) || asked[0] != 0 {
            // The global order: every rank's set, in rank order (strips follow key order).
            let mut ids = Pack::default();
            for i in 0..own {
                // SAFETY: the function's contract.
                ids.u32(unsafe { dst.id.get(i) });
            }
            if let Some(all) = lead.comm.gather(&ids.0) {
                let order: Vec<u32> = all
                    .iter()
                    .flat_map(|b| b.chunks_exact(4))
                    .map(|c| u32::from_le_bytes(c.try_into().expect("4 bytes")))
                    .collect();
                // SAFETY: observe phase: the gathered scene is complete and nobody writes it.
                let scene = unsafe { w.scene() };
                let tol = w.tol.to_f64();
                if let Err(e) = crate::format::checkpoint::write_checkpoint(
                    &plan.path,
                    scene,
                    step,
                    &order,
                    tol,
                    ctx.cfg.precision,
                    Default::default(),
                ) {
                    lead.error = Some(e);
                    verdict[0] = 2;
                }
            }
            if asked[0] != 0 && verdict[0] == 0 {
                let e = super::step::checkpoint_done(plan, step);
                lead.error = Some(e);
                verdict[0] = 1;
            }
        }
    }
    lead.comm.max_u8(&mut verdict);
    if verdict[0] == 2 && lead.error.is_none() {
        lead.error = Some(Error::Rank {
            code: 1,
            msg: "rank 0 could not record a step (see its message); every rank stops".into(),
        });
    }
    if verdict[0] != 0 {
        p.abort.store(true, Relaxed);
        return;
    }
    if !last
        && lead.policy.mode == StripMode::Balance
        && step.is_multiple_of(lead.policy.every.max(1))
    {
        rebalance(ctx, lead);
    }
}

/// Count the discs still colliding after a step that stopped early, as one process would:
/// rank 0 gathers every strip's pairs (by id) and counts them on the gathered state.
fn colliding_left<R: Real>(ctx: &Ctx<R>, lead: &mut Lead, dst: &DiscSet<R>) -> usize {
    let (w, p) = (ctx.w, &ctx.pub_);
    let (lo, hi) = (p.lo.load(Relaxed), p.hi.load(Relaxed));
    let mut mine = Pack::default();
    // SAFETY: observe phase: the arenas and the set are only read.
    unsafe {
        for arena in w.rows.slice(lo..hi) {
            for pair in &arena.pairs {
                mine.u32(dst.id.get(pair.a as usize));
                mine.u32(dst.id.get(pair.b as usize));
            }
        }
    }
    let count = lead.comm.gather(&mine.0).map(|all| {
        let pairs = all.iter().flat_map(|b| {
            b.chunks_exact(8).map(|c| {
                (
                    u32::from_le_bytes(c[..4].try_into().expect("4 bytes")),
                    u32::from_le_bytes(c[4..].try_into().expect("4 bytes")),
                )
            })
        });
        // SAFETY: observe phase: the gathered scene is complete and nobody writes it.
        let scene = unsafe { w.scene() };
        super::colliding_discs(scene, pairs.collect::<Vec<_>>().into_iter(), w.tol.to_f64())
    });
    let mut v = [count.unwrap_or(0) as u64];
    lead.comm.sum(&mut v);
    v[0] as usize
}

/// Move the cuts if the strips' loads drifted apart (LAMMPS's `balance shift`): every rank
/// sums the same row loads and takes the same decision.
fn rebalance<R: Real>(ctx: &Ctx<R>, lead: &mut Lead) {
    let (w, p) = (ctx.w, &ctx.pub_);
    let lay = w.lay;
    let per_row = lay.group() * lay.sdx;
    let (lo, hi) = (p.lo.load(Relaxed), p.hi.load(Relaxed));
    let mut load = vec![0u64; lay.sdy];
    for (row, slot) in load.iter_mut().enumerate().take(hi).skip(lo) {
        // SAFETY: observe phase: `start` is stable until the next prefix phase.
        let discs = unsafe { w.sorted_range(row * per_row..(row + 1) * per_row) }.len() as u64;
        *slot = discs + ctx.row_work[row].load(Relaxed);
    }
    lead.comm.sum(&mut load);
    let now = lead.strips.imbalance(&load);
    lead.imbalance.0 += now;
    lead.imbalance.1 += 1;
    if now <= lead.policy.threshold {
        return;
    }
    let next = Strips::by_load(&load, lead.comm.size);
    if next.imbalance(&load) < now && next != lead.strips {
        lead.strips = next;
        lead.rebalanced += 1;
        let me = lead.comm.rank;
        let rows = lead.strips.rows(me);
        p.lo.store(rows.start, Relaxed);
        p.hi.store(rows.end, Relaxed);
        p.above.store(lead.strips.above(me).is_some(), Relaxed);
        p.below.store(lead.strips.below(me).is_some(), Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::Unpack;

    #[test]
    fn indices_from_a_message_are_checked_in_every_build() {
        let msg: Vec<u8> = [3u32, 9].iter().flat_map(|v| v.to_le_bytes()).collect();
        let mut u = Unpack::new(&msg);
        assert_eq!(u.index("disc id", 4), 3);
        let past = std::panic::catch_unwind(move || u.index("disc id", 9));
        let err = past.expect_err("9 is past 9 discs");
        let text = err.downcast_ref::<String>().cloned().unwrap_or_default();
        assert!(text.contains("disc id 9, past the 9"), "{text}");
    }
}
