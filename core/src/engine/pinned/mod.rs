//! The pinned engine: a fixed team of workers, spawned once per run and pinned to cores, walks
//! the phases of every step in lock step, separated by barriers. No locks anywhere: binning is
//! an atomic counting sort, detection and resolution split supercell rows statically (per
//! step, balanced by the work each row cost the step before), and a pass ends when the atomic
//! pass counter shows nothing collided.
//!
//! This file sets the team up (its size, its pins, what it syncs on) and collects its
//! clocks; `worker.rs` is the step every worker walks, `passes.rs` its resolution passes.

mod passes;
mod worker;

use super::schedule::{Lead, Setup};
use super::{Engine, RunConfig, RunStats, StepObserver};
use crate::engine::stats::PhaseReport;
use crate::error::Result;
use crate::kernels::resolve::{RowSchedule, Strategy};
use crate::physics::real::{Precision, Real};
use crate::physics::scene::Scene;
use crate::state::config::TeamPolicy;
use crate::state::world::World;
use crate::team::adapt::Roster;
use crate::team::{self, Barrier, Progress, Shares};
use crossbeam::utils::CachePadded;
use std::sync::atomic::{AtomicU64, AtomicUsize};

/// What visiting a supercell row in one sub-pass costs, in candidates examined (the rebalanced
/// row schedule's floor): about 100 ns a task against 4 ns a candidate (experiments/schedsim.py).
const ROW_FLOOR: u64 = 25;

/// See the module documentation.
pub struct PinnedEngine {
    cfg: RunConfig,
    start: crate::state::start::Start,
}

impl PinnedEngine {
    /// An engine with these settings.
    pub fn new(cfg: RunConfig, start: crate::state::start::Start) -> Self {
        PinnedEngine { cfg, start }
    }
}

/// What a team of `k` workers (workers `0..k`) syncs on. A step runs with one team size
/// throughout; the team sizes of a run each have their own barrier and progress counters.
struct View {
    barrier: Barrier,
    /// Sub-passes finished per supercell row, over the steps this team size ran
    /// (`SubpassSync::Neighbours`).
    progress: Progress,
}

struct Ctx<'w, 'a, R: Real> {
    w: &'w World<'a, R>,
    /// `views[k - 1]`: the team of `k` workers.
    views: Vec<View>,
    /// Who runs the next step; the others sleep.
    roster: Roster,
    /// Each worker's run-queue wait in the step (`team::adapt`), for the lead's decision.
    waits: Vec<CachePadded<AtomicU64>>,
    /// Under `--team adapt`, where the plan gives the workers of the largest step a core each
    /// (the team can adapt), the cores the process may run on (counted before any worker is
    /// pinned, which narrows what a thread sees to its own core).
    machine_cores: Option<usize>,
    /// The core each worker got (`team::NO_CORE`: not pinned), published before the first barrier.
    cores: Vec<AtomicUsize>,
    strategy: &'w dyn Strategy<R>,
    cfg: &'w RunConfig,
    threads: usize,
    /// Each worker's learned speed per phase class (`--shares speed`; `team::speed`).
    speeds: team::Speeds,
    /// Under `--numa on`, the saved order of a resumed run's first disc set (None: id order),
    /// for the workers' fill of their blocks (`World::fill_first`).
    fill: Option<Option<&'w [u32]>>,
    steps: u64,
    need_state: bool,
}

impl Engine for PinnedEngine {
    fn run(&mut self, scene: &mut Scene, obs: &mut dyn StepObserver) -> Result<RunStats> {
        match self.cfg.precision {
            Precision::F64 => self.run_in::<f64>(scene, obs),
            Precision::F32 => self.run_in::<f32>(scene, obs),
        }
    }
}

