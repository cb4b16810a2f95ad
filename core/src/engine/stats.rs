//! Statistics: per-phase latency of every step in `hdrhistogram`s. Each worker records into its
//! own [`Clock`] (no locks, no sharing while recording); the clocks are merged after the run.

use hdrhistogram::Histogram;
use serde_json::{Value, json};
use std::time::Instant;

/// The phases of a step, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Move discs and count them per cell.
    Move = 0,
    /// Prefix sum of the counts.
    Prefix,
    /// Scatter ids to their slots.
    Scatter,
    /// Sort inside cells and gather into cell order.
    Gather,
    /// Find overlapping pairs and wall discs.
    Detect,
    /// Strategy preparation after detection (components, colouring).
    Prepare,
    /// All resolution passes.
    Resolve,
    /// Write velocities back to id order.
    WriteBack,
    /// Trace, validation and per-step bookkeeping.
    Observe,
}

/// Number of phases.
pub const NPHASES: usize = 9;
/// Phase names, indexed by `Phase as usize`.
pub const PHASE_NAMES: [&str; NPHASES] = [
    "move",
    "prefix",
    "scatter",
    "gather",
    "detect",
    "prepare",
    "resolve",
    "writeback",
    "observe",
];

fn hist() -> Histogram<u64> {
    Histogram::new(3).expect("3 significant figures is a valid precision")
}

/// What one resolve task (a supercell row in one sub-pass) examined: the raw material of
/// schedule studies that do not depend on the machine's noise (`--task-log`,
/// `experiments/schedsim.py`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct TaskRecord {
    /// Step, from 1.
    pub step: u64,
    /// Pass within the step, from 0.
    pub pass: u32,
    /// Position of the sub-pass within the pass (the run order).
    pub index: u32,
    /// The strategy's sub-pass number (differs from `index` in backward passes).
    pub sub: u32,
    /// The task's supercell row.
    pub row: u32,
    /// Its tile in the row (0 when rows are not cut into tiles).
    pub tile: u32,
    /// Candidates (pairs and wall discs) examined.
    pub examined: u64,
    /// Collisions resolved.
    pub hits: u64,
}

/// One worker's stopwatch. Inactive clocks cost one branch per call.
pub struct Clock {
    on: bool,
    /// Whether the step's totals go into the histograms and the run's totals (`--stats`);
    /// a clock may time without recording, for the speed shares.
    record: bool,
    last: Instant,
    /// `--handicap`: after each stretch of its own work the worker stays busy for this many
    /// times the stretch (1 / F - 1; 0: no handicap).
    handicap: f64,
    /// Where the work not yet handicapped began.
    mark: Instant,
    busy: [u64; NPHASES],
    wait: [u64; NPHASES],
    /// Per-phase busy time per step (ns).
    pub busy_hist: Vec<Histogram<u64>>,
    /// Per-phase wait per step (ns): at barriers, and in resolve also for neighbouring rows.
    pub wait_hist: Vec<Histogram<u64>>,
    /// Resolve tasks this worker ran, when the run logs them.
    pub tasks: Vec<TaskRecord>,
    /// The whole run's totals (the run-queue wait once [`Clock::end_run`] has read it).
    pub totals: WorkerTotals,
    /// The worker's run-queue counter, opened by the thread that made the clock.
    run_queue: Option<crate::team::adapt::RunDelay>,
}

/// Where one worker's run went, in nanoseconds: working, waiting for the others (barriers and
/// neighbouring rows), and runnable but without a CPU because another thread had it (the
/// kernel's count, `/proc/thread-self/schedstat`; 0 where it is missing). The last is what a
/// busy neighbour or an oversubscribed core costs, which no timing inside the worker can see.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct WorkerTotals {
    /// Steps the worker ran (fewer than the run's when the adaptive team left it out).
    pub steps: u64,
    /// Time in the phases' work.
    pub busy_ns: u64,
    /// Time in barrier and neighbour waits.
    pub wait_ns: u64,
    /// Time runnable but descheduled, over the whole run (sleeps excluded).
    pub run_queue_ns: u64,
}

impl Clock {
    /// A clock that records only if `on`, for the calling thread (its run-queue wait is the
    /// thread's own).
    pub fn new(on: bool) -> Self {
        Self::timing(on, on, 0.0)
    }

