//! The worker team: T threads spawned once per run, pinned to cores, walking the same phases
//! separated by [`Barrier`]s.

pub mod adapt;
mod barrier;
mod claim;
mod pin;
mod progress;
mod shared;
mod shares;
pub mod speed;
pub mod topology;
mod wait;

pub use barrier::Barrier;
pub(crate) use claim::claim;
use pin::CallerAffinity;
pub use pin::{Pinning, check_list, plan, plan_from, plan_on, unpin_current, usable_cpus};
pub(crate) use progress::Progress;
pub(crate) use shared::SharedSlice;
pub use shares::{Shares, sharing};
pub use speed::{Class, Speeds};
pub use topology::{TeamPlan, Topology};

/// Run a team of one worker per entry of `cores` (the [`plan`] of a pinning: the core each
/// worker is to be pinned to, None for none). Worker 0 is the calling thread
/// and runs `lead(core)` (which may borrow non-`Send` state such as an observer); workers
/// `1..threads` run `work(index, core)`, where `core` is the core the worker was pinned to
/// (None where pinning was off or refused). Returns worker 0's result, the others' results in
/// order, and each worker's core.
pub fn run<R, L, W>(cores: &[Option<usize>], lead: L, work: W) -> (R, Vec<R>, Vec<Option<usize>>)
where
    R: Send,
    L: FnOnce(Option<usize>) -> R,
    W: Fn(usize, Option<usize>) -> R + Sync,
{
    let threads = cores.len().max(1);
    // Worker 0 is the caller: its affinity is put back when the team ends, even by a panic.
    let _restore = CallerAffinity::save();
    // Dropped first, so a panicking lead ends the process before anything waits on the team.
    let _lead_guard = PanicGuard;
    let pin_self = |w: usize| -> Option<usize> {
        // `core_affinity` panics (inside a function that cannot unwind, so the process aborts)
        // on an id past the size of a CPU set, and a `--pin` list may name any number. Below
        // that, the system refuses a CPU this process may not use, and the worker floats.
        let id = cores
            .get(w)
            .copied()
            .flatten()
            .filter(|&id| id < CPU_SET_SIZE)?;
        core_affinity::set_for_current(core_affinity::CoreId { id }).then_some(id)
    };
    crossbeam::scope(|s| {
        let handles: Vec<_> = (1..threads)
            .map(|w| {
                let (work, pin_self) = (&work, &pin_self);
                s.builder()
                    .name(format!("collide-worker-{w}"))
                    .spawn(move |_| {
                        let _guard = PanicGuard;
                        let core = pin_self(w);
                        (work(w, core), core)
                    })
                    .expect("spawning a worker thread")
            })
            .collect();
        let core0 = pin_self(0);
        let r0 = lead(core0);
        let mut rest = Vec::new();
        let mut pinned = vec![core0];
        for h in handles {
            let (r, c) = h.join().expect("a worker thread panicked");
            rest.push(r);
            pinned.push(c);
        }
        (r0, rest, pinned)
    })
    .expect("a worker thread panicked")
}

/// What a worker's panic does once its message is printed: by default abort the process, for
/// the others would wait at the next barrier for a worker that never comes (the command line
/// sets its own, which removes temporary output files first). Set once, before a team runs.
static ON_PANIC: std::sync::OnceLock<fn() -> !> = std::sync::OnceLock::new();

/// Set what a panicking worker does after its message (see ON_PANIC); false if set before.
pub fn set_on_panic(f: fn() -> !) -> bool {
    ON_PANIC.set(f).is_ok()
}

/// Ends the process when dropped by a panicking worker (see ON_PANIC), instead of leaving
/// the rest of the team spinning and sleeping at a barrier for ever.
struct PanicGuard;

impl Drop for PanicGuard {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("collide: a worker thread panicked (a bug); stopping the run");
            ON_PANIC
                .get()
                .map_or_else(|| std::process::abort(), |f| f());
        }
    }
}

/// The slot value of a worker that is not pinned (see [`shares_after`]).
pub const NO_CORE: usize = usize::MAX;

/// Publish the core worker `wid` got (`slots[wid]`; None: not pinned), wait at `barrier` for
/// every worker to do the same, and read the team's [`Shares`] from all the slots. Every
/// worker computes the same shares from the same slots, so no one has to broadcast them.
pub fn shares_after(
    slots: &[std::sync::atomic::AtomicUsize],
    wid: usize,
    core: Option<usize>,
    barrier: &Barrier,
) -> Shares {
    use std::sync::atomic::Ordering::Relaxed;
    slots[wid].store(core.unwrap_or(NO_CORE), Relaxed);
    // The barrier orders every worker's store above before the loads below.
    barrier.wait();
    Shares::from_cores(&cores_in(slots))
}

