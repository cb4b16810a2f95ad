//! Move and bin: the phases before detection, as kernels over a range a worker owns.
//!
//! Binning is an atomic counting sort with no locks: count discs per key with `fetch_add`,
//! keeping the value it returns as the disc's rank inside its key; prefix-sum the counts in two
//! barrier-separated halves; scatter each disc to its key's start plus its rank, a plain store
//! (a second `fetch_add` per disc on scatter cursors cost 20-30% of the scatter phase); then
//! sort each key's few ids so the order no longer depends on which thread won which
//! `fetch_add` (the results must not depend on the number of threads).

use crate::physics::real::Real;
use crate::state::layout::Layout;
use crate::state::world::{DiscSet, World, sorted_range};
use crate::team::SharedSlice;
use crossbeam::utils::CachePadded;
use std::ops::Range;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64};

/// The move and count phases' view of the world (the first half of the prefix sum included):
/// the layout, the moved set's keys, ranks and strays, the counts, the current order's cells
/// and homes (read), and the step's moved flags. Nothing of the sorted order's, detection's or
/// resolution's: a kernel of these phases cannot reach them.
pub struct MoveView<'w, R: Real> {
    /// Cells, supercells and keys.
    pub lay: &'w Layout,
    /// Discs in the scene.
    pub n: usize,
    /// The run's first step (it always counts every disc as moved, unless resuming a binning).
    pub first_step: u64,
    /// The Verlet skin (0: none).
    pub skin: f64,
    /// `(skin / 2)^2`.
    pub half_skin2: f64,
    /// Whether the run resumed a binning.
    pub binned_at_start: bool,
    /// Whether a step with no disc out of its cell reuses the binning.
    pub reuse_bins: bool,
    /// Each disc's key, by index in the moved set (written).
    pub key_of: &'w SharedSlice<'w, u32>,
    /// Each disc's rank in its key (written).
    pub rank: &'w SharedSlice<'w, u32>,
    /// The current order's cells (read: written in the gather).
    pub cell_key: &'w SharedSlice<'w, u32>,
    /// The current order's homes under a skin (read: written in the gather).
    pub home: &'w SharedSlice<'w, [R; 2]>,
    /// Discs that left their block's zone (written in the move, read in the count).
    pub strays: &'w SharedSlice<'w, u32>,
    /// Strays per counting block.
    pub stray_count: &'w [CachePadded<AtomicU64>],
    /// Discs counted in their own zone per counting block.
    pub zone_count: &'w [CachePadded<AtomicU64>],
    /// Per-key counts.
    pub counts: &'w [AtomicU32],
    /// Whether some disc left its cell, slot `step % 2`.
    pub moved: &'w [AtomicBool; 2],
}

/// The sort's view of the world (the second half of the prefix sum, the scatter, the gather):
/// the counts, the keys' starts, the moved set's keys and ranks (read), the sorted order, and
/// the new order's cells and homes (written in the gather).
pub struct SortView<'w, R: Real> {
    /// The Verlet skin (0: none; under one the gather writes the homes).
    pub skin: f64,
    /// Per-key counts (read, and zeroed for the next step).
    pub counts: &'w [AtomicU32],
    /// Each key's first sorted position (`keys + 1` entries).
    pub start: &'w SharedSlice<'w, u32>,
    /// Each disc's key (read).
    pub key_of: &'w SharedSlice<'w, u32>,
    /// Each disc's rank in its key (read).
    pub rank: &'w SharedSlice<'w, u32>,
    /// The source index of each sorted position.
    pub order: &'w SharedSlice<'w, u32>,
    /// The new order's cells.
    pub cell_key: &'w SharedSlice<'w, u32>,
    /// The new order's homes.
    pub home: &'w SharedSlice<'w, [R; 2]>,
}

/// The write-back's view: the keys' starts (read) and the scene's columns, by id (written).
pub struct OutView<'w> {
    /// Each key's first sorted position (read).
    pub start: &'w SharedSlice<'w, u32>,
    /// The scene's columns.
    pub x: &'w SharedSlice<'w, f64>,
    /// See `x`.
    pub y: &'w SharedSlice<'w, f64>,
    /// See `x`.
    pub vx: &'w SharedSlice<'w, f64>,
    /// See `x`.
    pub vy: &'w SharedSlice<'w, f64>,
}

