//! The event queue of the exact engine: a calendar of buckets of equal width in time (Paul,
//! J. Comput. Phys. 221 (2007) 615; the near-future queue of Smallenburg, EPJE 45 (2022) 22),
//! in three tiers so that it holds events of any distance ahead, kept across steps:
//!
//! - **near:** the current bucket's events, sorted by (time, id) when the bucket comes up (a
//!   few dozen), taken from the end; an event predicted into it is put in its place;
//! - **fine:** a ring of up to 8192 buckets, the current "year", each an unsorted list;
//! - **coarse:** a ring of years, the current "era", each an unsorted list handed to the fine
//!   ring when its year comes up;
//! - **far:** everything past the era, one unsorted list looked through when an era begins.
//!
//! An event is moved down a tier at most three times, so an insertion is O(1) on average
//! whatever the spread of times; a year or an era without events is skipped at once.
//!
//! Why not the complete binary tree over the discs (Isobe, IJMPC 10 (1999) 1281) that the
//! engine used before: at 10^5 discs the tree's 4 MB, updated at a random leaf's path on
//! every prediction, pushed the discs out of the cache this machine gives one core
//! (`notes/exact.md`, "Speed"). Here an insertion writes the tail of one list, at most 8192
//! fine lists are open, and a bucket's list is read once, in order.
//!
//! A disc's event is replaced by inserting the new one: each disc counts its insertions,
//! each entry remembers the count it was made at, and an entry whose disc has counted on
//! since is dropped when met. The tiers are compacted when dropped entries would make them
//! longer than a few entries a disc, and a consumed list's room is kept for a new list only
//! if small, so memory stays O(N) whatever the events per step.
//!
//! The order of events is exactly that of their (time, id): the bucket of a time is a
//! monotone function of it (a product rounded down), years and eras are ranges of buckets,
//! so every event of a bucket comes after every event of the buckets before it, and the sort
//! orders each bucket. The width of the buckets changes nothing but speed.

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
    /// The current bucket's events (and any later-inserted event of an earlier bucket),
    /// sorted by (time, id), the earliest last.
    near: Vec<Entry>,
    /// The current year's later buckets: bucket `b` at `fine[b % fine.len()]`.
    fine: Vec<Vec<Entry>>,
    /// The current era's later years: year `y` at `coarse[y % coarse.len()]`.
    coarse: Vec<Vec<Entry>>,
    /// Events past the current era.
    far: Vec<Entry>,
    /// The room of consumed fine lists, for new lists.
    spare: Vec<Vec<Entry>>,
    /// The current bucket (absolute: `time * scale` rounded down, plus `base`).
    now: u64,
    /// The buckets the time origin has moved by since the rebuild: a shift of the times by
    /// whole units moves the buckets of the times by `base`, so no entry changes bucket.
    base: u64,
    /// Buckets per unit of time.
    scale: f64,
    /// Each disc's count of insertions.
    stamp: Vec<u32>,
    /// Each disc's id, for ties.
    id: Vec<u32>,
    /// Entries in the fine, coarse and far tiers, valid or not.
    in_fine: usize,
    in_coarse: usize,
    in_far: usize,
    /// The bound past which the tiers (or `near`) are compacted.
    bound: usize,
    /// Insertions since the last rebuild: the next rebuild sizes its buckets by them.
    inserted: usize,
}

/// Insertions a bucket gets on average, that the bucket width aims at: few, so that sorting
/// a bucket when it comes up is cheap.
const PER_BUCKET: f64 = 16.0;

/// Fine buckets at most: each holds a list's tail (a line) and its header, and past this
/// many those are themselves a cache's worth (at 10^5 discs, 16 a bucket would make 34 000).
const MAX_FINE: usize = 8192;

/// Years an era: the coarse ring's length.
const COARSE: usize = 256;

