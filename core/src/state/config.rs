//! The settings of a run, shared by every engine and every kernel: what the command line and
//! the library's callers choose. Beneath the kernels, so that a phase can read its settings
//! without knowing which driver runs it.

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
    pub strategy: StrategyKind,
    /// Supercell side, in cells (for `rows`: rows per group).
    pub supercell: usize,
    /// Supercell width in cells, for rectangular supercells (None: square).
    pub group_width: Option<usize>,
    /// Detection cell side, in disc radii (at least 2).
    pub cell_radii: f64,
    /// Verlet skin of the detection (the `skin` shortcut): see [`Shortcuts::skin`].
    pub skin: SkinSize,
    /// Resolve tasks per supercell row ([`Tiles`]).
    pub tiles: Tiles,
    /// Split of supercell rows among workers in each sub-pass.
    pub rows: RowSchedule,
    /// Most overlapping pairs a step may hold (None: 64 per disc + 4 000 000). A scene packed far
    /// beyond any packing limit (many discs on one spot) has N^2/2 of them; this stops it with
    /// a message before it takes all memory.
    pub max_pairs: Option<u64>,
    /// Rows per chunk of the cyclic row schedule.
    pub row_chunk: usize,
    /// How the pinned engine orders the sub-passes of a pass.
    pub subpass_sync: SubpassSync,
    /// Log what every resolve task examined (pinned engine; `RunStats::tasks`). The log is the
    /// same for every thread count, like the result.
    pub task_log: bool,
    /// Sub-pass order from pass to pass.
    pub sweep: Sweep,
    /// Streams the pairs of a unit are interleaved from (`crate::kernels::detect::stream_order`; 1:
    /// detection's order). It changes the order of resolution, so the bits, the same way at
    /// every thread count and in every engine but the reference.
    pub pair_streams: usize,
    /// Core pinning for the worker team.
    pub pin: crate::team::Pinning,
    /// Record per-phase latency histograms.
    pub stats: bool,
    /// Measure accuracy after every step (`crate::measure::accuracy`).
    pub accuracy: bool,
    /// Measure the impulses of every collision ([`crate::engine::Impulses`]) for
    /// `--observe`: the reference engine then adds a few operations per collision (the exact
    /// engine always measures them).
    pub observe: bool,
    /// Moves per step, each of `v / k`, with resolution after each (1: the exact model).
    pub substeps: u64,
    /// Print which core each worker got.
    pub show_pinning: bool,
    /// Floating-point type the engine stores and computes in.
    pub precision: crate::physics::real::Precision,
    /// Work the parallel engines skip because the scene cannot need it.
    pub shortcuts: Shortcuts,
    /// How the MPI engine keeps its strips.
    pub strips: crate::geometry::decompose::StripPolicy,
    /// Write checkpoints (on interrupt, and every K steps).
    pub checkpoint: Option<CheckpointPlan>,
    /// How the pinned engine sizes its team from step to step.
    pub team: TeamPolicy,
    /// How the pinned engine weighs its workers' blocks of the static splits.
    pub shares: SharesMode,
    /// `--handicap`: workers made slower on purpose, (worker, fraction of its speed).
    pub handicap: Vec<(usize, f64)>,
    /// `--numa on`: each page of the first step's disc set is first written by the worker
    /// that moves its discs (Linux places a page on the node of its first writer).
    pub numa: bool,
    /// The exact engine's regions: strips of cell rows whose interior events run in
    /// parallel (0: one a worker).
    pub regions: usize,
}

/// How the pinned engine weighs its workers' blocks of the statically split phases (move,
/// prefix, scatter, write-back, the rows' balance and resolution's per-pass blocks). Every
/// split gives the same bits, so this changes speed only.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum SharesMode {
    /// By each worker's speed, learned from its own timings per phase class
    /// ([`crate::team::speed`]), starting from its core's capacity.
    #[default]
    Speed,
    /// By each worker's share of its core only (equal blocks for a core each).
    Equal,
}

