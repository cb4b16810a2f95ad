//! The command line: `collide run|gen|check`, the course's `collide INPUT NUM_THREADS`, and a
//! bare `collide` that runs the built-in default scene.

use crate::engine::{EngineKind, OnCap, RunConfig, Shortcut, Shortcuts};
use crate::error::{Error, Result};
use crate::format::checkpoint::Resume;
use crate::format::{AtomicFile, read_scene, read_trace, write_state};
use crate::real::Precision;
use crate::resolve::{RowSchedule, StrategyKind, SubpassSync, Sweep};
use crate::run;
use crate::scene::Scene;
use crate::scenegen::{self, GenParams};
use crate::team::Pinning;
use crate::validate::{Validator, check_ids};
use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

/// The built-in default scene: about 10 000 discs, density 0.9, 100 steps.
pub const DEFAULT_PRESET: &str = "rush-10k-0.9";

#[derive(Parser, Debug)]
#[command(
    name = "collide",
    version,
    about = "Lock-free parallel simulator of elastic hard discs in a square box.",
    after_help = "Also: `collide INPUT NUM_THREADS` (the course's form: prints the final state), and `collide` alone runs a built-in scene."
)]
struct Cli {
    #[command(subcommand)]
    cmd: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Simulate a scene.
    Run(Box<RunArgs>),
    /// Generate a scene file.
    Gen(GenArgs),
    /// Run a study (experiments/*.toml): every configuration, warm-up, repetitions; CSV out.
    Sweep {
        /// The study definition.
        study: PathBuf,
        /// Output folder (CSV, per-run statistics, inputs).
        #[arg(long)]
        out: PathBuf,
        /// Also draw the charts into OUT.
        #[arg(long)]
        plot: bool,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Draw the charts of a sweep (its summary.csv) as PNG files.
    Plot {
        /// A sweep's summary.csv.
        summary: PathBuf,
        /// Output folder (default: beside the CSV).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Draw a line chart of two columns of any CSV, one line per value of a third.
    Chart(ChartArgs),
    /// Render a run as PNG snapshots and an animated GIF.
    Render(crate::render::RenderArgs),
    /// Turn a sweep's results (or a folder of sweeps) into one self-contained HTML page,
    /// DIR/report.html: machine, pinning, commands, tables, charts and fits.
    Report {
        /// A sweep's output folder, or a folder of them (what `make lab` writes).
        dir: PathBuf,
    },
    /// Validate a trace against its input, step by step.
    Check {
        /// The input scene.
        input: PathBuf,
        /// The trace (every step 1..S).
        trace: PathBuf,
    },
}

/// Options of `collide chart`.
#[derive(Args, Debug)]
struct ChartArgs {
    /// The CSV (comma-separated, a header row, no quoting).
    csv: PathBuf,
    /// Column for x.
    #[arg(long)]
    x: String,
    /// Column for y.
    #[arg(long)]
    y: String,
    /// Column whose values name the lines.
    #[arg(long)]
    series: Option<String>,
    /// Column whose values label each point (for trade-off charts whose points crowd).
    #[arg(long)]
    labels: Option<String>,
    /// Draw the Pareto front over all points (lower x and lower y are better).
    #[arg(long)]
    front: bool,
    /// Column with each point's y error (an error bar of plus and minus it).
    #[arg(long)]
    yerr: Option<String>,
    /// Chart title.
    #[arg(long, default_value = "")]
    title: String,
    /// Description of the x axis (default: the column's name).
    #[arg(long)]
    xdesc: Option<String>,
    /// Description of the y axis (default: the column's name).
    #[arg(long)]
    ydesc: Option<String>,
    /// Output PNG.
    #[arg(long)]
    out: PathBuf,
    /// Logarithmic x axis.
    #[arg(long)]
    logx: bool,
    /// Logarithmic y axis.
    #[arg(long)]
    logy: bool,
}

/// Options of `collide run`.
#[derive(Args, Debug, Clone)]
struct RunArgs {
    /// Input scene file (or use --preset).
    input: Option<PathBuf>,
    /// Run a generated preset scene instead of a file (see `collide gen --list`).
    #[arg(help_heading = "Scene", long, conflicts_with = "input")]
    preset: Option<String>,
    /// Worker threads (default: all available CPUs).
    ///
    /// With the pinned engine under `--team adapt` (the default) no step runs more workers than
    /// the machine has cores; `--team fixed` runs them all.
    #[arg(help_heading = "Engine and team", long, short = 't')]
    threads: Option<usize>,
    /// Engine.
    ///
    /// `mpi` needs the build with `--features mpi` and runs under mpirun (README, "Beyond one
    /// machine"). `exact` runs hard-disc states only, such as `collide gen --preset gas-N-ETA`;
    /// the course's inputs overlap and are refused (README, "Exact dynamics").
    #[arg(help_heading = "Engine and team", long, value_enum, default_value_t = EngineKind::Pinned)]
    engine: EngineKind,
    /// Write the final state here.
    ///
    /// One line per disc, `S i x y vx vy` with 8 decimals, in id order. Written under a
    /// temporary name and renamed when complete, so a failed run leaves nothing behind.
    #[arg(help_heading = "Output", long)]
    out: Option<PathBuf>,
    /// Write every step here.
    ///
    /// The course's text format; or, by the extension, `FILE.npy` (a NumPy array (S, N, 4) of
    /// float64 x, y, vx, vy in id order, written step by step; `numpy.load(FILE,
    /// mmap_mode="r")`) or `FILE.xyz` (extended XYZ for OVITO and ASE: `Lattice`, `Properties`,
    /// a radius per disc).
    #[arg(help_heading = "Output", long)]
    trace: Option<PathBuf>,
    /// Validate every step in memory.
    ///
    /// MODEL.md's rules and tolerances, after every step; the summary says whether the run was
    /// valid and the exit code is 4 if not.
    #[arg(help_heading = "Validation and accuracy", long)]
    check: bool,
    /// Most resolution passes in one step.
    ///
    /// A step that reaches it stops the run (exit 3) or, with `--on-cap continue`, ends with
    /// its collisions left and counts them.
    #[arg(help_heading = "When a step ends", long, default_value_t = 1_000_000)]
    max_passes: u64,
    /// What reaching --max-passes (or a jam) does.
    #[arg(help_heading = "When a step ends", long, value_enum, default_value_t = OnCap::Fail)]
    on_cap: OnCap,
    /// Declare a step jammed after this many collisions per overlapping pair or wall disc...
    ///
    /// A step is jammed after more than F collisions per candidate and W passes (`--stall-
    /// window`) without a new lowest collision count. 0 turns the detection off.
    #[arg(help_heading = "When a step ends", long, default_value_t = 10)]
    stall_factor: u64,
    /// ...and this many passes without a new fewest collisions per pass (0: never jammed).
    #[arg(help_heading = "When a step ends", long, default_value_t = 1000)]
    stall_window: u64,
    /// Resolution strategy: cell, supercell or rows (parallel engines).
    ///
    /// All give valid results; `notes/design.md` compares them. The MPI engine runs
    /// `supercell`, `cell` and `rows`.
    #[arg(help_heading = "Resolution", long, value_enum, default_value_t = StrategyKind::Supercell)]
    strategy: StrategyKind,
    /// Supercell side in cells (resolution granularity; for rows, rows per group).
    ///
    /// Resolution groups of K rows by W columns of cells (`--group-width`, default 3K;
    /// `--group-width 8` with K = 8 for square 8 x 8).
    #[arg(help_heading = "Resolution", long, default_value_t = 8)]
    supercell: usize,
    /// Supercell width in cells (default: 3 x --supercell; equal to it for square supercells).
    #[arg(help_heading = "Resolution", long)]
    group_width: Option<usize>,
    /// Detection cell side in radii (at least 2).
    ///
    /// Detection cells of this side in radii; the default 2 is the smallest that finds every
    /// pair from the half stencil (`notes/experiments.md` has the cell-size study).
    #[arg(help_heading = "Detection", long, default_value_t = 2.0)]
    cell_size: f64,
    /// Verlet skin of the detection in radii, or auto (sized from the fastest disc): the pairs
    /// closer than 2r + skin are listed and reused until some disc has moved half the skin.
    /// 0 (the default): detect afresh every step. Pinned and rayon engines; MPI runs without.
    ///
    /// Pays on slow scenes (1.6x where discs move 0.05 r a step), not on the course's rushes.
    /// Same bits at every thread count and on rayon, but not those without a skin
    /// (`notes/experiments.md`, "The detection skin").
    #[arg(help_heading = "Detection", long, default_value = "0")]
    skin: crate::config::SkinSize,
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
    tiles: crate::config::Tiles,
    /// Sub-pass order from pass to pass (parallel engines).
    #[arg(help_heading = "Resolution", long, value_enum, default_value_t = Sweep::Forward)]
    sweep: Sweep,
    /// Resolve a unit's pairs interleaved from this many streams, so a core overlaps that many
    /// dependency chains (1: detection's order, a disc's pairs in a row). Changes the bits,
    /// the same way at every thread count (parallel engines).
    ///
    /// 1-64, default 4 (`notes/design.md`, "Pairs in streams").
    #[arg(help_heading = "Resolution", long, default_value_t = crate::config::PAIR_STREAMS as u64, value_parser = clap::value_parser!(u64).range(1..=64))]
    pair_streams: u64,
    /// How supercell rows are shared among workers in a sub-pass (pinned engine).
    ///
    /// rebalance (default): in gathering and detection cyclic chunks of `--row-chunk` rows, an
    /// idle worker claiming rows not yet started; in resolution one block of rows per worker,
    /// split anew every pass by the work each row cost in the pass before. steal: cyclic chunks
    /// and claims throughout. cyclic, block, dynamic: the plain schedules, for comparison. Same
    /// bits under every one.
    #[arg(help_heading = "Schedule of the pinned team", long, value_enum, default_value_t = RowSchedule::Rebalance)]
    rows: RowSchedule,
    /// Rows per chunk of the cyclic row schedule.
    #[arg(
        help_heading = "Schedule of the pinned team",
        long,
        default_value_t = 4
    )]
    row_chunk: usize,
    /// How sub-passes are kept apart (pinned engine): a barrier after each, or each row
    /// waiting for its neighbouring rows only.
    ///
    /// neighbours (default): one barrier per pass, each row waiting for the two rows next to
    /// it; barrier: a barrier after every group of sub-passes. Same bits.
    #[arg(help_heading = "Schedule of the pinned team", long, value_enum, default_value_t = SubpassSync::Neighbours)]
    subpass_sync: SubpassSync,
    /// Most overlapping pairs in one step (default: 64 per disc + 4000000).
    ///
    /// Many discs on one spot would need N^2/2 pairs; such a scene stops with a message (exit
    /// 3) instead of exhausting memory.
    #[arg(help_heading = "When a step ends", long)]
    max_pairs: Option<u64>,
    /// Core pinning: compact, spread, none, or a list of CPU ids like 0,2,4.
    ///
    /// The topology comes from sysfs; `--show-pinning` prints it.
    #[arg(help_heading = "Engine and team", long, default_value = "compact")]
    pin: Pinning,
    /// Print which core each worker got.
    #[arg(help_heading = "Engine and team", long)]
    show_pinning: bool,
    /// Switch shortcuts off, to measure what they save: edge-walls, sized-grid, reuse-bins,
    /// skip-quiet, skin (comma-separated; parallel engines).
    ///
    /// Every shortcut but skin leaves the results identical.
    #[arg(help_heading = "Detection", long, value_enum, value_delimiter = ',')]
    no_shortcut: Vec<Shortcut>,
    /// Floating-point type the engine stores and computes in (pinned and rayon engines).
    ///
    /// f32 runs through the same engine code; boxes that f32 cannot hold are refused, and the
    /// summary warns about its rounding.
    #[arg(help_heading = "Engine and team", long, value_enum, default_value_t = Precision::F64)]
    precision: Precision,
    /// Approach tolerance of the pair rule (the model's is 1e-7).
    #[arg(help_heading = "Validation and accuracy", long, default_value_t = crate::model::APPROACH_TOL)]
    tolerance: f64,
    /// Print per-phase latency percentiles.
    ///
    /// Per-phase latency percentiles (an HdrHistogram per worker); waits at barriers (in
    /// resolve also for neighbouring rows); passes per step; and per worker the steps it ran
    /// and its time working, waiting for the others and runnable without a CPU (the kernel's
    /// run-queue wait: what a busy neighbour or a shared core costs).
    #[arg(help_heading = "Statistics", long)]
    stats: bool,
    /// Measure accuracy after every step: discs still colliding, deepest overlap, drift.
    ///
    /// With `--substeps k`, each step moves k times by v/k: not the exact model, so not with
    /// `--check`.
    #[arg(help_heading = "Validation and accuracy", long)]
    accuracy: bool,
    /// Write the physical observables of every step as CSV here: t, collisions, wall_hits,
    /// Z_wall, Z_virial, approach_speed, kurtosis, msd, kT (every engine but MPI measures its
    /// collisions' impulses), with block averages in the summary.
    ///
    /// The one-step pressures too. Block averages (last half of the run, 10 blocks) with error
    /// bars go in the summary (`src/observe.rs`).
    #[arg(help_heading = "Output", long)]
    observe: Option<PathBuf>,
    /// Moves per step, each of v/k, with resolution after each (approaches true hard-disc
    /// dynamics; 1 is the exact model).
    #[arg(help_heading = "Validation and accuracy", long, default_value_t = 1)]
    substeps: u64,
    /// Write the statistics as JSON here (implies --stats).
    #[arg(help_heading = "Statistics", long)]
    stats_json: Option<PathBuf>,
    /// Write what every resolve task examined as CSV here (pinned engine): step, pass,
    /// sub-pass, row, candidates, collisions. Input for `experiments/schedsim.py`.
    #[arg(help_heading = "Statistics", long)]
    task_log: Option<PathBuf>,
    /// Write the state, at full precision and in the engine's order, to this file when the run
    /// is interrupted (SIGINT, SIGTERM) and, with --every, every K steps; `collide run FILE`
    /// continues it to exactly the bytes of a run never stopped.
    ///
    /// A second interrupt stops at once. The checkpoint continues under any engine and thread
    /// count, and with the course form `collide FILE T`.
    #[arg(help_heading = "Output", long)]
    checkpoint: Option<PathBuf>,
    /// With --checkpoint: also every K steps.
    #[arg(help_heading = "Output", long)]
    every: Option<u64>,
    /// MPI engine: fixed strips of equal rows, or strips moved by load (discs and the
    /// resolution cost of each row) when the balance drifts.
    ///
    /// With balance, the cuts move every `--balance-every` steps when the largest strip's load
    /// exceeds the mean by `--balance-threshold`.
    #[arg(help_heading = "MPI engine", long, value_enum, default_value_t = crate::decompose::StripMode::Balance)]
    strips: crate::decompose::StripMode,
    /// MPI engine: steps between balance checks.
    #[arg(help_heading = "MPI engine", long, default_value_t = 10)]
    balance_every: u64,
    /// MPI engine: move the strips when the largest strip load exceeds the mean by this factor.
    #[arg(help_heading = "MPI engine", long, default_value_t = 1.05)]
    balance_threshold: f64,
    /// Team size from step to step (pinned engine): adapt (no more workers than cores, and
    /// fewer while other programs take cores), fixed (every worker in every step: the lockstep
    /// team of any size), or a list of sizes to cycle through, like 2,1,3 (tests).
    ///
    /// Under adapt a worker whose core another program takes (its run-queue wait, from
    /// /proc/thread-self/schedstat) is left out and let back once /proc/loadavg shows the core
    /// free. Same bits at any size; the summary says how many steps ran at each size.
    #[arg(help_heading = "Engine and team", long, default_value = "adapt")]
    team: crate::config::TeamPolicy,
    /// Print no summary.
    #[arg(help_heading = "Output", long, short = 'q')]
    quiet: bool,
}

