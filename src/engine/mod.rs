//! Engines run a scene step by step. All of them share the model (`crate::model`), the pass
//! governor below (when to stop resolving) and the observer interface (trace, validation).

pub mod pinned;
pub mod rayon;
pub mod reference;
pub mod step;
pub mod world;

use crate::error::Result;
use crate::scene::Scene;
use std::fmt;

/// What to do when a step's resolution reaches the pass cap or stalls.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum OnCap {
    /// Stop the run with a non-convergence error (non-zero exit).
    Fail,
    /// End the step with the collisions left and count them in the summary.
    Continue,
}

/// Settings shared by every engine.
#[derive(Clone, Debug)]
pub struct RunConfig {
    /// Worker threads (engines that are serial ignore it).
    pub threads: usize,
    /// Most passes in one step.
    pub max_passes: u64,
    /// A step is declared jammed once it has resolved more than this many collisions per
    /// candidate (overlapping pair or wall disc) *and* no pass in the last `stall_window`
    /// passes resolved fewer collisions than the fewest before. A converging step's count per
    /// pass keeps falling; a jam's hovers forever. A long chain (one collision per pass for
    /// thousands of passes) resolves each pair about once, so the factor spares it. 0 in
    /// either disables the test (only the cap ends a step).
    pub stall_factor: u64,
    /// See `stall_factor`.
    pub stall_window: u64,
    /// What reaching the cap (or stalling) does.
    pub on_cap: OnCap,
    /// Approach tolerance of the pair rule.
    pub tolerance: f64,
    /// Resolution strategy.
    pub strategy: crate::resolve::StrategyKind,
    /// Supercell side, in cells (for `rows`: rows per group).
    pub supercell: usize,
    /// Supercell width in cells, for rectangular supercells (None: square).
    pub group_width: Option<usize>,
    /// Detection cell side, in disc radii (at least 2).
    pub cell_radii: f64,
    /// Split of supercell rows among workers in each sub-pass.
    pub rows: crate::resolve::RowSchedule,
    /// Most overlapping pairs a step may hold (None: 64 per disc + 4 000 000). A scene packed far
    /// beyond any packing limit (many discs on one spot) has N^2/2 of them; this stops it with
    /// a message before it takes all memory.
    pub max_pairs: Option<u64>,
    /// Rows per chunk of the cyclic row schedule.
    pub row_chunk: usize,
    /// How the pinned engine orders the sub-passes of a pass.
    pub subpass_sync: crate::resolve::SubpassSync,
    /// Log what every resolve task examined (pinned engine; `RunStats::tasks`). The log is the
    /// same for every thread count, like the result.
    pub task_log: bool,
    /// Sub-pass order from pass to pass.
    pub sweep: crate::resolve::Sweep,
    /// Core pinning for the worker team.
    pub pin: crate::team::Pinning,
    /// Record per-phase latency histograms.
    pub stats: bool,
    /// Measure accuracy after every step (`crate::accuracy`).
    pub accuracy: bool,
    /// Moves per step, each of `v / k`, with resolution after each (1: the exact model).
    pub substeps: u64,
    /// Print which core each worker got.
    pub show_pinning: bool,
    /// Floating-point type the engine stores and computes in.
    pub precision: crate::real::Precision,
    /// Work the parallel engines skip because the scene cannot need it.
    pub shortcuts: Shortcuts,
}

/// Work the parallel engines derive from the scene instead of always doing it. Each is on by
/// default and can be switched off (`--no-shortcut`) to measure what it saves; all but
/// `sized_grid` leave the result bit-for-bit the same (`tests/shortcuts.rs`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shortcuts {
    /// Test only the discs of supercells on the box's edge against the walls. Cells are at
    /// least 2r wide and outside discs are binned into edge cells, so no other disc can
    /// overlap a wall.
    pub edge_walls: bool,
    /// Size the grid from N as well as r: at most about 4N cells, so a huge sparse box costs
    /// memory in N, not in (L / r)^2. Off, cells are as small as the radius allows; that
    /// changes the supercells and so the order of resolution (the result stays valid).
    pub sized_grid: bool,
    /// Skip the counting sort in a step in which no disc changed cell: the sort would be the
    /// identity, so the previous step's order, counts and offsets serve as they are.
    pub reuse_bins: bool,
    /// Resolve only where something can collide: skip a unit (or a whole row of units) whose
    /// supercells have not changed since it was last found quiet.
    pub skip_quiet: bool,
}

