//! A reusable barrier on atomics: arrive with a fetch-add, wait for the generation to flip.
//!
//! Waiting spins briefly (crossbeam's `Backoff`), then yields, then sleeps on a futex
//! (`atomic-wait`), so a team with more threads than cores does not burn the time slices the
//! late arrivers need. The last arriver flips the generation and wakes sleepers only if there
//! are any, so the common case costs no system call.

use crossbeam::utils::{Backoff, CachePadded};
use std::sync::atomic::{AtomicU32, AtomicUsize, Ordering};

/// See the module documentation.
pub struct Barrier {
    arrived: CachePadded<AtomicUsize>,
    generation: CachePadded<AtomicU32>,
    sleepers: CachePadded<AtomicU32>,
    n: usize,
    yields: u32,
}

impl Barrier {
    /// A barrier for `n` threads.
    pub fn new(n: usize) -> Self {
        // With more threads than cores a waiter usually holds a core a late arriver needs, so
        // it should give it up quickly.
        let cores = std::thread::available_parallelism()
            .map(|c| c.get())
            .unwrap_or(1);
        Barrier {
            arrived: CachePadded::new(AtomicUsize::new(0)),
            generation: CachePadded::new(AtomicU32::new(0)),
            sleepers: CachePadded::new(AtomicU32::new(0)),
            n: n.max(1),
            yields: if n > cores {
                4
            } else {
                std::env::var("COLLIDE_YIELDS")
                    .ok()
                    .and_then(|v| v.parse().ok())
                    .unwrap_or(64)
            },
        }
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
        let backoff = Backoff::new();
        while !backoff.is_completed() {
            if self.generation.load(Ordering::Acquire) != epoch {
                return false;
            }
            backoff.snooze();
        }
        for _ in 0..self.yields {
            if self.generation.load(Ordering::Acquire) != epoch {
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
            if self.generation.load(Ordering::Acquire) != epoch {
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
    fn rounds(threads: usize, rounds: u64) {
        let b = Barrier::new(threads);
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
            rounds(t, 2000);
        }
    }
}