#[derive(Args, Debug)]
struct GenArgs {
    /// Start from a preset (see --list); other options override it.
    #[arg(long)]
    preset: Option<String>,
    /// List the presets.
    #[arg(long)]
    list: bool,
    /// Number of discs.
    #[arg(long)]
    n: Option<usize>,
    /// Side of the square.
    #[arg(long)]
    l: Option<u64>,
    /// Radius.
    #[arg(long)]
    r: Option<u64>,
    /// Area fraction; sets L from N and r.
    #[arg(long, conflicts_with = "l")]
    density: Option<f64>,
    /// Steps.
    #[arg(long)]
    steps: Option<u64>,
    /// Lowest velocity component.
    #[arg(long, allow_negative_numbers = true)]
    vmin: Option<f64>,
    /// Highest velocity component.
    #[arg(long, allow_negative_numbers = true)]
    vmax: Option<f64>,
    /// Random seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Gas scenes: the temperature kT (unit mass, velocities per step; default (r/10)^2).
    #[arg(long)]
    kt: Option<f64>,
    /// Gas scenes: Maxwell-Boltzmann velocities, or every disc at one speed.
    #[arg(long, value_enum)]
    speeds: Option<scenegen::Speeds>,
    /// Output file (default: standard output).
    #[arg(long)]
    out: Option<PathBuf>,
}

