//! Point-to-point ordering: per-item progress counters that one owner raises and neighbours
//! wait on, in place of a barrier that would make every worker wait for the slowest.

use crossbeam::utils::CachePadded;
use std::sync::atomic::AtomicU64;
use std::sync::atomic::Ordering::{Acquire, Release};
use std::time::{Duration, Instant};

/// How long a waiter in a team that fits on the cores spins before it starts yielding. The
/// waits are short (a neighbour finishing one row of one sub-pass); yielding after this keeps a
/// loaded machine (tests in parallel, other programs) from starving the owner being waited for.
const SPIN: Duration = Duration::from_micros(50);

/// One counter per item, each raised only by the item's owner; counters never go down, so
/// they are never reset: values run on for the whole run.
pub struct Progress {
    slots: Vec<CachePadded<AtomicU64>>,
    /// More threads than cores: a waiter's owner may not be running, so yield at once.
    oversubscribed: bool,
}

impl Progress {
    /// Counters for `items` items, all at 0, for a team of `threads`.
    pub fn new(items: usize, threads: usize) -> Self {
        Progress {
            slots: (0..items)
                .map(|_| CachePadded::new(AtomicU64::new(0)))
                .collect(),
            oversubscribed: super::oversubscribed(threads),
        }
    }

    /// The owner of `item` has finished everything up to `value`. Release: whatever it wrote
    /// before is visible to a thread that then sees the value in [`Self::value`].
    #[inline]
    pub fn publish(&self, item: usize, value: u64) {
        self.slots[item].store(value, Release);
    }

    /// The value `item` has reached (Acquire: its owner's writes before it are visible).
    #[inline]
    pub fn value(&self, item: usize) -> u64 {
        self.slots[item].load(Acquire)
    }

    /// Wait until `item` has reached `value`, and return the value it has then (at least
    /// `value`): a waiter that keeps it knows everything up to it is done.
    pub fn wait_until(&self, item: usize, value: u64) -> u64 {
        let mut got = self.value(item);
        if got >= value {
            return got;
        }
        let start = Instant::now();
        let mut spinning = !self.oversubscribed;
        let mut spins = 0u32;
        loop {
            got = self.value(item);
            if got >= value {
                return got;
            }
            if spinning {
                std::hint::spin_loop();
                spins += 1;
                // Checking the clock every 64 rounds keeps its cost out of the spin.
                if spins.is_multiple_of(64) && start.elapsed() >= SPIN {
                    spinning = false;
                }
            } else {
                std::thread::yield_now();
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
    /// the serial one at every thread count, including more threads than cores.
    #[test]
    fn neighbour_waits_give_the_serial_result_at_odd_thread_counts() {
        let (items, rounds) = (23usize, 40u64);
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
        for threads in [1, 2, 3, 5, 9] {
            let p = Progress::new(items, threads);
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
            assert_eq!(got, want, "T = {threads}");
        }
    }
}