impl<'a, R: Real> World<'a, R> {
    /// The move and count phases' view ([`MoveView`]).
    pub fn move_view(&self) -> MoveView<'_, R> {
        MoveView {
            lay: self.lay,
            n: self.n,
            first_step: self.first_step,
            skin: self.skin,
            half_skin2: self.half_skin2,
            binned_at_start: self.binned_at_start,
            reuse_bins: self.shortcuts.reuse_bins,
            key_of: &self.key_of,
            rank: &self.rank,
            cell_key: &self.cell_key,
            home: &self.home,
            strays: &self.strays,
            stray_count: self.stray_count,
            zone_count: self.zone_count,
            counts: self.counts,
            moved: &self.ctl.moved,
        }
    }

    /// The sort's view ([`SortView`]).
    pub fn sort_view(&self) -> SortView<'_, R> {
        SortView {
            skin: self.skin,
            counts: self.counts,
            start: &self.start,
            key_of: &self.key_of,
            rank: &self.rank,
            order: &self.order,
            cell_key: &self.cell_key,
            home: &self.home,
        }
    }

    /// The write-back's view ([`OutView`]).
    pub fn out_view(&self) -> OutView<'_> {
        OutView {
            start: &self.start,
            x: &self.x,
            y: &self.y,
            vx: &self.vx,
            vy: &self.vy,
        }
    }
}

/// How the move counts its discs into their keys.
#[derive(Clone, Debug)]
pub enum Counting {
    /// No other thread counts in this step: plain loads and stores.
    Alone,
    /// Every disc with a `fetch_add`.
    Atomic,
    /// Plain loads and stores for the discs whose key is in this block's `zone` (which no
    /// other block counts into in the move), and the rest left as strays for
    /// [`prefix_part`]; `block` is this block's number in [`World::stray_count`].
    Zoned {
        /// See [`zone`].
        zone: Range<usize>,
        /// The counting block.
        block: usize,
    },
}

/// The move of step `step` over indices `ids` of `src`: with the counts ([`move_and_count`]),
/// or, under a skin, with the check of whether the step must bin ([`move_and_check`]).
///
/// # Safety
/// Move phase: no other thread touches indices `ids` of `src`, `key_of`, `rank`, `home` or
/// `strays` until the next barrier, and `how` is this block's (under [`Counting::Zoned`] no
/// other block counts into its zone; under [`Counting::Alone`] no other thread counts).
pub unsafe fn move_step<R: Real>(
    w: &MoveView<R>,
    src: &DiscSet<R>,
    ids: Range<usize>,
    step: u64,
    how: &Counting,
) {
    if w.skin > 0.0 {
        // SAFETY: the function's contract.
        unsafe { move_and_check(w, src, ids, step) };
    } else {
        // SAFETY: the function's contract.
        unsafe { move_and_count(w, src, ids, step, how) };
    }
}

/// How block `block` of `blocks` counts in this step's move (`starts` as in [`zone`]): alone
/// when it is the only one (`alone`); with `fetch_add` under a skin, whose counting is deferred
/// to the steps that bin ([`count_keys`], from the step); else zoned.
///
/// # Safety
/// Move phase, or before it (`cell_key` is written only in the gather phase).
pub unsafe fn counting<R: Real>(
    w: &MoveView<R>,
    starts: impl Fn(usize) -> usize,
    block: usize,
    blocks: usize,
    alone: bool,
) -> Counting {
    if alone {
        Counting::Alone
    } else if w.skin > 0.0 {
        Counting::Atomic
    } else {
        Counting::Zoned {
            // SAFETY: the function's contract.
            zone: unsafe { zone(w, starts, block, blocks) },
            block,
        }
    }
}

