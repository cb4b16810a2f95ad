//! The options of `collide run` and `collide gen` as words (clap's derive: each field's doc
//! comment is its help, the paragraphs after the first its long help), the check that turns
//! `collide run`'s into a [`RunConfig`], and the scene `collide gen`'s make. The command line
//! parses them; programs that embed collide (the Python module) parse the same words with the
//! same checks and messages ([`embed`]), so an embedded run is the command line's run.

pub mod embed;
mod generate;
pub mod resume;

pub use generate::{gen_scene, preset_params, preset_recipe, recipe_scene};

use crate::engine::{EngineKind, OnCap, RunConfig, Shortcut, Shortcuts};
use crate::error::{Error, Result};
use crate::kernels::resolve::{RowSchedule, StrategyKind, SubpassSync, Sweep};
use crate::physics::real::Precision;
use crate::physics::scenegen;
use crate::team::Pinning;
use clap::{Args, Parser};
use std::path::PathBuf;

/// Options of `collide run`.
#[derive(Args, Debug, Clone)]
pub struct RunArgs {
    /// Input scene file (or use --preset).
    pub input: Option<PathBuf>,
    /// Run a generated preset scene instead of a file (see `collide gen --list`).
    #[arg(help_heading = "Scene", long, conflicts_with = "input")]
    pub preset: Option<String>,
    /// Worker threads (default: all available CPUs).
    ///
    /// With the pinned engine under `--team adapt` (the default) no step runs more workers than
    /// the machine has cores; `--team fixed` runs them all.
    #[arg(help_heading = "Engine and team", long, short = 't', value_parser = thread_count,
          allow_negative_numbers = true)]
    pub threads: Option<usize>,
    /// Engine.
    ///
    /// `mpi` needs the build with `--features mpi` and runs under mpirun (README, "Beyond one
    /// machine"). `exact` runs hard-disc states only, such as `collide gen --preset gas-N-ETA`;
    /// the course's inputs overlap and are refused (README, "Exact dynamics").
    ///
    /// Default: pinned; for a checkpoint, the engine that wrote it, so a continued run keeps
    /// its physics (naming another continues under that one, where the state allows it).
    #[arg(help_heading = "Engine and team", long, value_enum)]
    pub engine: Option<EngineKind>,
    /// Write the final state here.
    ///
    /// One line per disc, `S i x y vx vy` with 8 decimals, in id order. Written under a
    /// temporary name and renamed when complete, so a failed run leaves nothing behind.
    #[arg(help_heading = "Output", long)]
    pub out: Option<PathBuf>,
    /// Write every step here.
    ///
    /// The course's text format; or, by the extension, `FILE.npy` (a NumPy array (S, N, 4) of
    /// float64 x, y, vx, vy in id order, written step by step; `numpy.load(FILE,
    /// mmap_mode="r")`) or `FILE.xyz` (extended XYZ for OVITO and ASE: `Lattice`, `Properties`,
    /// a radius per disc).
    #[arg(help_heading = "Output", long)]
    pub trace: Option<PathBuf>,
    /// Validate every step in memory.
    ///
    /// The model's rules and tolerances (notes/model.md), after every step; the summary says
    /// whether the run was valid and the exit code is 4 if not.
    #[arg(help_heading = "Validation and accuracy", long)]
    pub check: bool,
    /// Most resolution passes in one step.
    ///
    /// A step that reaches it stops the run (exit 3) or, with `--on-cap continue`, ends with
    /// its collisions left and counts them.
    #[arg(help_heading = "When a step ends", long, default_value_t = 1_000_000)]
    pub max_passes: u64,
    /// What reaching --max-passes (or a jam) does.
    #[arg(help_heading = "When a step ends", long, value_enum, default_value_t = OnCap::Fail)]
    pub on_cap: OnCap,
    /// Declare a step jammed after this many collisions per overlapping pair or wall disc...
    ///
    /// A step is jammed after more than F collisions per candidate and W passes (`--stall-
    /// window`) without a new lowest collision count. 0 turns the detection off.
    #[arg(help_heading = "When a step ends", long, default_value_t = 10)]
    pub stall_factor: u64,
    /// ...and this many passes without a new fewest collisions per pass (0: never jammed).
    #[arg(help_heading = "When a step ends", long, default_value_t = 1000)]
    pub stall_window: u64,
    /// Resolution strategy of the time-stepped parallel engines (pinned, rayon, MPI).
    ///
    /// All give valid results; `notes/design.md` compares them. The MPI engine runs
    /// `supercell`, `cell` and `rows`; the reference and exact engines refuse any but the
    /// default.
    #[arg(help_heading = "Resolution", long, value_enum, default_value_t = StrategyKind::Supercell)]
    pub strategy: StrategyKind,
    /// Supercell side in cells (resolution granularity; for rows, rows per group).
    ///
    /// Resolution groups of K rows by W columns of cells (`--group-width`, default 3K;
    /// `--group-width 8` with K = 8 for square 8 x 8).
    #[arg(help_heading = "Resolution", long, default_value_t = 8)]
    pub supercell: usize,
    /// Supercell width in cells (default: 3 x --supercell; equal to it for square supercells).
    #[arg(help_heading = "Resolution", long)]
    pub group_width: Option<usize>,
    /// Detection cell side in radii (at least 2).
    ///
    /// Detection cells of this side in radii; the default 2 is the smallest that finds every
    /// pair from the half stencil (`notes/experiments.md` has the cell-size study).
    #[arg(help_heading = "Detection", long, default_value_t = 2.0)]
    pub cell_size: f64,
    /// Verlet skin of the detection in radii, or auto (sized from the fastest disc): the pairs
    /// closer than 2r + skin are listed and reused until some disc has moved half the skin.
    /// 0 (the default): detect afresh every step. Pinned and rayon engines; the others refuse
    /// it.
    ///
    /// Pays on slow scenes (1.6x where discs move 0.05 r a step), not on the course's rushes.
    /// Same bits at every thread count and on rayon, but not those without a skin
    /// (`notes/experiments.md`, "The detection skin").
    #[arg(help_heading = "Detection", long, default_value = "0")]
    pub skin: crate::state::config::SkinSize,
    /// Resolve tasks per supercell row: column tiles with neighbour sync on all sides, for
    /// many threads on few rows (auto: whole rows up to 8 threads and with more threads than
    /// cores, then one more tile for every 8 threads, at most 3). Same bits at any count.
    ///
    /// Each tile waits only for the neighbouring tasks it shares a supercell with
    /// (`notes/design.md`, "Tiles").
    #[arg(
        help_heading = "Schedule of the pinned team",
        long,
        default_value = "auto"
    )]
    pub tiles: crate::state::config::Tiles,
    /// Sub-pass order from pass to pass (parallel engines).
    #[arg(help_heading = "Resolution", long, value_enum, default_value_t = Sweep::Forward)]
    pub sweep: Sweep,
    /// Resolve a unit's pairs interleaved from this many streams, so a core overlaps that many
    /// dependency chains (1: detection's order, a disc's pairs in a row). Changes the bits,
    /// the same way at every thread count (parallel engines).
    ///
    /// 1-64, default 4 (`notes/design.md`, "Pairs in streams").
    #[arg(help_heading = "Resolution", long, default_value_t = crate::state::config::PAIR_STREAMS as u64, value_parser = clap::value_parser!(u64).range(1..=64))]
    pub pair_streams: u64,
    /// How supercell rows are shared among workers in a sub-pass (pinned engine).
    ///
    /// rebalance (default): in gathering and detection cyclic chunks of `--row-chunk` rows, an
    /// idle worker claiming rows not yet started; in resolution one block of rows per worker,
    /// split anew every pass by the work each row cost in the pass before. steal: cyclic chunks
    /// and claims throughout. cyclic, block, dynamic: the plain schedules, for comparison. Same
    /// bits under every one.
    #[arg(help_heading = "Schedule of the pinned team", long, value_enum, default_value_t = RowSchedule::Rebalance)]
    pub rows: RowSchedule,
    /// Rows per chunk of the cyclic row schedule.
    #[arg(
        help_heading = "Schedule of the pinned team",
        long,
        default_value_t = 4
    )]
    pub row_chunk: usize,
    /// How sub-passes are kept apart (pinned engine): a barrier after each, or each row
    /// waiting for its neighbouring rows only.
    ///
    /// neighbours (default): one barrier per pass, each row waiting for the two rows next to
    /// it; barrier: a barrier after every group of sub-passes. Same bits.
    #[arg(help_heading = "Schedule of the pinned team", long, value_enum, default_value_t = SubpassSync::Neighbours)]
    pub subpass_sync: SubpassSync,
    /// Most overlapping pairs in one step (default: 64 per disc + 4000000).
    ///
    /// Many discs on one spot would need N^2/2 pairs; such a scene stops with a message (exit
    /// 3) instead of exhausting memory.
    #[arg(help_heading = "When a step ends", long)]
    pub max_pairs: Option<u64>,
    /// Core pinning: compact, spread, none, or a list of CPU ids like 0,2,4.
    ///
    /// compact starts on the fastest kind of core and puts each next worker on the free CPU
    /// closest to the last: its core's other thread, then its L2 cluster, L3, node, package.
    /// spread puts each next worker on a free core in the package, node and L3 with the fewest
    /// workers, P-cores before E-cores, and second threads only once every core has one. Only
    /// CPUs this process may use count (online, affinity mask, cgroup cpuset); a list naming
    /// another is refused. `collide topology` shows the machine and the plan; `--show-pinning`
    /// where each worker ran.
    #[arg(
        help_heading = "Engine and team",
        long,
        default_value = "compact",
        allow_negative_numbers = true
    )]
    pub pin: Pinning,
    /// Print which core each worker got.
    #[arg(help_heading = "Engine and team", long)]
    pub show_pinning: bool,
    /// Switch shortcuts off, to measure what they save: edge-walls, sized-grid, reuse-bins,
    /// skip-quiet, skin (comma-separated; parallel engines).
    ///
    /// Every shortcut but skin leaves the results identical.
    #[arg(help_heading = "Detection", long, value_enum, value_delimiter = ',')]
    pub no_shortcut: Vec<Shortcut>,
    /// Floating-point type the engine stores and computes in (pinned and rayon engines).
    ///
    /// f32 runs through the same engine code; boxes that f32 cannot hold are refused, and the
    /// summary warns about its rounding.
    #[arg(help_heading = "Engine and team", long, value_enum, default_value_t = Precision::F64)]
    pub precision: Precision,
    /// Approach tolerance of the pair rule (the model's is 1e-7).
    #[arg(help_heading = "Validation and accuracy", long, allow_negative_numbers = true,
          default_value_t = crate::physics::model::APPROACH_TOL)]
    pub tolerance: f64,
    /// Print per-phase latency percentiles.
    ///
    /// Per-phase latency percentiles (an HdrHistogram per worker); waits at barriers (in
    /// resolve also for neighbouring rows); passes per step; and per worker the steps it ran
    /// and its time working, waiting for the others and runnable without a CPU (the kernel's
    /// run-queue wait: what a busy neighbour or a shared core costs).
    #[arg(help_heading = "Statistics", long)]
    pub stats: bool,
    /// Measure accuracy after every step: discs still colliding, deepest overlap, drift.
    ///
    /// With `--substeps k`, each step moves k times by v/k: not the exact model, so not with
    /// `--check`.
    #[arg(help_heading = "Validation and accuracy", long)]
    pub accuracy: bool,
    /// Write the physical observables of every step as CSV here: t, collisions, wall_hits,
    /// Z_wall, Z_virial, approach_speed, kurtosis, msd, kT (every engine measures its
    /// collisions' impulses), with block averages in the summary.
    ///
    /// The one-step pressures too, every value in the shortest digits that read back to its
    /// bits, the same at every thread and rank count. Block averages (last half of the run,
    /// 10 blocks) with error bars go in the summary (`core/src/measure/observe.rs`).
    #[arg(help_heading = "Output", long)]
    pub observe: Option<PathBuf>,
    /// Moves per step, each of v/k, with resolution after each (approaches true hard-disc
    /// dynamics; 1 is the exact model).
    #[arg(help_heading = "Validation and accuracy", long, default_value_t = 1)]
    pub substeps: u64,
    /// Run the cheapest setting whose pressure and collision rate are predicted within this
    /// relative error of hard-disc dynamics: a fraction (0.03) or a percentage (3%).
    ///
    /// A short pilot on a copy of the scene measures its collisions per disc per step (exact
    /// engine) and what each setting costs here at this -t; the error model fitted on the
    /// trade studies (core/data/error_model.json, `make trade` then
    /// experiments/budget_fit.py) predicts each setting's error with a 95% margin. Candidates:
    /// the exact engine and the time-stepped engine at any whole number of sub-steps (within
    /// the named --engine only, if one is named; 1 sub-step only with --check). The summary
    /// and --stats-json (summary.budget) say what was chosen and why. Hard-disc scenes only:
    /// a scene whose discs overlap is refused.
    #[arg(help_heading = "Validation and accuracy", long, allow_hyphen_values = true,
          value_parser = parse_max_error)]
    pub max_error: Option<f64>,
    /// Write the statistics as JSON here (implies --stats).
    #[arg(help_heading = "Statistics", long)]
    pub stats_json: Option<PathBuf>,
    /// Write what every resolve task examined as CSV here (pinned engine): step, pass,
    /// sub-pass, row, candidates, collisions. Input for `experiments/schedsim.py`.
    #[arg(help_heading = "Statistics", long)]
    pub task_log: Option<PathBuf>,
    /// Write the state, at full precision and in the engine's order, to this file when the run
    /// is interrupted (SIGINT, SIGTERM) and, with --every, every K steps; `collide run FILE`
    /// continues it to exactly the bytes of a run never stopped.
    ///
    /// A second interrupt stops at once. The checkpoint continues under any engine and thread
    /// count, and with the course form `collide FILE T`.
    #[arg(help_heading = "Output", long)]
    pub checkpoint: Option<PathBuf>,
    /// With --checkpoint: also every K steps.
    #[arg(help_heading = "Output", long)]
    pub every: Option<u64>,
    /// MPI engine: fixed strips of equal rows, or strips moved by load (discs and the
    /// resolution cost of each row) when the balance drifts.
    ///
    /// With balance, the cuts move every `--balance-every` steps when the largest strip's load
    /// exceeds the mean by `--balance-threshold`.
    #[arg(help_heading = "MPI engine", long, value_enum, default_value_t = crate::geometry::decompose::StripMode::Balance)]
    pub strips: crate::geometry::decompose::StripMode,
    /// MPI engine: steps between balance checks.
    #[arg(help_heading = "MPI engine", long, default_value_t = 10)]
    pub balance_every: u64,
    /// MPI engine: move the strips when the largest strip load exceeds the mean by this factor.
    #[arg(help_heading = "MPI engine", long, default_value_t = 1.05)]
    pub balance_threshold: f64,
    /// How the pinned engine weighs its workers' blocks of the static splits: speed (by each
    /// worker's speed, learned per phase class from its own busy time, starting from its core's
    /// capacity) or equal (by its share of its core only).
    ///
    /// The move, prefix, scatter and write-back follow the memory-bound class; the rows'
    /// balance and resolution's per-pass blocks the compute-bound one. `--stats` shows the
    /// speeds learned. Same bits under every split.
    #[arg(help_heading = "Engine and team", long, value_enum)]
    pub shares: Option<crate::state::config::SharesMode>,
    /// Where the pinned team's memory goes: on (each page of the first step's disc set is
    /// first written, and so placed by Linux, by the worker that moves its discs) or off (one
    /// thread fills it, as on a one-node machine it makes no difference). Same bits.
    #[arg(help_heading = "Engine and team", long, value_enum)]
    pub numa: Option<crate::state::config::NumaMode>,
    /// Slow worker W down to F of its speed (0 < F <= 1), as an E-core would be: after each
    /// task of its own it stays busy for (1/F - 1) times the task's busy time (waits do not
    /// count). Repeat or list (1:0.5,2:0.7). Pinned engine.
    ///
    /// A stand-in for a slow core on a machine without one: its spin uses no memory
    /// bandwidth and slows every phase alike, which a real E-core does not (notes/topology.md).
    #[arg(help_heading = "Lab only (a machine this one is not)", long, value_name = "W:F",
          value_parser = handicap, value_delimiter = ',')]
    pub handicap: Vec<(usize, f64)>,
    /// Team size from step to step (pinned engine): adapt (no more workers than cores, and
    /// fewer while other programs take cores), fixed (every worker in every step: the lockstep
    /// team of any size), or a list of sizes to cycle through, like 2,1,3 (tests).
    ///
    /// Under adapt a worker whose core another program takes (its run-queue wait, from
    /// /proc/thread-self/schedstat) is left out and let back once /proc/loadavg shows the core
    /// free. Same bits at any size; the summary says how many steps ran at each size.
    #[arg(help_heading = "Engine and team", long, default_value = "adapt")]
    pub team: crate::state::config::TeamPolicy,
    /// Exact engine: strips of cell rows the box is cut into (default: one a worker).
    ///
    /// Each strip runs the events inside it on its own worker, up to the first event at a
    /// strip's border, which the lead runs alone (notes/exact.md, "On the team"). Same bits at
    /// any count and any -t; more strips than workers (up to one a cell row) are for tests.
    #[arg(
        help_heading = "Engine and team",
        long,
        default_value_t = 0,
        hide_default_value = true
    )]
    pub regions: usize,
    /// Print no summary.
    #[arg(help_heading = "Output", long, short = 'q')]
    pub quiet: bool,
}

