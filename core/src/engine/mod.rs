//! The drivers: the step written once (`step`) over the phase kernels
//! (`crate::kernels::binning`, `crate::kernels::detect`, [`crate::kernels::resolve`]) and
//! the shared state of a step (`crate::state::world`), and the engines that run it: the
//! pinned worker team ([`pinned`]), rayon ([`rayon`]) and `mpi` (cargo feature `mpi`: strips
//! of the box over MPI ranks, each run by a pinned team) are its executors; the reference
//! engine is the serial yardstick and [`exact`] the event-driven one, each with its own loop.
//! All of them share the model, the pass governor ([`crate::state::governor`]), the per-phase
//! statistics ([`stats`]) and the observer interface (trace, validation) below.

pub mod exact;
mod flow;
#[cfg(feature = "mpi")]
pub mod mpi;
pub mod pinned;
pub mod rayon;
pub mod reference;
pub(crate) mod schedule;
pub mod stats;
pub(crate) mod step;

use crate::error::Result;
pub use crate::physics::model::Impulses;
use crate::physics::scene::Scene;

pub use crate::state::config::{OnCap, RunConfig, Shortcut, Shortcuts};
pub use crate::state::governor::{
    NonConvergence, PassGovernor, StopReason, Verdict, colliding_discs, too_dense,
};
pub use crate::state::start::Start;

/// What happened in one step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepInfo {
    /// The step (1-based).
    pub step: u64,
    /// Passes run (the last one resolved nothing, unless capped).
    pub passes: u64,
    /// Overlapping pairs found after the move.
    pub pairs: u64,
    /// Discs overlapping a wall after the move.
    pub wall_discs: u64,
    /// Collisions resolved in the whole step.
    pub collisions: u64,
    /// Discs left colliding when the step was cut off (`--on-cap continue`), else 0.
    pub unresolved: u64,
    /// Pairs in the largest group resolved by one thread (components strategy), else 0.
    pub largest_group: u64,
    /// Rows gathered or detected by a worker other than their owner, which claimed them
    /// because it had finished its own (`--rows steal`); 0 elsewhere. Unlike everything else
    /// here it depends on timing, not only on the scene.
    pub helped: u64,
    /// Whether the discs were sorted into cells this step (false: the previous step's binning
    /// was reused because no disc changed cell; the reference engine always sorts).
    pub rebinned: bool,
    /// What the step's collisions did in the terms of physics (`--observe`), where the engine
    /// measures it.
    pub impulses: Impulses,
    /// Under `--observe`, the kinetic sums after the step where the engine adds them on its
    /// workers ([`StepObserver::needs_state_beside_kinetic`]); None: the observer adds them
    /// from the scene, to the same bits.
    pub kinetic: Option<crate::physics::moments::Kinetic>,
}

/// Receives the state after every step (in id order), always on the thread that called
/// [`Engine::run`]. Used for traces, `--check` and rendering.
///
/// ```
/// use collide::engine::{self, EngineKind, RunConfig, StepInfo, StepObserver};
/// use collide::physics::scene::Scene;
///
/// /// Passes per step, and no need for the state: engines may then skip the write-back.
/// struct Passes(Vec<u64>);
/// impl StepObserver for Passes {
///     fn after_step(&mut self, _: &Scene, info: &StepInfo) -> collide::error::Result<()> {
///         self.0.push(info.passes);
///         Ok(())
///     }
///     fn needs_state(&self) -> bool {
///         false
///     }
/// }
/// let mut s = collide::physics::scenegen::generate(&collide::physics::scenegen::GenParams {
///     n: 200, l: 200, r: 4, steps: 5, vmin: -1.0, vmax: 1.0, seed: 1,
/// });
/// let mut obs = Passes(Vec::new());
/// engine::make(EngineKind::Rayon, &RunConfig { threads: 2, ..RunConfig::default() })
///     .run(&mut s, &mut obs)
///     .unwrap();
/// assert_eq!(obs.0.len(), 5);
/// assert!(obs.0.iter().all(|&p| p >= 1)); // the last pass of a step resolves nothing
/// ```
pub trait StepObserver {
    /// Called after step `info.step` with the scene in id order (if [`Self::needs_state`]).
    fn after_step(&mut self, scene: &Scene, info: &StepInfo) -> Result<()>;

