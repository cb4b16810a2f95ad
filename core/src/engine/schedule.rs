//! What the drivers share around the one step (`engine::step::run_step`, which every
//! parallel driver runs through its `Executor`): the run's [`Setup`], the resolution's sub-pass
//! [`groups`] and the verdict at a pass's end ([`pass_end`]), and the end of a step on one
//! thread ([`Lead::finish_step`]: the observer, a step that did not converge, the
//! checkpoint). The executors are the pinned team's (barriers and neighbour counters), the
//! rayon pool's (a join per phase) and an MPI rank's (a pinned team whose hooks exchange
//! migrants, halos and edge rows, and sum the counters over the ranks); the reference
//! engine keeps its own serial loop as the yardstick, and the exact engine its event loop.

use super::{
    OnCap, PassGovernor, RunConfig, StepInfo, StepObserver, StopReason, Verdict, colliding_discs,
};
use crate::engine::stats::StepRecord;
use crate::error::{Error, Result};
use crate::kernels::resolve::{Strategy, runs_on};
use crate::physics::real::Real;
use crate::physics::scene::Scene;
use crate::state::config::Sweep;
use crate::state::layout::Layout;
use crate::state::start::Start;
use crate::state::world::{Buffers, World};
use std::sync::atomic::Ordering::Relaxed;

/// What every driver builds before its first step: the layout of cells and supercells, the
/// buffers (with `chunks` slots for per-chunk sums: workers, or rayon's chunks), the engine's
/// tolerance, and the scene's step count. [`Setup::world`] then lends them to a [`World`].
pub struct Setup<R: Real> {
    /// Cells, supercells and keys of the scene.
    pub lay: Layout,
    buf: Buffers<R>,
    tol: f64,
    /// Steps of the run (the scene's `S`).
    pub steps: u64,
}

impl<R: Real> Setup<R> {
    /// The setup of `scene` under `cfg` from `start`, or why the scene cannot be laid out.
    pub fn new(scene: &Scene, cfg: &RunConfig, start: &Start, chunks: usize) -> Result<Self> {
        let lay = Layout::starting(scene, cfg, start)?;
        Ok(Setup {
            buf: Buffers::new(scene.n(), &lay, chunks),
            tol: start.tolerance::<R>(cfg, scene),
            steps: scene.steps,
            lay,
        })
    }

    /// The setup of a distributed rank's run: a box of side `l` with `n` discs of radius
    /// `r` for `steps` steps, resolved with tolerance `tol` (no skin: the strips detect afresh).
    /// The disc buffers are sized for `n` discs of address space; a rank writes only the slots
    /// of the discs it holds, so only their pages are ever in memory (`notes/mpi.md`).
    #[cfg_attr(not(feature = "mpi"), allow(dead_code))]
    pub fn of_box(
        (l, r, n, steps): (f64, f64, usize, u64),
        tol: f64,
        cfg: &RunConfig,
        chunks: usize,
    ) -> Result<Self> {
        let lay = Layout::of_box(l, r, n, 0.0, cfg)?;
        Ok(Setup {
            buf: Buffers::new(n, &lay, chunks),
            tol,
            steps,
            lay,
        })
    }

    /// The world of a distributed rank: [`World::over`] `scene` (its box, and on rank 0 the
    /// whole state when an observer needs it), for `n` discs, with set 0 left to the caller.
    pub fn world_over<'s>(
        &'s mut self,
        scene: &'s mut Scene,
        n: usize,
        cfg: &RunConfig,
        start: &Start,
    ) -> (World<'s, R>, Box<dyn Strategy<R>>) {
        self.buf.keep_origin(n, cfg);
        let strategy = crate::kernels::resolve::make::<R>(cfg, n);
        (
            World::over(scene, n, &mut self.buf, &self.lay, cfg, start, self.tol),
            strategy,
        )
    }

    /// The world over `scene` with set 0 not yet filled, for a team whose workers each fill
    /// their own block ([`World::fill_first`]), and the strategy of `cfg`.
    pub fn world_unfilled<'s>(
        &'s mut self,
        scene: &'s mut Scene,
        cfg: &RunConfig,
        start: &Start,
    ) -> (World<'s, R>, Box<dyn Strategy<R>>) {
        let n = scene.n();
        self.world_over(scene, n, cfg, start)
    }

    /// The world over `scene` (copied into the first step's set, in `start`'s order) and the
    /// strategy of `cfg`.
    pub fn world<'s>(
        &'s mut self,
        scene: &'s mut Scene,
        cfg: &RunConfig,
        start: &Start,
    ) -> (World<'s, R>, Box<dyn Strategy<R>>) {
        let strategy = crate::kernels::resolve::make::<R>(cfg, scene.n());
        self.buf.keep_origin(scene.n(), cfg);
        (
            World::new(scene, &mut self.buf, &self.lay, cfg, start, self.tol),
            strategy,
        )
    }
}

