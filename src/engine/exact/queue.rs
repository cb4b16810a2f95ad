//! The event queue of the exact engine: a complete binary tree over the discs (Isobe, IJMPC
//! 10 (1999) 1281), each leaf the time of its disc's one pending event, each inner node the
//! earlier of its two children. The next event is the root; changing a disc's event walks its
//! leaf's path up, O(log N) at most, with no allocation ever, and stops at the first node the
//! change leaves as it was (nothing above it can change then): most new events are late, and
//! win only the lowest few nodes. Ties go to the lower id, so the order of events is a
//! function of the times alone and a run is reproducible bit for bit.
//!
//! A leaf also carries a word of its disc's event (the engine stores the partner of a
//! collision there), so the disc whose event comes next and its partner are known at once
//! and both can be fetched from memory together.

/// A node of the tree: the earliest event below it, and its word.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
struct Node {
    time: f64,
    disc: u32,
    word: u32,
}

impl Node {
    /// The same event: bits of the time (so an infinite or equal time compares), disc, word.
    #[inline]
    fn same(&self, o: &Node) -> bool {
        self.time.to_bits() == o.time.to_bits() && self.disc == o.disc && self.word == o.word
    }
}

impl Default for Node {
    fn default() -> Self {
        Node {
            time: f64::INFINITY,
            disc: 0,
            word: 0,
        }
    }
}

/// See the module documentation.
#[derive(Clone, Debug, Default)]
pub struct EventTree {
    /// Node `k` (1-based heap order; leaves at `leaves + i`) holds the earliest event of its
    /// subtree: its time and its disc. Siblings sit side by side in one cache line, so a step
    /// up the tree reads one line instead of two discs' leaves.
    node: Vec<Node>,
    /// Leaves in the tree (a power of two, at least 2).
    leaves: usize,
    /// The id of each disc, for ties (padding: the largest).
    id: Vec<u32>,
}

impl EventTree {
    /// Rebuild in place for these times, words and ids, O(n).
    pub fn rebuild(&mut self, times: &[f64], words: &[u32], ids: &[u32]) {
        debug_assert_eq!(times.len(), ids.len());
        debug_assert_eq!(times.len(), words.len());
        let leaves = times.len().next_power_of_two().max(2);
        if leaves != self.leaves {
            *self = EventTree {
                node: vec![Node::default(); 2 * leaves],
                leaves,
                id: vec![u32::MAX; leaves],
            };
        }
        for i in 0..leaves {
            self.node[leaves + i] = Node {
                time: times.get(i).copied().unwrap_or(f64::INFINITY),
                disc: i as u32,
                word: words.get(i).copied().unwrap_or(0),
            };
        }
        self.id[..ids.len()].copy_from_slice(ids);
        self.id[ids.len()..].fill(u32::MAX);
        for k in (1..leaves).rev() {
            self.pull(k);
        }
    }

    /// Node `k` takes the earlier of its children: by time, then by id.
    #[inline]
    fn pull(&mut self, k: usize) {
        let (a, b) = (self.node[2 * k], self.node[2 * k + 1]);
        self.node[k] = if b.time < a.time
            || (b.time == a.time && self.id[b.disc as usize] < self.id[a.disc as usize])
        {
            b
        } else {
            a
        };
    }

    /// The disc whose event comes next, its time (infinite: no event at all) and its word.
    #[inline]
    pub fn next(&self) -> (usize, f64, u32) {
        let n = self.node[1];
        (n.disc as usize, n.time, n.word)
    }

    /// The event that comes after the next one unless the next one changes the queue: the
    /// earliest of the siblings along the root's path (ties not broken, infinite: none). The
    /// path is the one the next event's update walks, so reading it early costs no extra
    /// lines.
    #[inline]
    pub fn runner_up(&self) -> (usize, u32) {
        let winner = self.node[1].disc;
        let mut k = 1;
        let mut best = Node::default();
        while k < self.leaves {
            let (a, b) = (2 * k, 2 * k + 1);
            let (on, off) = if self.node[a].disc == winner { (a, b) } else { (b, a) };
            if self.node[off].time < best.time {
                best = self.node[off];
            }
            k = on;
        }
        (best.disc as usize, best.word)
    }

    /// Give disc `i` the event time `t` (infinite: none) and the word `word`.
    #[inline]
    pub fn set(&mut self, i: usize, t: f64, word: u32) {
        let mut k = self.leaves + i;
        (self.node[k].time, self.node[k].word) = (t, word);
        while k > 1 {
            k /= 2;
            let was = self.node[k];
            self.pull(k);
            if self.node[k].same(&was) {
                break;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against a sorted list, under random updates (a small xorshift stream).
    #[test]
    fn the_root_is_always_the_earliest_event_lowest_id_first() {
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let mut rnd = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        for n in [1usize, 2, 3, 5, 8, 100] {
            // Few distinct values, so ties are common.
            let mut times: Vec<f64> = (0..n).map(|_| (rnd() % 7) as f64).collect();
            let mut words: Vec<u32> = (0..n).map(|_| (rnd() % 3) as u32).collect();
            // Ids in reverse, so ties go to the higher index.
            let ids: Vec<u32> = (0..n as u32).rev().collect();
            let mut t = EventTree::default();
            t.rebuild(&times, &words, &ids);
            for _ in 0..500 {
                let i = (rnd() % n as u64) as usize;
                times[i] = if rnd() % 5 == 0 {
                    f64::INFINITY
                } else {
                    (rnd() % 7) as f64
                };
                // Now and then the same time with another word only: the early stop must
                // still carry the word to the root.
                words[i] = (rnd() % 3) as u32;
                t.set(i, times[i], words[i]);
                let want = (0..n)
                    .min_by(|&a, &b| times[a].total_cmp(&times[b]).then(b.cmp(&a)))
                    .unwrap();
                assert_eq!(t.next(), (want, times[want], words[want]));
            }
            t.rebuild(&times, &words, &ids);
            assert_eq!(
                t.next().1,
                times.iter().copied().fold(f64::INFINITY, f64::min)
            );
        }
    }
}