/// Options of `collide gen`.
#[derive(Args, Debug)]
pub struct GenArgs {
    /// Start from a preset (see --list); other options override it.
    #[arg(long)]
    pub preset: Option<String>,
    /// List the presets.
    #[arg(long)]
    pub list: bool,
    /// Number of discs.
    #[arg(long)]
    pub n: Option<usize>,
    /// Side of the square.
    #[arg(long)]
    pub l: Option<u64>,
    /// Radius.
    #[arg(long)]
    pub r: Option<u64>,
    /// Area fraction; sets L from N and r.
    #[arg(long, conflicts_with = "l")]
    pub density: Option<f64>,
    /// Steps.
    #[arg(long)]
    pub steps: Option<u64>,
    /// Lowest velocity component.
    #[arg(long, allow_negative_numbers = true)]
    pub vmin: Option<f64>,
    /// Highest velocity component.
    #[arg(long, allow_negative_numbers = true)]
    pub vmax: Option<f64>,
    /// Random seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Gas scenes: the temperature kT (unit mass, velocities per step; default (r/10)^2).
    #[arg(long)]
    pub kt: Option<f64>,
    /// Gas scenes: Maxwell-Boltzmann velocities, or every disc at one speed.
    #[arg(long, value_enum)]
    pub speeds: Option<scenegen::Speeds>,
    /// Output file (default: standard output).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// `--handicap W:F`: a worker and the fraction of its speed it keeps.
fn handicap(s: &str) -> std::result::Result<(usize, f64), String> {
    let bad =
        || format!("'{s}' is not W:F (a worker from 0, and a fraction 0 < F <= 1, like 1:0.5)");
    let (w, f) = s.split_once(':').ok_or_else(bad)?;
    let w: usize = w.trim().parse().map_err(|_| bad())?;
    let f: f64 = f.trim().parse().map_err(|_| bad())?;
    if !(f > 0.0 && f <= 1.0) {
        return Err(format!(
            "--handicap {s}: F must be above 0 and at most 1, not {f}"
        ));
    }
    Ok((w, f))
}

/// Most worker threads a run takes.
pub const MAX_THREADS: usize = 1024;

/// `--threads N`: any integer reaches the range check, so `-t -1` and `-t 0` get the same
/// message as `-t 5000`, not a parser's.
fn thread_count(s: &str) -> std::result::Result<usize, String> {
    let range = format!("must be between 1 and {MAX_THREADS}");
    match s.trim().parse::<i128>() {
        Ok(n) if (1..=MAX_THREADS as i128).contains(&n) => Ok(n as usize),
        Ok(_) => Err(range),
        Err(_) => Err(format!("not a whole number; {range}")),
    }
}

impl RunArgs {
    /// Every file this run will write, with its option: checked before the run
    /// (`format::destination`).
    pub fn check_outputs(&self) -> Result<()> {
        let files = [
            ("--out", &self.out),
            ("--trace", &self.trace),
            ("--observe", &self.observe),
            ("--stats-json", &self.stats_json),
            ("--task-log", &self.task_log),
            ("--checkpoint", &self.checkpoint),
        ];
        for (option, path) in files {
            if let Some(p) = path {
                crate::format::destination::check_file(option, p)?;
            }
        }
        Ok(())
    }