impl Calendar {
    /// Start afresh with the events (time, word) of discs `0..n` of these ids, O(n), with
    /// buckets sized for `rate` insertions per unit of time (0: a guess of a few a disc).
    /// The times must be at least 0; an infinite or NaN time is no event.
    pub fn rebuild(&mut self, times: &[f64], words: &[u32], ids: &[u32], rate: f64) {
        let n = times.len();
        debug_assert_eq!(n, ids.len());
        debug_assert_eq!(n, words.len());
        let rate = if rate > 0.0 { rate } else { 4.0 * n as f64 };
        // A power of two, so the width is no rounding of its own; at least one bucket a unit.
        self.scale = (rate / PER_BUCKET).clamp(1.0, 1e15);
        self.scale = 2f64.powi(self.scale.log2().floor() as i32);
        let fine = n.clamp(1, MAX_FINE).next_power_of_two().min(MAX_FINE);
        self.fine.resize_with(fine, Vec::new);
        self.fine.truncate(fine);
        self.coarse.resize_with(COARSE, Vec::new);
        for l in self.fine.iter_mut().chain(&mut self.coarse) {
            l.clear();
        }
        self.far.clear();
        self.near.clear();
        (self.now, self.base) = (0, 0);
        self.stamp.clear();
        self.stamp.resize(n, 0);
        self.id.clear();
        self.id.extend_from_slice(ids);
        (self.in_fine, self.in_coarse, self.in_far) = (0, 0, 0);
        self.bound = 3 * n + 64;
        self.inserted = 0;
        for (i, (&t, &w)) in times.iter().zip(words).enumerate() {
            self.insert(i, t, w);
        }
    }

    /// Insertions since the last rebuild.
    pub fn inserted(&self) -> usize {
        self.inserted
    }

    /// Whether entry `a` comes before entry `b`: by time, then by id.
    #[inline]
    fn before(&self, a: &Entry, b: &Entry) -> bool {
        a.time < b.time || (a.time == b.time && self.id[a.disc as usize] < self.id[b.disc as usize])
    }

    #[inline]
    fn bucket(&self, t: f64) -> u64 {
        // Capped: a time too far for the bucket count sits in the last one (and far).
        (t * self.scale).min(4e18) as u64 + self.base
    }

    /// Count every time from `w` whole units later (`w` at least 1, `w * scale` below 2^53):
    /// every entry's time less `w`. Exact, and no entry moves: the caller has taken every
    /// event before `w`, so every entry, valid or replaced, is at or after `w` (a bucket after
    /// the current one starts after the current one's events), and `time - w` of a `time`
    /// at least `w` rounds nothing; the scale is a power of two, so `(time - w) scale` is
    /// `time scale - w scale` exactly, and `base` takes up the difference.
    pub fn shift(&mut self, w: f64) {
        let lists = self.fine.iter_mut().chain(&mut self.coarse);
        for e in std::iter::once(&mut self.near)
            .chain(lists)
            .chain(std::iter::once(&mut self.far))
            .flatten()
        {
            debug_assert!(e.time >= w);
            e.time -= w;
        }
        self.base += (w * self.scale) as u64;
    }

    /// The discs renumbered: disc `i` is now `to[i]`, with id `ids[to[i]]`; `word` names a
    /// disc too (or is `u32::MAX`) and follows it.
    pub fn renumber(&mut self, to: &[u32], ids: &[u32]) {
        let lists = self.fine.iter_mut().chain(&mut self.coarse);
        for e in std::iter::once(&mut self.near)
            .chain(lists)
            .chain(std::iter::once(&mut self.far))
            .flatten()
        {
            e.disc = to[e.disc as usize];
            if e.word != u32::MAX {
                e.word = to[e.word as usize];
            }
        }
        let old = self.stamp.clone();
        for (i, &s) in old.iter().enumerate() {
            self.stamp[to[i] as usize] = s;
        }
        self.id.clear();
        self.id.extend_from_slice(ids);
    }

    /// Whether the buckets are far from `rate` insertions per unit of time (4x either way),
    /// or the shifts have carried the bucket numbers near their range: a rebuild is due (for
    /// speed and range only; the order of events is the same either way).
    pub fn wants_rebuild(&self, rate: f64) -> bool {
        let fits = self.scale * PER_BUCKET;
        !(fits / 4.0..=fits * 4.0).contains(&rate) || self.base > 1 << 50
    }

    #[inline]
    fn year(&self, b: u64) -> u64 {
        b / self.fine.len() as u64
    }