impl RunArgs {
    fn defaults() -> Self {
        #[derive(Parser)]
        struct Only {
            #[command(flatten)]
            a: RunArgs,
        }
        Only::try_parse_from(["run"]).expect("the defaults parse").a
    }

    fn config(&self) -> Result<RunConfig> {
        let threads = self.threads.unwrap_or_else(|| {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        });
        if threads == 0 || threads > 1024 {
            return Err(Error::Usage(format!(
                "--threads must be between 1 and 1024, not {threads}"
            )));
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
        if self.engine == EngineKind::Exact {
            let why = if self.check {
                Some(
                    "--check validates the time-stepped model (MODEL.md), whose discs move a whole step before they collide; the exact engine's do not (use --observe or --accuracy)",
                )
            } else if self.substeps > 1 {
                Some("--substeps refines the time-stepped engines' step; the exact engine has none")
            } else if self.precision != Precision::F64 {
                Some("--precision f32: the exact engine computes in f64")
            } else {
                None
            };
            if let Some(why) = why {
                return Err(Error::Usage(format!("--engine exact: {why}")));
            }
        }
        if self.precision != Precision::F64 && self.engine == EngineKind::Reference {
            return Err(Error::Usage(
                "--precision f32 runs the pinned and rayon engines; the reference engine is the f64 yardstick".into(),
            ));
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
            strips: crate::decompose::StripPolicy {
                mode: self.strips,
                every: self.balance_every,
                threshold: self.balance_threshold,
            },
            resume: None,
            checkpoint: self
                .checkpoint
                .clone()
                .map(|path| crate::config::CheckpointPlan {
                    path,
                    every: self.every,
                }),
            team: self.team.clone(),
        })
    }
}