    /// The options of a bare `collide run` (every default).
    pub fn defaults() -> Self {
        #[derive(Parser)]
        struct Only {
            #[command(flatten)]
            a: RunArgs,
        }
        Only::try_parse_from(["run"]).expect("the defaults parse").a
    }

    /// The engine to run: the one named, else pinned (a checkpoint's writer is filled in by
    /// [`resume::with_checkpoint_engine`] before this is asked).
    pub fn engine(&self) -> EngineKind {
        self.engine.unwrap_or(EngineKind::Pinned)
    }

    /// The run's settings, or why the options do not make one (a usage error).
    pub fn config(&self) -> Result<RunConfig> {
        let threads = self.threads.unwrap_or_else(|| {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        });
        if threads == 0 || threads > MAX_THREADS {
            return Err(Error::Usage(format!(
                "--threads must be between 1 and {MAX_THREADS}, not {threads}"
            )));
        }
        if let Pinning::List(ids) = &self.pin {
            crate::team::check_list(ids, &crate::team::Topology::live()).map_err(Error::Usage)?;
        }
        if self.supercell == 0 {
            return Err(Error::Usage("--supercell must be at least 1".into()));
        }
        if self.group_width == Some(0) {
            return Err(Error::Usage("--group-width must be at least 1".into()));
        }
        if !(self.cell_size >= 2.0 && self.cell_size.is_finite()) {
            return Err(Error::Usage(format!(
                "--cell-size must be at least 2 radii, not {}",
                self.cell_size
            )));
        }
        if self.max_passes == 0 || self.max_passes > 100_000_000 {
            return Err(Error::Usage(format!(
                "--max-passes must be between 1 and 100000000, not {}",
                self.max_passes
            )));
        }
        if self.substeps == 0 || self.substeps > 4096 {
            return Err(Error::Usage(format!(
                "--substeps must be between 1 and 4096, not {}",
                self.substeps
            )));
        }
        if !(self.tolerance >= 0.0 && self.tolerance.is_finite()) {
            return Err(Error::Usage(format!(
                "--tolerance must be a non-negative number, not {}",
                self.tolerance
            )));
        }
        if self.balance_every == 0
            || self
                .balance_threshold
                .partial_cmp(&1.0)
                .is_none_or(|o| o.is_lt())
        {
            return Err(Error::Usage(format!(
                "--balance-every must be at least 1 and --balance-threshold at least 1.0, not {} and {}",
                self.balance_every, self.balance_threshold
            )));
        }
        if self.every.is_some() && self.checkpoint.is_none() {
            return Err(Error::Usage("--every K needs --checkpoint FILE".into()));
        }
        if self.every == Some(0) {
            return Err(Error::Usage("--every must be at least 1".into()));
        }
        if self.checkpoint.is_some() && self.substeps > 1 {
            return Err(Error::Usage(
                "--checkpoint saves whole steps of the exact model; not with --substeps".into(),
            ));
        }
        // What the engine cannot do, from its capabilities (`EngineKind::caps`).
        let (engine, caps) = (self.engine(), self.engine().caps());
        let refusals = [
            (
                self.check && !caps.time_stepped,
                "--check validates the time-stepped model (notes/model.md), whose discs move a whole step before they collide; this engine's do not (use --observe or --accuracy)",
            ),
            (
                self.substeps > 1 && !caps.time_stepped,
                "--substeps refines the time-stepped engines' step; this engine has none",
            ),
            (
                self.precision != Precision::F64 && !caps.f32,
                "--precision f32: this engine computes in f64 (the f64 yardstick)",
            ),
            (
                self.observe.is_some() && !caps.observe,
                "--observe: this engine does not measure its collisions",
            ),
            (
                self.checkpoint.is_some() && !caps.checkpoints,
                "--checkpoint: this engine writes no checkpoints",
            ),
            (
                self.task_log.is_some() && !caps.task_log,
                "--task-log records the pinned engine's tasks; use it with --engine pinned",
            ),
            (
                self.shares.is_some() && !caps.speed_shares,
                "--shares weighs the pinned engine's static splits; use it with --engine pinned",
            ),
            (
                self.numa.is_some() && !caps.speed_shares,
                "--numa places the pinned team's memory; use it with --engine pinned",
            ),
            (
                !self.handicap.is_empty() && !caps.speed_shares,
                "--handicap slows the pinned engine's workers; use it with --engine pinned",
            ),
        ];
        if let Some((_, why)) = refusals.iter().find(|(refused, _)| *refused) {
            return Err(Error::Usage(format!("--engine {}: {why}", engine.name())));
        }
        // Options the engine would ignore, refused with the engines that take them (the
        // message made only for a refusal).
        let takers = |takes: fn(&crate::state::config::EngineCaps) -> bool| {
            let names: Vec<&str> = EngineKind::all()
                .iter()
                .map(|e| e.caps())
                .filter(takes)
                .map(|c| c.name)
                .collect();
            names.join(", ")
        };
        let ignored = if self.strategy != StrategyKind::Supercell && !caps.strategies {
            Some(format!(
                "--strategy {}: this engine resolves in its own order (the reference's serial \
                 passes, the exact engine's events); the engines that take it: {}",
                self.strategy.name(),
                takers(|c| c.strategies)
            ))
        } else if self.skin != crate::state::config::SkinSize::Radii(0.0) && !caps.skin {
            Some(format!(
                "--skin keeps a detection list between steps, which this engine has none of; \
                 the engines that take it: {}",
                takers(|c| c.skin)
            ))
        } else {
            None
        };
        if let Some(why) = ignored {
            return Err(Error::Usage(format!("--engine {}: {why}", engine.name())));
        }
        if let Some((w, f)) = self.handicap.iter().find(|(w, _)| *w >= threads) {
            return Err(Error::Usage(format!(
                "--handicap {w}:{f}: there is no worker {w} in a team of {threads} (workers 0..{})",
                threads - 1
            )));
        }
        Ok(RunConfig {
            threads,
            max_passes: self.max_passes,
            stall_factor: self.stall_factor,
            stall_window: self.stall_window,
            on_cap: self.on_cap,
            tolerance: self.tolerance,
            strategy: self.strategy,
            supercell: self.supercell,
            group_width: self.group_width,
            cell_radii: self.cell_size,
            skin: self.skin,
            tiles: self.tiles,
            sweep: self.sweep,
            pair_streams: self.pair_streams as usize,
            rows: self.rows,
            row_chunk: self.row_chunk,
            subpass_sync: self.subpass_sync,
            task_log: self.task_log.is_some(),
            max_pairs: self.max_pairs,
            pin: self.pin.clone(),
            stats: self.stats || self.stats_json.is_some(),
            accuracy: self.accuracy,
            observe: self.observe.is_some(),
            substeps: self.substeps,
            show_pinning: self.show_pinning,
            precision: self.precision,
            shortcuts: Shortcuts::without(&self.no_shortcut),
            strips: crate::geometry::decompose::StripPolicy {
                mode: self.strips,
                every: self.balance_every,
                threshold: self.balance_threshold,
            },
            checkpoint: self
                .checkpoint
                .clone()
                .map(|path| crate::state::config::CheckpointPlan {
                    path,
                    every: self.every,
                    engine: self.engine(),
                }),
            team: self.team.clone(),
            shares: self.shares.unwrap_or_default(),
            handicap: self.handicap.clone(),
            numa: self.numa != Some(crate::state::config::NumaMode::Off),
            regions: self.regions,
        })
    }
}

/// `--max-error`'s value: a fraction (`0.03`) or a percentage (`3%`), above 0 and below 1.
pub fn parse_max_error(s: &str) -> std::result::Result<f64, String> {
    let t = s.trim();
    let (num, scale) = match t.strip_suffix('%') {
        Some(p) => (p.trim(), 0.01),
        None => (t, 1.0),
    };
    let v: f64 = num
        .parse()
        .map_err(|_| format!("'{s}' is not a number (give a fraction like 0.03 or 3%)"))?;
    let e = v * scale;
    if !e.is_finite() || e <= 0.0 || e >= 1.0 {
        return Err(format!(
            "'{s}' is not an error the budget can meet: give a fraction above 0 and below 1 \
             (0.03, or 3%)"
        ));
    }
    Ok(e)
}

#[cfg(test)]
mod tests {
    #[test]
    fn budgets_parse_as_fractions_or_percentages() {
        use super::parse_max_error;
        assert_eq!(parse_max_error("0.03"), Ok(0.03));
        assert_eq!(parse_max_error("3%"), Ok(0.03));
        assert_eq!(parse_max_error(" 20 % "), Ok(0.2));
        for bad in [
            "0", "-0.1", "1", "100%", "1.5", "nan", "inf", "abc", "", "%",
        ] {
            assert!(parse_max_error(bad).is_err(), "{bad} was taken");
        }
    }

