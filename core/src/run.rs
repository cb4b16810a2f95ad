//! Running a scene: pick the engine, attach the observers the user asked for (trace, in-memory
//! validation), time the run and summarise it.

use crate::engine::{self, EngineKind, RunConfig, RunStats, Start, StepInfo, StepObserver};
use crate::error::{Error, Result};
use crate::format::TraceWriter;
use crate::measure::accuracy::{self, Accuracy};
use crate::measure::validate::Validator;
use crate::physics::scene::{Frame, Scene};
use std::path::Path;
use std::time::{Duration, Instant};

/// Steps whose records [`Outcome::steps`] keeps. At 72 bytes a step, a record of every step
/// would grow without bound in a long run (10^8 steps of a small scene: 7 GB); past this
/// many, only [`Outcome::totals`] goes on counting.
pub const KEPT_STEPS: usize = 1 << 16;

/// Running totals over every step of a run, whatever its length: what the summaries print.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepTotals {
    /// Steps run.
    pub steps: u64,
    /// Passes, summed over the steps.
    pub passes: u64,
    /// Most passes in one step.
    pub passes_max: u64,
    /// Overlapping pairs, summed.
    pub pairs: u64,
    /// Wall-overlapping discs, summed.
    pub wall_discs: u64,
    /// Collisions resolved, summed.
    pub collisions: u64,
    /// Rows gathered or detected by a worker other than their owner, summed.
    pub helped: u64,
    /// Steps that reused the previous step's binning.
    pub reused: u64,
    /// Steps cut off with collisions left (`--on-cap continue`).
    pub cut: u64,
    /// Discs left colliding in those steps, summed.
    pub unresolved: u64,
    /// Whether any step had a largest component (components strategy).
    pub grouped: bool,
    /// The largest component's share of the step's pairs, summed over the steps.
    pub share_sum: f64,
    /// ... and its largest value.
    pub share_max: f64,
}

impl StepTotals {
    /// Count one more step.
    pub fn add(&mut self, i: &StepInfo) {
        self.steps += 1;
        self.passes += i.passes;
        self.passes_max = self.passes_max.max(i.passes);
        self.pairs += i.pairs;
        self.wall_discs += i.wall_discs;
        self.collisions += i.collisions;
        self.helped += i.helped;
        self.reused += u64::from(!i.rebinned);
        self.cut += u64::from(i.unresolved > 0);
        self.unresolved += i.unresolved;
        self.grouped |= i.largest_group > 0;
        let share = if i.pairs > 0 {
            i.largest_group as f64 / i.pairs as f64
        } else {
            0.0
        };
        self.share_sum += share;
        self.share_max = self.share_max.max(share);
    }

    /// `sum` per step (0 for a run of no steps).
    pub fn mean(&self, sum: u64) -> f64 {
        sum as f64 / self.steps.max(1) as f64
    }

    /// The largest component's mean share of a step's pairs.
    pub fn share_mean(&self) -> f64 {
        self.share_sum / self.steps.max(1) as f64
    }
}

/// Observers of a run: trace, validator and the per-step record.
struct RunObserver<'w> {
    trace: Option<TraceWriter>,
    validator: Option<Validator>,
    infos: Vec<StepInfo>,
    totals: StepTotals,
    accuracy: Option<AccuracyLog>,
    observe: Option<crate::measure::observe::Recorder>,
    /// The caller's own observer, after the run's ([`simulate_from`]).
    watch: Option<&'w mut dyn StepObserver>,
}

/// Initial energy and momentum, the run's tolerance, and one record per step.
struct AccuracyLog {
    e0: f64,
    p0: (f64, f64),
    tol: f64,
    steps: Vec<Accuracy>,
}