/// Whether the pinned team places its memory where its owners run (`--numa`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum NumaMode {
    /// Each worker first writes the pages of its own block of the first step.
    #[default]
    On,
    /// One thread fills the first step's disc set (every page on its node).
    Off,
}

/// How the pinned engine sizes its team from step to step. Every step gives the same bits at
/// any team size, so this changes speed only.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum TeamPolicy {
    /// Always all `threads` workers.
    Fixed,
    /// Fewer workers while other programs take cores, all of them again once the cores are
    /// free ([`crate::team::adapt`]); only for a team that fits on the machine.
    Adapt,
    /// Step `s` runs with `sizes[(s - 1) % len]` workers (at most `threads`): for tests, which
    /// must see every change of size give the same bits.
    Pattern(Vec<usize>),
}

impl std::str::FromStr for TeamPolicy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "fixed" => Ok(TeamPolicy::Fixed),
            "adapt" => Ok(TeamPolicy::Adapt),
            _ => {
                let sizes: Option<Vec<usize>> = s
                    .split(',')
                    .map(|v| v.trim().parse().ok().filter(|&k| k >= 1))
                    .collect();
                sizes
                    .filter(|v| !v.is_empty())
                    .map(TeamPolicy::Pattern)
                    .ok_or_else(|| {
                        format!("'{s}' is not fixed, adapt or a list of team sizes like 2,1,3")
                    })
            }
        }
    }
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
    /// Strips of the box over MPI ranks, each run by a pinned team (cargo feature `mpi`, run
    /// under `mpirun`).
    Mpi,
    /// Event-driven hard-disc dynamics in continuous time, serial at `-t 1` and on the team
    /// in strips of the box above, the same bits either way: the ground truth for the others'
    /// accuracy (hard-disc scenes only, such as `gas-N-ETA`).
    Exact,
}

/// What an engine can do: the one place the command line, the run driver and the outputs
/// ask, so a new engine is a variant, a row of [`EngineKind::caps`] and its constructor in
/// `engine::make` (notes/design.md, "Adding an engine, a strategy, an output").
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EngineCaps {
    /// The engine's name on the command line and in every output.
    pub name: &'static str,
    /// Whether it runs more than one thread (`-t`); the others run one whatever `-t` says.
    pub threads: bool,
    /// Whether it runs over MPI ranks (under `mpirun`, each rank a part of the box).
    pub ranks: bool,
    /// Whether it runs the time-stepped model of `MODEL.md`, which `--check` validates and
    /// `--substeps` refines (the exact engine runs continuous time).
    pub time_stepped: bool,
    /// Whether it can store and compute in f32 (`--precision f32`).
    pub f32: bool,
    /// Whether it measures the physics of its collisions (`--observe`).
    pub observe: bool,
    /// Whether it writes checkpoints (`--checkpoint`) and continues them.
    pub checkpoints: bool,
    /// Whether its checkpoints hold its own state beside the scene (a run continued by
    /// another engine then starts that engine's state afresh from the scene).
    pub own_state: bool,
    /// Whether it records its resolve tasks (`--task-log`).
    pub task_log: bool,
    /// Whether its workers' shares of the work follow their shares of their cores (two
    /// workers on one core get half a block each), which the summary then shows.
    pub core_shares: bool,
    /// Whether its static splits follow its workers' learned speeds (`--shares`), and so
    /// whether it takes `--handicap`.
    pub speed_shares: bool,
    /// Whether it resolves with a `--strategy` (the reference engine has its own serial
    /// passes, the exact engine runs events).
    pub strategies: bool,
    /// Whether it keeps a detection list under a Verlet skin (`--skin`).
    pub skin: bool,
}

