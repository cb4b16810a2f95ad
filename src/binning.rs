//! Move and bin: the phases before detection, as kernels over a range a worker owns.
//!
//! Binning is an atomic counting sort with no locks: count discs per key with `fetch_add`,
//! prefix-sum the counts in two barrier-separated halves, scatter with `fetch_add` on the
//! cursors, then sort each key's few ids so the order no longer depends on which thread won
//! which `fetch_add` (the results must not depend on the number of threads).

use crate::engine::world::World;
use std::ops::Range;
use std::sync::atomic::Ordering::Relaxed;

/// Move discs `ids` by their velocity and count them into their cell's key.
pub fn move_and_count(w: &World, ids: Range<usize>) {
    for i in ids {
        // SAFETY: move phase: each worker owns a disjoint block of ids; no one else reads or
        // writes the scene arrays or `key_of` at these ids until the next barrier.
        unsafe {
            let x = w.x.get(i) + w.vx.get(i);
            let y = w.y.get(i) + w.vy.get(i);
            w.x.set(i, x);
            w.y.set(i, y);
            let k = w.lay.key_of(x, y);
            w.key_of.set(i, k as u32);
            w.counts[k].fetch_add(1, Relaxed);
        }
    }
}

/// First half of the prefix sum: the total count of keys `keys`.
pub fn count_sum(w: &World, keys: Range<usize>) -> u64 {
    w.counts[keys].iter().map(|c| c.load(Relaxed) as u64).sum()
}

/// Second half: write `start` for `keys`, beginning at `base`, and turn the counts into scatter
/// cursors. The worker owning the last block also writes the final `start[keys]`.
pub fn write_starts(w: &World, keys: Range<usize>, base: u64, last: bool) {
    let mut acc = base as u32;
    for k in keys.clone() {
        let c = w.counts[k].load(Relaxed);
        // SAFETY: prefix phase: `start[k]` for k in `keys` is written only by this worker.
        unsafe { w.start.set(k, acc) };
        w.counts[k].store(acc, Relaxed);
        acc += c;
    }
    if last {
        // SAFETY: prefix phase: only the last block's worker writes the end marker.
        unsafe { w.start.set(w.lay.keys(), acc) };
    }
}

/// Scatter discs `ids` to their slots in `order`.
pub fn scatter(w: &World, ids: Range<usize>) {
    for i in ids {
        // SAFETY: scatter phase: `key_of` is read-only now; `fetch_add` hands every disc a
        // distinct slot of `order`, so no two workers write the same slot.
        unsafe {
            let k = w.key_of.get(i) as usize;
            let slot = w.counts[k].fetch_add(1, Relaxed);
            w.order.set(slot as usize, i as u32);
        }
    }
}

/// Sort the ids inside each key of `keys`, gather positions and velocities into sorted order,
/// and zero the counts for the next step.
pub fn sort_and_gather(w: &World, keys: Range<usize>) {
    for k in keys.clone() {
        w.counts[k].store(0, Relaxed);
    }
    // SAFETY: gather phase: the worker owning `keys` owns their sorted positions (`start` is
    // fixed since the prefix phase); the scene arrays are only read in this phase.
    unsafe {
        for k in keys.clone() {
            let cell = w.sorted_range(k..k + 1);
            if cell.len() > 1 {
                w.order.slice_mut(cell).sort_unstable();
            }
        }
        for p in w.sorted_range(keys) {
            let i = w.order.get(p) as usize;
            w.sx.set(p, w.x.get(i));
            w.sy.set(p, w.y.get(i));
            w.svx.set(p, w.vx.get(i));
            w.svy.set(p, w.vy.get(i));
        }
    }
}

/// Write resolved velocities of keys `keys` back to id order. Returns the block's energy and
/// largest speed for the diagnostic reductions.
pub fn write_back(w: &World, keys: Range<usize>) -> (f64, f64) {
    let (mut e, mut vmax2) = (0.0f64, 0.0f64);
    // SAFETY: write-back phase: the worker owning `keys` owns their sorted positions, and each
    // id appears at exactly one sorted position, so no two workers write one id.
    unsafe {
        for p in w.sorted_range(keys) {
            let i = w.order.get(p) as usize;
            let (vx, vy) = (w.svx.get(p), w.svy.get(p));
            w.vx.set(i, vx);
            w.vy.set(i, vy);
            let s2 = vx * vx + vy * vy;
            e += s2;
            vmax2 = vmax2.max(s2);
        }
    }
    (e, vmax2.sqrt())
}