    use super::*;

    /// The options of `collide run ARGS...`.
    fn parse(args: &[&str]) -> RunArgs {
        #[derive(Parser)]
        struct Only {
            #[command(flatten)]
            a: RunArgs,
        }
        Only::try_parse_from(std::iter::once("run").chain(args.iter().copied()))
            .expect("the options parse")
            .a
    }

    /// Every engine is refused exactly what its capabilities say it cannot do, by name.
    #[test]
    fn the_capabilities_decide_what_an_engine_refuses() {
        let mut refused = 0;
        for &kind in EngineKind::all() {
            let (name, caps) = (kind.name(), kind.caps());
            for (args, can) in [
                (vec!["--check"], caps.time_stepped),
                (vec!["--substeps", "2"], caps.time_stepped),
                (vec!["--precision", "f32"], caps.f32),
                (vec!["--observe", "o.csv"], caps.observe),
                (vec!["--checkpoint", "c.txt"], caps.checkpoints),
                (vec!["--task-log", "t.csv"], caps.task_log),
                (vec!["--shares", "equal"], caps.speed_shares),
                (vec!["--handicap", "0:0.5"], caps.speed_shares),
                (vec!["--numa", "off"], caps.speed_shares),
                (vec!["--strategy", "cell"], caps.strategies),
                (vec!["--skin", "auto"], caps.skin),
                (vec!["--skin", "0.5"], caps.skin),
            ] {
                let mut all = vec!["--engine", name];
                all.extend(&args);
                match parse(&all).config() {
                    Ok(_) => assert!(can, "--engine {name} {args:?} was not refused"),
                    Err(e) => {
                        assert!(!can, "--engine {name} {args:?}: {e}");
                        assert!(e.to_string().contains(&format!("--engine {name}")), "{e}");
                        refused += 1;
                    }
                }
            }
            let threads = parse(&["--engine", name, "-t", "3"])
                .config()
                .unwrap()
                .threads;
            assert_eq!(kind.threads(threads), if caps.threads { 3 } else { 1 });
        }
        // The reference engine's f32, the exact engine's --check, --substeps and f32, and
        // --task-log, --shares, --handicap and --numa for every engine but the pinned one;
        // --strategy for the reference and exact engines, and the two --skin for those and
        // MPI.
        assert_eq!(refused, 1 + 3 + 4 * 4 + 2 + 2 * 3);
        // The default strategy and no skin are what every engine runs, so never refused; a
        // refusal names the engines that take the option.
        for &kind in EngineKind::all() {
            let ok = parse(&[
                "--engine",
                kind.name(),
                "--strategy",
                "supercell",
                "--skin",
                "0",
            ]);
            assert!(ok.config().is_ok(), "{}", kind.name());
        }
        let e = parse(&["--engine", "exact", "--strategy", "rows"])
            .config()
            .unwrap_err();
        assert!(e.to_string().contains("take it: pinned, rayon, mpi"), "{e}");
    }

    /// The names are the command line's, in every direction.
    #[test]
    fn names_are_the_command_lines() {
        for &kind in EngineKind::all() {
            assert_eq!(EngineKind::from_name(kind.name()), Some(kind));
            let value = <EngineKind as clap::ValueEnum>::to_possible_value(&kind).unwrap();
            assert_eq!(value.get_name(), kind.name());
        }
        for s in <StrategyKind as clap::ValueEnum>::value_variants() {
            let value = clap::ValueEnum::to_possible_value(s).unwrap();
            assert_eq!(value.get_name(), s.name());
        }
    }
}
