//! Neighbour sync of the resolve sub-passes (`SubpassSync::Neighbours`): what a task waits for
//! before it runs, on one progress counter per worker.
//!
//! A worker runs its tasks of a pass in a fixed order, sub-pass by sub-pass and in task order
//! within each, and after each one publishes how many it has finished. Every worker can work
//! out every other's tasks ([`Owners`]), so "task `d` of sub-pass `j` is done" is "its owner
//! has finished at least `j * count + rank + 1` tasks of this pass". With one counter per
//! worker, the up to eight dependencies of a task fold into one per neighbouring worker (two,
//! with blocks of rows), and a value once seen covers every later dependency it exceeds, so
//! most tasks load no other worker's counter at all. A counter per task, as before, cost a
//! load for each of the eight, which at 16 workers was a tenth of the cost model's time
//! (`experiments/schedsim.py`, notes/design.md "One progress counter per worker").

use crate::team::Progress;

/// Who runs which resolve tasks of one pass, as every worker of the team can tell.
#[derive(Clone, Copy, Debug)]
pub enum Owners<'a> {
    /// Worker `k` runs tasks `bounds[k]..bounds[k + 1]` (the block and rebalanced schedules).
    Blocks(&'a [usize]),
    /// Chunks of `chunk` tasks dealt to `workers` in turn, `tasks` in all (the cyclic ones).
    Chunks {
        chunk: usize,
        workers: usize,
        tasks: usize,
    },
}

impl Owners<'_> {
    /// The owner of `task`, and how many of the owner's tasks come before it.
    #[inline]
    pub fn locate(&self, task: usize) -> (usize, usize) {
        match *self {
            Owners::Blocks(b) => {
                // The last block starting at or before `task`: empty blocks before it start
                // there too, but end there, so they are skipped.
                let k = b.partition_point(|&s| s <= task) - 1;
                (k, task - b[k])
            }
            Owners::Chunks { chunk, workers, .. } => {
                let c = task / chunk;
                (c % workers, (c / workers) * chunk + task % chunk)
            }
        }
    }

    /// Whether `me` runs every task of `lo..=hi` (clamped to the tasks there are, and holding
    /// at least one of them, as a task with its neighbours does): a task
    /// whose neighbours all lie there waits for nothing.
    #[inline]
    pub fn owns(&self, me: usize, lo: isize, hi: isize) -> bool {
        match *self {
            Owners::Blocks(b) => {
                b[me] as isize <= lo.max(0)
                    && hi.min(*b.last().unwrap() as isize - 1) < b[me + 1] as isize
            }
            Owners::Chunks { workers, .. } => workers == 1,
        }
    }

    /// How many tasks `owner` runs in each sub-pass.
    pub fn count(&self, owner: usize) -> usize {
        match *self {
            Owners::Blocks(b) => b[owner + 1] - b[owner],
            Owners::Chunks {
                chunk,
                workers,
                tasks,
            } => (0..tasks.div_ceil(chunk))
                .filter(|c| c % workers == owner)
                .map(|c| ((c + 1) * chunk).min(tasks) - c * chunk)
                .sum(),
        }
    }
}

/// One worker's side of the neighbour sync: the pass's progress values, and what it has
/// seen of the others'.
pub struct Flow {
    /// Values of one pass: pass `ord` publishes `ord * stride + n` after `n` tasks, with
    /// `n < stride`, so values rise from pass to pass and need no reset.
    stride: u64,
    /// Passes started so far: alike in every worker of the team, which all run the same
    /// passes.
    passes: u64,
    /// The current pass's ordinal times `stride`.
    base: u64,
    /// How many tasks this worker has finished in this pass.
    done: u64,
    /// The latest value read from each worker's counter. Values only rise, so anything at or
    /// below it is done without a load.
    seen: Vec<u64>,
    /// Each worker's task count in this pass.
    counts: Vec<u64>,
}

impl Flow {
    /// For a team of `workers`, passes of `subs` sub-passes over `tasks` tasks.
    pub fn new(workers: usize, subs: usize, tasks: usize) -> Self {
        Flow {
            stride: (subs * tasks) as u64 + 1,
            passes: 0,
            base: 0,
            done: 0,
            seen: vec![0; workers],
            counts: vec![0; workers],
        }
    }