    #[inline]
    fn era(&self, y: u64) -> u64 {
        y / COARSE as u64
    }

    /// Give disc `i` the event time `t` and the word `word`, replacing its pending event
    /// (an infinite time: none).
    #[inline]
    pub fn set(&mut self, i: usize, t: f64, word: u32) {
        self.stamp[i] = self.stamp[i].wrapping_add(1);
        self.insert(i, t, word);
    }

    fn insert(&mut self, i: usize, t: f64, word: u32) {
        // A NaN has no place either.
        if t.is_nan() || t == f64::INFINITY {
            return;
        }
        self.inserted += 1;
        let e = Entry {
            time: t,
            disc: i as u32,
            stamp: self.stamp[i],
            word,
        };
        self.place(e);
        if self.in_fine + self.in_coarse + self.in_far > self.bound {
            self.compact();
        }
    }

    /// Put `e` in the tier its bucket belongs to.
    #[inline]
    fn place(&mut self, e: Entry) {
        let b = self.bucket(e.time);
        if b <= self.now {
            self.push(e);
            return;
        }
        let (y, ynow) = (self.year(b), self.year(self.now));
        if y == ynow {
            let k = (b % self.fine.len() as u64) as usize;
            let list = &mut self.fine[k];
            if list.capacity() == 0
                && let Some(room) = self.spare.pop()
            {
                *list = room;
            }
            list.push(e);
            self.in_fine += 1;
        } else if self.era(y) == self.era(ynow) {
            self.coarse[(y % COARSE as u64) as usize].push(e);
            self.in_coarse += 1;
        } else {
            self.far.push(e);
            self.in_far += 1;
        }
    }