fn preset_params(name: &str) -> Result<GenParams> {
    match preset_recipe(name)? {
        scenegen::Recipe::Uniform(p) => Ok(p),
        scenegen::Recipe::Gas(_) => Err(Error::Usage(format!(
            "'{name}' is a gas scene; it takes --n, --kt, --speeds, --steps and --seed"
        ))),
    }
}

/// The scene of a recipe named `name`; an error if it cannot be made.
fn recipe_scene(r: &scenegen::Recipe, name: &str) -> Result<Scene> {
    r.scene().map_err(|e| Error::Usage(format!("{name}: {e}")))
}

fn preset_recipe(name: &str) -> Result<scenegen::Recipe> {
    scenegen::recipe(name).ok_or_else(|| {
        let names: Vec<&str> = scenegen::PRESETS.iter().map(|p| p.name).collect();
        Error::Usage(format!(
            "unknown preset '{name}'; the presets are: {}",
            names.join(", ")
        ))
    })
}

/// The scene to run: an input file, a checkpoint (with where to resume), or a preset.
fn load_scene(a: &RunArgs) -> Result<(Scene, Option<Resume>)> {
    match (&a.input, &a.preset) {
        (Some(p), _) => read_input(p),
        (None, Some(name)) => Ok((recipe_scene(&preset_recipe(name)?, name)?, None)),
        (None, None) => Err(Error::Usage(
            "collide run needs an INPUT file or --preset NAME".into(),
        )),
    }
}