    /// Start the team's next pass, under `owners`.
    pub fn start_pass(&mut self, owners: &Owners) {
        self.base = self.passes * self.stride;
        self.passes += 1;
        self.done = 0;
        for (k, c) in self.counts.iter_mut().enumerate() {
            *c = owners.count(k) as u64;
        }
    }

    /// Wait until every dependency of `task` run by another worker is done. `deps` lists the
    /// tasks and the sub-pass index of each (in this pass); `waiting(true)` is called before
    /// the first wait that has to block, `waiting(false)` after it.
    pub fn wait(
        &mut self,
        progress: &Progress,
        owners: &Owners,
        me: usize,
        deps: &[(usize, usize)],
        waiting: &mut dyn FnMut(bool),
    ) {
        // What each other worker must have reached, folded per worker (at most eight).
        let mut need = [(0usize, 0u64); 8];
        let mut n = 0;
        for &(task, sub) in deps {
            let (o, rank) = owners.locate(task);
            if o == me {
                // Own tasks of earlier sub-passes ran before this one.
                continue;
            }
            let v = self.base + sub as u64 * self.counts[o] + rank as u64 + 1;
            if v <= self.seen[o] {
                continue;
            }
            match need[..n].iter_mut().find(|(k, _)| *k == o) {
                Some(e) => e.1 = e.1.max(v),
                None => {
                    need[n] = (o, v);
                    n += 1;
                }
            }
        }
        let mut blocked = false;
        for &(o, v) in &need[..n] {
            let mut got = progress.value(o);
            if got < v {
                if !blocked {
                    waiting(true);
                    blocked = true;
                }
                got = progress.wait_until(o, v);
            }
            self.seen[o] = got;
        }
        if blocked {
            waiting(false);
        }
    }