/// How a step's resolution ended, as every worker saw it.
pub struct StepEnd<'g> {
    /// The step's governor (passes, collisions).
    pub gov: &'g PassGovernor,
    /// Why it stopped early, if it did.
    pub stop: Option<StopReason>,
    /// Candidates examined in all passes.
    pub examined: u64,
    /// The strategy's report.
    pub note: crate::kernels::resolve::StepNote,
    /// The disc set holding this step's order.
    pub set: usize,
    /// Whether the step sorted the discs (false: it reused the previous step's binning).
    pub sorted: bool,
}

/// What the lead keeps across steps.
pub struct Lead<'o> {
    /// Receives every step.
    pub obs: &'o mut dyn StepObserver,
    /// Per-step records (only with `--stats`).
    pub records: Vec<StepRecord>,
    /// The error that stopped the run.
    pub error: Option<Error>,
    /// Steps run at each team size (`team_steps[k - 1]`; pinned engine, else empty).
    pub team_steps: Vec<u64>,
}

/// The sub-pass groups of pass `pass`: ranges `i..j` of sub-passes, in run order, whose tasks
/// a worker runs back to back with nothing in between (the strategy says a sub-pass's units
/// stay inside the task that ran them in the one before: [`runs_on`]). A driver syncs its
/// workers after each group. Without `fuse` (a worker's tasks change from sub-pass to
/// sub-pass, as under self-scheduling), every sub-pass is a group of its own.
pub fn groups<'s, R: Real>(
    strategy: &'s dyn Strategy<R>,
    w: &'s World<R>,
    sweep: Sweep,
    pass: usize,
    fuse: bool,
) -> impl Iterator<Item = std::ops::Range<usize>> + 's {
    let subs = strategy.subpasses();
    let mut i = 0;
    std::iter::from_fn(move || {
        if i >= subs {
            return None;
        }
        let mut j = i + 1;
        while fuse && runs_on(strategy, w, sweep, pass, j - 1, subs) {
            j += 1;
        }
        let group = i..j;
        i = j;
        Some(group)
    })
}

/// After a pass of a parallel driver: None to run another, or Some with why the step stopped
/// early (None inside: it converged). The strategy's own stop comes before the governor's.
pub fn pass_end<R: Real>(
    strategy: &dyn Strategy<R>,
    gov: &mut PassGovernor,
    hits: u64,
) -> Option<Option<StopReason>> {
    let verdict = match strategy.stopped() {
        Some(reason) => Verdict::Stop(reason),
        None => gov.after_pass(hits),
    };
    match verdict {
        Verdict::Again => None,
        Verdict::Done => Some(None),
        Verdict::Stop(reason) => Some(Some(reason)),
    }
}

/// A step that stopped early for `reason` with `left` discs still colliding: under `--on-cap
/// fail` the run's error, else the count the step reports as unresolved. The rule of every
/// driver (the MPI lead counts `left` over all ranks first).
pub fn stopped_early(
    cfg: &RunConfig,
    gov: &PassGovernor,
    step: u64,
    reason: StopReason,
    left: usize,
) -> Result<u64> {
    match cfg.on_cap {
        OnCap::Fail => Err(Error::NonConvergence(gov.failure(step, reason, left))),
        OnCap::Continue => Ok(left as u64),
    }
}

/// What every lead (the pinned team's, rayon's, rank 0's) does with a finished step once it
/// has the step's figures: under `--stats` (`stats` given: candidates examined over the whole
/// step, the energy and largest speed after it) the step's record into `records`, then the
/// observer's call on `scene`.
pub fn record_step(
    records: &mut Vec<StepRecord>,
    obs: &mut dyn StepObserver,
    scene: &Scene,
    info: &StepInfo,
    stats: Option<(u64, f64, f64)>,
) -> Result<()> {
    if let Some((examined, energy, max_speed)) = stats {
        records.push(StepRecord {
            step: info.step,
            passes: info.passes,
            pairs: info.pairs,
            collisions: info.collisions,
            examined,
            energy,
            max_speed,
        });
    }
    obs.after_step(scene, info)
}

/// Write the checkpoint of `plan` after `step`; an interrupt that asked for it then ends the
/// run (as an error, so every driver stops the same way).
pub fn checkpoint(
    plan: &crate::state::config::CheckpointPlan,
    scene: &crate::physics::scene::Scene,
    step: u64,
    order: &[u32],
    tolerance: f64,
    precision: crate::physics::real::Precision,
    binned: crate::format::checkpoint::Binned,
) -> Result<()> {
    crate::format::checkpoint::write_checkpoint(
        &plan.path,
        plan.engine,
        scene,
        step,
        order,
        tolerance,
        precision,
        binned,
    )?;
    if crate::interrupt::requested() {
        return Err(checkpoint_done(plan, step));
    }
    Ok(())
}