/// An input file or a checkpoint (told apart by its first line).
fn read_input(p: &std::path::Path) -> Result<(Scene, Option<Resume>)> {
    if crate::format::checkpoint::is_checkpoint(p) {
        let (scene, resume) = crate::format::checkpoint::read_checkpoint(p)?;
        Ok((scene, Some(resume)))
    } else {
        Ok((read_scene(p)?, None))
    }
}

/// The settings of a run that resumes `resume` (if any): refuses what a checkpoint cannot
/// carry on, and lets an interrupt wait for the step's end when checkpoints are written.
fn resume_config(mut cfg: RunConfig, resume: Option<Resume>) -> Result<RunConfig> {
    if resume.is_some() && cfg.substeps > 1 {
        return Err(Error::Usage(
            "a checkpoint continues the exact model; not with --substeps".into(),
        ));
    }
    if let Some(r) = &resume {
        // The checkpoint's type is the run's: the same bits need the same arithmetic.
        cfg.precision = r.precision;
    }
    cfg.resume = resume.map(std::sync::Arc::new);
    if cfg.checkpoint.is_some() {
        crate::interrupt::defer();
    }
    Ok(cfg)
}

fn cmd_run(a: &RunArgs) -> Result<()> {
    let cfg = a.config()?;
    if a.task_log.is_some() && a.engine != EngineKind::Pinned {
        return Err(Error::Usage(
            "--task-log records the pinned engine's tasks; use it with --engine pinned".into(),
        ));
    }
    #[cfg(feature = "mpi")]
    if a.engine == EngineKind::Mpi {
        return cmd_run_mpi(a, &cfg);
    }
    let t0 = std::time::Instant::now();
    let (mut scene, resume) = load_scene(a)?;
    // Only a file is read; a preset is generated.
    let read = if a.input.is_some() {
        t0.elapsed()
    } else {
        std::time::Duration::ZERO
    };
    let cfg = resume_config(cfg, resume)?;
    warn_precision(&scene, &cfg)?;
    let out = run::simulate(&mut scene, a.engine, &cfg, a.trace.as_deref(), a.check)?;
    write_run_files(a, &cfg, &scene, &out, read)
}

/// `collide run --engine mpi` on every rank: rank 0 reads the scene and writes every file;
/// a failure on any rank ends every rank with the same message and exit code.
#[cfg(feature = "mpi")]
fn cmd_run_mpi(a: &RunArgs, cfg: &RunConfig) -> Result<()> {
    use crate::engine::mpi;
    let (rank, ranks) = mpi::init(cfg.stats, cfg.threads)?;
    let (mut scene, resume) = mpi::share_scene(|| {
        let (scene, resume) = load_scene(a)?;
        warn_precision(&scene, cfg)?;
        // Files rank 0 will write: refuse an unwritable one before any rank starts.
        for path in [&a.out, &a.trace, &a.stats_json, &a.checkpoint]
            .into_iter()
            .flatten()
        {
            drop(AtomicFile::create(path)?);
        }
        Ok((scene, resume))
    })?;
    let cfg = &resume_config(cfg.clone(), resume)?;
    if rank == 0 {
        let lay = crate::world::Layout::new(&scene, cfg)?;
        if ranks > lay.sdy {
            eprintln!(
                "collide: {ranks} ranks but only {} supercell rows: ranks {}..{} stay idle \
                 (smaller --supercell gives more rows)",
                lay.sdy,
                lay.sdy,
                ranks - 1
            );
        }
    }
    let (trace, check) = if rank == 0 {
        (a.trace.as_deref(), a.check)
    } else {
        (None, false)
    };
    let done = run::simulate(&mut scene, EngineKind::Mpi, cfg, trace, check).and_then(|out| {
        if rank == 0 {
            write_run_files(a, cfg, &scene, &out, std::time::Duration::ZERO)
        } else {
            Ok(())
        }
    });
    mpi::agree(done)
}

fn warn_precision(scene: &Scene, cfg: &RunConfig) -> Result<()> {
    for w in crate::accuracy::precision_check(scene, cfg.precision).map_err(Error::Usage)? {
        eprintln!("collide: {w}");
    }
    if cfg.precision == Precision::F32 {
        let tol = crate::real::engine_tolerance::<f32>(cfg.tolerance, scene);
        if tol > cfg.tolerance {
            eprintln!(
                "collide: f32: approach tolerance raised from {:e} to {tol:.2e} (f32 spacing x radius x largest speed), \
                 below which rounding keeps pairs colliding for ever",
                cfg.tolerance
            );
        }
    }
    Ok(())
}