impl StepObserver for RunObserver<'_> {
    fn after_step(&mut self, scene: &Scene, info: &StepInfo) -> Result<()> {
        if let Some(t) = &mut self.trace {
            t.step(info.step, scene)?;
        }
        if let Some(v) = &mut self.validator {
            v.check(info.step, scene);
        }
        if let Some(a) = &mut self.accuracy {
            a.steps.push(accuracy::measure(scene, a.e0, a.p0, a.tol));
        }
        if let Some(o) = &mut self.observe {
            o.record(scene, info);
        }
        if self.infos.len() < KEPT_STEPS {
            self.infos.push(*info);
        }
        self.totals.add(info);
        match &mut self.watch {
            Some(w) => w.after_step(scene, info),
            None => Ok(()),
        }
    }

    fn needs_state(&self) -> bool {
        self.needs_state_beside_kinetic() || self.observe.is_some()
    }

    fn needs_state_beside_kinetic(&self) -> bool {
        self.trace.is_some()
            || self.validator.is_some()
            || self.accuracy.is_some()
            || self.watch.as_ref().is_some_and(|w| w.needs_state())
    }
}

/// Sub-stepping (`--substeps k`): k moves of `v / k` with resolution after each. The rules are
/// unchanged when every velocity and the approach tolerance are divided by k, so this runs the
/// engine on `k S` steps of the scaled scene and reports every k-th, scaled back.
struct Substeps<'o> {
    k: u64,
    inner: &'o mut dyn StepObserver,
    acc: StepInfo,
    view: Scene,
}

impl StepObserver for Substeps<'_> {
    fn after_step(&mut self, scene: &Scene, info: &StepInfo) -> Result<()> {
        let a = &mut self.acc;
        a.passes += info.passes;
        a.collisions += info.collisions;
        a.unresolved = a.unresolved.max(info.unresolved);
        a.largest_group = a.largest_group.max(info.largest_group);
        a.rebinned |= info.rebinned;
        (a.pairs, a.wall_discs) = (info.pairs, info.wall_discs);
        // Added by the engine at the model's steps alone, in the model's velocities.
        a.kinetic = info.kinetic;
        // Impulses in the scaled velocities (v / k) are k times smaller.
        let (ai, i, k) = (&mut a.impulses, info.impulses, self.k as f64);
        ai.measured = i.measured;
        ai.pair_hits += i.pair_hits;
        ai.wall_hits += i.wall_hits;
        ai.virial += i.virial * k;
        ai.wall_momentum += i.wall_momentum * k;
        ai.approach += i.approach * k;
        if !info.step.is_multiple_of(self.k) {
            return Ok(());
        }
        let mut out = std::mem::take(&mut self.acc);
        out.step = info.step / self.k;
        let needs = if out.kinetic.is_some() {
            self.inner.needs_state_beside_kinetic()
        } else {
            self.inner.needs_state()
        };
        if needs {
            self.view.clone_from(scene);
            let k = self.k as f64;
            self.view.map_velocities(|v| v * k);
            self.view.steps /= self.k;
        }
        self.inner.after_step(&self.view, &out)
    }

    fn needs_state(&self) -> bool {
        self.inner.needs_state()
    }

    fn needs_state_beside_kinetic(&self) -> bool {
        self.inner.needs_state_beside_kinetic()
    }
}

/// What a run did.
#[derive(Debug)]
pub struct Outcome {
    /// Per-step records of the first [`KEPT_STEPS`] steps.
    pub steps: Vec<StepInfo>,
    /// Totals over every step.
    pub totals: StepTotals,
    /// Wall time of the simulation (without reading input and writing the final state).
    pub wall: Duration,
    /// Engine statistics.
    pub stats: RunStats,
    /// Validation report: None if not checked, Some(None) if valid, Some(Some(text)) if not.
    pub validation: Option<Option<String>>,
    /// Per-step accuracy (with `--accuracy`), else empty.
    pub accuracy: Vec<Accuracy>,
    /// Per-step observables (when `RunConfig::observe`).
    pub observed: Option<crate::measure::observe::Recorder>,
    /// The error budget that chose this run's setting (`--max-error`), set by the caller
    /// that planned it (`crate::budget::choose`).
    pub budget: Option<crate::measure::budget::Budget>,
}

/// Run `scene` in place with `kind`, from step 1. With `trace`, writes every step there
/// (atomically, only if the run succeeds); with `check`, validates every step in memory.
pub fn simulate(
    scene: &mut Scene,
    kind: EngineKind,
    cfg: &RunConfig,
    trace: Option<&Path>,
    check: bool,
) -> Result<Outcome> {
    simulate_from(scene, kind, cfg, &Start::default(), trace, check, None)
}