    /// Whether `after_step` looks at the scene. If not, engines may leave the scene stale
    /// between steps (it is complete after the last one) and save a write-back per step.
    fn needs_state(&self) -> bool {
        true
    }

    /// Whether `after_step` looks at the scene of a step whose kinetic sums the engine gives
    /// (`StepInfo::kinetic`): the observables need no write-back then.
    fn needs_state_beside_kinetic(&self) -> bool {
        self.needs_state()
    }
}

/// An observer that does nothing.
pub struct NoObserver;

impl StepObserver for NoObserver {
    fn after_step(&mut self, _: &Scene, _: &StepInfo) -> Result<()> {
        Ok(())
    }

    fn needs_state(&self) -> bool {
        false
    }
}

/// A simulation engine.
///
/// Every engine gives a valid result; the parallel ones give the same bits at every thread
/// count:
///
/// ```
/// use collide::engine::{self, EngineKind, NoObserver, RunConfig};
/// let scene = collide::physics::scenegen::generate(&collide::physics::scenegen::GenParams {
///     n: 400, l: 250, r: 5, steps: 10, vmin: 2.0, vmax: 5.0, seed: 3,
/// });
/// let run = |kind, threads| {
///     let mut s = scene.clone();
///     let cfg = RunConfig { threads, pin: collide::team::Pinning::None, ..RunConfig::default() };
///     engine::make(kind, &cfg).run(&mut s, &mut NoObserver).unwrap();
///     s
/// };
/// assert_eq!(run(EngineKind::Pinned, 1), run(EngineKind::Pinned, 3));
/// assert_eq!(run(EngineKind::Pinned, 2), run(EngineKind::Rayon, 2));
/// ```
pub trait Engine {
    /// Run `scene.steps` steps, updating `scene` in place, calling `obs` after each step.
    fn run(&mut self, scene: &mut Scene, obs: &mut dyn StepObserver) -> Result<RunStats>;
}

/// What an engine measured beyond the per-step infos.
#[derive(Clone, Debug, Default)]
pub struct RunStats {
    /// The Verlet skin the run detected with (0: none).
    pub skin: f64,
    /// Per-phase statistics, when `--stats` was asked for.
    pub phases: Option<crate::engine::stats::PhaseReport>,
    /// Which core each worker was pinned to (None: not pinned).
    pub pinned_to: Vec<Option<usize>>,
    /// Which core each worker was to be pinned to (the pinning's plan; empty for rayon).
    pub pin_plan: Vec<Option<usize>>,
    /// Every resolve task of the run in run order (step, pass, sub-pass, row), when
    /// `RunConfig::task_log` asked for it (pinned engine, row strategies).
    pub tasks: Vec<crate::engine::stats::TaskRecord>,
    /// What each MPI rank reported (on rank 0; empty for the other engines): its CPU set and
    /// pinning, strip, messages and bytes per step, exchange and global-count latencies.
    pub ranks: Vec<serde_json::Value>,
    /// Steps run at each team size, `team_steps[k - 1]` for k workers (pinned engine; empty
    /// elsewhere). All at the full size unless other programs took cores (`--team adapt`).
    pub team_steps: Vec<u64>,
    /// The exact engine's event counts (None for the time-stepped engines).
    pub events: Option<exact::EventCounts>,
    /// What the exact engine's regions did, when it ran on a team or in several regions.
    pub exact_team: Option<exact::TeamCounts>,
    /// The pinned team's learned speed of each worker, `[memory, compute]`, relative to the
    /// fastest (`--shares speed`; empty otherwise).
    pub speeds: Vec<[f64; 2]>,
}

/// The engines that can be chosen with `--engine`; defined with the run's settings, which a
/// checkpoint carries.
pub use crate::state::config::EngineKind;

/// Build an engine that runs a scene from step 1.
pub fn make(kind: EngineKind, cfg: &RunConfig) -> Box<dyn Engine> {
    make_from(kind, cfg, &Start::default())
}

