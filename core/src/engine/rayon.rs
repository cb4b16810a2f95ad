//! The rayon baseline: the same step as the pinned engine (`engine::step`), run by an executor
//! of rayon's fork-join parallel iterators instead of a pinned team and barriers. It gives the
//! bit-identical result (the schedule, not the executor, fixes the order of resolution), so
//! the benchmark compares executors alone.

use super::schedule::{Lead, Setup, StepEnd};
use super::step::{Driver, Executor, StepIn, StepOut, Subpass, drive, run_step};
use super::{Engine, RunConfig, RunStats, StepObserver};
use crate::engine::stats::{Phase, PhaseReport};
use crate::error::{Error, Result};
use crate::kernels::resolve::{Strategy, SubpassWork, WorkSum};
use crate::physics::real::{Precision, Real};
use crate::physics::scene::Scene;
use crate::state::world::{DiscSet, Order, World};
use crate::team::block;
use rayon::prelude::*;
use std::ops::Range;
use std::sync::atomic::Ordering::Relaxed;

/// See the module documentation.
pub struct RayonEngine {
    cfg: RunConfig,
    start: crate::state::start::Start,
}

impl RayonEngine {
    /// An engine with these settings (pinning is rayon's business and is ignored).
    pub fn new(cfg: RunConfig, start: crate::state::start::Start) -> Self {
        RayonEngine { cfg, start }
    }
}

impl Engine for RayonEngine {
    fn run(&mut self, scene: &mut Scene, obs: &mut dyn StepObserver) -> Result<RunStats> {
        match self.cfg.precision {
            Precision::F64 => self.run_in::<f64>(scene, obs),
            Precision::F32 => self.run_in::<f32>(scene, obs),
        }
    }
}

impl RayonEngine {
    /// The run, storing and computing in `R`.
    fn run_in<R: Real>(&self, scene: &mut Scene, obs: &mut dyn StepObserver) -> Result<RunStats> {
        let cfg = &self.cfg;
        let threads = cfg.threads.max(1);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| Error::Usage(format!("cannot start {threads} rayon threads: {e}")))?;
        // Several chunks per thread let rayon balance; the chunking never changes the result.
        let chunks = 4 * threads;
        let mut setup = Setup::<R>::new(scene, cfg, &self.start, chunks)?;
        let steps = setup.steps;
        let (w, strategy) = setup.world(scene, cfg, &self.start);
        // A checkpoint is written from the state in id order, so it needs the write-back; the
        // observables do not where the workers add their kinetic sums.
        let need_state =
            crate::engine::schedule::needs_state(&*obs, &w) || cfg.checkpoint.is_some();
        let lead = Lead {
            obs,
            records: Vec::new(),
            error: None,
            team_steps: Vec::new(),
        };
        let mut steps = PoolSteps {
            pool: &pool,
            w: &w,
            strategy: &*strategy,
            cfg,
            chunks,
            need_state,
            lead,
            next: self.start.first_step(),
            last: steps,
            order: Order::default(),
        };
        drive(&mut steps);
        let mut lead = steps.lead;
        lead.result()?;
        let phases = cfg
            .stats
            .then(|| PhaseReport::merge(&[], std::mem::take(&mut lead.records)));
        Ok(RunStats {
            phases,
            pinned_to: Vec::new(),
            pin_plan: Vec::new(),
            tasks: Vec::new(),
            skin: w.skin,
            ..RunStats::default()
        })
    }
}

/// The rayon engine's steps ([`super::step::Driver`]): `next..=last` in turn, each one
/// fork-join region on the pool; the observer runs outside it, on this thread.
struct PoolSteps<'x, 'o, R: Real> {
    pool: &'x rayon::ThreadPool,
    w: &'x World<'x, R>,
    strategy: &'x dyn Strategy<R>,
    cfg: &'x RunConfig,
    chunks: usize,
    need_state: bool,
    lead: Lead<'o>,
    next: u64,
    last: u64,
    order: Order,
}

impl<R: Real> Driver for PoolSteps<'_, '_, R> {
    fn next(&mut self) -> Option<(u64, Order)> {
        (self.next <= self.last).then_some((self.next, self.order))
    }

    fn run(&mut self, step: u64, order: Order) -> Option<StepOut> {
        let (w, strategy, cfg, chunks) = (self.w, self.strategy, self.cfg, self.chunks);
        let write_back = self.need_state || step == self.last;
        // SAFETY: this thread owns the world between steps and runs one step at a time on
        // it; the observer reads it only after `install` returns, and the order is advanced
        // by each step's outcome (`drive`).
        self.pool.install(|| unsafe {
            step_on_pool(w, strategy, cfg, (step, order), chunks, write_back)
        })
    }

    fn end(&mut self, step: u64, out: StepOut, order: Order) -> bool {
        let w = self.w;
        // SAFETY: no task is running; this thread is the only one touching the world.
        unsafe {
            self.lead.finish_step(
                w,
                self.cfg,
                step,
                StepEnd {
                    gov: &out.gov,
                    stop: out.stop,
                    examined: w.ctl.examined.load(Relaxed),
                    note: self.strategy.note(),
                    set: order.moved(),
                    sorted: out.sorted,
                },
            )
        };
        (self.next, self.order) = (step + 1, order);
        !w.ctl.abort.load(Relaxed)
    }