    /// A clock that times if `on` (for the speed shares), records the histograms if `record`
    /// (`--stats`, which implies `on`), and makes its worker `1 / (1 + handicap)` as fast.
    pub fn timing(on: bool, record: bool, handicap: f64) -> Self {
        let on = on || record || handicap > 0.0;
        let now = Instant::now();
        Clock {
            on,
            record,
            last: now,
            handicap,
            mark: now,
            busy: [0; NPHASES],
            wait: [0; NPHASES],
            busy_hist: if record {
                (0..NPHASES).map(|_| hist()).collect()
            } else {
                Vec::new()
            },
            wait_hist: if record {
                (0..NPHASES).map(|_| hist()).collect()
            } else {
                Vec::new()
            },
            tasks: Vec::new(),
            totals: WorkerTotals::default(),
            run_queue: record.then(crate::team::adapt::RunDelay::open),
        }
    }

    /// The run is over: record the run-queue wait the thread had since the clock was made.
    pub fn end_run(&mut self) {
        if let Some(rq) = self.run_queue.as_mut() {
            self.totals.run_queue_ns = rq.take();
        }
    }

    /// Start timing now.
    #[inline]
    pub fn restart(&mut self) {
        if self.on {
            self.last = Instant::now();
            self.mark = self.last;
        }
    }

    /// A task of the worker's own ended: under `--handicap` it keeps its core busy for the
    /// handicap's multiple of the work since the last task (or wait) ended, as a slower core
    /// would take longer; the spin counts as its busy time, the waits never do.
    #[inline]
    pub fn task_done(&mut self) {
        if self.handicap > 0.0 {
            let now = Instant::now();
            let until = now + (now - self.mark).mul_f64(self.handicap);
            while Instant::now() < until {
                std::hint::spin_loop();
            }
            self.mark = Instant::now();
        }
    }

    /// Wait at `barrier` after `phase`: the time before it counted as the phase's work, the
    /// time in it as its wait (every engine's team waits this way).
    #[inline]
    pub fn at_barrier(&mut self, phase: Phase, barrier: &crate::team::Barrier) {
        self.arrive(phase);
        barrier.wait();
        self.depart(phase);
    }

    /// The worker finished its share of `phase` and arrives at the barrier.
    #[inline]
    pub fn arrive(&mut self, phase: Phase) {
        if self.on {
            self.task_done();
            let now = Instant::now();
            self.busy[phase as usize] += (now - self.last).as_nanos() as u64;
            self.last = now;
        }
    }

    /// The barrier after `phase` let the worker go.
    #[inline]
    pub fn depart(&mut self, phase: Phase) {
        if self.on {
            let now = Instant::now();
            self.wait[phase as usize] += (now - self.last).as_nanos() as u64;
            self.last = now;
            self.mark = now;
        }
    }

    /// The busy time of `phase` so far this step (ns; 0 on a clock that does not time).
    pub fn busy_in(&self, phase: Phase) -> u64 {
        self.busy[phase as usize]
    }

    /// Close the step: record its per-phase totals.
    pub fn end_step(&mut self) {
        if !self.record {
            self.busy = [0; NPHASES];
            self.wait = [0; NPHASES];
            return;
        }
        self.totals.steps += 1;
        self.totals.busy_ns += self.busy.iter().sum::<u64>();
        self.totals.wait_ns += self.wait.iter().sum::<u64>();
        for p in 0..NPHASES {
            self.busy_hist[p]
                .record(self.busy[p])
                .expect("auto-resizing histograms take any u64");
            self.wait_hist[p]
                .record(self.wait[p])
                .expect("auto-resizing histograms take any u64");
        }
        self.busy = [0; NPHASES];
        self.wait = [0; NPHASES];
    }
}

/// One step's counters, for the statistics report.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct StepRecord {
    /// Step number.
    pub step: u64,
    /// Passes.
    pub passes: u64,
    /// Overlapping pairs.
    pub pairs: u64,
    /// Collisions resolved.
    pub collisions: u64,
    /// Candidates examined over all passes (a unit skipped as quiet is not examined).
    pub examined: u64,
    /// Energy after the step.
    pub energy: f64,
    /// Largest speed after the step.
    pub max_speed: f64,
}

/// Quantiles sampled for latency curves.
const CURVE: [f64; 12] = [
    0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 0.95, 0.99, 0.995, 0.999, 0.9999, 1.0,
];

/// Merged statistics of a run.
#[derive(Clone, Debug)]
pub struct PhaseReport {
    /// Workers that recorded.
    pub workers: usize,
    /// Per phase: busy time per step, all workers merged (ns).
    pub busy: Vec<Histogram<u64>>,
    /// Per phase: wait per step (barriers, and neighbouring rows), all workers merged (ns).
    pub wait: Vec<Histogram<u64>>,
    /// Per step counters.
    pub steps: Vec<StepRecord>,
    /// Each worker's totals, in worker order.
    pub per_worker: Vec<WorkerTotals>,
}

