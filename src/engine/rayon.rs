//! The rayon baseline: the same phases, kernels and schedule as the pinned engine, driven by
//! rayon's fork-join parallel iterators instead of a pinned team and barriers. It gives the
//! bit-identical result (the schedule, not the executor, fixes the order of resolution), so
//! the benchmark compares executors alone.

use super::schedule::{Lead, Setup, StepEnd, groups, pass_end};
use super::{Engine, PassGovernor, RunConfig, RunStats, StepObserver};
use crate::binning;
use crate::detect::detect;
use crate::error::{Error, Result};
use crate::real::{Precision, Real};
use crate::resolve::{SubpassWork, subpass_stamp};
use crate::scene::Scene;
use crate::stats::PhaseReport;
use crate::team::block;
use crate::world::{Order, World};
use rayon::prelude::*;
use std::sync::atomic::Ordering::Relaxed;

/// See the module documentation.
pub struct RayonEngine {
    cfg: RunConfig,
    start: crate::config::Start,
}

impl RayonEngine {
    /// An engine with these settings (pinning is rayon's business and is ignored).
    pub fn new(cfg: RunConfig, start: crate::config::Start) -> Self {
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
        // A checkpoint is written from the state in id order, so it needs the write-back.
        let need_state = obs.needs_state() || cfg.checkpoint.is_some();
        let mut lead = Lead {
            obs,
            records: Vec::new(),
            error: None,
            team_steps: Vec::new(),
        };
        let strategy = &*strategy;
        let mut order = Order::default();
        for step in self.start.first_step()..=steps {
            // One fork-join region per step; the observer runs outside it, on this thread.
            let outcome = pool.install(|| {
                step_on_pool(
                    &w,
                    strategy,
                    cfg,
                    step,
                    order,
                    chunks,
                    need_state || step == steps,
                )
            });
            let Some(PoolStep {
                gov,
                stop,
                examined,
                sorted,
            }) = outcome
            else {
                lead.error = Some(super::too_dense(step, w.max_pairs));
                break;
            };
            order.advance(sorted);
            // SAFETY: no task is running; this thread is the only one touching the world.
            unsafe {
                lead.finish_step(
                    &w,
                    cfg,
                    step,
                    StepEnd {
                        gov: &gov,
                        stop,
                        examined,
                        note: strategy.note(),
                        set: order.moved(),
                        sorted,
                    },
                )
            };
            if w.ctl.abort.load(Relaxed) {
                break;
            }
        }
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

/// What one step on the pool ends with, for the lead's bookkeeping.
pub struct PoolStep {
    /// The pass governor after the step's passes (how many ran, and why they stopped).
    pub gov: PassGovernor,
    /// Why the step stopped early, if it did.
    pub stop: Option<super::StopReason>,
    /// Candidates examined in all passes.
    pub examined: u64,
    /// Whether the step sorted the discs (false: it reused the previous step's binning).
    pub sorted: bool,
}

/// One step of the schedule on the current rayon pool (`chunks` tasks per streaming phase),
/// the set holding the current order being `order`'s: move, bin, detect, resolve, and the
/// write-back when `write_back` (or the step stopped early). None if the step was too dense;
/// the caller advances its [`Order`] by the step's `sorted`.
pub fn step_on_pool<R: Real>(
    w: &World<R>,
    strategy: &dyn crate::resolve::Strategy<R>,
    cfg: &RunConfig,
    step: u64,
    order: Order,
    chunks: usize,
    write_back: bool,
) -> Option<PoolStep> {
    let threads = rayon::current_num_threads();
    let (n, nkeys, sd) = (w.n, w.lay.keys(), w.lay.sdy);
    w.begin_step(step);
    let src = w.set(order.moved());
    // The pinned engine's counting, by chunk (see `binning::Counting`).
    let counting: Vec<_> = (0..chunks)
        // SAFETY: before the move: `cell_key` is written in the gather.
        .map(|c| unsafe {
            binning::counting(w, |j| block(n, chunks, j).start, c, chunks, threads == 1)
        })
        .collect();
    (0..chunks).into_par_iter().for_each(|c| {
        binning::move_step(w, src, block(n, chunks, c), step, &counting[c]);
    });
    let sorted = binning::must_sort(w, step);
    binning::reset_moved(w, step);
    let dst = w.set(order.resolved(sorted));
    (0..chunks).into_par_iter().for_each(|c| {
        binning::count_deferred(w, src, block(n, chunks, c), step, threads == 1, sorted);
    });
    if sorted {
        let parts: Vec<(std::ops::Range<usize>, u64)> = (0..chunks)
            .into_par_iter()
            .map(|c| {
                let starts = |j| block(n, chunks, j).start;
                binning::prefix_part(w, &counting[c], starts, chunks, block(nkeys, chunks, c))
            })
            .collect();
        let mut base = vec![0u64; chunks];
        for c in 1..chunks {
            base[c] = base[c - 1] + parts[c - 1].1;
        }
        (0..chunks).into_par_iter().for_each(|c| {
            binning::write_starts(
                w,
                parts[c].0.clone(),
                base[c],
                (c == chunks - 1).then_some(nkeys),
            )
        });
        (0..chunks)
            .into_par_iter()
            .for_each(|c| binning::scatter(w, block(n, chunks, c)));
        (0..chunks)
            .into_par_iter()
            .for_each(|c| binning::sort_and_gather(w, src, dst, block(nkeys, chunks, c)));
    } else {
        (0..chunks)
            .into_par_iter()
            .for_each(|c| binning::clear_counts(w, block(nkeys, chunks, c)));
    }
    let rebinned = binning::relists(w, step, sorted);
    // SAFETY: detection phase: each row is detected by exactly one task.
    let cand: u64 = (0..sd)
        .into_par_iter()
        .map(|row| unsafe {
            let c = detect(w, dst, row, rebinned);
            strategy.after_detect(w, dst, row..row + 1);
            c
        })
        .sum();
    if w.ctl.too_dense.load(Relaxed) {
        return None;
    }
    if strategy.has_prepare() {
        // SAFETY: no task is running; this thread alone touches the world.
        unsafe { strategy.prepare(w, dst) };
    }
    let mut gov = PassGovernor::new(cfg, cand);
    let mut stop = None;
    let mut examined = 0;
    for pass in 0usize.. {
        let mut hits = 0;
        let subs = strategy.subpasses();
        // A group's sub-passes run back to back inside one task, with no join between them.
        for group in groups(strategy, w, cfg.sweep, pass, true) {
            let tasks = strategy.tasks(w, cfg.sweep.order(pass, group.start, subs).0);
            let work = (0..tasks)
                .into_par_iter()
                .map(|task| {
                    group
                        .clone()
                        .map(|k| {
                            let (sub, backward) = cfg.sweep.order(pass, k, subs);
                            let stamp = subpass_stamp(pass, k, subs);
                            // SAFETY: resolve phase: each row is run by one task;
                            // the strategy makes the units of one sub-pass disjoint
                            // across rows, and those of a task-local group disjoint
                            // across tasks.
                            unsafe { strategy.run_task(w, dst, sub, task, stamp, backward) }
                        })
                        .fold(SubpassWork::default(), |a, b| a + b)
                })
                .reduce(SubpassWork::default, |a, b| a + b);
            hits += work.hits;
            examined += work.examined;
            if w.observe {
                w.ctl.add_impulses(&work.imp);
            }
        }
        if let Some(end) = pass_end(strategy, &mut gov, hits) {
            stop = end;
            break;
        }
    }
    if write_back || stop.is_some() {
        (0..chunks)
            .into_par_iter()
            .for_each(|c| binning::write_back(w, dst, block(nkeys, chunks, c)));
    }
    if cfg.stats {
        let (e, vmax) = (0..chunks)
            .into_par_iter()
            .map(|c| binning::velocity_sums(w, dst, block(nkeys, chunks, c)))
            .reduce(|| (0.0, 0.0), |a, b| (a.0 + b.0, a.1.max(b.1)));
        w.ctl.energy.store(e, Relaxed);
        w.ctl.max_speed.store(vmax, Relaxed);
    }
    Some(PoolStep {
        gov,
        stop,
        examined,
        sorted,
    })
}
