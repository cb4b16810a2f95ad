//! The pinned engine: a fixed team of workers, spawned once per run and pinned to cores, walks
//! the phases of every step in lock step, separated by barriers. No locks anywhere: binning is
//! an atomic counting sort, detection and resolution split supercell rows statically (per
//! step, balanced by the work each row cost the step before), and a pass ends when the atomic
//! pass counter shows nothing collided.
//!
//! Every worker runs the same control flow and takes the same decisions from the same shared
//! counters, read after the same barrier, so no one has to broadcast them.

use super::flow::{Flow, Owners};
use super::step::{Lead, StepEnd};
use super::{Engine, PassGovernor, RunConfig, RunStats, StepObserver};
use crate::binning;
use crate::config::TeamPolicy;
use crate::detect::detect;
use crate::error::Result;
use crate::real::{Precision, Real};
use crate::resolve::{
    Distribution, NEIGHBOURS, RowSchedule, Strategy, SubpassSync, neighbour_deps, runs_on,
    subpass_stamp,
};
use crate::scene::Scene;
use crate::stats::{Clock, Phase, PhaseReport, TaskRecord};
use crate::team::adapt::{Adapt, Rejoin, Roster, RunDelay};
use crate::team::{self, Barrier, Progress, Shares};
use crate::world::{Buffers, Layout, Order, RowPhase, World, claim_tag};
use crossbeam::utils::CachePadded;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::atomic::{AtomicU64, AtomicUsize};

/// What visiting a supercell row in one sub-pass costs, in candidates examined (the rebalanced
/// row schedule's floor): about 100 ns a task against 4 ns a candidate (experiments/schedsim.py).
const ROW_FLOOR: u64 = 25;

/// See the module documentation.
pub struct PinnedEngine {
    cfg: RunConfig,
}

