//! The parallel pieces of the readers and writers, run on fresh scoped threads, one per
//! core, that take tasks from a shared counter while the calling thread waits. Called from a
//! pinned worker (the trace, after each step), the helpers leave its core for all the CPUs
//! the run may use ([`crate::team::unpin_current`]).
//!
//! Why not rayon's pool: its workers sleep between uses, and on a 2-vCPU KVM guest (Intel
//! Xeon @ 2.00GHz, 2026-12-18) both were woken onto one vCPU and stayed there for several
//! milliseconds: eight tasks of 1.8 ms of arithmetic took 13.2 ms (median of 20) on the pool
//! against 7.4 ms on two fresh threads, which the scheduler places on idle CPUs. A reader or
//! a writer runs once per file or trace step, so a thread's start (tens of microseconds) is
//! small beside the 5-20 ms it shares out.

use std::sync::atomic::{AtomicUsize, Ordering};

/// The most threads a reader or writer may use (0: one per usable CPU).
static LIMIT: AtomicUsize = AtomicUsize::new(0);

/// Let the readers and writers of this process use at most `threads` threads: a rank of the
/// distributed engine keeps to its team's, as its simulation does, instead of every CPU of the
/// node (which the node's other ranks use).
pub fn limit_threads(threads: usize) {
    LIMIT.store(threads, Ordering::Relaxed);
}

/// Threads for `tasks` tasks: one per hardware thread (or the limit), at most one per task, at
/// least one.
fn workers(tasks: usize) -> usize {
    let limit = match LIMIT.load(Ordering::Relaxed) {
        0 => usize::MAX,
        k => k,
    };
    crate::team::usable_cpus().min(limit).min(tasks).max(1)
}

/// `f(state, k)` for every `k` in `0..tasks`, in order of `k`, computed on up to one thread
/// per core, with a state per thread made by `init` on the thread that uses it: scratch space
/// a thread reuses from task to task instead of faulting in fresh pages for each.
pub fn map_with<S, T: Send>(
    tasks: usize,
    init: impl Fn() -> S + Sync,
    f: impl Fn(&mut S, usize) -> T + Sync,
) -> Vec<T> {
    let mut out = Vec::with_capacity(tasks);
    for_each_in_order_with(tasks, init, f, |v| {
        out.push(v);
        Ok::<(), std::convert::Infallible>(())
    })
    .unwrap_or_else(|e| match e {});
    out
}

/// `sink(f(k))` for every `k` in `0..tasks`, in order of `k`: helper threads (one per core)
/// compute `f` while the calling thread passes each result on as soon as it and all before
/// it are done, so a writer's system calls overlap the formatting of later pieces. Stops at
/// the first error of `sink` and returns it.
pub fn for_each_in_order<T: Send, E>(
    tasks: usize,
    f: impl Fn(usize) -> T + Sync,
    sink: impl FnMut(T) -> Result<(), E>,
) -> Result<(), E> {
    for_each_in_order_with(tasks, || (), |(), k| f(k), sink)
}

/// [`for_each_in_order`] with a state per helper thread (see [`map_with`]).
///
/// The caller only passes results on: a helper started beside a caller that keeps working
/// was put on the caller's own CPU and stayed there (8 tasks of 1.8 ms on 2 vCPUs: 13.2 ms,
/// median of 20, as on rayon's pool), where helpers alone spread (7.4 ms).
fn for_each_in_order_with<S, T: Send, E>(
    tasks: usize,
    init: impl Fn() -> S + Sync,
    f: impl Fn(&mut S, usize) -> T + Sync,
    mut sink: impl FnMut(T) -> Result<(), E>,
) -> Result<(), E> {
    // On the caller: one task, or no helper could start.
    let alone = |sink: &mut dyn FnMut(T) -> Result<(), E>| {
        let mut state = init();
        (0..tasks).try_for_each(|k| sink(f(&mut state, k)))
    };
    if tasks <= 1 {
        return alone(&mut sink);
    }
    let next = AtomicUsize::new(0);
    let stop = std::sync::atomic::AtomicBool::new(false);
    std::thread::scope(|s| {
        let (tx, rx) = std::sync::mpsc::channel();
        let mut started = 0;
        for _ in 0..workers(tasks) {
            let (tx, next, stop, init, f) = (tx.clone(), &next, &stop, &init, &f);
            let helper = move || {
                crate::team::unpin_current();
                let mut state = None;
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    if k >= tasks || stop.load(Ordering::Relaxed) {
                        return;
                    }
                    let v = f(state.get_or_insert_with(init), k);
                    if tx.send((k, v)).is_err() {
                        return;
                    }
                }
            };
            // A thread the system refuses to start leaves its tasks to the others.
            started += std::thread::Builder::new().spawn_scoped(s, helper).is_ok() as usize;
        }
        drop(tx);
        if started == 0 {
            return alone(&mut sink);
        }
        let mut held: Vec<Option<T>> = std::iter::repeat_with(|| None).take(tasks).collect();
        let mut want = 0;
        // Ends when every helper has hung up (a helper's panic reaches the caller when the
        // scope ends).
        for (k, v) in rx {
            held[k] = Some(v);
            while let Some(v) = held.get_mut(want).and_then(Option::take) {
                if let Err(e) = sink(v) {
                    stop.store(true, Ordering::Relaxed);
                    return Err(e);
                }
                want += 1;
            }
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map<T: Send>(tasks: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
        map_with(tasks, || (), |(), k| f(k))
    }

    /// Helpers started by a pinned worker (the trace's, by the lead) may run on every CPU the
    /// process may use, not on the worker's one core.
    #[test]
    fn helpers_of_a_pinned_worker_are_not_pinned() {
        let cpus = core_affinity::get_core_ids().unwrap_or_default().len();
        let first = core_affinity::get_core_ids()
            .unwrap_or_default()
            .first()
            .map(|c| c.id);
        let (seen, _, _) = crate::team::run(
            &[first, first],
            |_| {
                let lead = core_affinity::get_core_ids().unwrap_or_default().len();
                let helpers = map(4, |_| {
                    core_affinity::get_core_ids().unwrap_or_default().len()
                });
                (lead, helpers, workers(4))
            },
            |_, _| (0, Vec::new(), 0),
        );
        if cpus > 1 {
            assert_eq!(seen.0, 1, "the lead was pinned");
        }
        assert_eq!(seen.1, vec![cpus; 4]);
        assert_eq!(seen.2, cpus.min(4));
    }

    #[test]
    fn every_task_runs_once_in_order() {
        for tasks in [0, 1, 2, 3, 5, 17, 100] {
            let runs = AtomicUsize::new(0);
            let got = map(tasks, |k| {
                runs.fetch_add(1, Ordering::Relaxed);
                k * k
            });
            assert_eq!(got, (0..tasks).map(|k| k * k).collect::<Vec<_>>());
            assert_eq!(runs.into_inner(), tasks);
            let mut seen = Vec::new();
            let done: Result<(), ()> = for_each_in_order(
                tasks,
                |k| 3 * k,
                |v| {
                    seen.push(v);
                    Ok(())
                },
            );
            assert_eq!((done, seen), (Ok(()), (0..tasks).map(|k| 3 * k).collect()));
            // The first error stops the sink and is returned.
            let mut sunk = 0;
            let done = for_each_in_order(
                tasks,
                |k| k,
                |v| {
                    sunk += 1;
                    if v == 2 { Err(v) } else { Ok(()) }
                },
            );
            assert_eq!(
                (done, sunk),
                if tasks > 2 {
                    (Err(2), 3)
                } else {
                    (Ok(()), tasks)
                }
            );
        }
    }
}
