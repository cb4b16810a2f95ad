//! The pinned team's resolution passes: which tasks of a sub-pass each worker runs, and how
//! the workers keep the sub-passes apart (a barrier after each group of sub-passes, or each
//! task waiting only for the neighbouring tasks it shares a supercell with).

use super::worker::{Turn, Worker};
use crate::engine::flow::{Flow, Owners};
use crate::engine::schedule::{groups, pass_end};
use crate::engine::{PassGovernor, StopReason};
use crate::real::Real;
use crate::resolve::{
    Distribution, NEIGHBOURS, RowSchedule, SubpassSync, neighbour_deps, subpass_stamp,
};
use crate::stats::{Phase, TaskRecord};
use crate::world::DiscSet;
use std::ops::Range;
use std::sync::atomic::Ordering::Relaxed;

/// A worker's resolve tasks in one pass under the static row schedules.
struct Rows<'p> {
    schedule: RowSchedule,
    /// `block`: the step's block of rows (from the balance after binning).
    block: Range<usize>,
    /// `rebalance`: this pass's block, split by what each task cost in the pass before.
    pass_block: Range<usize>,
    /// The cyclic schedules: this worker's chunks of rows.
    local: Option<&'p [(usize, usize)]>,
}

impl Rows<'_> {
    /// Call `f` on this worker's tasks among the first `tasks`.
    fn each(&self, tasks: usize, f: &mut dyn FnMut(usize)) {
        match self.schedule {
            RowSchedule::Block => self.block.clone().for_each(f),
            RowSchedule::Rebalance => self
                .pass_block
                .clone()
                .take_while(|&r| r < tasks)
                .for_each(f),
            _ => self
                .local
                .into_iter()
                .flatten()
                .flat_map(|&(r0, r1)| r0..r1.min(tasks))
                .for_each(f),
        }
    }
}