    /// This worker has finished one more task: publish it.
    #[inline]
    pub fn publish(&mut self, progress: &Progress, me: usize) {
        self.done += 1;
        debug_assert!(self.done < self.stride);
        progress.publish(me, self.base + self.done);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicU64;
    use std::sync::atomic::Ordering::Relaxed;

    /// Passes of rounds over a line of tasks, as the resolve passes run them: in round `r`,
    /// task `k` writes from tasks `k - 1`, `k` and `k + 1` of round `r - 1` (and the last
    /// round of the pass before, across a barrier). The owners change from pass to pass,
    /// blocks (one of them empty) and cyclic chunks; the result must be the serial one at
    /// every thread count, more threads than cores included.
    #[test]
    fn waits_on_worker_counters_give_the_serial_result_at_odd_thread_counts() {
        // Miri runs some 10^4 times slower and explores interleavings itself: a smaller wave.
        let (tasks, rounds, passes) = if cfg!(miri) {
            (7usize, 2usize, 2u64)
        } else {
            (23, 6, 5)
        };
        let step = |left: u64, me: u64, right: u64, k: usize| {
            left.wrapping_mul(31)
                .wrapping_add(right ^ me)
                .wrapping_add(k as u64)
        };
        let serial = {
            let mut v: Vec<u64> = (0..tasks as u64).collect();
            for _ in 0..passes as usize * rounds {
                let old = v.clone();
                v = (0..tasks)
                    .map(|k| {
                        let l = if k > 0 { old[k - 1] } else { 7 };
                        let r = if k + 1 < tasks { old[k + 1] } else { 11 };
                        step(l, old[k], r, k)
                    })
                    .collect();
            }
            v
        };
        for threads in [1, 2, 3, 5, 9] {
            let progress = Progress::new(threads, threads);
            let barrier = std::sync::Barrier::new(threads);
            // Round r of the whole run reads buffer r % 2 and writes the other.
            let bufs: [Vec<AtomicU64>; 2] =
                std::array::from_fn(|_| (0..tasks as u64).map(AtomicU64::new).collect());
            // Blocks for even passes (shifted by the pass), cyclic chunks of 2 for odd ones.
            let bounds_of = |pass: u64| -> Vec<usize> {
                let mut b: Vec<usize> = (0..=threads)
                    .map(|k| (k * tasks / threads + pass as usize).min(tasks))
                    .collect();
                b[0] = 0;
                if threads > 2 {
                    b[2] = b[1]; // worker 1 gets nothing
                }
                b
            };
            std::thread::scope(|s| {
                for me in 0..threads {
                    let (progress, barrier, bufs) = (&progress, &barrier, &bufs);
                    s.spawn(move || {
                        let mut flow = Flow::new(threads, rounds, tasks);
                        for pass in 0..passes {
                            let bounds = bounds_of(pass);
                            let owners = if pass % 2 == 0 {
                                Owners::Blocks(&bounds)
                            } else {
                                Owners::Chunks {
                                    chunk: 2,
                                    workers: threads,
                                    tasks,
                                }
                            };
                            flow.start_pass(&owners);
                            let mine: Vec<usize> =
                                (0..tasks).filter(|&k| owners.locate(k).0 == me).collect();
                            for r in 0..rounds {
                                let at = pass as usize * rounds + r;
                                let (old, new) = (&bufs[at % 2], &bufs[1 - at % 2]);
                                for &k in &mine {
                                    // Round 0 reads the pass before's last round: the barrier
                                    // below orders it.
                                    let deps: Vec<(usize, usize)> = if r == 0 {
                                        Vec::new()
                                    } else {
                                        [k.wrapping_sub(1), k + 1]
                                            .into_iter()
                                            .filter(|&j| j < tasks)
                                            .map(|j| (j, r - 1))
                                            .collect()
                                    };
                                    flow.wait(progress, &owners, me, &deps, &mut |_| {});
                                    let l = if k > 0 { old[k - 1].load(Relaxed) } else { 7 };
                                    let rt = if k + 1 < tasks {
                                        old[k + 1].load(Relaxed)
                                    } else {
                                        11
                                    };
                                    new[k].store(step(l, old[k].load(Relaxed), rt, k), Relaxed);
                                    flow.publish(progress, me);
                                }
                            }
                            barrier.wait();
                        }
                    });
                }
            });
            let end = passes as usize * rounds;
            let got: Vec<u64> = bufs[end % 2].iter().map(|a| a.load(Relaxed)).collect();
            assert_eq!(got, serial, "T = {threads}");
        }
    }

    /// Every task is located at its owner's position in the order the engine runs them.
    #[test]
    fn owners_locate_tasks_in_run_order() {
        let bounds = [0, 0, 3, 3, 7, 10];
        let blocks = Owners::Blocks(&bounds);
        let cyclic = Owners::Chunks {
            chunk: 3,
            workers: 4,
            tasks: 29,
        };
        for (owners, workers, tasks) in [(blocks, 5, 10), (cyclic, 4, 29)] {
            // The engine's run order: each owner's tasks, ascending.
            let mut rank = vec![0; workers];
            let mut total = 0;
            for task in 0..tasks {
                let (o, r) = owners.locate(task);
                assert!(o < workers);
                assert_eq!(r, rank[o], "task {task}");
                rank[o] += 1;
            }
            for (o, &r) in rank.iter().enumerate() {
                assert_eq!(owners.count(o), r);
                total += r;
            }
            assert_eq!(total, tasks);
        }
        // `owns`: every task of the span, clamped to the tasks there are, is the worker's.
        for me in 0..5 {
            for lo in -3..13isize {
                for hi in lo..13 {
                    let want = (lo.max(0)..=hi.min(9)).all(|k| blocks.locate(k as usize).0 == me);
                    let nonempty = bounds[me] < bounds[me + 1];
                    if nonempty && lo.max(0) <= hi.min(9) {
                        assert_eq!(blocks.owns(me, lo, hi), want, "{me} {lo}..={hi}");
                    }
                }
            }
        }
        let alone = Owners::Chunks {
            chunk: 4,
            workers: 1,
            tasks: 9,
        };
        assert!(alone.owns(0, -5, 20));
        assert!(!cyclic.owns(0, 0, 0));
    }
}