/// Whether `obs` needs the state in id order after every step of a run on `w`: not for the
/// observables' kinetic sums where the workers add them (`World::kinetic_every`).
pub fn needs_state<R: Real>(obs: &dyn StepObserver, w: &World<R>) -> bool {
    if w.kinetic_every > 0 {
        obs.needs_state_beside_kinetic()
    } else {
        obs.needs_state()
    }
}

/// The error that ends a run interrupted after its checkpoint of `step` was written.
pub fn checkpoint_done(plan: &crate::state::config::CheckpointPlan, step: u64) -> Error {
    Error::Interrupted(format!(
        "the state after step {step} is in {} (continue with `collide run {}`)",
        plan.path.display(),
        plan.path.display()
    ))
}

impl Lead<'_> {
    /// Finish step `step`. Must run while no worker writes the scene or the arenas (after the
    /// write-back barrier). Sets `w.ctl.abort` if the run must stop.
    ///
    /// # Safety
    /// Observe phase, on one thread only, with every other worker waiting at a barrier.
    pub unsafe fn finish_step<R: Real>(
        &mut self,
        w: &World<R>,
        cfg: &RunConfig,
        step: u64,
        end: StepEnd,
    ) {
        let StepEnd {
            gov,
            stop,
            examined,
            note,
            set,
            sorted,
        } = end;
        // SAFETY: observe phase; see the function's contract.
        let scene = unsafe { w.scene() };
        // SAFETY: observe phase: the arenas' pair and wall lists are written only in
        // detection, and their flags (`clean`, `row_clean`, `sparse`) in resolution; both are
        // over, and every other worker waits at the barrier after this call (the contract).
        let rows = unsafe { w.rows.slice(0..w.rows.len()) };
        let pairs: u64 = rows.iter().map(|a| a.pairs.len() as u64).sum();
        let walls: u64 = rows.iter().map(|a| a.walls.len() as u64).sum();
        let mut unresolved = 0;
        if let Some(reason) = stop {
            // SAFETY: the sorted set is only read after resolution; the ids are its own.
            let order = unsafe { w.set(set).id.slice(0..w.n) };
            let ids = rows
                .iter()
                .flat_map(|a| a.pairs.iter())
                .map(|p| (order[p.a as usize], order[p.b as usize]));
            let left = colliding_discs(scene, ids, w.tol.to_f64());
            match stopped_early(cfg, gov, step, reason, left) {
                Ok(count) => unresolved = count,
                Err(e) => {
                    self.fail(w, e);
                    return;
                }
            }
        }
        let info = StepInfo {
            step,
            passes: gov.passes(),
            pairs,
            wall_discs: walls,
            collisions: gov.collisions(),
            unresolved,
            largest_group: note.largest_group,
            helped: w.ctl.helped.load(Relaxed),
            rebinned: sorted,
            impulses: w.ctl.take_impulses(w.observe),
            kinetic: w.kinetic_due(step).then(|| w.ctl.take_kinetic()),
        };
        let stats = cfg.stats.then(|| {
            let energy = w.ctl.energy.take().value();
            (examined, energy, w.ctl.max_speed.load(Relaxed))
        });
        if let Err(e) = record_step(&mut self.records, self.obs, scene, &info, stats) {
            self.fail(w, e);
            return;
        }
        if let Some(plan) = cfg.checkpoint.as_ref().filter(|p| p.due(step)) {
            // SAFETY: the order of this step's set is only read after resolution.
            let order = unsafe { w.set(set).id.slice(0..w.n) };
            // The binning is part of the state under a skin: the homes, in the order's order.
            let home: Vec<[f64; 2]> = if w.skin > 0.0 {
                // SAFETY: the homes are written only in the gather phase, long over.
                let home = unsafe { w.home.slice(0..w.n) };
                home.iter()
                    .map(|&[x, y]| [x.to_f64(), y.to_f64()])
                    .collect()
            } else {
                Vec::new()
            };
            let binned = crate::format::checkpoint::Binned {
                skin: w.skin,
                home: &home,
            };
            let tol = w.tol.to_f64();
            if let Err(e) = checkpoint(plan, scene, step, order, tol, cfg.precision, binned) {
                self.fail(w, e);
            }
        }
    }

    fn fail<R: Real>(&mut self, w: &World<R>, e: Error) {
        self.error = Some(e);
        w.ctl.abort.store(true, Relaxed);
    }

    /// The run's result.
    pub fn result(&mut self) -> Result<()> {
        match self.error.take() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}
