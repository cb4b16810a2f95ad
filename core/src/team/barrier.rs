//! A reusable barrier on atomics: arrive with a fetch-add, wait for the generation to flip.
//!
//! Waiting spins first, then yields, then sleeps on a futex (`atomic-wait`), as every wait of
//! the team does (`team::wait`). How long to spin is the whole design: on a virtual machine a sleeping vCPU is halted by the host, and waking
//! it costs 40 µs and more (measured in `notes/design.md`, "Barrier"), while a dense step runs
//! about a thousand barriers, most of them after a few microseconds of work. So a team that
//! fits on the cores spins for a time budget (500 µs at most, about ten wake-ups) before it
//! gives up the core: a short wait never pays the wake-up, a long one pays it at most once.
//!
//! The budget adapts (`team::wait`): on a loaded machine (other programs, tests run in parallel)
//! a waiter's partner is often descheduled, waits run long, and the team soon stops burning the
//! cores that partner needs. Yielding inside the spin would be the obvious
//! alternative, but on this machine a yield every 20 µs made the dense scene 13% slower even
//! idle. A team with more threads than cores skips the spin and yields instead. The last
//! arriver flips the generation and wakes sleepers only if there are any, so the common case
//! costs no system call.

use super::wait::WaitPolicy;
use crossbeam::utils::CachePadded;
use std::sync::atomic::{AtomicU32, AtomicUsize, Ordering};
use std::time::Duration;

/// See the module documentation.
pub struct Barrier {
    arrived: CachePadded<AtomicUsize>,
    generation: CachePadded<AtomicU32>,
    sleepers: CachePadded<AtomicU32>,
    n: usize,
    policy: WaitPolicy,
}

/// Default spin budget of a team that fits on the cores, in microseconds.
pub const DEFAULT_SPIN_US: u64 = 500;

impl Barrier {
    /// A barrier for `n` threads, with the wait policy chosen for `n` against the machine's
    /// cores. `COLLIDE_SPIN_US` overrides the spin budget (for the barrier experiment).
    pub fn new(n: usize) -> Self {
        Self::for_load(n, super::oversubscribed(n))
    }

    /// A barrier for `n` threads whose cores may also be running other threads of the same
    /// job (`oversubscribed`: then a waiter yields at once instead of spinning). The MPI
    /// engine decides it from every rank on the node, not from its own team alone.
    pub fn for_load(n: usize, oversubscribed: bool) -> Self {
        let spin_us = std::env::var("COLLIDE_SPIN_US")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(DEFAULT_SPIN_US);
        Self::with(
            n,
            WaitPolicy::for_team(Duration::from_micros(spin_us), oversubscribed),
        )
    }

    /// A barrier for `n` threads that spins for at most `spin` (adapting as `team::wait`
    /// says), then yields `yields` times, then sleeps.
    pub fn with_policy(n: usize, spin: Duration, yields: u32) -> Self {
        Self::with(n, WaitPolicy::new(spin, yields))
    }

    fn with(n: usize, policy: WaitPolicy) -> Self {
        Barrier {
            arrived: CachePadded::new(AtomicUsize::new(0)),
            generation: CachePadded::new(AtomicU32::new(0)),
            sleepers: CachePadded::new(AtomicU32::new(0)),
            n: n.max(1),
            policy,
        }
    }

    /// The spin budget the next wait gets.
    pub fn spin_budget(&self) -> Duration {
        self.policy.spin_budget()
    }

    /// Wait until all `n` threads have arrived. Returns true on exactly one thread (the last).
    pub fn wait(&self) -> bool {
        if self.n == 1 {
            return false;
        }
        let epoch = self.generation.load(Ordering::Acquire);
        if self.arrived.fetch_add(1, Ordering::AcqRel) + 1 == self.n {
            // Nobody touches `arrived` again until they see the new generation, and the
            // Release store below publishes this reset with it.
            self.arrived.store(0, Ordering::Relaxed);
            self.generation
                .store(epoch.wrapping_add(1), Ordering::SeqCst);
            if self.sleepers.load(Ordering::SeqCst) > 0 {
                atomic_wait::wake_all(&*self.generation);
            }
            return true;
        }
        let flipped = || self.generation.load(Ordering::Acquire) != epoch;
        if self.policy.spin_then_yield(flipped) {
            return false;
        }
        loop {
            // SeqCst on both sides: either the leader sees our count, or we see its generation.
            self.sleepers.fetch_add(1, Ordering::SeqCst);
            if self.generation.load(Ordering::SeqCst) != epoch {
                self.sleepers.fetch_sub(1, Ordering::SeqCst);
                return false;
            }
            atomic_wait::wait(&self.generation, epoch);
            self.sleepers.fetch_sub(1, Ordering::SeqCst);
            if flipped() {
                return false;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicU64;

    /// Every thread adds to a shared counter per round and checks, after the barrier, that all
    /// threads' adds of that round are visible: a barrier that lets anyone through early fails.
    fn rounds(b: Barrier, threads: usize, rounds: u64) {
        let sum = AtomicU64::new(0);
        let leaders = AtomicU64::new(0);
        std::thread::scope(|s| {
            for _ in 0..threads {
                s.spawn(|| {
                    for r in 0..rounds {
                        sum.fetch_add(1, Ordering::Relaxed);
                        if b.wait() {
                            leaders.fetch_add(1, Ordering::Relaxed);
                        }
                        assert!(sum.load(Ordering::Relaxed) >= (r + 1) * threads as u64);
                        b.wait();
                    }
                });
            }
        });
        assert_eq!(sum.into_inner(), rounds * threads as u64);
        let expect = if threads == 1 { 0 } else { rounds };
        assert_eq!(leaders.into_inner(), expect);
    }

    #[test]
    fn odd_thread_counts() {
        // Miri (`cargo +nightly miri test`) runs some 10^4 times slower, and explores thread
        // interleavings itself: a few rounds are enough there.
        let n = if cfg!(miri) { 8 } else { 2000 };
        for t in [1, 2, 3, 5, 8, 13] {
            rounds(Barrier::new(t), t, n);
        }
    }

    /// Each wait policy on its own: spin only (a budget longer than any wait here), the short
    /// `Backoff` then sleep, and straight to sleep. The sleep path must neither lose a wake-up
    /// nor let anyone through early, at thread counts below, at and above the cores.
    #[test]
    fn every_wait_policy_at_odd_thread_counts() {
        let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
        let n = if cfg!(miri) { 6 } else { 500 };
        for t in [2, 3, 5, 8] {
            // Spinning past the cores only burns the time slices the others need (that is why
            // `new` does not do it), so the spin-only policy runs where it is meant to.
            if t <= cores {
                rounds(Barrier::with_policy(t, Duration::from_secs(5), 0), t, n);
            }
            rounds(Barrier::with_policy(t, Duration::ZERO, 4), t, n);
            rounds(Barrier::with_policy(t, Duration::ZERO, 0), t, n);
        }
    }
}
