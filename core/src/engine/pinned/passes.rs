//! The pinned team's side of the resolution passes: which tasks of a sub-pass each worker
//! runs, and how the workers keep the sub-passes apart (a barrier after each group of
//! sub-passes, or each task waiting only for the neighbouring tasks it shares a supercell
//! with). The pass loop itself is the step's (`engine::step`).

use super::worker::{Stepper, Worker};
use crate::engine::RunConfig;
use crate::engine::flow::Owners;
use crate::engine::stats::{Phase, TaskRecord};
use crate::engine::step::Subpass;
use crate::kernels::resolve::{
    Distribution, NEIGHBOURS, RowSchedule, SubpassSync, SubpassWork, WorkSum, neighbour_deps,
};
use crate::physics::real::Real;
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

impl<R: Real> Stepper<'_, '_, '_, '_, R> {
    /// The start of pass `pass`: under the rebalanced schedule this pass's blocks, and under
    /// neighbour sync (set up in the step's first pass) the owners of every task.
    pub(super) fn start_pass(&mut self, pass: usize) {
        let (w, cfg) = (self.me.w, self.me.ctx.cfg);
        let strategy = self.me.ctx.strategy;
        let (subs, ntasks) = (strategy.subpasses(), w.lay.tasks());
        if pass == 0 {
            // Under neighbour sync, what each sub-pass's tasks wait for (see
            // `neighbour_deps`), for the order of even and of odd passes (the sweeps
            // alternate at most). `engine::flow` locates a dependency by its place in its
            // owner's run order, which needs the same tasks in every sub-pass.
            self.deps = (cfg.subpass_sync == SubpassSync::Neighbours
                && self.me.static_tasks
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
            if self.deps.is_none() {
                self.flow = None;
            }
        }
        if self.me.rebalance {
            let slot = (pass % 2) * ntasks;
            let weight: Vec<u64> = w.pass_work[slot..slot + ntasks]
                .iter()
                .map(|a| a.load(Relaxed))
                .collect();
            self.pass_bounds = self.turn.part.compute.split(&weight);
        }
        let owners = owners(
            cfg,
            self.me.rebalance,
            self.turn.t,
            ntasks,
            &self.bounds,
            &self.pass_bounds,
        );
        if let Some(f) = self.flow.as_deref_mut() {
            f.start_pass(&owners);
        }
    }

    /// This worker's tasks of a group's sub-passes `subs` of pass `pass`, one sub-pass
    /// after the other; the work they did.
    pub(super) fn group(
        &mut self,
        pass: usize,
        subs: &[Subpass],
        run: &(dyn Fn(&Subpass, usize) -> SubpassWork + Sync),
        done: &mut WorkSum,
    ) {
        let wid = self.me.wid;
        let total = self.me.ctx.strategy.subpasses();
        let rows = Rows {
            schedule: self.me.ctx.cfg.rows,
            block: self.bounds[wid]..self.bounds[wid + 1],
            pass_block: self
                .pass_bounds
                .get(wid..wid + 2)
                .map_or(0..0, |b| b[0]..b[1]),
            local: self.turn.part.local_rows.as_deref(),
        };
        for s in subs {
            self.subpass(pass, s, &rows, run, done);
        }
        if self.me.rebalance && subs.last().is_some_and(|s| s.index + 1 == total) {
            // Slot (pass + 1) % 2 was last read at the start of pass - 1, before the barrier
            // that ended it; it is read again after the barrier ending this pass. Every row
            // has one owner per pass.
            let (w, ntasks) = (self.me.w, self.me.w.lay.tasks());
            let slot = ((pass + 1) % 2) * ntasks;
            for row in rows.pass_block.clone() {
                let work = std::mem::take(&mut self.me.pass_row_work[row]);
                w.pass_work[slot + row].store(work + self.me.row_floor, Relaxed);
            }
        }
    }

    /// Run this worker's tasks of sub-pass `s` of pass `pass`. Under neighbour sync each task
    /// first waits for the neighbouring tasks it depends on.
    fn subpass(
        &mut self,
        pass: usize,
        s: &Subpass,
        rows: &Rows,
        run_task: &(dyn Fn(&Subpass, usize) -> SubpassWork + Sync),
        done: &mut WorkSum,
    ) {
        let cfg = self.me.ctx.cfg;
        let (wid, t, step) = (self.me.wid, self.turn.t, self.turn.step);
        let strategy = self.me.ctx.strategy;
        let (subs, tiles, w) = (strategy.subpasses(), self.me.w.lay.tiles, self.me.w);
        let (i, tasks) = (s.index, s.tasks);
        let seq = pass * subs + i;
        let dist = strategy.distribution();
        let owners = owners(
            cfg,
            self.me.rebalance,
            t,
            w.lay.tasks(),
            &self.bounds,
            &self.pass_bounds,
        );
        let table = self.deps.as_ref().map(|d| &d[pass % 2][i]);
        let view = self.turn.view;
        let progress = &view.progress;
        let floor = self.me.row_floor;
        let Worker {
            clock,
            task_log,
            row_work,
            pass_row_work,
            resolve_units,
            ..
        } = &mut *self.me;
        let mut run = |task: usize, clock: &mut crate::engine::stats::Clock| {
            let work = run_task(s, task);
            clock.task_done();
            *resolve_units += work.examined + floor;
            if cfg.task_log {
                task_log.push(TaskRecord {
                    step,
                    pass: pass as u32,
                    index: i as u32,
                    sub: s.sub as u32,
                    row: (task / tiles) as u32,
                    tile: (task % tiles) as u32,
                    examined: work.examined,
                    hits: work.hits,
                });
            }
            if dist == Distribution::Rows {
                row_work[task] += work.examined;
                pass_row_work[task] += work.examined;
            }
            *done += work;
        };
        if let Some((table, f)) = table.zip(self.flow.as_deref_mut()) {
            // A task of row k touches rows k and k + 1 at most, and under tiles at most one
            // supercell column past its tile (tiles are two columns wide or more), so it can
            // conflict only with the eight tasks around it. It waits, for each, for the
            // latest earlier sub-pass of this pass whose task there shares a supercell with
            // it (`neighbour_deps`); the barrier ending a pass orders it against the next. So
            // the order of conflicting tasks is the barriers' order, and with it the bits.
            let rows_of = (tasks / tiles) as isize;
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
                    f.wait(progress, &owners, wid, &deps[..nd], &mut |blocked| {
                        if blocked {
                            clock.arrive(Phase::Resolve)
                        } else {
                            clock.depart(Phase::Resolve)
                        }
                    });
                }
                run(task, clock);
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
                ) => rows.each(tasks, &mut |task| run(task, clock)),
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
                        run(task, clock);
                    }
                }
                (Distribution::Cyclic, _) => {
                    (wid..tasks).step_by(t).for_each(|task| run(task, clock))
                }
            }
        }
    }
}

/// Who runs which task in a pass, as every worker can tell (see `flow`): the step's blocks,
/// this pass's rebalanced ones, or the cyclic chunks of `t` workers over `tasks`.
fn owners<'b>(
    cfg: &RunConfig,
    rebalance: bool,
    t: usize,
    tasks: usize,
    bounds: &'b [usize],
    pass_bounds: &'b [usize],
) -> Owners<'b> {
    match cfg.rows {
        _ if rebalance => Owners::Blocks(pass_bounds),
        RowSchedule::Block => Owners::Blocks(bounds),
        _ => Owners::Chunks {
            chunk: cfg.row_chunk.max(1),
            workers: t,
            tasks,
        },
    }
}