impl PinnedEngine {
    /// The run, storing and computing in `R`.
    fn run_in<R: Real>(&self, scene: &mut Scene, obs: &mut dyn StepObserver) -> Result<RunStats> {
        let asked = self.cfg.threads.max(1);
        let machine_cores = (self.cfg.team == TeamPolicy::Adapt && asked > 1)
            .then(|| std::thread::available_parallelism().map_or(1, |c| c.get()));
        // The adaptive team never runs a step with more workers than cores, so workers past
        // them would only sleep: they are not spawned (beside a busy process, 6 idle workers
        // cost a jammed scene of 50 ms about 10 ms of starting, parking and joining). Where
        // the first workers of the plan share a core the team cannot adapt, and runs them all.
        // A refused pin only makes a worker float (a whole share), so the workers get a core
        // each wherever the plan gives them one, and the team adapts exactly when it does.
        let pin_plan_all = team::plan(&self.cfg.pin, asked);
        let machine_cores = machine_cores.filter(|&c| team::adapt_cap(&pin_plan_all, c).is_some());
        let threads = machine_cores.map_or(asked, |c| asked.min(c));
        let mut setup = Setup::<R>::new(scene, &self.cfg, &self.start, threads)?;
        let steps = setup.steps;
        // Under `--numa on` each worker fills its own block of the first step's disc set.
        let (world, strategy) = if self.cfg.numa {
            setup.world_unfilled(scene, &self.cfg, &self.start)
        } else {
            setup.world(scene, &self.cfg, &self.start)
        };
        // A checkpoint is written from the state in id order, so it needs the write-back; the
        // observables do not where the workers add their kinetic sums.
        let need_state =
            crate::engine::schedule::needs_state(&*obs, &world) || self.cfg.checkpoint.is_some();
        let first_team = match (&self.cfg.team, machine_cores) {
            (TeamPolicy::Pattern(sizes), _) => {
                pattern_team(sizes, self.start.first_step(), threads)
            }
            // Programs already running take their cores from the first step on (the first
            // step of a dense scene is its longest); a wrong guess is undone after a window.
            (TeamPolicy::Adapt, Some(cores)) => {
                team::adapt::first_team(threads, cores, team::adapt::others_runnable())
            }
            _ => threads,
        };
        let ctx = Ctx {
            w: &world,
            views: (1..=threads)
                .map(|k| View {
                    barrier: Barrier::new(k),
                    progress: Progress::new(k, k),
                })
                .collect(),
            roster: Roster::new(self.start.first_step(), 0, first_team),
            waits: (0..threads)
                .map(|_| CachePadded::new(AtomicU64::new(0)))
                .collect(),
            machine_cores,
            cores: (0..threads)
                .map(|_| AtomicUsize::new(team::NO_CORE))
                .collect(),
            strategy: &*strategy,
            cfg: &self.cfg,
            threads,
            speeds: team::Speeds::new(&capacities(&pin_plan_all[..threads])),
            fill: self
                .cfg
                .numa
                .then(|| self.start.resume().map(|r| &r.order[..])),
            steps,
            need_state,
        };
        let mut lead = Lead {
            obs,
            records: Vec::new(),
            error: None,
            team_steps: vec![0; threads],
        };
        let pin_plan = pin_plan_all[..threads].to_vec();
        let (c0, rest, pinned) = team::run(
            &pin_plan,
            |core| worker::worker(&ctx, 0, core, Some(&mut lead)),
            |w, core| worker::worker(&ctx, w, core, None),
        );
        lead.result()?;
        let mut clocks = vec![c0];
        clocks.extend(rest);
        let mut tasks: Vec<_> = clocks
            .iter_mut()
            .flat_map(|c| std::mem::take(&mut c.tasks))
            .collect();
        tasks.sort_unstable();
        let phases = self
            .cfg
            .stats
            .then(|| PhaseReport::merge(&clocks, std::mem::take(&mut lead.records)));
        let speeds = if self.cfg.shares == crate::state::config::SharesMode::Speed {
            ctx.speeds.averages()
        } else {
            Vec::new()
        };
        Ok(RunStats {
            phases,
            speeds,
            pinned_to: pinned,
            pin_plan,
            tasks,
            // One entry per worker asked for, so the report shows the ones never run.
            team_steps: {
                let mut ts = lead.team_steps;
                ts.resize(asked, 0);
                ts
            },
            skin: world.skin,
            ..RunStats::default()
        })
    }
}

/// Each planned worker's core capacity (1.0 for the fastest kind; 1.0 where unknown or not
/// pinned): where the speed shares start.
fn capacities(plan: &[Option<usize>]) -> Vec<f64> {
    let topo = team::Topology::live();
    plan.iter()
        .map(|c| {
            c.and_then(|c| topo.get(c))
                .and_then(|c| c.capacity)
                .unwrap_or(1.0)
        })
        .collect()
}

/// The team size of step `step` under `--team` with a list of sizes.
fn pattern_team(sizes: &[usize], step: u64, full: usize) -> usize {
    sizes[((step.max(1) - 1) % sizes.len() as u64) as usize].clamp(1, full)
}

/// One worker's share of the static splits in a team of `k`.
struct Part {
    /// The cores of the team's workers (what their shares of a core follow).
    cores: Vec<Option<usize>>,
    /// The rows' balance and resolution's per-pass blocks (the compute-bound class).
    compute: Shares,
    /// The move, prefix, scatter and write-back (the memory-bound class).
    memory: Shares,
    /// The team's blocks of discs in the move and the scatter (`Shares::bounds`).
    disc_bounds: Vec<usize>,
    /// The team's blocks of keys in the prefix sum and the write-back.
    key_bounds: Vec<usize>,
    /// Under the cyclic row schedules, the chunks of rows it gathers, detects and resolves.
    local_rows: Option<Vec<(usize, usize)>>,
}

impl Part {
    fn new<R: Real>(
        w: &World<R>,
        cfg: &RunConfig,
        by_rows: bool,
        cores: Vec<Option<usize>>,
        wid: usize,
        k: usize,
    ) -> Self {
        let shares = Shares::from_cores(&cores);
        let sd = w.lay.sdy;
        // Under the cyclic row schedules a worker gathers and detects the rows it resolves (as
        // chunks `r0..r1`), so each row's discs and pairs are written where they are used.
        let local_rows = (by_rows
            && matches!(
                cfg.rows,
                RowSchedule::Cyclic | RowSchedule::Steal | RowSchedule::Rebalance
            ))
        .then(|| {
            let c = cfg.row_chunk.max(1);
            (wid * c..sd)
                .step_by(k * c)
                .map(|r0| (r0, (r0 + c).min(sd)))
                .collect()
        });
        Part {
            disc_bounds: shares.bounds(w.n),
            key_bounds: shares.bounds(w.lay.keys()),
            local_rows,
            cores,
            compute: shares.clone(),
            memory: shares,
        }
    }

    /// Weigh the splits by the workers' speeds in use (`--shares speed`); every worker of
    /// the team computes the same from the same speeds, read after the same barrier.
    fn reweigh<R: Real>(&mut self, w: &World<R>, speeds: &team::Speeds) {
        let k = self.cores.len();
        let memory = Shares::weighted(&self.cores, &speeds.used(k, team::Class::Memory));
        let compute = Shares::weighted(&self.cores, &speeds.used(k, team::Class::Compute));
        if memory != self.memory {
            self.disc_bounds = memory.bounds(w.n);
            self.key_bounds = memory.bounds(w.lay.keys());
            self.memory = memory;
        }
        self.compute = compute;
    }
}