/// The files and the summary of a finished run.
/// `read` is how long reading the input took (shown in the summary; zero: not measured).
fn write_run_files(
    a: &RunArgs,
    cfg: &RunConfig,
    scene: &Scene,
    out: &run::Outcome,
    read: std::time::Duration,
) -> Result<()> {
    for w in run::pin_warnings(&out.stats) {
        eprintln!("collide: {w}");
    }
    let t0 = std::time::Instant::now();
    if let Some(path) = &a.out {
        write_state(path, scene.steps, scene)?;
    }
    let written = t0.elapsed();
    if !a.quiet {
        say(run::summary(scene, a.engine, cfg, out))?;
        let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
        match (read.is_zero(), &a.out) {
            (false, Some(_)) => say(format!(
                "I/O: input read in {:.1} ms, final state written in {:.1} ms\n",
                ms(read),
                ms(written)
            ))?,
            (false, None) => say(format!("I/O: input read in {:.1} ms\n", ms(read)))?,
            _ => {}
        }
    }
    if let (Some(ph), false) = (&out.stats.phases, a.quiet) {
        say(ph.table())?;
    }
    if let (Some(path), Some(rec)) = (&a.observe, &out.observed) {
        if !rec.rows.first().is_none_or(|r| r.imp.measured) {
            eprintln!(
                "collide: --observe: the {:?} engine does not measure collision impulses; the \
                 pressure and approach-speed columns are empty (every other engine measures them)",
                a.engine
            );
        }
        let mut f = AtomicFile::create(path)?;
        f.write_all(rec.csv().as_bytes())?;
        f.commit()?;
    }
    if let Some(path) = &a.task_log {
        let mut f = AtomicFile::create(path)?;
        let mut text = String::from("step,pass,index,sub,row,tile,examined,hits\n");
        for t in &out.stats.tasks {
            use std::fmt::Write as _;
            let _ = writeln!(
                text,
                "{},{},{},{},{},{},{},{}",
                t.step, t.pass, t.index, t.sub, t.row, t.tile, t.examined, t.hits
            );
        }
        f.write_all(text.as_bytes())?;
        f.commit()?;
    }
    if let Some(path) = &a.stats_json {
        let mut doc = out
            .stats
            .phases
            .as_ref()
            .map_or_else(|| serde_json::json!({}), |ph| ph.to_json());
        doc["summary"] = run::summary_json(scene, a.engine, cfg, out);
        let mut f = AtomicFile::create(path)?;
        let text = serde_json::to_string_pretty(&doc).expect("statistics serialise");
        f.write_all(text.as_bytes())?;
        f.commit()?;
    }
    Ok(())
}

fn cmd_gen(a: &GenArgs) -> Result<()> {
    if a.list {
        for p in scenegen::PRESETS {
            say(format!("{:<16} {}\n", p.name, p.about))?;
        }
        say(
            "rush-N-D         family: corner rush (velocities in [2, 5]), N 10k, 100k or 1m, density D (e.g. rush-1m-0.8)\n\
             random-N-D       family: velocities in [-5, 5], N 10k, 100k or 1m, density D (e.g. random-100k-0.7)\n\
             gas-N-ETA        family: a hard-disc gas (no overlaps, Maxwell-Boltzmann at --kt), any N (1k, 2500, 1m), packing fraction ETA up to 0.85 (e.g. gas-10k-0.5)\n",
        )?;
        return Ok(());
    }
    if let Some(scenegen::Recipe::Gas(g)) = a.preset.as_deref().map(preset_recipe).transpose()? {
        return gen_gas(a, g);
    }
    if a.kt.is_some() || a.speeds.is_some() {
        return Err(Error::Usage(
            "--kt and --speeds are for gas scenes (--preset gas-N-ETA)".into(),
        ));
    }
    let mut p = match &a.preset {
        Some(name) => preset_params(name)?,
        None => scenegen::preset("random-1k")
            .expect("built-in preset")
            .params
            .clone(),
    };
    if let Some(v) = a.n {
        p.n = v;
    }
    if let Some(v) = a.r {
        p.r = v;
    }
    if let Some(v) = a.l {
        p.l = v;
    }
    if let Some(d) = a.density {
        if !(d > 0.0 && d.is_finite()) {
            return Err(Error::Usage(format!("--density must be positive, not {d}")));
        }
        p.l = scenegen::side_for_density(p.n, p.r, d);
    }
    if let Some(v) = a.steps {
        p.steps = v;
    }
    if let Some(v) = a.vmin {
        p.vmin = v;
    }
    if let Some(v) = a.vmax {
        p.vmax = v;
    }
    if let Some(v) = a.seed {
        p.seed = v;
    }
    if p.l == 0 || p.r == 0 {
        return Err(Error::Usage("L and r must be positive".into()));
    }
    // The reader's limit, so that a generated scene can always be read back.
    if p.n > (u32::MAX / 2) as usize {
        return Err(Error::Usage(format!(
            "--n {} is more discs than collide supports ({})",
            p.n,
            u32::MAX / 2
        )));
    }
    if !(p.vmin.is_finite() && p.vmax.is_finite() && p.vmin <= p.vmax) {
        return Err(Error::Usage(format!(
            "need finite --vmin <= --vmax, not {} and {}",
            p.vmin, p.vmax
        )));
    }
    write_scene_text(a, &scenegen::generate(&p))
}