impl<'w, 'a, R: Real> Worker<'_, 'w, 'a, R> {
    /// Resolution passes until nothing collides (or the governor or the strategy stops the
    /// step). `bounds`: the step's blocks of rows; `flow`: this worker's side of the
    /// neighbour sync in a team of this step's size. Returns the step's governor and why it
    /// stopped early, if it did.
    pub(super) fn resolve(
        &mut self,
        turn: &Turn,
        dst: &'w DiscSet<'a, R>,
        bounds: &[usize],
        flow: Option<&mut Flow>,
    ) -> (PassGovernor, Option<StopReason>) {
        let (w, cfg, wid, strategy) = (self.w, self.ctx.cfg, self.wid, self.ctx.strategy);
        let (subs, ntasks) = (strategy.subpasses(), w.lay.tasks());
        // Whether a worker gets the same tasks in every sub-pass (not so when self-scheduled).
        let static_tasks = match (strategy.distribution(), cfg.rows) {
            (Distribution::Rows, RowSchedule::Dynamic) | (Distribution::Dynamic, _) => false,
            (Distribution::Rows, _) | (Distribution::Cyclic, _) => true,
        };
        // Under neighbour sync, what each sub-pass's tasks wait for (see `neighbour_deps`),
        // for the order of even and of odd passes (the sweeps alternate at most).
        // `engine::flow` locates a dependency by its place in its owner's run order, which
        // needs the same tasks in every sub-pass.
        let deps: Option<[Vec<[Option<usize>; 8]>; 2]> = (cfg.subpass_sync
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
        let mut flow = flow.filter(|_| deps.is_some());
        let mut gov = PassGovernor::new(cfg, w.ctl.candidates[turn.cur].load(Relaxed));
        let mut pass = 0;
        loop {
            let pass_bounds = if self.rebalance {
                let slot = (pass % 2) * ntasks;
                let weight: Vec<u64> = w.pass_work[slot..slot + ntasks]
                    .iter()
                    .map(|a| a.load(Relaxed))
                    .collect();
                turn.part.shares.split(&weight)
            } else {
                Vec::new()
            };
            let rows = Rows {
                schedule: cfg.rows,
                block: bounds[wid]..bounds[wid + 1],
                pass_block: pass_bounds.get(wid..wid + 2).map_or(0..0, |b| b[0]..b[1]),
                local: turn.part.local_rows.as_deref(),
            };
            // Who runs which task in this pass, as every worker can tell (see `flow`).
            let owners = match cfg.rows {
                _ if self.rebalance => Owners::Blocks(&pass_bounds),
                RowSchedule::Block => Owners::Blocks(bounds),
                _ => Owners::Chunks {
                    chunk: cfg.row_chunk.max(1),
                    workers: turn.t,
                    tasks: ntasks,
                },
            };
            if let Some(f) = flow.as_deref_mut() {
                f.start_pass(&owners);
            }
            if wid == 0 {
                // Slot (pass + 1) % 3 was last read after pass - 2, two barriers ago at least.
                w.ctl.pass_hits[(pass + 1) % 3].store(0, Relaxed);
            }
            // Every worker takes the same groups from the same settings.
            for group in groups(strategy, w, cfg.sweep, pass, static_tasks) {
                for i in group.clone() {
                    let table = deps.as_ref().map(|d| &d[pass % 2][i]);
                    let flow = flow.as_deref_mut();
                    self.subpass(turn, dst, pass, i, &rows, &owners, table.zip(flow));
                }
                if self.rebalance && group.end == subs {
                    // Slot (pass + 1) % 2 was last read at the start of pass - 1, before the
                    // barrier that ended it; it is read again after the barrier ending this
                    // pass. Every row has one owner per pass.
                    let slot = ((pass + 1) % 2) * ntasks;
                    for row in rows.pass_block.clone() {
                        let work = std::mem::take(&mut self.pass_row_work[row]);
                        w.pass_work[slot + row].store(work + self.row_floor, Relaxed);
                    }
                }
                if flow.is_none() {
                    self.sync(turn, Phase::Resolve);
                }
            }
            if flow.is_some() {
                self.sync(turn, Phase::Resolve);
            }
            if let Some(end) = pass_end(strategy, &mut gov, w.ctl.pass_hits[pass % 3].load(Relaxed))
            {
                return (gov, end);
            }
            pass += 1;
        }
    }

    /// Run this worker's tasks of sub-pass `i` (in run order) of pass `pass`. With `sync`
    /// (the sub-pass's dependencies and this worker's flow), each task first waits for the
    /// neighbouring tasks it depends on.
    #[allow(clippy::too_many_arguments)]
    fn subpass(
        &mut self,
        turn: &Turn,
        dst: &'w DiscSet<'a, R>,
        pass: usize,
        i: usize,
        rows: &Rows,
        owners: &Owners,
        sync: Option<(&[Option<usize>; 8], &mut Flow)>,
    ) {
        let (w, cfg, wid, t, step) = (self.w, self.ctx.cfg, self.wid, turn.t, turn.step);
        let strategy = self.ctx.strategy;
        let (subs, tiles) = (strategy.subpasses(), w.lay.tiles);
        let seq = pass * subs + i;
        let stamp = subpass_stamp(pass, i, subs);
        let (sub, backward) = cfg.sweep.order(pass, i, subs);
        let tasks = strategy.tasks(w, sub);
        let dist = strategy.distribution();
        let mut hits = 0;
        let Worker {
            clock,
            task_log,
            row_work,
            pass_row_work,
            other_work,
            imp,
            ..
        } = self;
        let mut run = |task: usize| {
            // SAFETY: resolve phase: the distribution below hands task `task` of this
            // sub-pass to this worker alone; the strategy makes the tasks of one sub-pass
            // disjoint.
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
            *imp += work.imp;
            if dist == Distribution::Rows {
                row_work[task] += work.examined;
                pass_row_work[task] += work.examined;
            } else {
                *other_work += work.examined;
            }
        };
        if let Some((table, f)) = sync {
            // A task of row k touches rows k and k + 1 at most, and under tiles at most one
            // supercell column past its tile (tiles are two columns wide or more), so it can
            // conflict only with the eight tasks around it. It waits, for each, for the
            // latest earlier sub-pass of this pass whose task there shares a supercell with
            // it (`neighbour_deps`); the barrier ending a pass orders it against the next. So
            // the order of conflicting tasks is the barriers' order, and with it the bits.
            let rows_of = (tasks / tiles) as isize;
            let progress = &turn.view.progress;
            let mut each = |task: usize| {
                // Inside this worker's block a task's eight neighbours are its own, run in
                // order: nothing to look up (most tasks with few workers).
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
                    f.wait(progress, owners, wid, &deps[..nd], &mut |blocked| {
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
            rows.each(tasks, &mut each);
        } else {
            match (dist, cfg.rows) {
                (
                    Distribution::Rows,
                    RowSchedule::Block
                    | RowSchedule::Cyclic
                    | RowSchedule::Steal
                    | RowSchedule::Rebalance,
                ) => rows.each(tasks, &mut run),
                (Distribution::Rows, RowSchedule::Dynamic) | (Distribution::Dynamic, _) => {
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
                }
                (Distribution::Cyclic, _) => (wid..tasks).step_by(t).for_each(&mut run),
            }
        }
        if hits > 0 {
            w.ctl.pass_hits[pass % 3].fetch_add(hits, Relaxed);
        }
    }
}
