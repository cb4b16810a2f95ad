//! The event queue of the exact engine: a calendar of a step's time (Paul, J. Comput. Phys.
//! 221 (2007) 615; the near-future queue of Smallenburg, EPJE 45 (2022) 22). The step's
//! interval [0, 1) is cut into buckets of equal width. An event of a later bucket is appended
//! to that bucket's list, unsorted; when its bucket comes up, the list is sorted by (time, id)
//! (a few dozen entries) and the events are taken from its end, an event predicted into the
//! current bucket being put in its place. Events at or after the step's end are not kept at
//! all: the engine predicts every event afresh at each step.
//!
//! Why not the complete binary tree over the discs (Isobe, IJMPC 10 (1999) 1281) that the
//! engine used before: at 10^5 discs the tree's 4 MB, updated at a random leaf's path on
//! every prediction, pushed the discs out of the cache this machine gives one core
//! (`notes/exact.md`, "Speed"). Here an insertion writes the tail of one list, at most 8192
//! lists are open, and a bucket's list is read once, in order.
//!
//! A disc's event is replaced by inserting the new one: each disc counts its insertions,
//! each entry remembers the count it was made at, and an entry whose disc has counted on
//! since is dropped when met. The buckets are compacted when dropped entries would make the
//! lists longer than a few entries a disc, and a consumed list's room is kept for a new list
//! only if small, so memory stays O(N) whatever the events per step.
//!
//! The order of events is exactly that of their (time, id): bucket indices are a monotone
//! function of time (a product rounded down), so every event of a bucket comes after every
//! event of the buckets before it, and the sort orders each bucket. The number of buckets
//! changes nothing but speed.

use super::prefetch;

/// One pending event: its time, disc, the disc's insertion count when made, and a word of
/// the engine's (the partner of a collision, so both discs can be fetched together).
#[derive(Clone, Copy, Debug)]
struct Entry {
    time: f64,
    disc: u32,
    stamp: u32,
    word: u32,
}

/// See the module documentation.
#[derive(Clone, Debug, Default)]
pub struct Calendar {
    /// The current bucket's events, sorted by (time, id), the earliest last.
    near: Vec<Entry>,
    /// The later buckets' events, unsorted.
    lists: Vec<Vec<Entry>>,
    /// The room of consumed buckets' lists, for new lists.
    spare: Vec<Vec<Entry>>,
    /// The bucket whose events are in `near`.
    now: usize,
    /// Buckets per unit of time (the step is [0, 1)).
    scale: f64,
    /// Each disc's count of insertions.
    stamp: Vec<u32>,
    /// Each disc's id, for ties.
    id: Vec<u32>,
    /// Entries in the lists, valid or not, and the bound past which they (or `near`'s) are
    /// compacted.
    listed: usize,
    bound: usize,
    /// Insertions since the last rebuild: the next rebuild sizes its buckets by them.
    inserted: usize,
}

/// Insertions a bucket gets in a step, on average, that the next step's bucket count aims
/// at: few, so that sorting a bucket when it comes up is cheap.
const PER_BUCKET: usize = 16;

/// Buckets at most: each holds a list's tail (a line) and its header, and past this many
/// those are themselves a cache's worth (at 10^5 discs, 16 a bucket would make 34 000).
const MAX_BUCKETS: usize = 8192;

impl Calendar {
    /// Start a step with these events (time, word) for discs `0..n` of these ids, O(n).
    pub fn rebuild(&mut self, times: &[f64], words: &[u32], ids: &[u32]) {
        let n = times.len();
        debug_assert_eq!(n, ids.len());
        debug_assert_eq!(n, words.len());
        // As many buckets as the last step's insertions ask for (a first step guesses a
        // few a disc), within [1, n] and at most MAX_BUCKETS: the lists' room is at most
        // twice their entries and a few entries a bucket.
        let guess = if self.inserted == 0 {
            4 * n
        } else {
            self.inserted
        };
        let buckets = (guess / PER_BUCKET).clamp(1, n.clamp(1, MAX_BUCKETS));
        self.lists.resize_with(buckets, Vec::new);
        self.lists.truncate(buckets);
        for l in &mut self.lists {
            l.clear();
        }
        self.near.clear();
        self.now = 0;
        self.scale = buckets as f64;
        self.stamp.clear();
        self.stamp.resize(n, 0);
        self.id.clear();
        self.id.extend_from_slice(ids);
        self.listed = 0;
        self.bound = 3 * n + 64;
        self.inserted = 0;
        for (i, (&t, &w)) in times.iter().zip(words).enumerate() {
            self.insert(i, t, w);
        }
    }