/// The keys that block `j` of `blocks` counts alone ([`Counting::Zoned`]), where block `j`
/// moves the discs at indices `starts(j)..starts(j + 1)` of the current order: the keys from
/// that of its first disc to that of the next block's first disc (the first block from key 0,
/// the last to the end). The order is sorted by key, so the zones are contiguous, in order,
/// and cover every key once; and a disc that stays in its cell, or moves within its block's
/// span of keys, is counted in its own block's zone.
///
/// # Safety
/// Move phase (`cell_key` is written only in the gather phase).
pub unsafe fn zone<R: Real>(
    w: &MoveView<R>,
    starts: impl Fn(usize) -> usize,
    j: usize,
    blocks: usize,
) -> Range<usize> {
    let lo = |j: usize| match j {
        0 => 0,
        _ if j == blocks => w.lay.keys(),
        _ => match starts(j) {
            i if i >= w.n => w.lay.keys(),
            // SAFETY: the function's contract.
            i => unsafe { w.cell_key.get(i) as usize },
        },
    };
    lo(j)..lo(j + 1)
}

/// After the move barrier of a step that sorts: this block's part of the prefix sum, its keys
/// and their total count. Under [`Counting::Zoned`] that is its zone, once it has counted the
/// strays that landed there (`count_strays`; `starts` and `blocks` as in [`zone`]), and the
/// total needs no pass over the keys; otherwise the block `keys` of a static split.
///
/// # Safety
/// After the move (and count) barrier of a step that sorts: under [`Counting::Zoned`]
/// `how` is this block's, and no other thread counts into its zone. Counting the strays
/// writes the ranks of other blocks' discs, those whose key lies in this zone: since each key
/// lies in one zone, no two threads write one disc's rank. The strays, keys and ranks the
/// move wrote are no longer written.
pub unsafe fn prefix_part<R: Real>(
    w: &MoveView<R>,
    how: &Counting,
    starts: impl Fn(usize) -> usize,
    blocks: usize,
    keys: Range<usize>,
) -> (Range<usize>, u64) {
    match how {
        Counting::Zoned { zone, block } => {
            // SAFETY: the function's contract.
            let strays = unsafe { count_strays(w, starts, blocks, zone) };
            (zone.clone(), w.zone_count[*block].load(Relaxed) + strays)
        }
        _ => (keys.clone(), count_sum(w, keys)),
    }
}

/// Count the strays of every block (`starts(j)` as in [`zone`]) whose key is in `zone`, this
/// block's; how many. Each key is in one zone, so each stray is counted once, by the zone's
/// block alone.
///
/// # Safety
/// As [`prefix_part`]'s: after the move barrier, `zone` is this block's and no other thread
/// counts into it.
unsafe fn count_strays<R: Real>(
    w: &MoveView<R>,
    starts: impl Fn(usize) -> usize,
    blocks: usize,
    zone: &Range<usize>,
) -> u64 {
    let mut counted = 0;
    for j in 0..blocks {
        let from = starts(j);
        let strays = w.stray_count[j].load(Relaxed) as usize;
        for q in from..from + strays {
            // SAFETY: count phase: the strays and their keys were written in the move, before
            // the barrier; only the zone's block counts into its keys now, and it alone
            // writes the rank of a stray whose key is in its zone (one zone per key).
            unsafe {
                let i = w.strays.get(q) as usize;
                let k = w.key_of.get(i) as usize;
                if zone.contains(&k) {
                    count_plain(w, i, k);
                    counted += 1;
                }
            }
        }
    }
    counted
}

/// Whether detection in step `step` lists the pairs anew: whenever the discs were binned (and
/// in the first step of a run, which may resume a binning without its list).
pub fn relists<R: Real>(w: &MoveView<R>, step: u64, sorted: bool) -> bool {
    sorted || step == w.first_step
}