/// `collide gen --preset gas-N-ETA`: the gas, and on stderr the packing fraction it hit.
fn gen_gas(a: &GenArgs, mut g: scenegen::GasParams) -> Result<()> {
    if a.l.is_some() || a.r.is_some() || a.density.is_some() || a.vmin.is_some() || a.vmax.is_some()
    {
        return Err(Error::Usage(
            "a gas scene sets L and r from N and its packing fraction, and its velocities from \
             --kt: --l, --r, --density, --vmin and --vmax do not apply"
                .into(),
        ));
    }
    if let Some(v) = a.n {
        g.n = v;
    }
    if let Some(v) = a.steps {
        g.steps = v;
    }
    if let Some(v) = a.seed {
        g.seed = v;
    }
    if let Some(v) = a.speeds {
        g.speeds = v;
    }
    g.kt = a.kt.or(g.kt);
    if g.n > (u32::MAX / 2) as usize {
        return Err(Error::Usage(format!("--n {} is too many discs", g.n)));
    }
    let scene = scenegen::gas::generate(&g).map_err(Error::Usage)?;
    eprintln!(
        "collide: gas of {} discs, L {}, r {}: packing fraction {:.5} (asked {}), kT {:.6e}",
        scene.n(),
        scene.l,
        scene.r,
        scene.density(),
        g.eta,
        scene.energy() / (2.0 * scene.n() as f64)
    );
    write_scene_text(a, &scene)
}

fn write_scene_text(a: &GenArgs, scene: &Scene) -> Result<()> {
    let text = scenegen::scene_text(scene);
    match &a.out {
        Some(path) => {
            let mut f = AtomicFile::create(path)?;
            f.write_all(text.as_bytes())?;
            f.commit()
        }
        None => say(&text),
    }
}

fn cmd_check(input: &std::path::Path, trace: &std::path::Path) -> Result<()> {
    let scene = read_scene(input)?;
    let mut reader = read_trace(trace, &scene)?;
    let mut v = Validator::new(&scene, 20);
    while let Some(step) = reader.next_step()? {
        v.record(check_ids(step.step, &step.counts));
        v.check(step.step, &step.scene);
    }
    match v.report() {
        None => say(format!("valid: {} steps of {} discs\n", v.steps, scene.n())),
        Some(r) => Err(Error::Invalid(r)),
    }
}

fn cmd_sweep(
    study: &std::path::Path,
    out: &std::path::Path,
    plot: bool,
    quiet: bool,
) -> Result<()> {
    let s = crate::experiment::study::Study::load(study)?;
    let t0 = std::time::Instant::now();
    let summary = crate::experiment::sweep::sweep(study, &s, out, !quiet && !cfg!(test))?;
    say(format!(
        "sweep '{}': {} in {:.1} s\n",
        s.name,
        summary.display(),
        t0.elapsed().as_secs_f64()
    ))?;
    if plot {
        cmd_plot(&summary, Some(out))?;
    }
    Ok(())
}

fn cmd_plot(summary: &std::path::Path, out: Option<&std::path::Path>) -> Result<()> {
    let out = out.unwrap_or_else(|| summary.parent().unwrap_or(std::path::Path::new(".")));
    let (files, fits) = crate::experiment::plot::plot_summary(summary, out)?;
    for f in &files {
        say(format!("wrote {}\n", f.display()))?;
    }
    say(&fits)
}

fn cmd_chart(a: &ChartArgs) -> Result<()> {
    use crate::experiment::plot::{Extras, line_chart, read_csv};
    let (csv, x, y, series) = (&a.csv, a.x.as_str(), a.y.as_str(), a.series.as_deref());
    let rows = read_csv(csv)?;
    for c in [
        Some(x),
        Some(y),
        series,
        a.labels.as_deref(),
        a.yerr.as_deref(),
    ]
    .into_iter()
    .flatten()
    {
        if rows.first().is_some_and(|r| !r.contains_key(c)) {
            return Err(Error::Usage(format!("{}: no column '{c}'", csv.display())));
        }
    }
    type Points = Vec<((f64, f64), String, f64)>;
    let mut by: std::collections::BTreeMap<String, Points> = Default::default();
    for r in &rows {
        let v = |c: &str| r[c].parse::<f64>().unwrap_or(f64::NAN);
        let label = a.labels.as_ref().map_or(String::new(), |l| r[l].clone());
        // A row without a value (an empty field, NaN) has no point to draw.
        if !(v(x).is_finite() && v(y).is_finite()) {
            continue;
        }
        let err = a.yerr.as_ref().map_or(f64::NAN, |e| v(e));
        by.entry(series.map_or(String::new(), |s| r[s].clone()))
            .or_default()
            .push(((v(x), v(y)), label, err));
    }
    let (mut labels, mut errs) = (Vec::new(), Vec::new());
    let series: Vec<(String, Vec<(f64, f64)>)> = by
        .into_iter()
        .map(|(k, mut v)| {
            v.sort_by(|a, b| a.0.0.total_cmp(&b.0.0));
            labels.push(v.iter().map(|p| p.1.clone()).collect());
            errs.push(v.iter().map(|p| p.2).collect());
            (k, v.into_iter().map(|p| p.0).collect())
        })
        .collect();
    let extras = Extras {
        labels: a.labels.is_some().then_some(labels),
        front: a.front,
        yerr: a.yerr.is_some().then_some(errs),
        ..Extras::default()
    };
    let (xd, yd) = (
        a.xdesc.as_deref().unwrap_or(x),
        a.ydesc.as_deref().unwrap_or(y),
    );
    line_chart(
        &a.out, &a.title, xd, yd, &series, false, a.logx, a.logy, &extras,
    )?;
    say(format!("wrote {}\n", a.out.display()))
}

