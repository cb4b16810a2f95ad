//! Claiming work items at run time: the first worker to ask for an item under a tag gets it.

use std::sync::atomic::AtomicU64;
use std::sync::atomic::Ordering::Relaxed;

/// Claim the item whose slot is `slot` under `tag`: true for exactly one caller per slot and
/// tag. A slot holds the last tag it was claimed under, so nothing is reset between rounds;
/// tags must differ from round to round (and from the slot's initial 0), and the rounds must
/// be separated by a barrier, which also publishes what the winner wrote. Relaxed suffices:
/// the swaps on one slot are totally ordered, so exactly one sees the old tag.
#[inline]
pub fn claim(slot: &AtomicU64, tag: u64) -> bool {
    // The load spares the cache line a write when the item is visibly taken (the scan after a
    // worker's own items meets mostly those).
    slot.load(Relaxed) != tag && slot.swap(tag, Relaxed) != tag
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Barrier;
    use std::sync::atomic::AtomicU32;

    /// Every thread scans every item (own share first, then all from the far end, as the
    /// engine does); each item must be won exactly once per round, at any thread count.
    #[test]
    fn each_item_is_won_once_per_round_at_odd_thread_counts() {
        // Miri runs some 10^4 times slower and explores interleavings itself: fewer rounds.
        let items = if cfg!(miri) { 9 } else { 37 };
        for threads in [1, 2, 3, 5, 9] {
            let slots: Vec<AtomicU64> = (0..items).map(|_| AtomicU64::new(0)).collect();
            let rounds = if cfg!(miri) { 3 } else { 50 };
            let wins: Vec<AtomicU32> = (0..rounds * items).map(|_| AtomicU32::new(0)).collect();
            let barrier = Barrier::new(threads);
            std::thread::scope(|s| {
                for t in 0..threads {
                    let (slots, wins, barrier) = (&slots, &wins, &barrier);
                    s.spawn(move || {
                        for round in 0..rounds {
                            let tag = round as u64 + 1;
                            let own = (t..items).step_by(threads);
                            for i in own.chain((0..items).rev()) {
                                if claim(&slots[i], tag) {
                                    wins[round * items + i].fetch_add(1, Relaxed);
                                }
                            }
                            barrier.wait();
                        }
                    });
                }
            });
            for (k, w) in wins.iter().enumerate() {
                let n = w.load(Relaxed);
                assert_eq!(
                    n,
                    1,
                    "T = {threads}: item {} of round {} won {n} times",
                    k % items,
                    k / items
                );
            }
        }
    }
}