impl Default for Shortcuts {
    fn default() -> Self {
        Shortcuts {
            edge_walls: true,
            sized_grid: true,
            reuse_bins: true,
            skip_quiet: true,
        }
    }
}

/// One shortcut, as named on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Shortcut {
    /// Wall tests only on the box's edge ([`Shortcuts::edge_walls`]).
    EdgeWalls,
    /// Grid sized from N and r ([`Shortcuts::sized_grid`]).
    SizedGrid,
    /// Binning reused when no disc changed cell ([`Shortcuts::reuse_bins`]).
    ReuseBins,
    /// Resolution only where something changed ([`Shortcuts::skip_quiet`]).
    SkipQuiet,
}

impl Shortcuts {
    /// All on except `off`.
    pub fn without(off: &[Shortcut]) -> Self {
        let mut s = Shortcuts::default();
        for o in off {
            match o {
                Shortcut::EdgeWalls => s.edge_walls = false,
                Shortcut::SizedGrid => s.sized_grid = false,
                Shortcut::ReuseBins => s.reuse_bins = false,
                Shortcut::SkipQuiet => s.skip_quiet = false,
            }
        }
        s
    }
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            threads: 1,
            max_passes: 1_000_000,
            stall_factor: 10,
            stall_window: 1_000,
            on_cap: OnCap::Fail,
            tolerance: crate::model::APPROACH_TOL,
            strategy: crate::resolve::StrategyKind::Supercell,
            supercell: 8,
            group_width: None,
            cell_radii: 2.0,
            sweep: crate::resolve::Sweep::Forward,
            rows: crate::resolve::RowSchedule::Rebalance,
            row_chunk: 4,
            subpass_sync: crate::resolve::SubpassSync::Neighbours,
            task_log: false,
            max_pairs: None,
            pin: crate::team::Pinning::Compact,
            stats: false,
            accuracy: false,
            substeps: 1,
            show_pinning: false,
            precision: crate::real::Precision::F64,
            shortcuts: Shortcuts::default(),
        }
    }
}

impl RunConfig {
    /// The pair budget for `n` discs.
    pub fn pair_limit(&self, n: usize) -> u64 {
        self.max_pairs.unwrap_or(64 * n as u64 + 4_000_000)
    }
}

/// The error for a step whose overlapping pairs exceed the budget.
pub fn too_dense(step: u64, limit: u64) -> crate::error::Error {
    crate::error::Error::TooDense(format!(
        "step {step}: more than {limit} overlapping pairs (--max-pairs): the discs are packed far \
         beyond any packing limit (many on one spot?), and holding every pair would exhaust memory"
    ))
}

/// Why a step's resolution did not finish.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// Reached `max_passes`.
    Cap,
    /// No progress in `stall_window` passes after `stall_factor` collisions per candidate.
    Stall,
}

/// A step whose resolve loop did not end with nothing colliding.
#[derive(Clone, Debug, PartialEq)]
pub struct NonConvergence {
    /// The step (1-based).
    pub step: u64,
    /// Passes run in that step.
    pub passes: u64,
    /// Discs still in a collision (with a wall or in a colliding pair).
    pub colliding_discs: usize,
    /// Cap or stall.
    pub reason: StopReason,
    /// The settings that ended it.
    pub max_passes: u64,
    /// See `max_passes`.
    pub stall_factor: u64,
    /// See `max_passes`.
    pub stall_window: u64,
}