/// The course's form: `collide INPUT NUM_THREADS`, printing the final state.
fn cmd_course(input: &str, threads: &str) -> Result<()> {
    let threads: usize = threads.parse().map_err(|_| {
        Error::Usage(format!(
            "NUM_THREADS must be a positive integer, not '{threads}'"
        ))
    })?;
    let mut a = RunArgs::defaults();
    a.threads = Some(threads);
    let (mut scene, resume) = read_input(std::path::Path::new(input))?;
    let cfg = resume_config(a.config()?, resume)?;
    run::simulate(&mut scene, EngineKind::Pinned, &cfg, None, false)?;
    // Printed piece by piece as the pieces are formatted; every piece ends a line, so the
    // line-buffered stdout passes each on whole. A closed pipe is no error (see `say`).
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    stdout_result(crate::format::stream_state(scene.steps, &scene, |p| {
        out.write_all(p)
    }))
}

/// Write text (a summary, a scene, the course form's state) on stdout. A closed pipe
/// (`collide run ... | head -1`) is not an error: the reader took what it wanted, and the
/// run's files (`--out`, `--stats-json`, `--task-log`) must still be written. Any other
/// failure is one.
pub(crate) fn say(text: impl AsRef<[u8]>) -> Result<()> {
    use std::io::Write;
    stdout_result(std::io::stdout().lock().write_all(text.as_ref()))
}

/// A write to stdout as [`say`] judges it: a closed pipe is no error.
fn stdout_result(written: std::io::Result<()>) -> Result<()> {
    match written {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(Error::io(std::path::Path::new("<stdout>"), e))
        }
        _ => Ok(()),
    }
}

/// Whether `arg`, the first argument, is the course form's INPUT rather than a subcommand
/// or an option.
fn is_course_input(arg: &str) -> bool {
    const COMMANDS: [&str; 9] = [
        "run", "gen", "check", "help", "sweep", "plot", "render", "chart", "report",
    ];
    !arg.starts_with('-') && !COMMANDS.contains(&arg)
}

/// Entry point; returns the process exit code.
pub fn main() -> i32 {
    // An interrupted run leaves no temporary output behind (exit 130, as shells expect).
    let _ = ctrlc::set_handler(|| {
        // With --checkpoint the run stops at the end of its step, after saving it.
        if crate::interrupt::on_signal() {
            crate::format::remove_pending();
            eprintln!("collide: interrupted; no output written");
            std::process::exit(130);
        }
    });
    // A worker's panic (a bug) ends the run as a main-thread panic would, output removed.
    crate::team::set_on_panic(|| {
        crate::format::remove_pending();
        std::process::exit(101)
    });
    let args: Vec<String> = std::env::args().collect();
    let result = match args.len() {
        1 => {
            let mut a = RunArgs::defaults();
            a.preset = Some(DEFAULT_PRESET.to_string());
            a.check = true;
            say(format!(
                "collide: running the built-in scene '{DEFAULT_PRESET}' (see `collide --help`)\n"
            ))
            .and_then(|()| cmd_run(&a))
        }
        3 if is_course_input(&args[1]) => cmd_course(&args[1], &args[2]),
        2 if is_course_input(&args[1]) => Err(Error::Usage(format!(
            "the course's form needs a thread count: `collide {0} NUM_THREADS`; \
             or `collide run {0}` for a summary (see `collide --help`)",
            args[1]
        ))),
        _ => match Cli::try_parse() {
            Ok(cli) => match &cli.cmd {
                Command::Run(a) => cmd_run(a),
                Command::Gen(a) => cmd_gen(a),
                Command::Check { input, trace } => cmd_check(input, trace),
                Command::Sweep {
                    study,
                    out,
                    plot,
                    quiet,
                } => cmd_sweep(study, out, *plot, *quiet),
                Command::Plot { summary, out } => cmd_plot(summary, out.as_deref()),
                Command::Render(a) => crate::render::render(a).and_then(|r| {
                    say(format!(
                        "wrote {} frames and {} to {}\n",
                        r.frames,
                        r.gif.display(),
                        r.dir.display()
                    ))
                }),
                Command::Report { dir } => {
                    crate::experiment::report::report(dir).and_then(|(path, charts)| {
                        say(format!("wrote {} ({charts} charts)\n", path.display()))
                    })
                }
                Command::Chart(a) => cmd_chart(a),
            },
            Err(e) => {
                let _ = e.print();
                return if e.use_stderr() { 2 } else { 0 };
            }
        },
    };
    match result {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("collide: error: {e}");
            e.exit_code()
        }
    }
}