impl EngineKind {
    /// Every engine, in the order `--engine` lists them (clap's list of the variants).
    pub fn all() -> &'static [EngineKind] {
        <Self as clap::ValueEnum>::value_variants()
    }

    /// What the engine can do.
    pub const fn caps(self) -> EngineCaps {
        const STEPPED: EngineCaps = EngineCaps {
            name: "",
            threads: true,
            ranks: false,
            time_stepped: true,
            f32: true,
            observe: true,
            checkpoints: true,
            own_state: false,
            task_log: false,
            core_shares: false,
            speed_shares: false,
            strategies: true,
            skin: true,
        };
        match self {
            EngineKind::Reference => EngineCaps {
                name: "reference",
                threads: false,
                f32: false,
                strategies: false,
                skin: false,
                ..STEPPED
            },
            EngineKind::Pinned => EngineCaps {
                name: "pinned",
                task_log: true,
                core_shares: true,
                speed_shares: true,
                ..STEPPED
            },
            EngineKind::Rayon => EngineCaps {
                name: "rayon",
                ..STEPPED
            },
            EngineKind::Mpi => EngineCaps {
                name: "mpi",
                ranks: true,
                skin: false,
                ..STEPPED
            },
            EngineKind::Exact => EngineCaps {
                name: "exact",
                time_stepped: false,
                f32: false,
                own_state: true,
                strategies: false,
                skin: false,
                ..STEPPED
            },
        }
    }

    /// The engine's name on the command line and in every output.
    pub fn name(self) -> &'static str {
        self.caps().name
    }

    /// The engine named `name` (as [`Self::name`] writes it).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::all().iter().copied().find(|k| k.name() == name)
    }

    /// Whether the engine runs the time-stepped model of `MODEL.md` (every engine but the
    /// exact one, which runs continuous time).
    pub fn time_stepped(self) -> bool {
        self.caps().time_stepped
    }

    /// The threads it runs with `-t threads`.
    pub fn threads(self, threads: usize) -> usize {
        if self.caps().threads { threads } else { 1 }
    }
}

/// Where and when checkpoints are written.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CheckpointPlan {
    /// The checkpoint file (replaced atomically each time).
    pub path: std::path::PathBuf,
    /// Every this many steps, besides on an interrupt.
    pub every: Option<u64>,
    /// The engine that writes it (named in the file, so a continued run keeps its physics).
    pub engine: EngineKind,
}

impl CheckpointPlan {
    /// Whether a checkpoint is due after `step`: every K steps, or when interrupted.
    pub fn due(&self, step: u64) -> bool {
        self.every.is_some_and(|k| step.is_multiple_of(k)) || crate::interrupt::requested()
    }
}

/// How wide the Verlet skin is. None by default: on the course's scenes discs move 0.1 to 0.4 r
/// a step, so a skin that lasts a few steps is 1.5 to 3 r, and listing pairs over cells that
/// wide costs about what it saves (`notes/experiments.md`, "The detection skin"); and the MPI
/// engine has none, so that its bits are the default run's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SkinSize {
    /// This many radii (0: no skin).
    Radii(f64),
    /// From the scene's fastest disc at the start: a skin it takes [`AUTO_SKIN_STEPS`] steps
    /// to cross half of, at least a quarter radius; none if that is wider than one radius.
    Auto,
}

/// How many resolve tasks a supercell row is cut into: column tiles of at least two
/// supercells, each a task of its own with neighbour sync on all sides, so that many workers
/// can share few rows. The order of every two conflicting units stays the sub-pass order, so
/// the bits do not depend on it (`tests/determinism.rs`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Tiles {
    /// Whole rows up to [`TILES_FROM`] threads, and for a team larger than the machine (where
    /// a wait on a descheduled neighbour costs a time slice, and tiles multiply the waits);
    /// beyond, one tile more for every [`TILES_FROM`] threads, at most [`AUTO_TILES`] (the
    /// cost model's choice with the measured cost of a tile visit, `notes/design.md`, "One
    /// progress counter per worker").
    Auto,
    /// This many (at most half the supercells of a row; 1: whole rows).
    Fixed(usize),
}