impl fmt::Display for NonConvergence {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let why = match self.reason {
            StopReason::Cap => format!(
                "reached the cap of {} passes (--max-passes)",
                self.max_passes
            ),
            StopReason::Stall => format!(
                "the scene looks jammed: more than {} collisions per overlapping pair or wall disc, \
                 and no pass in the last {} resolved fewer than the fewest before \
                 (--stall-factor, --stall-window)",
                self.stall_factor, self.stall_window
            ),
        };
        write!(
            f,
            "step {}: collision resolution did not converge: {} after {} passes; {} discs still collide. \
             Use --on-cap continue to go on with collisions left.",
            self.step, why, self.passes, self.colliding_discs
        )
    }
}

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
}

/// Receives the state after every step (in id order), always on the thread that called
/// [`Engine::run`]. Used for traces, `--check` and rendering.
pub trait StepObserver {
    /// Called after step `info.step` with the scene in id order (if [`Self::needs_state`]).
    fn after_step(&mut self, scene: &Scene, info: &StepInfo) -> Result<()>;

    /// Whether `after_step` looks at the scene. If not, engines may leave the scene stale
    /// between steps (it is complete after the last one) and save a write-back per step.
    fn needs_state(&self) -> bool {
        true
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
pub trait Engine {
    /// Run `scene.steps` steps, updating `scene` in place, calling `obs` after each step.
    fn run(&mut self, scene: &mut Scene, obs: &mut dyn StepObserver) -> Result<RunStats>;
}

/// What an engine measured beyond the per-step infos.
#[derive(Clone, Debug, Default)]
pub struct RunStats {
    /// Per-phase statistics, when `--stats` was asked for.
    pub phases: Option<crate::stats::PhaseReport>,
    /// Which core each worker was pinned to (None: not pinned).
    pub pinned_to: Vec<Option<usize>>,
    /// Which core each worker was to be pinned to (the pinning's plan; empty for rayon).
    pub pin_plan: Vec<Option<usize>>,
    /// Every resolve task of the run in run order (step, pass, sub-pass, row), when
    /// `RunConfig::task_log` asked for it (pinned engine, row strategies).
    pub tasks: Vec<crate::stats::TaskRecord>,
}

/// The engines that can be chosen with `--engine`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum EngineKind {
    /// Single-threaded yardstick.
    Reference,
    /// The pinned worker team (default).
    Pinned,
    /// The same schedule on rayon.
    Rayon,
}

/// Build an engine.
pub fn make(kind: EngineKind, cfg: &RunConfig) -> Box<dyn Engine> {
    match kind {
        EngineKind::Reference => Box::new(reference::ReferenceEngine::new(cfg.clone())),
        EngineKind::Pinned => Box::new(pinned::PinnedEngine::new(cfg.clone())),
        EngineKind::Rayon => Box::new(rayon::RayonEngine::new(cfg.clone())),
    }
}

/// Decides after each pass whether resolution goes on. Every engine uses it, so cap and stall
/// mean the same thing everywhere.
#[derive(Clone, Debug)]
pub struct PassGovernor {
    max_passes: u64,
    stall_factor: u64,
    stall_window: u64,
    stall_limit: u64,
    passes: u64,
    total: u64,
    fewest: u64,
    fewest_at: u64,
}

/// The governor's verdict after a pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Run another pass.
    Again,
    /// The pass resolved nothing: the step is done.
    Done,
    /// Stop without converging.
    Stop(StopReason),
}

impl PassGovernor {
    /// A governor for one step with `candidates` overlapping pairs and wall discs.
    pub fn new(cfg: &RunConfig, candidates: u64) -> Self {
        PassGovernor {
            max_passes: cfg.max_passes.max(1),
            stall_factor: cfg.stall_factor,
            stall_window: cfg.stall_window,
            stall_limit: cfg.stall_factor.saturating_mul(candidates.max(1)),
            passes: 0,
            total: 0,
            fewest: u64::MAX,
            fewest_at: 0,
        }
    }