impl PinnedEngine {
    /// An engine with these settings.
    pub fn new(cfg: RunConfig) -> Self {
        PinnedEngine { cfg }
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
        // Equal shares are not enough: two workers planned on one core have equal halves.
        let machine_cores = machine_cores.filter(|&c| {
            team::sharing(&pin_plan_all[..asked.min(c)])
                .iter()
                .all(|&k| k == 1)
        });
        let threads = machine_cores.map_or(asked, |c| asked.min(c));
        let lay = Layout::new(scene, &self.cfg)?;
        let mut buf = Buffers::<R>::new(scene.n(), &lay, threads);
        let steps = scene.steps;
        let scene_n = scene.n();
        let tol = self.cfg.engine_tolerance::<R>(scene);
        let world = World::new(scene, &mut buf, &lay, &self.cfg, tol);
        // A checkpoint is written from the state in id order, so it needs the write-back.
        let need_state = obs.needs_state() || self.cfg.checkpoint.is_some();
        let strategy = crate::resolve::make::<R>(&self.cfg, scene_n);
        let first_team = match (&self.cfg.team, machine_cores) {
            (TeamPolicy::Pattern(sizes), _) => pattern_team(sizes, self.cfg.first_step(), threads),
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
            roster: Roster::new(self.cfg.first_step(), 0, first_team),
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
            |core| worker(&ctx, 0, core, Some(&mut lead)),
            |w, core| worker(&ctx, w, core, None),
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
        Ok(RunStats {
            phases,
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

fn worker<R: Real>(
    ctx: &Ctx<R>,
    wid: usize,
    core: Option<usize>,
    mut lead: Option<&mut Lead>,
) -> Clock {
    let Ctx {
        w,
        views,
        roster,
        waits,
        cores,
        strategy,
        cfg,
        threads: full,
        steps,
        need_state,
        machine_cores,
    } = ctx;
    let (full, sd) = (*full, w.lay.sdy);
    // Resolve tasks: supercell rows, or `tiles` tiles of each (task `row * tiles + k`).
    let (tiles, ntasks) = (w.lay.tiles, w.lay.tasks());
    let shares_all = team::shares_after(cores, wid, core, &views[full - 1].barrier);
    let got = team::cores_in(cores);
    // `machine_cores` is set only where the workers of the team's largest step (no more than
    // the cores) have a whole core each: workers sharing a core wait on a run queue for each
    // other, which says nothing about other programs.
    let adapting = machine_cores.is_some();
    let mut adapt = machine_cores
        .filter(|_| wid == 0 && adapting)
        .map(|cores| Adapt::new(full, cores));
    let mut delay = adapting.then(RunDelay::open);
    let mut clock = Clock::new(cfg.stats);
    let mut row_work = vec![0u64; ntasks];
    // Under `RowSchedule::Rebalance`, the work of each row in the current pass.
    let mut pass_row_work = vec![0u64; ntasks];
    // What a task costs beyond its candidates (visiting its supercells in every sub-pass), in
    // candidates examined: a task with nothing to do still takes a share of a pass. A tile
    // visits its share of the row's supercells (a whole row's floor in every tile made the
    // split of many small tiles nearly even, whatever their work).
    let row_floor = (ROW_FLOOR * strategy.subpasses() as u64 / tiles as u64).max(1);
    let mut task_log: Vec<TaskRecord> = Vec::new();
    // Under the cyclic row schedules a worker gathers and detects the rows it resolves (as
    // chunks `r0..r1`), so each row's discs and pairs are written where they are used.
    let by_rows = strategy.distribution() == Distribution::Rows;
    let claims = by_rows && matches!(cfg.rows, RowSchedule::Steal | RowSchedule::Rebalance);
    let rebalance = by_rows && cfg.rows == RowSchedule::Rebalance;
    // This worker's part in a team of each size it can be in (`parts[k - 1]`, for k > wid).
    let parts: Vec<Option<Part>> = (1..=full)
        .map(|k| {
            (wid < k).then(|| {
                let shares = if k == full {
                    shares_all.clone()
                } else {
                    Shares::from_cores(&got[..k])
                };
                Part::new(w, cfg, by_rows, shares, wid, k)
            })
        })
        .collect();
    // Visit this worker's rows `own` and then, when claiming, every row nobody has claimed
    // under `tag` yet, from the far end (where the other owners get to last).
    let own_then_unclaimed = |own: &[(usize, usize)], tag: u64, f: &mut dyn FnMut(usize)| {
        let own = own.iter().flat_map(|&(r0, r1)| r0..r1);
        if claims {
            // A worker's own rows are its to claim first, so what it wins afterwards is help.
            own.filter(|&row| w.claim_row(row, tag)).for_each(&mut *f);
            let mut helped = 0;
            for row in (0..sd).rev() {
                if w.claim_row(row, tag) {
                    f(row);
                    helped += 1;
                }
            }
            if helped > 0 {
                w.ctl.helped.fetch_add(helped, Relaxed);
            }
        } else {
            own.for_each(f);
        }
    };
    let per_row = w.lay.group() * w.lay.sdx;
    let mut other_work = 0u64;
    // This worker's side of the neighbour sync, for each team size it can be in.
    let mut flows: Vec<Option<Flow>> = (0..=full)
        .map(|k| (k > wid).then(|| Flow::new(k, strategy.subpasses(), ntasks)))
        .collect();
    let mut next = roster.next();
    // The wake-up epoch as of the barrier that ended this worker's last step.
    let mut seen = roster.epoch();
    let mut step_start = std::time::Instant::now();
    while next.step <= *steps {
        if wid >= next.team {
            // Left out: sleep (giving the core up) until a step needs this worker again.
            match roster.sleep(wid, seen) {
                Some(r) => {
                    next = r;
                    continue;
                }
                None => break,
            }
        }
        let (step, t) = (next.step, next.team);
        let mut order = Order::at(next.set);
        let part = parts[t - 1]
            .as_ref()
            .expect("a worker has a part in every team it is in");
        let View { barrier, progress } = &views[t - 1];
        let (shares, ids, keys) = (&part.shares, part.ids.clone(), part.keys.clone());
        let local_rows = &part.local_rows;
        let sync = |clock: &mut Clock, phase: Phase| {
            clock.arrive(phase);
            barrier.wait();
            clock.depart(phase);
        };
        if wid == 0 {
            step_start = std::time::Instant::now();
        }
        if let Some(d) = delay.as_mut() {
            // The observe phase is left out: while the lead writes a trace or validates on the
            // rayon pool, the other workers waiting at its barrier give their cores to those
            // threads of our own, which is no sign of another program.
            d.take();
        }
        clock.restart();
        let cur = (step % 2) as usize;
        let src = w.set(order.moved());
        if wid == 0 {
            // Nobody reads these until after the move barrier; last step's values were read
            // before the observe barrier.
            for slot in &w.ctl.pass_hits {
                slot.store(0, Relaxed);
            }
            w.ctl.candidates[cur].store(0, Relaxed);
            w.ctl.examined.store(0, Relaxed);
            w.ctl.helped.store(0, Relaxed);
            w.ctl.pairs_total.store(0, Relaxed);
            w.ctl.list_total.store(0, Relaxed);
            for slot in &w.ctl.next_row {
                slot.store(0, Relaxed);
            }
            for row in 0..sd {
                w.work[cur * sd + row].store(0, Relaxed);
            }
            w.ctl.energy.store(0.0, Relaxed);
            w.ctl.max_speed.store(0.0, Relaxed);
        }
        let starts = |j: usize| shares.range(w.n, j).start;
        // SAFETY: move phase, before its barrier: `counting` reads the cells' keys
        // (`cell_key`), which only the gather phase writes, and every worker is here or
        // still before the gather of this step.
        let counting = unsafe { binning::counting(w, starts, wid, t, t == 1) };
        binning::move_step(w, src, ids.clone(), step, &counting);
        sync(&mut clock, Phase::Move);
        let sorted = binning::must_sort(w, step);
        if wid == 0 {
            binning::reset_moved(w, step);
        }
        let dst = w.set(order.resolved(sorted));
        if binning::count_deferred(w, src, ids.clone(), step, t == 1, sorted) {
            sync(&mut clock, Phase::Move);
        }
        if sorted {
            // Under zoned counting each worker's prefix block is its zone, whose counts it
            // alone has written (the strays it counts now included): no barrier in between.
            let (block, total) = binning::prefix_part(w, &counting, starts, t, keys.clone());
            w.chunk_sum[wid].store(total, Relaxed);
            sync(&mut clock, Phase::Prefix);
            let base: u64 = (0..wid).map(|j| w.chunk_sum[j].load(Relaxed)).sum();
            binning::write_starts(w, block, base, (wid == t - 1).then(|| w.lay.keys()));
            sync(&mut clock, Phase::Prefix);
            binning::scatter(w, ids.clone());
            sync(&mut clock, Phase::Scatter);
            if let Some(rows) = &local_rows {
                // The keys of a supercell row are contiguous, so gather by the rows this
                // worker detects and resolves: their discs land in its own cache.
                own_then_unclaimed(rows, claim_tag(step, RowPhase::Gather), &mut |row| {
                    binning::sort_and_gather(w, src, dst, row * per_row..(row + 1) * per_row)
                });
            } else {
                binning::sort_and_gather(w, src, dst, keys.clone());
            }
            sync(&mut clock, Phase::Gather);
        } else {
            // No disc changed cell: the sort would be the identity. The counts are zeroed
            // before the detection barrier, long before the next move adds to them.
            binning::clear_counts(w, keys.clone());
        }
        let rebinned = binning::relists(w, step, sorted);
        order.advance(sorted);

        // SAFETY: detect phase, after the prefix and scatter barriers: `balance` reads the
        // cells' `start`, which the prefix phase wrote and nobody writes again until the
        // next step's prefix, behind the barriers to come.
        let bounds = unsafe { w.balance(step, shares) };
        let block_rows = bounds[wid]..bounds[wid + 1];
        let mut cand = 0;
        let block = [(block_rows.start, block_rows.end)];
        let detect_rows: &[(usize, usize)] = local_rows.as_deref().unwrap_or(&block);
        own_then_unclaimed(detect_rows, claim_tag(step, RowPhase::Detect), &mut |row| {
            // SAFETY: detection phase: `balance`, the cyclic schedule or the claim gives every
            // row to exactly one worker.
            let found = unsafe { detect(w, dst, row, rebinned) };
            cand += found;
            if rebalance {
                // Pass 0 examines every candidate of the row once.
                for task in row * tiles..(row + 1) * tiles {
                    // SAFETY: detection phase: this worker owns row `row`, and its arenas.
                    let a = unsafe { &w.rows.slice(task..task + 1)[0] };
                    let found = (a.pairs.len() + a.walls.len()) as u64;
                    w.pass_work[task].store(found + row_floor, Relaxed);
                }
            }
            // SAFETY: detection phase: as above, this worker owns row `row`.
            unsafe { strategy.after_detect(w, dst, row..row + 1) };
        });
        w.ctl.candidates[cur].fetch_add(cand, Relaxed);
        sync(&mut clock, Phase::Detect);
        if w.ctl.too_dense.load(Relaxed) {
            // Every worker sees the flag after the same barrier and leaves; no one waits again.
            if let Some(lead) = lead.as_deref_mut() {
                lead.error = Some(super::too_dense(step, w.max_pairs));
            }
            break;
        }
        if strategy.has_prepare() {
            if wid == 0 {
                // SAFETY: only worker 0 runs it; the others wait at the barrier below.
                unsafe { strategy.prepare(w, dst) };
            }
            sync(&mut clock, Phase::Prepare);
        }

        // This worker's rows under the static row schedules, `tasks` of them in all.
        let own_rows = |pass_block: &std::ops::Range<usize>,
                        tasks: usize,
                        f: &mut dyn FnMut(usize)| match cfg.rows {
            RowSchedule::Block => block_rows.clone().for_each(f),
            RowSchedule::Rebalance => pass_block.clone().take_while(|&r| r < tasks).for_each(f),
            _ => local_rows
                .iter()
                .flatten()
                .flat_map(|&(r0, r1)| r0..r1.min(tasks))
                .for_each(f),
        };
        let subs = strategy.subpasses();
        // Whether a worker gets the same tasks in every sub-pass (not so when self-scheduled).
        let static_tasks = match (strategy.distribution(), cfg.rows) {
            (Distribution::Rows, RowSchedule::Dynamic) | (Distribution::Dynamic, _) => false,
            (Distribution::Rows, _) | (Distribution::Cyclic, _) => true,
        };
        // Under neighbour sync, what each sub-pass's tasks wait for (see `neighbour_deps`),
        // for the order of even and of odd passes (the sweeps alternate at most).
        // `engine::flow` locates a dependency by its place in its owner's run order, which
        // needs the same tasks in every sub-pass.
        let flow: Option<[Vec<[Option<usize>; 8]>; 2]> = (cfg.subpass_sync
            == SubpassSync::Neighbours
            && static_tasks
            && strategy.distribution() == Distribution::Rows
            && (0..subs).all(|sub| strategy.tasks(w, sub) == ntasks))
        .then(|| (0..subs).map(|sub| strategy.unit_dir(sub)).collect())
        .flatten()
        .map(|dirs: Vec<(isize, isize)>| {
            [0, 1].map(|pass| {
                let order: Vec<_> = (0..subs)
                    .map(|i| dirs[cfg.sweep.order(pass, i, subs).0])
                    .collect();
                neighbour_deps(&order)
            })
        });
        let mut gov = PassGovernor::new(cfg, w.ctl.candidates[cur].load(Relaxed));
        let mut stop = None;
        let mut step_imp = crate::model::Impulses::default();
        for pass in 0usize.. {
            let (pass_bounds, pass_block) = if rebalance {
                let slot = (pass % 2) * ntasks;
                let weight: Vec<u64> = w.pass_work[slot..slot + ntasks]
                    .iter()
                    .map(|a| a.load(Relaxed))
                    .collect();
                let bounds = shares.split(&weight);
                let block = bounds[wid]..bounds[wid + 1];
                (bounds, block)
            } else {
                (Vec::new(), 0..0)
            };
            // Who runs which task in this pass, as every worker can tell (see `flow`).
            let owners = match cfg.rows {
                _ if rebalance => Owners::Blocks(&pass_bounds),
                RowSchedule::Block => Owners::Blocks(&bounds),
                _ => Owners::Chunks {
                    chunk: cfg.row_chunk.max(1),
                    workers: t,
                    tasks: ntasks,
                },
            };
            if flow.is_some() {
                let f = flows[t]
                    .as_mut()
                    .expect("a flow for every team of this worker");
                f.start_pass(&owners);
            }
            if wid == 0 {
                // Slot (pass + 1) % 3 was last read after pass - 2, two barriers ago at least.
                w.ctl.pass_hits[(pass + 1) % 3].store(0, Relaxed);
            }
            for i in 0..subs {
                let seq = pass * subs + i;
                let stamp = subpass_stamp(pass, i, subs);
                let (sub, backward) = cfg.sweep.order(pass, i, subs);
                let mut hits = 0;
                let tasks = strategy.tasks(w, sub);
                let dist = strategy.distribution();
                let mut run = |task: usize| {
                    // SAFETY: resolve phase: the distribution below hands task `task` of this
                    // sub-pass to this worker alone; the strategy makes the tasks of one
                    // sub-pass disjoint.
                    let work = unsafe { strategy.run_task(w, dst, sub, task, stamp, backward) };
                    if cfg.task_log {
                        task_log.push(TaskRecord {
                            step,
                            pass: pass as u32,
                            index: i as u32,
                            sub: sub as u32,
                            row: (task / tiles) as u32,
                            tile: (task % tiles) as u32,
                            examined: work.examined,
                            hits: work.hits,
                        });
                    }
                    hits += work.hits;
                    step_imp += work.imp;
                    if dist == Distribution::Rows {
                        row_work[task] += work.examined;
                        pass_row_work[task] += work.examined;
                    } else {
                        other_work += work.examined;
                    }
                };
                let dynamic = |run: &mut dyn FnMut(usize)| {
                    if wid == 0 {
                        // Slot (seq + 1) % 3 was last used in sub-pass seq - 2, which every
                        // worker left two barriers ago.
                        w.ctl.next_row[(seq + 1) % 3].store(0, Relaxed);
                    }
                    let next = &w.ctl.next_row[seq % 3];
                    loop {
                        let task = next.fetch_add(1, Relaxed);
                        if task >= tasks {
                            break;
                        }
                        run(task);
                    }
                };
                if let Some(deps_of) = &flow {
                    // A task of row k touches rows k and k + 1 at most, and under tiles at most
                    // one supercell column past its tile (tiles are two columns wide or
                    // more), so it can conflict only with the eight tasks around it. It waits,
                    // for each, for the latest earlier sub-pass of this pass whose task there
                    // shares a supercell with it (`neighbour_deps`); the barrier ending a pass
                    // orders it against the next. So the order of conflicting tasks is the
                    // barriers' order, and with it the bits.
                    let table = &deps_of[pass % 2][i];
                    let rows_of = (tasks / tiles) as isize;
                    let f = flows[t]
                        .as_mut()
                        .expect("a flow for every team of this worker");
                    let mut each = |task: usize| {
                        // Inside this worker's block a task's eight neighbours are its own,
                        // run in order: nothing to look up (most tasks with few workers).
                        let reach = tiles as isize + 1;
                        if !owners.owns(wid, task as isize - reach, task as isize + reach) {
                            let (row, k) = ((task / tiles) as isize, (task % tiles) as isize);
                            let mut deps = [(0usize, 0usize); 8];
                            let mut nd = 0;
                            for (&(drow, dk), j) in NEIGHBOURS.iter().zip(table) {
                                let (r, kk) = (row + drow, k + dk);
                                if let Some(j) = j
                                    && (0..rows_of).contains(&r)
                                    && (0..tiles as isize).contains(&kk)
                                {
                                    deps[nd] = ((r * tiles as isize + kk) as usize, *j);
                                    nd += 1;
                                }
                            }
                            f.wait(progress, &owners, wid, &deps[..nd], &mut |blocked| {
                                if blocked {
                                    clock.arrive(Phase::Resolve)
                                } else {
                                    clock.depart(Phase::Resolve)
                                }
                            });
                        }
                        run(task);
                        f.publish(progress, wid);
                    };
                    own_rows(&pass_block, tasks, &mut each);
                } else {
                    match (dist, cfg.rows) {
                        (
                            Distribution::Rows,
                            RowSchedule::Block
                            | RowSchedule::Cyclic
                            | RowSchedule::Steal
                            | RowSchedule::Rebalance,
                        ) => own_rows(&pass_block, tasks, &mut run),
                        (Distribution::Rows, RowSchedule::Dynamic) | (Distribution::Dynamic, _) => {
                            dynamic(&mut run)
                        }
                        (Distribution::Cyclic, _) => (wid..tasks).step_by(t).for_each(&mut run),
                    }
                }
                if hits > 0 {
                    w.ctl.pass_hits[pass % 3].fetch_add(hits, Relaxed);
                }
                if rebalance && i + 1 == subs {
                    // Slot (pass + 1) % 2 was last read at the start of pass - 1, before the
                    // barrier that ended it; it is read again after the barrier ending this
                    // pass (below, or the last sub-pass's). Every row has one owner per pass.
                    let slot = ((pass + 1) % 2) * ntasks;
                    for row in pass_block.clone() {
                        let work = std::mem::take(&mut pass_row_work[row]);
                        w.pass_work[slot + row].store(work + row_floor, Relaxed);
                    }
                }
                // Every worker takes the same decision from the same settings.
                let fuse = static_tasks && runs_on(*strategy, w, cfg.sweep, pass, i, subs);
                if flow.is_none() && !fuse {
                    sync(&mut clock, Phase::Resolve);
                }
            }
            if flow.is_some() {
                sync(&mut clock, Phase::Resolve);
            }
            if let Some(end) =
                super::pass_end(*strategy, &mut gov, w.ctl.pass_hits[pass % 3].load(Relaxed))
            {
                stop = end;
                break;
            }
        }
        let mut examined = other_work;
        other_work = 0;
        for (task, work) in row_work.iter_mut().enumerate() {
            if *work > 0 {
                w.work[cur * sd + task / tiles].fetch_add(*work, Relaxed);
                examined += *work;
                *work = 0;
            }
        }
        w.ctl.examined.fetch_add(examined, Relaxed);
        if w.observe {
            // Once a step a worker; the lead reads them after the write-back barrier.
            w.ctl.add_impulses(&step_imp);
        }
        // Every worker takes the same decision: `stop` comes from the shared pass counters.
        if *need_state || step == *steps || stop.is_some() {
            binning::write_back(w, dst, keys.clone());
        }
        if cfg.stats {
            let (e, vmax) = binning::velocity_sums(w, dst, keys.clone());
            w.ctl.energy.fetch_add(e, Relaxed);
            w.ctl.max_speed.fetch_max(vmax, Relaxed);
        }
        if let Some(d) = delay.as_mut() {
            waits[wid].store(d.take(), Relaxed);
        }
        sync(&mut clock, Phase::WriteBack);
        if let Some(lead) = lead.as_deref_mut() {
            let examined = w.ctl.examined.load(Relaxed);
            // SAFETY: observe phase: every other worker waits at the barrier below.
            unsafe {
                lead.finish_step(
                    w,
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
            lead.team_steps[t - 1] += 1;
            // A run that ends here (an error, the last step) wakes no one: a sleeper woken
            // into a step that never runs would wait at its barrier for ever.
            let ends = w.ctl.abort.load(Relaxed) || step == *steps;
            let team = match &cfg.team {
                _ if ends => t,
                TeamPolicy::Pattern(sizes) => pattern_team(sizes, step + 1, full),
                _ => match adapt.as_mut() {
                    Some(a) => {
                        let taken: Vec<u64> = waits[..t].iter().map(|x| x.load(Relaxed)).collect();
                        let wall = step_start.elapsed().as_nanos() as u64;
                        a.next(t, wall, &taken, team::adapt::others_runnable)
                    }
                    None => full,
                },
            };
            // Read after the barrier below by every worker of this step; a worker left out of
            // the next one sleeps, one let back in is woken.
            roster.set(
                Rejoin {
                    step: step + 1,
                    set: order.moved(),
                    team,
                },
                team > t,
            );
        } else {
            seen = roster.epoch();
        }
        sync(&mut clock, Phase::Observe);
        clock.end_step();
        if w.ctl.abort.load(Relaxed) {
            break;
        }
        next = roster.next();
    }
    if wid == 0 {
        // Whatever ended the run, no sleeper may wait for a step that will not come.
        roster.finish();
    }
    clock.tasks = task_log;
    clock.end_run();
    clock
}

/// The team size of step `step` under `--team` with a list of sizes.
fn pattern_team(sizes: &[usize], step: u64, full: usize) -> usize {
    sizes[((step.max(1) - 1) % sizes.len() as u64) as usize].clamp(1, full)
}

/// One worker's share of the static splits in a team of `k`.
struct Part {
    shares: Shares,
    /// Its discs in the move and the scatter.
    ids: std::ops::Range<usize>,
    /// Its cells in the prefix sum and the write-back.
    keys: std::ops::Range<usize>,
    /// Under the cyclic row schedules, the chunks of rows it gathers, detects and resolves.
    local_rows: Option<Vec<(usize, usize)>>,
}

impl Part {
    fn new<R: Real>(
        w: &World<R>,
        cfg: &RunConfig,
        by_rows: bool,
        shares: Shares,
        wid: usize,
        k: usize,
    ) -> Self {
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
            ids: shares.range(w.n, wid),
            keys: shares.range(w.lay.keys(), wid),
            local_rows,
            shares,
        }
    }
}
