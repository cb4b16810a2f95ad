//! How a worker waits for another: spin for a budget that adapts to how waits end, then yield a
//! bounded number of times, then let the caller park on a futex. The barrier and the
//! neighbour counters both wait this way.
//!
//! Spinning is right when the thread waited for is running on another core: the wait ends in
//! microseconds and a futex round trip (40 µs and more on a VM, whose halted vCPU the host must
//! wake) would cost more than the wait. It is wrong when that thread is descheduled, because it
//! shares a core with another worker or with another program: then the spinner holds the core
//! the late thread needs, and a yield under CFS hands the core to whoever else is runnable,
//! often the other program, for a whole slice. So no waiter spins or yields without bound. The
//! budget is measured, not set: each wait that runs out of spin halves the budget of the waits
//! after it (down to 1/1024 of it), each wait the spin ends restores a step. On an idle machine
//! waits end inside the spin and the budget stays whole; beside a busy process they run long and
//! the team soon stops burning the cores that process and its own late workers need.

use crossbeam::utils::{Backoff, CachePadded};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// Most halvings of the spin budget: 500 µs becomes 0.5 µs.
const MAX_PENALTY: u32 = 10;

/// See the module documentation.
pub struct WaitPolicy {
    /// The whole spin budget (zero: a few `Backoff` rounds only).
    spin: Duration,
    /// How many times a waiter yields after the spin, before it parks.
    yields: u32,
    /// How many halvings the spin budget currently takes (0 ..= `MAX_PENALTY`).
    penalty: CachePadded<AtomicU32>,
}

impl WaitPolicy {
    /// Spin for at most `spin` (adapting as the module says), then yield `yields` times.
    pub fn new(spin: Duration, yields: u32) -> Self {
        WaitPolicy {
            spin,
            yields,
            penalty: CachePadded::new(AtomicU32::new(0)),
        }
    }

    /// A policy for waits in a team whose threads may share cores (`oversubscribed`: then a
    /// waiter gives its core up at once, and yields for longer before it parks, since a yield
    /// hands the core straight to a late worker of the same team), spinning for `spin`
    /// otherwise.
    pub fn for_team(spin: Duration, oversubscribed: bool) -> Self {
        // With more threads than cores, 1000 yields (about 0.2 ms when nothing else is
        // runnable) made 3 threads on 2 cores 2.6x faster and 8 threads 1.5x faster than 4
        // yields (`notes/design.md`, "Barrier").
        if oversubscribed {
            Self::new(Duration::ZERO, 1000)
        } else {
            Self::new(spin, 64)
        }
    }

    /// The spin budget the next wait gets.
    pub fn spin_budget(&self) -> Duration {
        self.spin / (1 << self.penalty.load(Ordering::Relaxed))
    }

    /// Spin, then yield, until `done()`: true once it is, false when the yields run out first
    /// (the caller then parks, and checks `done` again under its futex protocol).
    pub fn spin_then_yield(&self, done: impl Fn() -> bool) -> bool {
        let budget = self.spin_budget();
        if budget > Duration::ZERO {
            // Reading the clock costs about as much as a few dozen spins, so read it rarely.
            let t0 = Instant::now();
            loop {
                for _ in 0..64 {
                    if done() {
                        let p = self.penalty.load(Ordering::Relaxed);
                        if p > 0 {
                            // A lost update between waiters only delays the recovery a step.
                            self.penalty.store(p - 1, Ordering::Relaxed);
                        }
                        return true;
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
                if done() {
                    return true;
                }
                backoff.snooze();
            }
        }
        for _ in 0..self.yields {
            if done() {
                return true;
            }
            std::thread::yield_now();
        }
        done()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn waits_that_run_out_of_spin_shrink_the_budget_and_quick_ones_restore_it() {
        let p = WaitPolicy::new(Duration::from_micros(64), 0);
        assert_eq!(p.spin_budget(), Duration::from_micros(64));
        for k in 1..=3 {
            assert!(!p.spin_then_yield(|| false));
            assert_eq!(p.spin_budget(), Duration::from_micros(64) / (1 << k));
        }
        for _ in 0..20 {
            p.spin_then_yield(|| false);
        }
        assert_eq!(
            p.spin_budget(),
            Duration::from_micros(64) / (1 << MAX_PENALTY)
        );
        assert!(p.spin_then_yield(|| true));
        assert_eq!(
            p.spin_budget(),
            Duration::from_micros(64) / (1 << (MAX_PENALTY - 1))
        );
    }
}