/// The cores published in `slots` (None: not pinned), once every worker has published its own
/// (after [`shares_after`]).
pub fn cores_in(slots: &[std::sync::atomic::AtomicUsize]) -> Vec<Option<usize>> {
    use std::sync::atomic::Ordering::Relaxed;
    slots
        .iter()
        .map(|c| Some(c.load(Relaxed)).filter(|&c| c != NO_CORE))
        .collect()
}

/// CPUs a Linux CPU set can name (glibc's `CPU_SETSIZE`).
const CPU_SET_SIZE: usize = 1024;

/// Whether a team of `threads` has more threads than the machine has cores, so that a waiter
/// may hold the core the thread it waits for needs (the barrier and the progress waits then
/// give their core up at once instead of spinning).
pub fn oversubscribed(threads: usize) -> bool {
    threads > std::thread::available_parallelism().map_or(1, |c| c.get())
}

/// The most workers a step of `--team adapt` runs on a machine of `cores` CPUs (its
/// parallelism), given the team's pin `plan`: `min(plan.len(), cores)`, or None where the
/// first workers of the plan share a core (then the team cannot adapt and runs them all).
/// Equal shares are not enough: two workers planned on one core have equal halves.
pub fn adapt_cap(plan: &[Option<usize>], cores: usize) -> Option<usize> {
    let cap = plan.len().min(cores);
    sharing(&plan[..cap]).iter().all(|&k| k == 1).then_some(cap)
}

/// The `k`-th of `parts` equal static blocks of `0..len`.
#[inline]
pub fn block(len: usize, parts: usize, k: usize) -> std::ops::Range<usize> {
    (len * k / parts)..(len * (k + 1) / parts)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A worker's panic ends the process (here: aborts the child running the test) instead of
    /// leaving the lead at a barrier for ever. The test runs itself in a child process.
    #[test]
    #[cfg_attr(
        miri,
        ignore = "runs itself in a child process, which Miri cannot spawn"
    )]
    fn a_panicking_worker_ends_the_run_instead_of_hanging() {
        const CHILD: &str = "COLLIDE_TEAM_PANIC_CHILD";
        if std::env::var_os(CHILD).is_some() {
            let barrier = Barrier::new(3);
            run(
                &[None, None, None],
                |_| barrier.wait(),
                |w, _| {
                    if w == 2 {
                        panic!("a deliberate bug in worker 2");
                    }
                    barrier.wait()
                },
            );
            // Reached only if the guard did nothing: the parent sees a success and fails.
            std::process::exit(0);
        }
        let mut child = std::process::Command::new(std::env::current_exe().unwrap())
            .args([
                "--exact",
                "team::tests::a_panicking_worker_ends_the_run_instead_of_hanging",
                "--test-threads=1",
                "--nocapture",
            ])
            .env(CHILD, "1")
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let t0 = std::time::Instant::now();
        let status = loop {
            if let Some(status) = child.try_wait().unwrap() {
                break status;
            }
            if t0.elapsed() > std::time::Duration::from_secs(60) {
                let _ = child.kill();
                panic!("the team hung after a worker's panic");
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        };
        let mut err = String::new();
        std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
        assert!(!status.success(), "{status:?}: {err}");
        assert!(err.contains("a deliberate bug in worker 2"), "{err}");
        assert!(err.contains("a worker thread panicked"), "{err}");
    }

    /// The caller may use the same CPUs after a pinned team as before it, at any team size.
    #[test]
    fn the_caller_gets_its_cpus_back() {
        let before = core_affinity::get_core_ids().unwrap_or_default();
        let first = before.first().map(|c| c.id);
        for threads in [1, 2, 3, 5] {
            let cores = vec![first; threads];
            let (core0, rest, pinned) = run(&cores, |c| c, |_, c| c);
            assert_eq!(rest.len(), threads - 1);
            assert_eq!(pinned[0], core0);
            // The lead really was pinned (the test would prove nothing otherwise).
            if before.len() > 1 {
                assert_eq!(core0, first);
            }
            let after = core_affinity::get_core_ids().unwrap_or_default();
            assert_eq!(after, before, "after a team of {threads}");
        }
    }
}