/// [`simulate`] from `start`: the state of a checkpoint (`scene` is its state after its step),
/// or step 1; with the caller's observer `watch` called after every step, after the run's own
/// (a trace, the validator, the observables), with the state at the model's step (sub-steps
/// scaled back): an error from it ends the run with that error.
pub fn simulate_from(
    scene: &mut Scene,
    kind: EngineKind,
    cfg: &RunConfig,
    start: &Start,
    trace: Option<&Path>,
    check: bool,
    watch: Option<&mut dyn StepObserver>,
) -> Result<Outcome> {
    let k = cfg.substeps.max(1);
    if k > 1 && check {
        return Err(Error::Usage(
            "--check validates the exact model; with --substeps positions move between resolutions, so it does not apply \
             (use --accuracy to measure)"
                .into(),
        ));
    }
    let p0 = (scene.vx.iter().sum(), scene.vy.iter().sum());
    let mut obs = RunObserver {
        trace: trace
            .map(|p| TraceWriter::create(p, scene, start.steps_left(scene.steps)))
            .transpose()?,
        validator: check.then(|| Validator::new(scene, 20)),
        infos: Vec::with_capacity(scene.steps.min(KEPT_STEPS as u64) as usize),
        totals: StepTotals::default(),
        accuracy: cfg.accuracy.then(|| AccuracyLog {
            e0: scene.energy(),
            p0,
            // The model's tight test, whatever tolerance the run resolves with.
            tol: crate::physics::model::APPROACH_TOL,
            steps: Vec::new(),
        }),
        observe: cfg
            .observe
            .then(|| crate::measure::observe::Recorder::new(scene)),
        watch,
    };
    let t0 = Instant::now();
    let stats = if k == 1 {
        engine::make_from(kind, cfg, start).run(scene, &mut obs)?
    } else {
        let kf = k as f64;
        scene.map_velocities(|v| v / kf);
        scene.steps *= k;
        let sub = RunConfig {
            tolerance: cfg.tolerance / kf,
            ..cfg.clone()
        };
        let mut wrap = Substeps {
            k,
            inner: &mut obs,
            acc: StepInfo::default(),
            view: Scene::new(scene.l, scene.r, scene.steps),
        };
        let r = engine::make_from(kind, &sub, start).run(scene, &mut wrap);
        scene.map_velocities(|v| v * kf);
        scene.steps /= k;
        r?
    };
    let wall = t0.elapsed();
    let validation = obs.validator.as_ref().map(|v| v.report());
    if let Some(Some(report)) = &validation {
        return Err(Error::Invalid(report.clone()));
    }
    if let Some(t) = obs.trace.take() {
        t.finish()?;
    }
    Ok(Outcome {
        accuracy: obs.accuracy.map(|a| a.steps).unwrap_or_default(),
        observed: obs.observe,
        steps: obs.infos,
        totals: obs.totals,
        wall,
        stats,
        validation,
        budget: None,
    })
}