    fn too_dense(&mut self, step: u64) {
        self.lead.error = Some(super::too_dense(step, self.w.max_pairs));
    }
}

/// The rayon executor of one step ([`run_step`]): one caller, the thread that installed the
/// pool, which runs each phase's pieces as parallel iterators; every phase has joined by the
/// time `each` returns, so there is nothing to wait for at a sync.
struct Pool<'s, R: Real> {
    w: &'s World<'s, R>,
    /// Pieces of each streaming phase (several per thread, so rayon can balance them).
    chunks: usize,
    /// Whether the pool has one thread.
    alone: bool,
    /// Whether the step writes the state back whatever happens (the observer needs it, or it
    /// is the last step).
    write_back: bool,
}

// SAFETY: the one caller runs every piece, row and task itself, each once, through parallel
// iterators that have joined when a call returns: every phase is over before the next starts.
// Within a group, a task runs its sub-passes back to back, which the step allows only where
// the strategy keeps a task's units inside it (`groups` with `fuse`).
unsafe impl<R: Real> Executor<R> for Pool<'_, R> {
    fn pieces(&self) -> usize {
        self.chunks
    }

    fn mine(&self) -> Range<usize> {
        0..self.chunks
    }

    fn alone(&self) -> bool {
        self.alone
    }

    fn disc_bounds(&self) -> Vec<usize> {
        (0..=self.chunks)
            .map(|c| block(self.w.n, self.chunks, c).start)
            .collect()
    }

    fn key_bounds(&self) -> Vec<usize> {
        let keys = self.w.lay.keys();
        (0..=self.chunks)
            .map(|c| block(keys, self.chunks, c).start)
            .collect()
    }

    fn lead(&self) -> bool {
        true
    }

    fn each<T: Send, F: Fn(usize) -> T + Sync + Send>(&mut self, f: F) -> Vec<T> {
        (0..self.chunks).into_par_iter().map(f).collect()
    }

    fn sync(&mut self, _phase: Phase) {}

    fn scan(&mut self, totals: Vec<u64>) -> Vec<u64> {
        let mut acc = 0;
        totals
            .iter()
            .map(|t| {
                let base = acc;
                acc += t;
                base
            })
            .collect()
    }

    fn begin(&mut self, _step: u64) {}

    fn rows<F: Fn(usize) -> u64 + Sync + Send>(&mut self, f: F) -> u64 {
        (0..self.w.lay.sdy).into_par_iter().map(f).sum()
    }

    fn detected(&mut self, candidates: u64) -> Option<u64> {
        (!self.w.ctl.too_dense.load(Relaxed)).then_some(candidates)
    }

    fn fuses(&self) -> bool {
        true
    }

    fn run_group<F: Fn(&Subpass, usize) -> SubpassWork + Sync + Send>(
        &mut self,
        _pass: usize,
        subs: &[Subpass],
        _dst: &DiscSet<R>,
        run: F,
        done: &mut WorkSum,
    ) {
        // A group's sub-passes run back to back inside one task, with no join between them.
        // Each task's work is added exactly (`WorkSum`), so rayon's splitting of the range
        // and the order of its joins change no bit of the step's impulses.
        let group = (0..subs[0].tasks)
            .into_par_iter()
            .fold(WorkSum::default, |mut acc, task| {
                for s in subs {
                    acc += run(s, task);
                }
                acc
            })
            .reduce(WorkSum::default, |mut a, b| {
                a += &b;
                a
            });
        *done += &group;
    }

    fn end_group(&mut self, _pass: usize, _last: bool, _hits: u64) {}

    fn pass_total(&mut self, _pass: usize, hits: u64, _dst: &DiscSet<R>) -> u64 {
        hits
    }

    fn writes_back(&self, stopped: bool) -> bool {
        self.write_back || stopped
    }
}

/// One step of the schedule on the current rayon pool (`chunks` pieces per streaming phase),
/// the set holding the current order being `order`'s, writing the state back when
/// `write_back` (or the step stopped early). None if the step was too dense; the caller
/// advances its [`Order`] by the step's `sorted`.
///
/// # Safety
/// The caller owns `w` for the step: no other thread runs a step on it or reads its sets,
/// its scene or its buffers until this returns (the step's tasks write them through shared
/// references, kept apart only by the step's own phases), and `order` is the order the last
/// step on `w` left.
unsafe fn step_on_pool<R: Real>(
    w: &World<R>,
    strategy: &dyn crate::kernels::resolve::Strategy<R>,
    cfg: &RunConfig,
    (step, order): (u64, Order),
    chunks: usize,
    write_back: bool,
) -> Option<StepOut> {
    let mut pool = Pool {
        w,
        chunks,
        alone: rayon::current_num_threads() == 1,
        write_back,
    };
    let input = StepIn {
        w,
        strategy,
        cfg,
        step,
        order,
    };
    run_step(&mut pool, &input)
}
