//! Point-to-point ordering: per-item progress counters that one owner raises and neighbours
//! wait on, in place of a barrier that would make every worker wait for the slowest.

use super::wait::WaitPolicy;
use crossbeam::utils::CachePadded;
use std::sync::atomic::Ordering::{Acquire, Relaxed, SeqCst};
use std::sync::atomic::{AtomicU32, AtomicU64};
use std::time::Duration;

/// How long a waiter in a team that fits on the cores spins before it starts yielding: the
/// barrier's budget, halved by each wait that outlasts it (`team::wait`). Beside a busy process,
/// with the fixed team of 2 on 2 cores, 50 µs followed by yields without end took 1.25 s on
/// rush-100k-0.7 and this 0.6-0.9 s (`notes/design.md`, "More threads than cores").
const SPIN: Duration = Duration::from_micros(super::barrier::DEFAULT_SPIN_US);

/// One item's counter, with what a waiter parks on: all on one cache line, so the owner's
/// check for sleepers after each publish reads a line it has just written.
#[derive(Default)]
struct Slot {
    value: AtomicU64,
    /// Waiters parked (or about to park) on `wake`.
    sleepers: AtomicU32,
    /// Raised by a publish that finds sleepers; the futex word they park on.
    wake: AtomicU32,
}

/// One counter per item, each raised only by the item's owner; counters never go down, so
/// they are never reset: values run on for the whole run.
pub struct Progress {
    slots: Vec<CachePadded<Slot>>,
    policy: WaitPolicy,
}

impl Progress {
    /// Counters for `items` items, all at 0, for a team of `threads`.
    pub fn new(items: usize, threads: usize) -> Self {
        Progress {
            slots: (0..items)
                .map(|_| CachePadded::new(Slot::default()))
                .collect(),
            policy: WaitPolicy::for_team(SPIN, super::oversubscribed(threads)),
        }
    }

    /// The owner of `item` has finished everything up to `value`. Whatever it wrote before is
    /// visible to a thread that then sees the value in [`Self::value`].
    #[inline]
    pub fn publish(&self, item: usize, value: u64) {
        let slot = &self.slots[item];
        // SeqCst store, then SeqCst load of the sleepers: with the waiter's SeqCst increment
        // and re-check in `park`, either the waiter sees the value or this sees the waiter.
        slot.value.store(value, SeqCst);
        if slot.sleepers.load(SeqCst) > 0 {
            slot.wake.fetch_add(1, SeqCst);
            atomic_wait::wake_all(&slot.wake);
        }
    }

    /// The value `item` has reached (Acquire: its owner's writes before it are visible).
    #[inline]
    pub fn value(&self, item: usize) -> u64 {
        self.slots[item].value.load(Acquire)
    }

    /// Wait until `item` has reached `value`, and return the value it has then (at least
    /// `value`): a waiter that keeps it knows everything up to it is done.
    pub fn wait_until(&self, item: usize, value: u64) -> u64 {
        let got = self.value(item);
        if got >= value {
            return got;
        }
        if !self.policy.spin_then_yield(|| self.value(item) >= value) {
            self.park(item, value);
        }
        self.value(item)
    }

    /// Sleep on the futex of `item` until its value reaches `value`.
    fn park(&self, item: usize, value: u64) {
        let slot = &self.slots[item];
        loop {
            slot.sleepers.fetch_add(1, SeqCst);
            let seen = slot.wake.load(SeqCst);
            if slot.value.load(SeqCst) >= value {
                slot.sleepers.fetch_sub(1, Relaxed);
                return;
            }
            // Returns at once if a publish has raised `wake` since `seen`.
            atomic_wait::wait(&slot.wake, seen);
            slot.sleepers.fetch_sub(1, Relaxed);
            if self.value(item) >= value {
                return;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::Ordering::Relaxed;

    /// A wavefront as the resolve passes use it: item k's round r waits for items k - 1 and
    /// k + 1 to finish round r - 1, and items are dealt to threads cyclically. Each round
    /// writes data[k] from data[k - 1] and data[k + 1] of the round before; the result must be
    /// the serial one at every thread count, including more threads than cores, and under each
    /// way of waiting: the team's own policy, and parking at once (which must never lose a
    /// publish's wake-up).
    #[test]
    fn neighbour_waits_give_the_serial_result_at_odd_thread_counts() {
        // Miri runs some 10^4 times slower and explores interleavings itself: fewer rounds.
        let (items, rounds) = if cfg!(miri) { (7usize, 4u64) } else { (23, 40) };
        // Item k's new value from its own and its neighbours' old ones (7 and 11 past the ends).
        let step = |old: &dyn Fn(usize) -> u64, k: usize| -> u64 {
            let left = if k > 0 { old(k - 1) } else { 7 };
            let right = if k + 1 < items { old(k + 1) } else { 11 };
            left.wrapping_mul(31)
                .wrapping_add(right ^ old(k))
                .wrapping_add(k as u64)
        };
        // Serial reference, double-buffered by round.
        let mut want: Vec<u64> = (0..items as u64).collect();
        for _ in 0..rounds {
            let old = want.clone();
            want = (0..items).map(|k| step(&|j| old[j], k)).collect();
        }
        let policies = [false, true];
        for (threads, park_at_once) in [1, 2, 3, 5, 9]
            .into_iter()
            .flat_map(|t| policies.map(|p| (t, p)))
        {
            let mut p = Progress::new(items, threads);
            if park_at_once {
                p.policy = WaitPolicy::new(Duration::ZERO, 0);
            }
            // Round r reads buffer r % 2 and writes the other.
            let bufs: [Vec<AtomicU64>; 2] =
                std::array::from_fn(|_| (0..items as u64).map(AtomicU64::new).collect());
            std::thread::scope(|s| {
                for t in 0..threads {
                    let (p, bufs) = (&p, &bufs);
                    s.spawn(move || {
                        for r in 0..rounds {
                            let (old, new) = (&bufs[(r % 2) as usize], &bufs[(1 - r % 2) as usize]);
                            for k in (t..items).step_by(threads) {
                                // Round r - 1 of the neighbours wrote what this reads, and read
                                // the slot this writes.
                                for j in [k.wrapping_sub(1), k + 1] {
                                    if j < items {
                                        p.wait_until(j, r);
                                    }
                                }
                                new[k].store(step(&|j| old[j].load(Relaxed), k), Relaxed);
                                p.publish(k, r + 1);
                            }
                        }
                    });
                }
            });
            let got: Vec<u64> = bufs[(rounds % 2) as usize]
                .iter()
                .map(|a| a.load(Relaxed))
                .collect();
            assert_eq!(got, want, "T = {threads}, parking at once: {park_at_once}");
        }
    }
}
