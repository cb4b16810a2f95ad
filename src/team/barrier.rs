//! A reusable barrier on atomics: arrive with a fetch-add, wait for the generation to flip.
//!
//! Waiting spins first, then yields, then sleeps on a futex (`atomic-wait`). How long to spin
//! is the whole design: on a virtual machine a sleeping vCPU is halted by the host, and waking
//! it costs 40 µs and more (measured in `notes/design.md`, "Barrier"), while a dense step runs
//! about a thousand barriers, most of them after a few microseconds of work. So a team that
//! fits on the cores spins for a time budget (500 µs at most, about ten wake-ups) before it
//! gives up the core: a short wait never pays the wake-up, a long one pays it at most once.
//!
//! The budget adapts. Each wait that runs out of spin halves the budget of the waits
//! after it (down to 1/1024), each wait that the spin ends restores a step. On an idle machine
//! waits end inside the spin and the budget stays whole. On a loaded one (other programs, tests
//! run in parallel) a waiter's partner is often descheduled, waits run long, and the team soon
//! stops burning the cores that partner needs. Yielding inside the spin would be the obvious
//! alternative, but on this machine a yield every 20 µs made the dense scene 13% slower even
//! idle. A team with more threads than cores skips the spin and yields instead. The last
//! arriver flips the generation and wakes sleepers only if there are any, so the common case
//! costs no system call.

use crossbeam::utils::{Backoff, CachePadded};
use std::sync::atomic::{AtomicU32, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// See the module documentation.
pub struct Barrier {
    arrived: CachePadded<AtomicUsize>,
    generation: CachePadded<AtomicU32>,
    sleepers: CachePadded<AtomicU32>,
    /// How many halvings the spin budget currently takes (0 ..= `MAX_PENALTY`).
    penalty: CachePadded<AtomicU32>,
    n: usize,
    /// The whole spin budget (zero: a few `Backoff` rounds only).
    spin: Duration,
    /// How many times a waiter yields after the spin, before it sleeps.
    yields: u32,
}

/// Most halvings of the spin budget: 500 µs becomes 0.5 µs.
const MAX_PENALTY: u32 = 10;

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
        let spin_us = if oversubscribed {
            0
        } else {
            std::env::var("COLLIDE_SPIN_US")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(DEFAULT_SPIN_US)
        };
        // With more threads than cores a yield hands the core straight to a late arriver,
        // without a futex round trip or a halted vCPU; 1000 yields (about 0.2 ms when nothing
        // else is runnable) made 3 threads on 2 cores 2.6x faster and 8 threads 1.5x faster
        // than 4 yields (`notes/design.md`, "Barrier").
        Self::with_policy(
            n,
            Duration::from_micros(spin_us),
            if oversubscribed { 1000 } else { 64 },
        )
    }

    /// A barrier for `n` threads that spins for at most `spin` (adapting as the module says),
    /// then yields `yields` times, then sleeps.
    pub fn with_policy(n: usize, spin: Duration, yields: u32) -> Self {
        Barrier {
            arrived: CachePadded::new(AtomicUsize::new(0)),
            generation: CachePadded::new(AtomicU32::new(0)),
            sleepers: CachePadded::new(AtomicU32::new(0)),
            penalty: CachePadded::new(AtomicU32::new(0)),
            n: n.max(1),
            spin,
            yields,
        }
    }

    /// The spin budget the next wait gets.
    pub fn spin_budget(&self) -> Duration {
        self.spin / (1 << self.penalty.load(Ordering::Relaxed))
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
        let budget = self.spin_budget();
        if budget > Duration::ZERO {
            // Reading the clock costs about as much as a few dozen spins, so read it rarely.
            let t0 = Instant::now();
            loop {
                for _ in 0..64 {
                    if flipped() {
                        let p = self.penalty.load(Ordering::Relaxed);
                        if p > 0 {
                            // A lost update between waiters only delays the recovery a step.
                            self.penalty.store(p - 1, Ordering::Relaxed);
                        }
                        return false;
                    }
                    std::hint::spin_loop();
                }
                if t0.elapsed() >= budget {
                    break;
                }
            }
            let p = self.penalty.load(Ordering::Relaxed);
            if p < MAX_PENALTY {
                self.penalty.store(p + 1, Ordering::Relaxed);
            }
        } else {
            let backoff = Backoff::new();
            while !backoff.is_completed() {
                if flipped() {
                    return false;
                }
                backoff.snooze();
            }
        }
        for _ in 0..self.yields {
            if flipped() {
                return false;
            }
            std::thread::yield_now();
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
        for t in [1, 2, 3, 5, 8, 13] {
            rounds(Barrier::new(t), t, 2000);
        }
    }

    /// Each wait policy on its own: spin only (a budget longer than any wait here), the short
    /// `Backoff` then sleep, and straight to sleep. The sleep path must neither lose a wake-up
    /// nor let anyone through early, at thread counts below, at and above the cores.
    #[test]
    fn every_wait_policy_at_odd_thread_counts() {
        let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
        for t in [2, 3, 5, 8] {
            // Spinning past the cores only burns the time slices the others need (that is why
            // `new` does not do it), so the spin-only policy runs where it is meant to.
            if t <= cores {
                rounds(Barrier::with_policy(t, Duration::from_secs(5), 0), t, 500);
            }
            rounds(Barrier::with_policy(t, Duration::ZERO, 4), t, 500);
            rounds(Barrier::with_policy(t, Duration::ZERO, 0), t, 500);
        }
    }
}