    /// Whether entry `a` comes before entry `b`: by time, then by id.
    #[inline]
    fn before(&self, a: &Entry, b: &Entry) -> bool {
        a.time < b.time || (a.time == b.time && self.id[a.disc as usize] < self.id[b.disc as usize])
    }

    #[inline]
    fn bucket(&self, t: f64) -> usize {
        ((t * self.scale) as usize).min(self.lists.len() - 1)
    }

    /// Give disc `i` the event time `t` and the word `word`, replacing its pending event
    /// (infinite, or at or after the step's end: none).
    #[inline]
    pub fn set(&mut self, i: usize, t: f64, word: u32) {
        self.stamp[i] = self.stamp[i].wrapping_add(1);
        self.insert(i, t, word);
    }

    fn insert(&mut self, i: usize, t: f64, word: u32) {
        // A NaN has no place either.
        if t.is_nan() || t >= 1.0 {
            return;
        }
        self.inserted += 1;
        let e = Entry {
            time: t,
            disc: i as u32,
            stamp: self.stamp[i],
            word,
        };
        let b = self.bucket(t);
        if b <= self.now {
            self.push(e);
        } else {
            let list = &mut self.lists[b];
            if list.capacity() == 0
                && let Some(room) = self.spare.pop()
            {
                *list = room;
            }
            list.push(e);
            self.listed += 1;
            if self.listed > self.bound {
                self.compact();
            }
        }
    }

    /// Drop every replaced entry from the later buckets, and the room they held.
    fn compact(&mut self) {
        let stamp = &self.stamp;
        self.listed = 0;
        for l in &mut self.lists[self.now + 1..] {
            l.retain(|e| stamp[e.disc as usize] == e.stamp);
            if l.capacity() > 2 * l.len() + 16 {
                l.shrink_to(2 * l.len());
            }
            self.listed += l.len();
        }
        // At most one valid entry a disc: the bound leaves room for 2 n replaced ones.
        self.bound = self.listed + 2 * self.stamp.len() + 64;
    }

    /// Put `e` among the current bucket's events, in order.
    fn push(&mut self, e: Entry) {
        if self.near.len() >= self.bound {
            self.compact_near();
        }
        let k = self.near.partition_point(|x| self.before(&e, x));
        self.near.insert(k, e);
    }

    /// Drop every replaced entry from the current bucket's (with one bucket, or a bucket
    /// that gets most of the insertions, this is where they pile up); the order stands.
    fn compact_near(&mut self) {
        let stamp = &self.stamp;
        self.near.retain(|e| stamp[e.disc as usize] == e.stamp);
        self.bound = self.bound.max(self.near.len() + 2 * self.stamp.len() + 64);
    }

    /// The order of `near`: later events first.
    fn later_first(&self, a: &Entry, b: &Entry) -> std::cmp::Ordering {
        if self.before(b, a) {
            std::cmp::Ordering::Less
        } else if self.before(a, b) {
            std::cmp::Ordering::Greater
        } else {
            std::cmp::Ordering::Equal
        }
    }

    /// Take the next event: its disc, time and word; an infinite time when the step has no
    /// event left. The disc has no pending event until `set` gives it one.
    pub fn take(&mut self) -> (usize, f64, u32) {
        loop {
            while let Some(e) = self.near.pop() {
                if self.stamp[e.disc as usize] == e.stamp {
                    // Taken: a later `set` of this disc must not find it valid again.
                    self.stamp[e.disc as usize] = e.stamp.wrapping_add(1);
                    return (e.disc as usize, e.time, e.word);
                }
            }
            if self.now + 1 >= self.lists.len() {
                return (0, f64::INFINITY, u32::MAX);
            }
            self.now += 1;
            // The bucket's room goes to the spares, for the next bucket to start a list: kept
            // with its bucket for the next step, the rooms of all the buckets would add up to
            // every insertion of a step, not O(n); freed, every list would grow afresh.
            let mut list = std::mem::take(&mut self.lists[self.now]);
            self.listed -= list.len();
            // Each entry's check reads its disc's count, at a random place: all are asked
            // for before the first is read.
            for e in &list {
                prefetch(&self.stamp[e.disc as usize]);
            }
            let mut near = std::mem::take(&mut self.near);
            near.extend(
                list.drain(..)
                    .filter(|e| self.stamp[e.disc as usize] == e.stamp),
            );
            // Only a small room is kept: a busy bucket's would make the spares a step's worth.
            if list.capacity() <= 2 * PER_BUCKET {
                self.spare.push(list);
            }
            near.sort_unstable_by(|a, b| self.later_first(a, b));
            self.near = near;
        }
    }

    /// Ask for the line of disc `i`'s count of insertions, which its next `set` reads.
    #[inline]
    pub fn warm(&self, i: usize) {
        prefetch(&self.stamp[i]);
    }