/// A short human summary of a run.
pub fn summary(scene: &Frame, kind: EngineKind, cfg: &RunConfig, o: &Outcome) -> String {
    let t = &o.totals;
    let secs = o.wall.as_secs_f64();
    let threads = kind.threads(cfg.threads);
    let mut s = format!(
        "collide: {} discs, L {}, r {}, density {:.3}, {} steps; engine {}, {} thread(s), {}\n",
        scene.n,
        scene.l,
        scene.r,
        scene.density(),
        t.steps,
        kind.name(),
        threads,
        cfg.precision.name()
    );
    s.push_str(&format!(
        "wall time {:.3} s, {:.1} steps/s\n",
        secs,
        if secs > 0.0 {
            t.steps as f64 / secs
        } else {
            f64::INFINITY
        }
    ));
    if let Some(b) = &o.budget {
        s.push_str(&b.line());
    }
    if let Some(e) = &o.stats.events {
        s.push_str(&format!(
            "events: {} pair collisions ({:.3e}/s), {} wall bounces, {} cell crossings, {} stale; \
             {:.1} collisions per disc per step\n",
            e.collisions,
            if secs > 0.0 {
                e.collisions as f64 / secs
            } else {
                f64::INFINITY
            },
            e.walls,
            e.cells,
            e.stale,
            2.0 * t.mean(e.collisions) / scene.n.max(1) as f64
        ));
        if let Some(x) = &o.stats.exact_team {
            let all = (e.collisions + e.walls + e.cells + e.stale).max(1) as f64;
            s.push_str(&format!(
                "regions: {} on {} worker(s), {} windows, {} team-wide barriers; {:.2}% of events \
                 at borders (each agreed by the blocks it touches), {:.2}% rolled back; {:.3} s \
                 at barriers, {:.3} s waiting for neighbours\n",
                x.regions,
                x.workers,
                x.windows,
                x.global_barriers,
                100.0 * x.border_events as f64 / all,
                100.0 * x.rolled_back as f64 / all,
                x.wait_seconds,
                x.neighbour_wait_seconds
            ));
        }
    } else {
        s.push_str(&format!(
            "per step: {:.1} passes (max {}), {:.0} overlapping pairs, {:.0} wall discs, {:.0} collisions resolved\n",
            t.mean(t.passes),
            t.passes_max,
            t.mean(t.pairs),
            t.mean(t.wall_discs),
            t.mean(t.collisions)
        ));
    }
    if let Some(sm) = o.observed.as_ref().and_then(|r| r.summary(scene.n)) {
        s.push_str(&sm.line());
    }
    let skin = o.stats.skin;
    if skin > 0.0 {
        s.push_str(&format!(
            "skin {:.3} ({:.2} r): discs binned and listed in {} of {} steps\n",
            skin,
            skin / scene.r,
            t.steps - t.reused,
            t.steps
        ));
    } else if t.reused > 0 {
        s.push_str(&format!(
            "binning reused in {} of {} steps (no disc changed cell)\n",
            t.reused, t.steps
        ));
    }
    let ts = &o.stats.team_steps;
    if ts.len() > 1 && ts[..ts.len() - 1].iter().any(|&k| k > 0) {
        let sizes: Vec<String> = ts
            .iter()
            .enumerate()
            .filter(|(_, n)| **n > 0)
            .map(|(k, n)| format!("{n} at {}", k + 1))
            .collect();
        let why = match cfg.team {
            crate::state::config::TeamPolicy::Pattern(_) => "the sizes --team lists, in turn",
            _ => "no more than the cores; fewer while other programs took cores",
        };
        s.push_str(&format!(
            "team size: steps {} worker(s) ({why})\n",
            sizes.join(", ")
        ));
    }
    if kind.caps().threads {
        s.push_str(&quota_line(cfg.threads));
    }
    if cfg.stats && o.stats.speeds.len() > 1 {
        let each: Vec<String> = o
            .stats
            .speeds
            .iter()
            .enumerate()
            .map(|(w, [m, c])| format!("{w}: {m:.2} / {c:.2}"))
            .collect();
        s.push_str(&format!(
            "learned speed per worker (memory-bound / compute-bound phases, 1 = fastest; the static splits follow it): {}\n",
            each.join(", ")
        ));
    }
    if t.helped > 0 {
        s.push_str(&format!(
            "rows helped: {:.1} per step (gathered or detected by a worker other than the owner)\n",
            t.mean(t.helped)
        ));
    }
    if t.grouped {
        s.push_str(&format!(
            "largest component: {:.1}% of the step's pairs on average, {:.1}% at most (resolved by one thread)\n",
            100.0 * t.share_mean(),
            100.0 * t.share_max
        ));
    }
    if t.cut > 0 {
        s.push_str(&format!(
            "WARNING: {} step(s) ended with collisions left (--on-cap continue), {} disc-collisions in all\n",
            t.cut, t.unresolved
        ));
    }
    if let Some(last) = o.accuracy.last() {
        let worst = |f: fn(&Accuracy) -> f64| o.accuracy.iter().map(f).fold(0.0, f64::max);
        s.push_str(&format!(
            "accuracy: at most {} discs colliding (definite test), {} (tight test); deepest overlap {:.3e}; \
             energy drift {:+.3e} at the end ({:.3e} at worst); momentum change {:.3e}\n",
            worst(|a| a.colliding_definite as f64),
            worst(|a| a.colliding_tight as f64),
            worst(|a| a.deepest_overlap),
            last.energy_drift,
            worst(|a| a.energy_drift.abs()),
            last.momentum_drift
        ));
    }
    s.push_str(match &o.validation {
        // The validator checks the time-stepped model, which the exact engine does not run.
        None if !kind.time_stepped() => {
            "validation: does not apply (exact dynamics; --observe measures the physics)\n"
        }
        None => "validation: not checked (add --check)\n",
        Some(None) => "validation: every step valid\n",
        Some(Some(_)) => "validation: FAILED\n",
    });
    for r in &o.stats.ranks {
        s.push_str(&rank_line(r, cfg.show_pinning || cfg.stats));
    }
    if !o.stats.pinned_to.is_empty() && cfg.show_pinning && o.stats.ranks.is_empty() {
        let cores: Vec<String> = o
            .stats
            .pinned_to
            .iter()
            .map(|c| c.map_or("-".into(), |c| c.to_string()))
            .collect();
        s.push_str(&format!("workers pinned to cores: {}\n", cores.join(" ")));
        let topo = crate::team::Topology::live();
        for (w, c) in o.stats.pinned_to.iter().enumerate() {
            if let Some(c) = c {
                s.push_str(&format!("  worker {w}: CPU {c} ({})\n", topo.place(*c)));
            }
        }
        let p = &o.stats.pinned_to;
        if kind.caps().core_shares && !crate::team::Shares::from_cores(p).is_equal() {
            let of_core: Vec<String> = crate::team::sharing(p)
                .into_iter()
                .map(|k| match k {
                    1 => "1".into(),
                    k => format!("1/{k}"),
                })
                .collect();
            s.push_str(&format!(
                "share of a core per worker (the static splits follow it): {}\n",
                of_core.join(" ")
            ));
        }
    }
    s
}