/// Move the discs at indices `ids` of `src` by their velocity and count them into their
/// cell's key, as `how` says. `src` is in the previous step's cell order, so a block of indices
/// covers a compact block of keys: the workers' `fetch_add`s rarely meet on one cache line,
/// and under [`Counting::Zoned`] few discs leave their block's zone.
///
/// Sets `ctl.moved[step % 2]` if a disc left the cell it had in the previous order (always in
/// the run's first step, when there is no previous order).
///
/// A plain load and store give the same counts and ranks as `fetch_add`, without its locked
/// read-modify-write, where no other thread counts into the key: the move fell from 833 to
/// 580 µs per step on 100k-0.9 at one thread.
///
/// # Safety
/// As [`move_step`].
pub unsafe fn move_and_count<R: Real>(
    w: &MoveView<R>,
    src: &DiscSet<R>,
    ids: Range<usize>,
    step: u64,
    how: &Counting,
) {
    let left = match how {
        // SAFETY: move phase: the caller's block `ids` of `key_of` and `rank` is its own too,
        // and no other thread counts.
        Counting::Alone => move_with(src, ids, |i, x, y| unsafe { count_one(w, i, x, y, true) }),
        // SAFETY: as above; the counts are shared, and `fetch_add`ed.
        Counting::Atomic => move_with(src, ids, |i, x, y| unsafe { count_one(w, i, x, y, false) }),
        Counting::Zoned { zone, block } => {
            let (mut strays, mut in_zone) = (ids.start, 0u64);
            // SAFETY: move phase: the caller's block `ids` of `key_of`, `rank`, `cell_key` and
            // `strays` is its own, and so are the counts of its `zone` (see `zone`).
            let left = move_with(src, ids.clone(), |i, x, y| unsafe {
                let k = w.lay.key_of(x, y);
                w.key_of.set(i, k as u32);
                if zone.contains(&k) {
                    // No other block counts into this zone in the move.
                    count_plain(w, i, k);
                    in_zone += 1;
                } else {
                    w.strays.set(strays, i as u32);
                    strays += 1;
                }
                w.cell_key.get(i) != k as u32
            });
            w.stray_count[*block].store((strays - ids.start) as u64, Relaxed);
            w.zone_count[*block].store(in_zone, Relaxed);
            left
        }
    };
    if left || step == w.first_step {
        w.moved[(step % 2) as usize].store(true, Relaxed);
    }
}

/// The move under a Verlet skin, which bins only once some disc has moved more than half the
/// skin from where it was binned (its home): move the discs at indices `ids` of `src` and set
/// `ctl.moved[step % 2]` if one of them has (always in the run's first step, unless it resumes
/// a binning). The counting is left to [`count_keys`], in the steps that bin.
///
/// # Safety
/// As [`move_step`] (the caller's block of `home` is its own).
pub unsafe fn move_and_check<R: Real>(
    w: &MoveView<R>,
    src: &DiscSet<R>,
    ids: Range<usize>,
    step: u64,
) {
    let h2 = w.half_skin2;
    let far = move_with(src, ids, |i, x, y| {
        // SAFETY: move phase: the caller's block of `home` (the current order's) is its own.
        let [hx, hy] = unsafe { w.home.get(i) };
        let (dx, dy) = (x.to_f64() - hx.to_f64(), y.to_f64() - hy.to_f64());
        dx * dx + dy * dy > h2
    });
    if far || (step == w.first_step && !w.binned_at_start) {
        w.moved[(step % 2) as usize].store(true, Relaxed);
    }
}

/// Move the discs at indices `ids` of `src` by their velocity, and tell `moved(i, x, y)` where
/// each went; whether it said true for any.
#[inline(always)]
fn move_with<R: Real>(
    src: &DiscSet<R>,
    ids: Range<usize>,
    mut moved: impl FnMut(usize, R, R) -> bool,
) -> bool {
    let mut any = false;
    for i in ids {
        // SAFETY: move phase: each worker owns a disjoint block of indices of `src`; no one
        // else reads or writes them until the next barrier.
        unsafe {
            let [vx, vy] = src.v.get(i);
            let x = src.x.get(i) + vx;
            let y = src.y.get(i) + vy;
            src.x.set(i, x);
            src.y.set(i, y);
            any |= moved(i, x, y);
        }
    }
    any
}

/// The move alone, for a driver that must see where the discs went before it counts them
/// (the MPI engine migrates the discs that left its strip in between).
///
/// # Safety
/// Move phase: no other thread reads or writes indices `ids` of `src` until the next barrier.
pub unsafe fn move_discs<R: Real>(src: &DiscSet<R>, ids: Range<usize>) {
    move_with(src, ids, |_, _, _| false);
}

/// The counting half of [`move_and_count`], on discs already moved. `fresh`: the indices of
/// `src` no longer match the previous order (discs arrived or left), so every disc counts as
/// having changed cell.
///
/// # Safety
/// Count phase, after the move barrier: no other thread touches indices `ids` of `src`,
/// `key_of` or `rank`; with `alone`, no other thread counts at all.
pub unsafe fn count_keys<R: Real>(
    w: &MoveView<R>,
    src: &DiscSet<R>,
    ids: Range<usize>,
    step: u64,
    alone: bool,
    fresh: bool,
) {
    let mut left = step == w.first_step || fresh;
    for i in ids {
        // SAFETY: count phase: as in the move, each worker owns a disjoint block of indices.
        unsafe {
            left |= count_one(w, i, src.x.get(i), src.y.get(i), alone);
        }
    }
    if left {
        w.moved[(step % 2) as usize].store(true, Relaxed);
    }
}