    /// Drop every replaced entry from the later tiers, and the room they held.
    fn compact(&mut self) {
        let stamp = &self.stamp;
        let valid = |e: &Entry| stamp[e.disc as usize] == e.stamp;
        let tally = |lists: &mut [Vec<Entry>]| {
            let mut kept = 0;
            for l in lists {
                l.retain(valid);
                if l.capacity() > 2 * l.len() + 16 {
                    l.shrink_to(2 * l.len());
                }
                kept += l.len();
            }
            kept
        };
        self.in_fine = tally(&mut self.fine);
        self.in_coarse = tally(&mut self.coarse);
        self.in_far = tally(std::slice::from_mut(&mut self.far));
        // At most one valid entry a disc: the bound leaves room for 2 n replaced ones.
        self.bound = self.in_fine + self.in_coarse + self.in_far + 2 * self.stamp.len() + 64;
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

    /// Take the next event if it comes before `end`: its disc, time and word. The disc has
    /// no pending event until `set` gives it one. None (the event left in place) if the next
    /// event is at or after `end`, or there is none.
    #[inline]
    pub fn take_before(&mut self, end: f64) -> Option<(usize, f64, u32)> {
        let next = self.peek_before(end)?;
        self.take();
        Some(next)
    }

    /// The next event if it comes before `end`, left in place: what [`Self::take_before`]
    /// would take. The team's regions look at an event before they decide it is theirs.
    #[inline]
    pub fn peek_before(&mut self, end: f64) -> Option<(usize, f64, u32)> {
        loop {
            while let Some(e) = self.near.last() {
                if self.stamp[e.disc as usize] != e.stamp {
                    self.near.pop();
                    continue;
                }
                if e.time >= end {
                    return None;
                }
                return Some((e.disc as usize, e.time, e.word));
            }
            // The next bucket can hold nothing before `end` if it starts at or after it.
            if !self.advance(end) {
                return None;
            }
        }
    }

    /// Take the event [`Self::peek_before`] just returned.
    #[inline]
    pub fn take(&mut self) {
        let e = self.near.pop().expect("an event peeked at");
        // Taken: a later `set` of this disc must not find it valid again.
        self.stamp[e.disc as usize] = e.stamp.wrapping_add(1);
    }

    /// Move to the next bucket that holds entries and sort it into `near`; false if none is
    /// left, or the next starts at or after `end` (then nothing moves).
    fn advance(&mut self, end: f64) -> bool {
        let f = self.fine.len() as u64;
        let mut next = self.now + 1;
        if self.in_fine == 0 {
            // The year is done: the next year holding entries, or the next era's first.
            let y = self.year(self.now) + 1;
            let (mut y, era_end) = (y, (self.era(y - 1) + 1) * COARSE as u64);
            if self.in_coarse == 0 {
                y = era_end;
            } else {
                while y < era_end && self.coarse[(y % COARSE as u64) as usize].is_empty() {
                    y += 1;
                }
            }
            if y == era_end && self.in_coarse == 0 && self.in_far > 0 {
                // Nothing in this era: jump to the era of the earliest far event.
                let first = self.far.iter().map(|e| self.bucket(e.time)).min();
                y = y.max(first.map_or(y, |b| self.era(self.year(b)) * COARSE as u64));
            } else if y == era_end && self.in_coarse == 0 {
                return false;
            }
            next = y * f;
        }
        if next >= self.base && (next - self.base) as f64 >= end * self.scale {
            return false;
        }
        let (yold, ynew) = (self.year(self.now), self.year(next));
        self.now = next;
        if ynew != yold {
            if self.era(ynew) != self.era(yold) {
                // A new era: the far events that belong to it come down.
                let far = std::mem::take(&mut self.far);
                self.in_far = 0;
                for e in far {
                    if self.stamp[e.disc as usize] == e.stamp {
                        self.place(e);
                    }
                }
            }
            // A new year: its events come down to the fine ring (or to `near`).
            let k = (ynew % COARSE as u64) as usize;
            let list = std::mem::take(&mut self.coarse[k]);
            self.in_coarse -= list.len();
            for &e in &list {
                if self.stamp[e.disc as usize] == e.stamp {
                    self.place(e);
                }
            }
            // A busy year's room is freed, so the ring's rooms stay O(n) in all.
            if list.capacity() <= 4 * PER_BUCKET as usize {
                let mut list = list;
                list.clear();
                self.coarse[k] = list;
            }
        }
        let k = (self.now % f) as usize;
        let mut list = std::mem::take(&mut self.fine[k]);
        self.in_fine -= list.len();
        // Each entry's check reads its disc's count, at a random place: all are asked for
        // before the first is read.
        for e in &list {
            prefetch(&self.stamp[e.disc as usize]);
        }
        let mut near = std::mem::take(&mut self.near);
        near.extend(
            list.drain(..)
                .filter(|e| self.stamp[e.disc as usize] == e.stamp),
        );
        // Only a small room is kept: a busy bucket's would make the spares a step's worth.
        if list.capacity() <= 2 * PER_BUCKET as usize {
            self.spare.push(list);
        }
        near.sort_unstable_by(|a, b| self.later_first(a, b));
        self.near = near;
        true
    }

    /// Every pending event: (disc, time, word), in no particular order.
    pub fn pending(&self) -> Vec<(usize, f64, u32)> {
        let lists = self.fine.iter().chain(&self.coarse);
        std::iter::once(&self.near)
            .chain(lists)
            .chain(std::iter::once(&self.far))
            .flatten()
            .filter(|e| self.stamp[e.disc as usize] == e.stamp)
            .map(|e| (e.disc as usize, e.time, e.word))
            .collect()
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

    fn xorshift(mut s: u64) -> impl FnMut() -> u64 {
        move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        }
    }

    /// Against a sorted list, under random replacements and takes, with times spread over
    /// every tier (the near bucket, the year, the era, far past it) and taken in windows
    /// ("steps") of random length, as the engine takes them.
    #[test]
    fn events_come_in_time_then_id_order_and_replaced_ones_never() {
        let mut rnd = xorshift(0x2545_f491_4f6c_dd1d);
        for n in [1usize, 2, 3, 5, 8, 100, 1000] {
            for rate in [0.0, 1.0, 1e6] {
                // Few distinct times, so ties are common; some infinite, some very far.
                let time = |r: u64, now: f64| match r % 13 {
                    0 => f64::INFINITY,
                    1 => now + (r % 7) as f64 * 1e4,
                    2 => now + (r % 5) as f64 * 40.0,
                    _ => now + (r % 11) as f64 / 10.0,
                };
                let mut times: Vec<f64> = (0..n).map(|_| time(rnd(), 0.0)).collect();
                let words: Vec<u32> = (0..n as u32).map(|i| i * 7).collect();
                // Ids in reverse, so ties go to the higher index.
                let ids: Vec<u32> = (0..n as u32).rev().collect();
                let mut c = Calendar::default();
                c.rebuild(&times, &words, &ids, rate);
                let (mut end, mut now) = (0.0, 0.0);
                for _ in 0..40 * n {
                    let want = (0..n)
                        .filter(|&a| times[a] < end)
                        .min_by(|&a, &b| times[a].total_cmp(&times[b]).then(b.cmp(&a)));
                    let got = c.take_before(end);
                    let Some(want) = want else {
                        assert_eq!(got, None, "n {n}, rate {rate}, end {end}");
                        if times.iter().all(|t| t.is_infinite()) {
                            break;
                        }
                        end += [0.3, 1.0, 50.0, 2e4][(rnd() % 4) as usize];
                        continue;
                    };
                    let (i, t, w) = got.expect("an event before the end");
                    assert_eq!((i, t, w), (want, times[want], words[want]));
                    assert!(t >= now);
                    now = t;
                    times[i] = f64::INFINITY;
                    // Replace a few events with later ones (never before now, as the engine
                    // never predicts the past), the taken disc's among them at times.
                    for _ in 0..(rnd() % 4) {
                        let k = if rnd().is_multiple_of(3) {
                            i
                        } else {
                            (rnd() % n as u64) as usize
                        };
                        let t = time(rnd(), now);
                        times[k] = t;
                        c.set(k, t, words[k]);
                    }
                    let mut pend = c.pending();
                    pend.sort_by_key(|p| p.0);
                    let want: Vec<_> = (0..n)
                        .filter(|&a| times[a].is_finite())
                        .map(|a| (a, times[a], words[a]))
                        .collect();
                    assert_eq!(pend, want);
                    assert!(c.in_fine + c.in_coarse + c.in_far <= c.bound);
                }
            }
        }
    }

    /// A disc whose event is replaced again and again leaves replaced entries behind; the
    /// compaction keeps them, and the room they take, within O(n).
    #[test]
    fn replaced_entries_are_compacted_away() {
        for n in [3, 1000] {
            compacted(n);
        }
    }

    fn compacted(n: usize) {
        let times: Vec<f64> = (0..n).map(|i| 0.5 * i as f64 / n as f64).collect();
        let words = vec![0; n];
        let ids: Vec<u32> = (0..n as u32).collect();
        let mut c = Calendar::default();
        c.rebuild(&times, &words, &ids, 0.0);
        let at = |k: u32| 0.6 + (k % 397) as f64 / 10.0;
        for k in 0..100_000u32 {
            // Late times over every tier, for discs 0 and 1 only.
            c.set((k % 2) as usize, at(k), k);
            let listed = c.in_fine + c.in_coarse + c.in_far;
            assert!(
                listed <= c.bound && c.bound <= 8 * n + 128,
                "{listed} {}",
                c.bound
            );
            assert!(c.near.len() <= c.bound, "{} {}", c.near.len(), c.bound);
        }
        let room: usize = c
            .fine
            .iter()
            .chain(&c.coarse)
            .chain(&c.spare)
            .map(|l| l.capacity())
            .sum::<usize>()
            + c.near.capacity()
            + c.far.capacity();
        assert!(
            room <= 64 * n + 4096,
            "{room} entries of room for {n} discs"
        );
        // Discs 2..n keep their first events, 0 and 1 their last ones.
        let mut got = vec![];
        while let Some(e) = c.take_before(f64::INFINITY) {
            got.push(e);
        }
        assert_eq!(got.len(), n);
        assert_eq!(got[0], (2, times[2], 0));
        let last0 = (0..100_000u32).rev().find(|k| k % 2 == 0).unwrap();
        let last1 = last0 + 1;
        assert!(got.contains(&(0, at(last0), last0)));
        assert!(got.contains(&(1, at(last1), last1)));
        assert!(got.windows(2).all(|w| w[0].1 <= w[1].1));
    }
}