/// The summary's word on a CPU quota that bounds the team (the cgroup's `cpu.max` or CFS
/// quota below the usable CPUs), or nothing.
fn quota_line(threads: usize) -> String {
    let topo = crate::team::Topology::live();
    let usable = topo.usable().count();
    match &topo.quota {
        Some(q) if topo.parallelism() < usable => format!(
            "CPU quota: {:.2} CPUs ({}) of {usable} usable: the default team is {} worker(s), \
             and --team adapt runs at most that many a step ({threads} asked)\n",
            q.cpus,
            q.file,
            topo.parallelism()
        ),
        _ => String::new(),
    }
}

/// Where each pinned worker sits (kind, L3, node), for `--stats-json` and the lab's records.
fn pinned_places(pinned: &[Option<usize>]) -> Vec<Option<String>> {
    let topo = crate::team::Topology::live();
    pinned.iter().map(|c| c.map(|c| topo.place(c))).collect()
}

/// One MPI rank's line of the summary, from its report (see `engine::mpi`); `detail` adds its
/// CPU set, pinning and message latencies.
fn rank_line(r: &serde_json::Value, detail: bool) -> String {
    let num = |k: &str| r[k].as_f64().unwrap_or(0.0);
    let rows = &r["rows"];
    let mut s = format!(
        "rank {}: rows {}..{}, {} discs at the end; {:.1} messages and {:.0} bytes sent per step",
        r["rank"],
        rows[0],
        rows[1],
        r["discs"],
        num("messages_per_step"),
        num("bytes_per_step"),
    );
    if num("rebalanced_steps") > 0.0 {
        s.push_str(&format!(
            "; strips moved {} times (mean imbalance {:.3})",
            r["rebalanced_steps"],
            num("imbalance_mean")
        ));
    }
    if detail {
        let list = |k: &str| {
            r[k].as_array()
                .map(|v| {
                    v.iter()
                        .map(|c| c.as_u64().map_or("-".into(), |c| c.to_string()))
                        .collect::<Vec<_>>()
                        .join(" ")
                })
                .unwrap_or_default()
        };
        s.push_str(&format!(
            "\n  CPU set {{{}}}; workers pinned to cores {} (inside the rank's set)",
            list("cpus"),
            list("pinned_to")
        ));
        for (k, what) in [
            ("exchange", "neighbour exchanges"),
            ("global_count", "global counts"),
            ("migrate_gather", "migrations and gathers"),
        ] {
            let h = &r[k];
            if h.is_object() {
                s.push_str(&format!(
                    "\n  {what}: {} calls, p50 {:.1} us, p99 {:.1} us, max {:.1} us, {:.1} ms in all",
                    h["calls"],
                    h["p50_us"].as_f64().unwrap_or(0.0),
                    h["p99_us"].as_f64().unwrap_or(0.0),
                    h["max_us"].as_f64().unwrap_or(0.0),
                    h["total_ms"].as_f64().unwrap_or(0.0)
                ));
            }
        }
    }
    s.push('\n');
    s
}