/// The default of [`RunConfig::pair_streams`]: a unit's pairs resolved four streams at a time,
/// so the core overlaps four dependency chains where detection's order (a disc's pairs one
/// after another) made one; it also took fewer collisions and passes on the rushes and the
/// sparse scenes (`notes/design.md`, "Pairs in streams").
pub const PAIR_STREAMS: usize = 4;

/// Teams of up to this many threads resolve whole rows under [`Tiles::Auto`].
pub const TILES_FROM: usize = 8;

/// The most tiles per row under [`Tiles::Auto`].
pub const AUTO_TILES: usize = 3;

impl std::str::FromStr for Tiles {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(Tiles::Auto),
            _ => s
                .parse::<usize>()
                .ok()
                .filter(|&k| k >= 1)
                .map(Tiles::Fixed)
                .ok_or_else(|| format!("'{s}' is not 'auto' or a number of tiles (at least 1)")),
        }
    }
}

impl Tiles {
    /// Tiles per row for a team of `threads` on a machine of `cores`, with `sdx` supercells
    /// across and `schedule`: never more than `sdx / 2` (a tile is at least two supercells
    /// wide, so that only next tiles share supercells), and 1 where rows are not split by
    /// work (the block and cyclic schedules own whole rows).
    pub fn count(self, threads: usize, cores: usize, sdx: usize, schedule: RowSchedule) -> usize {
        let most = (sdx / 2).max(1);
        if !matches!(schedule, RowSchedule::Rebalance | RowSchedule::Dynamic) {
            return 1;
        }
        match self {
            Tiles::Fixed(k) => k.clamp(1, most),
            Tiles::Auto if threads <= TILES_FROM || threads > cores => 1,
            Tiles::Auto => threads.div_ceil(TILES_FROM).min(AUTO_TILES).min(most),
        }
    }
}

/// Steps a disc at the starting top speed takes to move half an automatic skin.
pub const AUTO_SKIN_STEPS: f64 = 4.0;

impl std::str::FromStr for SkinSize {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "auto" {
            return Ok(SkinSize::Auto);
        }
        match s.parse::<f64>() {
            Ok(v) if (0.0..=1000.0).contains(&v) => Ok(SkinSize::Radii(v)),
            _ => Err(format!(
                "'{s}' is not 'auto' or a number of radii between 0 and 1000"
            )),
        }
    }
}

/// The skin [`SkinSize::Auto`] gives `scene` (0: none).
pub fn auto_skin(scene: &crate::physics::scene::Scene) -> f64 {
    let v2 = (0..scene.n())
        .map(|i| scene.vx[i] * scene.vx[i] + scene.vy[i] * scene.vy[i])
        .fold(0.0f64, f64::max);
    let s = 2.0 * AUTO_SKIN_STEPS * v2.sqrt();
    // NaN speeds (which the reader refuses anyway) fall to "none".
    if s <= scene.r {
        s.max(0.25 * scene.r)
    } else {
        0.0
    }
}

impl RunConfig {
    /// The Verlet skin `s` for `scene` in a run from step 1 (0: detection afresh every step);
    /// a resumed run keeps its checkpoint's (`Start::skin`).
    pub fn skin(&self, scene: &crate::physics::scene::Scene) -> f64 {
        match self.skin {
            _ if !self.shortcuts.skin => 0.0,
            SkinSize::Radii(k) => k * scene.r,
            SkinSize::Auto => auto_skin(scene),
        }
    }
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
    /// Detect from a Verlet list: the pairs closer than `2r + s` (a skin `s`) are listed when
    /// the discs are binned, and the binning and the list are kept until some disc has moved
    /// more than `s / 2` since; each step takes its overlapping pairs from the list. Cells are
    /// then at least `2r + s` wide. Changes the order of resolution (and so the bits, which
    /// stay the same at every thread count and on rayon); the MPI engine runs without it.
    pub skin: bool,
}