    /// Record a pass that resolved `collisions` collisions.
    pub fn after_pass(&mut self, collisions: u64) -> Verdict {
        self.passes += 1;
        self.total += collisions;
        if collisions == 0 {
            return Verdict::Done;
        }
        if collisions < self.fewest {
            self.fewest = collisions;
            self.fewest_at = self.passes;
        }
        let stalled = self.stall_factor > 0
            && self.stall_window > 0
            && self.total > self.stall_limit
            && self.passes - self.fewest_at >= self.stall_window;
        if self.passes >= self.max_passes {
            Verdict::Stop(StopReason::Cap)
        } else if stalled {
            Verdict::Stop(StopReason::Stall)
        } else {
            Verdict::Again
        }
    }

    /// Passes so far.
    pub fn passes(&self) -> u64 {
        self.passes
    }

    /// Collisions resolved so far.
    pub fn collisions(&self) -> u64 {
        self.total
    }

    /// The non-convergence record for `step` with `colliding_discs` left.
    pub fn failure(&self, step: u64, reason: StopReason, colliding_discs: usize) -> NonConvergence {
        NonConvergence {
            step,
            passes: self.passes,
            colliding_discs,
            reason,
            max_passes: self.max_passes,
            stall_factor: self.stall_factor,
            stall_window: self.stall_window,
        }
    }
}

/// Count the discs that still collide (wall, or a pair in `pairs`), serially. Used only when a
/// step is cut off, so it is not on the hot path.
pub fn colliding_discs(scene: &Scene, pairs: impl Iterator<Item = (u32, u32)>, tol: f64) -> usize {
    use crate::model;
    let mut hit: Vec<bool> = (0..scene.n())
        .map(|i| {
            model::wall_collides(
                scene.x[i],
                scene.y[i],
                scene.vx[i],
                scene.vy[i],
                scene.r,
                scene.l,
            )
        })
        .collect();
    for (a, b) in pairs {
        let (a, b) = (a as usize, b as usize);
        let g = model::PairGeom::new(scene.x[a], scene.y[a], scene.x[b], scene.y[b]);
        if model::pair_collides(&g, scene.vx[a], scene.vy[a], scene.vx[b], scene.vy[b], tol) {
            hit[a] = true;
            hit[b] = true;
        }
    }
    hit.iter().filter(|&&h| h).count()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn governor_stops_on_stall_and_cap() {
        // 2 candidates, factor 10, window 3: stalls once more than 20 collisions were resolved
        // and 3 passes went by without a new fewest.
        let cfg = RunConfig {
            max_passes: 100,
            stall_factor: 10,
            stall_window: 3,
            ..RunConfig::default()
        };
        let mut g = PassGovernor::new(&cfg, 2);
        for _ in 0..3 {
            assert_eq!(g.after_pass(5), Verdict::Again);
        }
        assert_eq!(g.after_pass(4), Verdict::Again); // new fewest
        assert_eq!(g.after_pass(5), Verdict::Again);
        assert_eq!(g.after_pass(5), Verdict::Again);
        assert_eq!(g.after_pass(5), Verdict::Stop(StopReason::Stall));
        // A chain resolving one collision per pass for ever never has 10 per candidate.
        let mut g = PassGovernor::new(&cfg, 1000);
        for _ in 0..99 {
            assert_eq!(g.after_pass(1), Verdict::Again);
        }
        let cfg = RunConfig {
            max_passes: 3,
            stall_factor: 0,
            ..RunConfig::default()
        };
        let mut g = PassGovernor::new(&cfg, 2);
        assert_eq!(g.after_pass(3), Verdict::Again);
        assert_eq!(g.after_pass(2), Verdict::Again);
        assert_eq!(g.after_pass(1), Verdict::Stop(StopReason::Cap));
        let mut g = PassGovernor::new(&cfg, 2);
        assert_eq!(g.after_pass(0), Verdict::Done);
    }
}