impl PhaseReport {
    /// Merge the workers' clocks.
    pub fn merge(clocks: &[Clock], steps: Vec<StepRecord>) -> Self {
        let mut busy: Vec<Histogram<u64>> = (0..NPHASES).map(|_| hist()).collect();
        let mut wait: Vec<Histogram<u64>> = (0..NPHASES).map(|_| hist()).collect();
        for c in clocks.iter().filter(|c| c.record) {
            for p in 0..NPHASES {
                busy[p]
                    .add(&c.busy_hist[p])
                    .expect("histograms of one precision merge");
                wait[p]
                    .add(&c.wait_hist[p])
                    .expect("histograms of one precision merge");
            }
        }
        PhaseReport {
            workers: clocks.len(),
            busy,
            wait,
            steps,
            per_worker: clocks
                .iter()
                .filter(|c| c.record)
                .map(|c| c.totals)
                .collect(),
        }
    }

    fn summary(h: &Histogram<u64>) -> Value {
        json!({
            "count": h.len(),
            "mean_us": h.mean() / 1e3,
            "p50_us": h.value_at_quantile(0.5) as f64 / 1e3,
            "p90_us": h.value_at_quantile(0.9) as f64 / 1e3,
            "p99_us": h.value_at_quantile(0.99) as f64 / 1e3,
            "max_us": h.max() as f64 / 1e3,
            // The latency curve: (percentile, microseconds), for percentile plots.
            "curve": CURVE.iter().map(|&q| [100.0 * q, h.value_at_quantile(q) as f64 / 1e3]).collect::<Vec<_>>(),
        })
    }

    /// Passes per step, as a histogram.
    fn passes(&self) -> Histogram<u64> {
        let mut h = hist();
        for s in &self.steps {
            h.record(s.passes)
                .expect("auto-resizing histograms take any u64");
        }
        h
    }

    /// The report as JSON (for `--stats-json` and experiments).
    pub fn to_json(&self) -> Value {
        let mut phases = serde_json::Map::new();
        for (p, name) in PHASE_NAMES.iter().enumerate() {
            phases.insert(
                name.to_string(),
                json!({ "busy": Self::summary(&self.busy[p]), "barrier_wait": Self::summary(&self.wait[p]) }),
            );
        }
        let passes = self.passes();
        json!({
            "workers": self.workers,
            "per_worker": self.per_worker,
            "phases": phases,
            "passes_per_step": {
                "p50": passes.value_at_quantile(0.5), "p90": passes.value_at_quantile(0.9),
                "p99": passes.value_at_quantile(0.99), "max": passes.max(),
            },
            "steps": self.steps,
        })
    }

    /// A table of per-phase latencies (per step, per worker) for the terminal.
    pub fn table(&self) -> String {
        let us = |h: &Histogram<u64>, q: f64| h.value_at_quantile(q) as f64 / 1e3;
        let mut s = format!(
            "per-phase time per step and worker, microseconds ({} workers)\n{:<10} {:>10} {:>10} {:>10} {:>10}   {:>10} {:>10}\n",
            self.workers, "phase", "p50", "p90", "p99", "max", "wait p50", "wait p99"
        );
        for (p, name) in PHASE_NAMES.iter().enumerate() {
            let (b, w) = (&self.busy[p], &self.wait[p]);
            if b.is_empty() || b.max() == 0 {
                continue;
            }
            s.push_str(&format!(
                "{:<10} {:>10.1} {:>10.1} {:>10.1} {:>10.1}   {:>10.1} {:>10.1}\n",
                name,
                us(b, 0.5),
                us(b, 0.9),
                us(b, 0.99),
                b.max() as f64 / 1e3,
                us(w, 0.5),
                us(w, 0.99)
            ));
        }
        let passes = self.passes();
        s.push_str(&format!(
            "passes per step: p50 {} p90 {} p99 {} max {}\n",
            passes.value_at_quantile(0.5),
            passes.value_at_quantile(0.9),
            passes.value_at_quantile(0.99),
            passes.max()
        ));
        if self.per_worker.len() > 1 {
            s.push_str(&format!(
                "per worker, seconds (waiting: for other workers; no CPU: runnable while another thread had its CPU)\n{:<10} {:>8} {:>10} {:>10} {:>10}\n",
                "worker", "steps", "working", "waiting", "no CPU"
            ));
            let sec = |ns: u64| ns as f64 / 1e9;
            for (k, t) in self.per_worker.iter().enumerate() {
                s.push_str(&format!(
                    "{k:<10} {:>8} {:>10.3} {:>10.3} {:>10.3}\n",
                    t.steps,
                    sec(t.busy_ns),
                    sec(t.wait_ns),
                    sec(t.run_queue_ns)
                ));
            }
        }
        s
    }
}