impl Default for Shortcuts {
    fn default() -> Self {
        Shortcuts {
            edge_walls: true,
            sized_grid: true,
            reuse_bins: true,
            skip_quiet: true,
            skin: true,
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
    /// Detection from a Verlet list kept over steps ([`Shortcuts::skin`]).
    Skin,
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
                Shortcut::Skin => s.skin = false,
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
            tolerance: crate::physics::model::APPROACH_TOL,
            strategy: StrategyKind::Supercell,
            supercell: 8,
            group_width: None,
            cell_radii: 2.0,
            skin: SkinSize::Radii(0.0),
            tiles: Tiles::Auto,
            sweep: Sweep::Forward,
            pair_streams: PAIR_STREAMS,
            rows: RowSchedule::Rebalance,
            row_chunk: 4,
            subpass_sync: SubpassSync::Neighbours,
            task_log: false,
            max_pairs: None,
            pin: crate::team::Pinning::Compact,
            stats: false,
            accuracy: false,
            observe: false,
            substeps: 1,
            show_pinning: false,
            precision: crate::physics::real::Precision::F64,
            shortcuts: Shortcuts::default(),
            strips: crate::geometry::decompose::StripPolicy::default(),
            checkpoint: None,
            team: TeamPolicy::Adapt,
            shares: SharesMode::Speed,
            handicap: Vec::new(),
            numa: true,
            regions: 0,
        }
    }
}

impl RunConfig {
    /// The pair budget for `n` discs.
    pub fn pair_limit(&self, n: usize) -> u64 {
        self.max_pairs.unwrap_or(64 * n as u64 + 4_000_000)
    }
}

/// The resolution strategies that can be chosen with `--strategy`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum StrategyKind {
    /// Directional passes over single cells (the seed's "grid" synchronisation).
    Cell,
    /// The same over supercells of K rows by 3K columns of cells (`--supercell K`,
    /// `--group-width W` for another width, W = K for square ones; the seed's winner).
    Supercell,
    /// The same over groups of K whole rows of cells (the seed's row synchronisation).
    Rows,
    /// Connected components of the overlap graph (union-find on atomics), each resolved to the
    /// end by one thread (the seed's BFS variant).
    Components,
    /// Pairs coloured so that no two of a colour share a disc, resolved colour by colour.
    GraphColor,
}

/// What a resolution strategy is and can do: the one place the layout, the engines and the
/// outputs ask, so a new strategy is a variant, a row of [`StrategyKind::caps`] and its
/// constructor in `resolve::make`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StrategyCaps {
    /// The name `--strategy` takes (`graph-color`), for every output that names a strategy.
    pub name: &'static str,
    /// Whether it resolves by supercell rows, so the rows can be split into tiles
    /// (`--tiles`) and handed out by the row schedules.
    pub by_rows: bool,
    /// Whether a strip of whole supercell rows can resolve its own discs with only its edge
    /// rows exchanged (MPI ranks own strips); not so for a strategy that builds a graph of
    /// the whole step first.
    pub strip_local: bool,
}

impl StrategyKind {
    /// What the strategy is and can do.
    pub const fn caps(self) -> StrategyCaps {
        const ROWS: StrategyCaps = StrategyCaps {
            name: "",
            by_rows: true,
            strip_local: true,
        };
        const GRAPH: StrategyCaps = StrategyCaps {
            name: "",
            by_rows: false,
            strip_local: false,
        };
        match self {
            StrategyKind::Cell => StrategyCaps {
                name: "cell",
                ..ROWS
            },
            StrategyKind::Supercell => StrategyCaps {
                name: "supercell",
                ..ROWS
            },
            StrategyKind::Rows => StrategyCaps {
                name: "rows",
                ..ROWS
            },
            StrategyKind::Components => StrategyCaps {
                name: "components",
                ..GRAPH
            },
            StrategyKind::GraphColor => StrategyCaps {
                name: "graph-color",
                ..GRAPH
            },
        }
    }