    /// The event the current bucket holds `k` events on (0: the next; it may have been
    /// replaced since): a hint for the memory system, the disc and its word. None past the
    /// bucket's end.
    #[inline]
    pub fn ahead(&self, k: usize) -> Option<(usize, u32)> {
        let n = self.near.len();
        (k < n).then(|| {
            let e = &self.near[n - 1 - k];
            (e.disc as usize, e.word)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against a sorted list, under random replacements and takes (a small xorshift stream).
    #[test]
    fn events_come_in_time_then_id_order_and_replaced_ones_never() {
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let mut rnd = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        for n in [1usize, 2, 3, 5, 8, 100, 1000] {
            // Few distinct times, so ties are common; some past the step's end.
            let time = |r: u64| {
                if r.is_multiple_of(9) {
                    f64::INFINITY
                } else {
                    (r % 11) as f64 / 10.0
                }
            };
            let mut times: Vec<f64> = (0..n).map(|_| time(rnd())).collect();
            let words: Vec<u32> = (0..n as u32).map(|i| i * 7).collect();
            // Ids in reverse, so ties go to the higher index.
            let ids: Vec<u32> = (0..n as u32).rev().collect();
            let mut c = Calendar::default();
            // Twice, so the second rebuild sizes its buckets from the first step.
            for _ in 0..2 {
                c.rebuild(&times, &words, &ids);
                loop {
                    let want = (0..n)
                        .filter(|&a| times[a] < 1.0)
                        .min_by(|&a, &b| times[a].total_cmp(&times[b]).then(b.cmp(&a)));
                    let (i, t, w) = c.take();
                    let Some(want) = want else {
                        assert_eq!(t, f64::INFINITY);
                        break;
                    };
                    assert_eq!((i, t, w), (want, times[want], words[want]));
                    let now = t;
                    times[i] = f64::INFINITY;
                    // Replace a few events with later ones (never before now, as the engine
                    // never predicts the past), the taken disc's among them at times.
                    for _ in 0..(rnd() % 4) {
                        let k = if rnd().is_multiple_of(3) {
                            i
                        } else {
                            (rnd() % n as u64) as usize
                        };
                        let t = now + time(rnd()) * 0.3;
                        times[k] = t;
                        c.set(k, t, words[k]);
                    }
                }
                times = (0..n).map(|_| time(rnd())).collect();
                assert!(c.listed <= c.bound);
            }
        }
    }

    /// A disc whose event is replaced again and again leaves replaced entries behind; the
    /// compaction keeps them, and the room they take, within O(n).
    #[test]
    fn replaced_entries_are_compacted_away() {
        // One bucket (the current bucket takes all), and many.
        for n in [3, 1000] {
            compacted(n);
        }
    }

    fn compacted(n: usize) {
        let times: Vec<f64> = (0..n).map(|i| 0.5 * i as f64 / n as f64).collect();
        let words = vec![0; n];
        let ids: Vec<u32> = (0..n as u32).collect();
        let mut c = Calendar::default();
        c.rebuild(&times, &words, &ids);
        for k in 0..100_000u32 {
            // Late times all over the later buckets, for discs 0 and 1 only.
            c.set((k % 2) as usize, 0.6 + (k % 397) as f64 / 1000.0, k);
            assert!(
                c.listed <= c.bound && c.bound <= 8 * n + 128,
                "{} {}",
                c.listed,
                c.bound
            );
            assert!(c.near.len() <= c.bound, "{} {}", c.near.len(), c.bound);
        }
        let room: usize = c
            .lists
            .iter()
            .chain(&c.spare)
            .map(|l| l.capacity())
            .sum::<usize>()
            + c.near.capacity();
        assert!(room <= 64 * n, "{room} entries of room for {n} discs");
        assert_eq!(c.lists.len() > 1, n > 100, "buckets: {}", c.lists.len());
        // Discs 2..n keep their first events, 0 and 1 their last ones.
        let mut got = vec![];
        loop {
            let (i, t, w) = c.take();
            if t == f64::INFINITY {
                break;
            }
            got.push((i, t, w));
        }
        assert_eq!(got.len(), n);
        assert_eq!(got[0], (2, times[2], 0));
        let last0 = (0..100_000u32).rev().find(|k| k % 2 == 0).unwrap();
        let last1 = last0 + 1;
        let at = |k: u32| 0.6 + (k % 397) as f64 / 1000.0;
        assert!(got.contains(&(0, at(last0), last0)));
        assert!(got.contains(&(1, at(last1), last1)));
        assert!(got.windows(2).all(|w| w[0].1 <= w[1].1));
    }
}