/// Count the disc at index `i` of the moved set, now at `(x, y)`, into its key; whether it left
/// the cell it had in the previous order.
///
/// # Safety
/// Move or count phase: the caller owns index `i` of `key_of`, `rank` and `cell_key`. With
/// `alone` the caller is the only thread counting, so its load-then-store on `counts` loses no
/// increment.
#[inline(always)]
unsafe fn count_one<R: Real>(w: &MoveView<R>, i: usize, x: R, y: R, alone: bool) -> bool {
    let k = w.lay.key_of(x, y);
    // SAFETY: the function's contract; `cell_key` is written only in the gather phase.
    unsafe {
        w.key_of.set(i, k as u32);
        if alone {
            count_plain(w, i, k);
        } else {
            w.rank.set(i, w.counts[k].fetch_add(1, Relaxed));
        }
        w.cell_key.get(i) != k as u32
    }
}

/// Count the disc at index `i` into key `k` with a plain load and store, keeping its rank.
///
/// # Safety
/// No other thread counts into key `k` in this phase, and no other thread writes index `i` of
/// `rank`: the caller's own disc in the move, or a stray whose key `k` lies in the caller's
/// zone (each key lies in one zone, so each stray is counted by one block).
#[inline(always)]
unsafe fn count_plain<R: Real>(w: &MoveView<R>, i: usize, k: usize) {
    let c = w.counts[k].load(Relaxed);
    w.counts[k].store(c + 1, Relaxed);
    // SAFETY: the function's contract.
    unsafe { w.rank.set(i, c) };
}

/// Whether step `step` must sort: some disc changed cell, or the shortcut is off. Read after
/// the move barrier, so every worker gets the same answer.
pub fn must_sort<R: Real>(w: &MoveView<R>, step: u64) -> bool {
    !w.reuse_bins || w.moved[(step % 2) as usize].load(Relaxed)
}

/// Reset the flag of step `step + 1`. Call after the move barrier of step `step`: the flag's
/// slot was last read after the move barrier of step `step - 1`, which everyone has passed.
pub fn reset_moved<R: Real>(w: &MoveView<R>, step: u64) {
    w.moved[((step + 1) % 2) as usize].store(false, Relaxed);
}

/// In a step that reuses the binning: zero the counts of `keys` that the move added, for the
/// next step (the sort would have done it).
pub fn clear_counts<R: Real>(w: &SortView<R>, keys: Range<usize>) {
    if w.skin > 0.0 {
        // Under a skin the move counts nothing: the counts are still zero.
        return;
    }
    for k in keys {
        w.counts[k].store(0, Relaxed);
    }
}

/// First half of the prefix sum: the total count of keys `keys`.
pub fn count_sum<R: Real>(w: &MoveView<R>, keys: Range<usize>) -> u64 {
    w.counts[keys].iter().map(|c| c.load(Relaxed) as u64).sum()
}

/// Second half: write `start` for `keys`, beginning at `base`, and zero their counts for the
/// next step. The worker owning the last block also writes the end marker, `start[end]` (the
/// number of keys in a whole box; the end of its strip's keys for an MPI rank).
///
/// # Safety
/// Prefix phase: no other thread writes `start` for `keys` (or, with `end`, the end
/// marker) or reads it before the next barrier.
pub unsafe fn write_starts<R: Real>(
    w: &SortView<R>,
    keys: Range<usize>,
    base: u64,
    end: Option<usize>,
) {
    let mut acc = base as u32;
    for k in keys.clone() {
        let c = w.counts[k].load(Relaxed);
        // SAFETY: prefix phase: `start[k]` for k in `keys` is written only by this worker.
        unsafe { w.start.set(k, acc) };
        w.counts[k].store(0, Relaxed);
        acc += c;
    }
    if let Some(end) = end {
        // SAFETY: prefix phase: only the last block's worker writes the end marker.
        unsafe { w.start.set(end, acc) };
    }
}