/// Build an engine that runs a scene from `start` (a checkpoint's state, or step 1).
pub fn make_from(kind: EngineKind, cfg: &RunConfig, start: &Start) -> Box<dyn Engine> {
    let (cfg, start) = (cfg.clone(), start.clone());
    match kind {
        EngineKind::Reference => Box::new(reference::ReferenceEngine::new(cfg, start)),
        EngineKind::Pinned => Box::new(pinned::PinnedEngine::new(cfg, start)),
        EngineKind::Rayon => Box::new(rayon::RayonEngine::new(cfg, start)),
        EngineKind::Exact => Box::new(exact::ExactEngine::new(cfg, start)),
        #[cfg(feature = "mpi")]
        EngineKind::Mpi => Box::new(mpi::MpiEngine::new(cfg, start)),
        #[cfg(not(feature = "mpi"))]
        EngineKind::Mpi => Box::new(NoMpi),
    }
}

/// The MPI engine of a build without the `mpi` feature: says how to get it.
#[cfg(not(feature = "mpi"))]
struct NoMpi;

#[cfg(not(feature = "mpi"))]
impl Engine for NoMpi {
    fn run(&mut self, _: &mut Scene, _: &mut dyn StepObserver) -> Result<RunStats> {
        Err(crate::error::Error::Usage(
            "--engine mpi needs a build with MPI: install an MPI library (Debian: libopenmpi-dev \
             openmpi-bin libclang-dev), build with `cargo build --release --features mpi` and run \
             under mpirun"
                .into(),
        ))
    }
}

#[cfg(test)]
mod tests {
    use crate::engine::{EngineKind, RunConfig};
    use crate::physics::scenegen::{GenParams, generate};
    use crate::state::config::{StrategyKind, TeamPolicy};
    use crate::team::Pinning;

    /// The whole pipeline on a small dense scene (every phase's unsafe code: the move, the
    /// counting sort, gathering, detection and each strategy's resolve kernel, on shared
    /// columns), so that Miri (`cargo +nightly miri test`) checks it for undefined behaviour
    /// and data races between the workers. Every strategy at 1 and 3 workers, and the rayon
    /// twin, must give the same bits.
    #[test]
    fn every_strategy_gives_the_same_bits_at_odd_thread_counts_on_a_small_dense_scene() {
        let scene = generate(&GenParams {
            n: if cfg!(miri) { 40 } else { 400 },
            l: if cfg!(miri) { 32 } else { 100 },
            r: 3,
            steps: if cfg!(miri) { 2 } else { 6 },
            vmin: -2.0,
            vmax: 2.0,
            seed: 11,
        });
        assert!(scene.density() > 0.5, "density {}", scene.density());
        let bits = |s: &crate::physics::scene::Scene| -> Vec<u64> {
            (0..s.n())
                .flat_map(|i| [s.x[i], s.y[i], s.vx[i], s.vy[i]])
                .map(f64::to_bits)
                .collect()
        };
        for &strategy in <StrategyKind as clap::ValueEnum>::value_variants() {
            let mut want = None;
            // Under Miri's Stacked Borrows, rayon's pool fails inside crossbeam-epoch (its
            // intrusive lists are not Stacked-Borrows clean; Tree Borrows accepts them), so
            // the rayon twin runs natively only.
            let runs: &[(EngineKind, usize)] = if cfg!(miri) {
                &[(EngineKind::Pinned, 1), (EngineKind::Pinned, 3)]
            } else {
                &[
                    (EngineKind::Pinned, 1),
                    (EngineKind::Pinned, 3),
                    (EngineKind::Rayon, 3),
                ]
            };
            for &(kind, threads) in runs {
                let cfg = RunConfig {
                    threads,
                    strategy,
                    pin: Pinning::None,
                    team: TeamPolicy::Fixed,
                    ..RunConfig::default()
                };
                let mut s = scene.clone();
                crate::run::simulate(&mut s, kind, &cfg, None, false)
                    .unwrap_or_else(|e| panic!("{strategy:?}, {kind:?} at {threads}: {e}"));
                let got = bits(&s);
                match &want {
                    None => want = Some(got),
                    Some(w) => assert!(
                        *w == got,
                        "{strategy:?}: {kind:?} at {threads} threads differs from one worker"
                    ),
                }
            }
        }
    }
}