    /// The name `--strategy` takes (`graph-color`), for every output that names a strategy.
    pub fn name(self) -> &'static str {
        self.caps().name
    }

    /// The group shape `(kx, ky)` in cells for supercell side `k` (and width `width`, when
    /// given, for rectangular supercells) on a grid `dim` cells wide.
    pub fn group(self, k: usize, width: Option<usize>, dim: usize) -> (usize, usize) {
        match self {
            StrategyKind::Cell => (1, 1),
            // 3K x K by default: measured 10-15% faster than K x K on rush-100k-0.7 and equal on
            // rush-100k-0.9 (notes/experiments.md, "Supercell shape").
            StrategyKind::Supercell => (width.unwrap_or(3 * k), k),
            StrategyKind::Rows => (dim, k),
            // Detection still files pairs by supercell; these strategies regroup them.
            StrategyKind::Components | StrategyKind::GraphColor => (k, k),
        }
    }
}

/// Order of the sub-passes (and of the work inside them) from pass to pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Sweep {
    /// Every pass runs forward.
    Forward,
    /// Odd passes run backward (symmetric Gauss-Seidel): a push travelling against the
    /// forward order crosses a pile in a few passes instead of one disc per pass.
    Alternate,
    /// Every pass runs backward (from the top-right corner).
    Backward,
}

impl Sweep {
    /// The `i`-th sub-pass to run in pass `pass` of `n`, and whether it runs backward.
    #[inline]
    pub fn order(self, pass: usize, i: usize, n: usize) -> (usize, bool) {
        if self == Sweep::Backward || (self == Sweep::Alternate && pass % 2 == 1) {
            (n - 1 - i, true)
        } else {
            (i, false)
        }
    }
}

/// How the supercell rows of a sub-pass are shared among the workers. Any split is race-free
/// (the strategy makes units of one sub-pass disjoint) and gives the same result; they differ
/// in balance only.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum RowSchedule {
    /// One contiguous block per worker, balanced by the work each row cost the step before.
    Block,
    /// Row `r` belongs to worker `r mod T`: a busy front a few rows high is shared by all.
    Cyclic,
    /// Workers take the next row from an atomic counter (self-scheduling, no static owner).
    Dynamic,
    /// Cyclic, but in gathering and detection a worker that has done its own rows takes,
    /// from the far end, the rows their owners have not started. A worker held up (a busier
    /// stretch of the scene, the host taking its CPU) is helped instead of waited for; rows
    /// are claimed with one atomic swap each. Resolution stays cyclic: claiming there was
    /// measured no faster (notes/design.md).
    Steal,
    /// As `steal` in gathering and detection. In resolution every pass is split anew into one
    /// contiguous block of rows per worker, balanced by the work each row cost in the pass
    /// before (pass 0: by the row's overlapping pairs and wall discs, known from detection).
    /// The work of a step moves between rows from pass to pass as its collisions settle, so
    /// a static share leaves one worker waiting in most passes; one block each keeps the
    /// waits across workers to T - 1 row boundaries.
    Rebalance,
}

/// How the sub-passes of a pass are kept apart in the pinned engine.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SubpassSync {
    /// A barrier after every sub-pass (after every fused group): everyone waits for the
    /// slowest worker seven times a pass.
    Barrier,
    /// Each supercell row publishes how many sub-passes it has finished, and a row's task
    /// waits only for the neighbouring rows its units share discs with (see
    /// [`crate::kernels::resolve::neighbour_deps`]); one barrier per pass, for the pass's collision count. Same
    /// bits as the barriers: every task still runs after every earlier task it conflicts with.
    /// Falls back to barriers for strategies that are not by rows and for the dynamic row
    /// schedule.
    Neighbours,
}

#[cfg(test)]
mod tests {
    use super::StrategyKind;
    use clap::ValueEnum as _;

    /// The names outputs write are the ones `--strategy` takes.
    #[test]
    fn strategy_names_are_the_command_line_s() {
        for s in StrategyKind::value_variants() {
            let v = s.to_possible_value().expect("a command-line name");
            assert_eq!(s.name(), v.get_name());
        }
    }
}