/// Scatter the source indices `ids` to their slots in `order`.
///
/// # Safety
/// Scatter phase, after the prefix barrier: `key_of`, `rank` and `start` are no longer
/// written, and the callers' `ids` are disjoint.
pub unsafe fn scatter<R: Real>(w: &SortView<R>, ids: Range<usize>) {
    for i in ids {
        // SAFETY: scatter phase: `key_of`, `rank` and `start` are read-only now; the ranks
        // of one key are distinct and below its count (each came from one count into the
        // key: a `fetch_add`, or a plain increment by the one block whose zone holds the
        // key), so every disc gets a distinct slot of `order` and no two workers write the
        // same slot.
        unsafe {
            let k = w.key_of.get(i) as usize;
            let slot = w.start.get(k) + w.rank.get(i);
            w.order.set(slot as usize, i as u32);
        }
    }
}

/// Sort the source indices inside each key of `keys` (undoing the arbitrary order of the
/// `fetch_add`s) and gather the discs from `src` into `dst` in sorted order.
///
/// Both are flat loops over the sorted positions, not loops over keys: keys hold about one
/// disc, so a loop per key ends after 0-2 turns and mispredicts its end (0.7 a disc,
/// cachegrind). A key is out of order only where a descent in `order` falls inside it, which
/// happens only where two workers' discs met in one key; the scan for descents is taken about
/// once per disc that changed cell, and sorts only the keys that need it.
///
/// # Safety
/// Gather phase, after the scatter barrier: no other thread touches the sorted positions of
/// `keys` (in `order`, `cell_key`, `home` and `dst`), and nobody writes `src`, `key_of` or
/// `start`.
pub unsafe fn sort_and_gather<R: Real>(
    w: &SortView<R>,
    src: &DiscSet<R>,
    dst: &DiscSet<R>,
    keys: Range<usize>,
) {
    let skin = w.skin > 0.0;
    let carry = !dst.origin.is_empty();
    // SAFETY: gather phase: the worker owning `keys` owns their sorted positions in `order`,
    // `cell_key`, `home` and `dst` (`start` is fixed since the prefix phase); `src` and
    // `key_of` (written in the move or count phase) are only read in this phase.
    unsafe {
        let range = sorted_range(w.start, keys);
        let mut prev = u32::MAX;
        for p in range.clone() {
            let i = w.order.get(p);
            if i < prev && p > range.start {
                let k = w.key_of.get(i as usize);
                if w.key_of.get(prev as usize) == k {
                    let cell = sorted_range(w.start, k as usize..k as usize + 1);
                    w.order.slice_mut(cell).sort_unstable();
                }
            }
            prev = w.order.get(p);
        }
        for p in range {
            let i = w.order.get(p) as usize;
            w.cell_key.set(p, w.key_of.get(i));
            let (x, y) = (src.x.get(i), src.y.get(i));
            dst.x.set(p, x);
            dst.y.set(p, y);
            dst.v.set(p, src.v.get(i));
            dst.id.set(p, src.id.get(i));
            if carry {
                dst.origin.set(p, src.origin.get(i));
            }
            if skin {
                // The home of the new order: the move of this step has read the old
                // one (by the old order's indices) before the barrier that ended it.
                w.home.set(p, [x, y]);
            }
        }
    }
}

/// Write the state of `dst` at sorted positions of `keys` to the scene, in id order.
///
/// # Safety
/// Write-back phase, after resolution: nobody writes `dst` until the next step's move,
/// and no other thread writes back the sorted positions of `keys`.
pub unsafe fn write_back<R: Real>(w: &OutView, dst: &DiscSet<R>, keys: Range<usize>) {
    // SAFETY: write-back phase: the worker owning `keys` reads their sorted positions, and
    // each id appears at exactly one position, so no two workers write one id of the scene.
    unsafe {
        for p in sorted_range(w.start, keys) {
            let i = dst.id.get(p) as usize;
            let [vx, vy] = dst.v.get(p);
            w.x.set(i, dst.x.get(p).to_f64());
            w.y.set(i, dst.y.get(p).to_f64());
            w.vx.set(i, vx.to_f64());
            w.vy.set(i, vy.to_f64());
        }
    }
}