/// One warning per worker whose pin the system refused (a core that does not exist, or one
/// outside this process's CPU set): such a worker ran wherever the scheduler put it, and a
/// scaling study that asked for pinning should know.
pub fn pin_warnings(stats: &crate::engine::RunStats) -> Vec<String> {
    stats
        .pin_plan
        .iter()
        .zip(&stats.pinned_to)
        .enumerate()
        .filter_map(|(w, (want, got))| match (want, got) {
            (Some(core), None) => Some(format!(
                "warning: worker {w} could not be pinned to core {core} (no such CPU, or not one \
                 this process may use); it ran unpinned"
            )),
            _ => None,
        })
        .collect()
}

/// A machine-readable summary of a run (for `--stats-json` and the sweep tool).
pub fn summary_json(
    scene: &Frame,
    kind: EngineKind,
    cfg: &RunConfig,
    o: &Outcome,
) -> serde_json::Value {
    let t = &o.totals;
    let shares =
        <crate::state::config::SharesMode as clap::ValueEnum>::to_possible_value(&cfg.shares)
            .map(|v| v.get_name().to_string());
    let speeds: Vec<serde_json::Value> = o
        .stats
        .speeds
        .iter()
        .map(|[m, c]| serde_json::json!({"memory": m, "compute": c}))
        .collect();
    let mut doc = serde_json::json!({
        "wall_s": o.wall.as_secs_f64(),
        "n": scene.n,
        "l": scene.l,
        "r": scene.r,
        "density": scene.density(),
        "steps": t.steps,
        "engine": kind.name(),
        // An engine without strategies resolved with none: null, not the default's name.
        "strategy": kind.caps().strategies.then(|| cfg.strategy.name()),
        "threads": kind.threads(cfg.threads),
        "pin": cfg.pin.to_string(),
        "pinned_to": o.stats.pinned_to,
        "supercell": cfg.supercell,
        "cell_radii": cfg.cell_radii,
        "skin": o.stats.skin,
        "passes_mean": t.mean(t.passes),
        "passes_max": t.passes_max,
        "pairs_mean": t.mean(t.pairs),
        "collisions_mean": t.mean(t.collisions),
        "largest_share_mean": t.share_mean(),
        "reused_bins_steps": t.reused,
        "helped_rows_mean": t.mean(t.helped),
        "team_steps": o.stats.team_steps,
        "unresolved_steps": t.cut,
        "substeps": cfg.substeps.max(1),
        "budget": o.budget,
        "tolerance": cfg.tolerance,
        "precision": cfg.precision.name(),
        "max_passes": cfg.max_passes,
        "ranks": o.stats.ranks,
        "events": o.stats.events,
        "exact_team": o.stats.exact_team,
        "observables": o.observed.as_ref().and_then(|r| r.summary(scene.n)),
        "accuracy": (!o.accuracy.is_empty()).then(|| serde_json::json!({
            "colliding_definite_max": o.accuracy.iter().map(|a| a.colliding_definite).max(),
            "colliding_tight_max": o.accuracy.iter().map(|a| a.colliding_tight).max(),
            "deepest_overlap_max": o.accuracy.iter().map(|a| a.deepest_overlap).fold(0.0, f64::max),
            "energy_drift_final": o.accuracy.last().map(|a| a.energy_drift),
            "energy_drift_max_abs": o.accuracy.iter().map(|a| a.energy_drift.abs()).fold(0.0, f64::max),
            "momentum_drift_final": o.accuracy.last().map(|a| a.momentum_drift),
            "per_step": o.accuracy,
        })),
    });
    // The team's placement and its splits (beside the macro's limit of keys).
    doc["pinned_places"] = pinned_places(&o.stats.pinned_to).into();
    doc["shares"] = shares.into();
    doc["handicap"] = serde_json::json!(cfg.handicap);
    doc["speeds"] = speeds.into();
    doc
}
