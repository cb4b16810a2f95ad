//! The exchanges of a step between neighbouring ranks, run by worker 0 of each rank while the
//! other workers wait or run interior rows: migration of the discs that left the strip, the
//! halo row, and the changes to the shared edge rows in every group of sub-passes.

use super::wire::{
    Pack, Unpack, apply_changes, disc_bytes, edge_keys, pack_changes, pack_disc, unpack_disc,
};
use super::{RankCtx, RankLead};
use crate::physics::real::Real;
use crate::state::world::DiscSet;
use std::sync::atomic::Ordering::Relaxed;

/// Send the discs that left the strip to their new ranks and rebuild the moved set as
/// [arrivals from below | stayers | arrivals from above]. `first`: the moved set is in the
/// order the run starts from (id order, or a checkpoint's), not a cell order, so the rebuilt
/// set is put in that order too.
///
/// # Safety
/// Worker 0, while every other worker waits at a barrier.
pub(super) unsafe fn migrate<R: Real>(
    ctx: &RankCtx<R>,
    lead: &mut RankLead,
    src: &DiscSet<R>,
    first: bool,
) {
    let (w, p) = (ctx.w, &ctx.pub_);
    let lay = w.lay;
    let me = lead.comm.rank;
    let own = p.own.load(Relaxed);
    let mut parts: Vec<Pack> = (0..lead.comm.size).map(|_| Pack::default()).collect();
    // The strip in rows of cells: a disc stays when its cell row is in `ys` (the common case,
    // decided without a division or a look-up of the owner).
    let (lo, hi) = (p.lo.load(Relaxed), p.hi.load(Relaxed));
    let ys = lo * lay.ky..hi * lay.ky;
    let mut kept = 0;
    // SAFETY: the whole function: this thread alone touches the world now.
    unsafe {
        // Stayers slide down over the holes the leavers left, a run at a time.
        let mut run_start = 0;
        let slide = |from: usize, to: usize, at: usize| {
            if from != at && to > from {
                src.copy_within(from..to, at);
            }
        };
        for i in 0..own {
            let row = lay.grid.coord(src.y.get(i).to_f64());
            if ys.contains(&row) {
                continue;
            }
            let to = lead.strips.owner(row / lay.ky);
            if to == me {
                continue;
            }
            slide(run_start, i, kept);
            kept += i - run_start;
            run_start = i + 1;
            pack_disc(&mut parts[to], src, i);
        }
        slide(run_start, own, kept);
        kept += own - run_start;
        let parts: Vec<Vec<u8>> = parts.into_iter().map(|p| p.0).collect();
        let got = lead.comm.all_to_all(&parts);
        let count = |q: usize| got[q].len() / disc_bytes(src);
        let below: usize = (0..me).map(count).sum();
        let above: usize = (me + 1..lead.comm.size).map(count).sum();
        let fresh = kept != own || below + above > 0;
        if below > 0 {
            src.copy_within(0..kept, below);
        }
        let mut at = 0;
        for (q, bytes) in got.iter().enumerate() {
            if q == me {
                at += kept;
                continue;
            }
            let mut u = Unpack::new(bytes);
            while !u.done() {
                unpack_disc(&mut u, src, at);
                at += 1;
            }
        }
        if first && fresh {
            // One process starts from that order, and each part above is in it, so the whole
            // set must be too before the in-cell sort ranks discs by their index.
            let start = |id: u32| ctx.start_rank.as_ref().map_or(id, |r| r[id as usize]);
            let mut by_id: Vec<(u32, u32, usize)> = (0..at)
                .map(|i| (start(src.id.get(i)), src.id.get(i), i))
                .collect();
            by_id.sort_unstable();
            let x: Vec<R> = by_id.iter().map(|&(_, _, i)| src.x.get(i)).collect();
            let y: Vec<R> = by_id.iter().map(|&(_, _, i)| src.y.get(i)).collect();
            let v: Vec<[R; 2]> = by_id.iter().map(|&(_, _, i)| src.v.get(i)).collect();
            let carry = !src.origin.is_empty();
            let o: Vec<[f64; 2]> = by_id
                .iter()
                .filter(|_| carry)
                .map(|&(_, _, i)| src.origin.get(i))
                .collect();
            for (k, &(_, id, _)) in by_id.iter().enumerate() {
                src.x.set(k, x[k]);
                src.y.set(k, y[k]);
                src.v.set(k, v[k]);
                src.id.set(k, id);
                if carry {
                    src.origin.set(k, o[k]);
                }
            }
        }
        p.own.store(at, Relaxed);
        p.fresh.store(fresh, Relaxed);
    }
}

/// Send the bottom cells of this strip's first row, sorted, to the rank below; append the
/// bottom cells of the row above the strip (sent by the rank above) after the strip's own
/// discs in `dst`, as its keys' only discs.
///
/// # Safety
/// Worker 0, while every other worker waits at a barrier, after the gather.
pub(super) unsafe fn halo<R: Real>(ctx: &RankCtx<R>, lead: &mut RankLead, dst: &DiscSet<R>) {
    let (w, p) = (ctx.w, &ctx.pub_);
    let (sdx, kk) = (w.lay.sdx, w.lay.group());
    let per_row = kk * sdx;
    let (lo, hi) = (p.lo.load(Relaxed), p.hi.load(Relaxed));
    let me = lead.comm.rank;
    let (above, below) = (lead.strips.above(me), lead.strips.below(me));
    // SAFETY: the whole function: this thread alone touches the world now.
    unsafe {
        let mut down = Pack::default();
        if below.is_some() {
            let row = lo * sdx..(lo + 1) * sdx;
            for s in row.clone() {
                for k in edge_keys(w, s) {
                    down.u32(w.sorted_range(k..k + 1).len() as u32);
                }
            }
            for s in row {
                for i in w.sorted_range(edge_keys(w, s)) {
                    pack_disc(&mut down, dst, i);
                }
            }
        }
        let (from_above, _) = lead.comm.neighbours(above, below, &[], &down.0);
        let own = w.start.get(hi * per_row) as usize;
        if above.is_some() {
            let mut u = Unpack::new(&from_above);
            let mut at = own;
            for s in hi * sdx..(hi + 1) * sdx {
                let edge = edge_keys(w, s);
                for k in s * kk..(s + 1) * kk {
                    w.start.set(k, at as u32);
                    if edge.contains(&k) {
                        at += u.u32() as usize;
                    }
                }
            }
            w.start.set((hi + 1) * per_row, at as u32);
            for i in own..at {
                unpack_disc(&mut u, dst, i);
            }
            // Detection marks its own rows' supercells changed; the halo row's are marked here.
            for s in hi * sdx..(hi + 1) * sdx {
                w.changed[s].store(1, Relaxed);
            }
            w.row_changed[hi].store(1, Relaxed);
        }
    }
}

/// After a group of sub-passes that began with stamp `from`, once the edge rows are done:
/// post to each neighbour what this rank changed in the row they share.
///
/// # Safety
/// Worker 0, while no other worker touches the edge rows (they run interior rows or wait).
pub(super) unsafe fn post_edges<R: Real>(
    ctx: &RankCtx<R>,
    lead: &mut RankLead,
    dst: &DiscSet<R>,
    from: u32,
) {
    let (w, p) = (ctx.w, &ctx.pub_);
    let (lo, hi) = (p.lo.load(Relaxed), p.hi.load(Relaxed));
    let me = lead.comm.rank;
    let (above, below) = (lead.strips.above(me), lead.strips.below(me));
    // SAFETY: the whole function: the edge rows' supercells, and with them the halo cells
    // that `pack_changes` reads and `apply_changes` writes, are this thread's alone now.
    unsafe {
        let up = if above.is_some() {
            pack_changes(w, dst, hi, from)
        } else {
            Vec::new()
        };
        let down = if below.is_some() {
            pack_changes(w, dst, lo, from)
        } else {
            Vec::new()
        };
        lead.comm.post(above, below, &up, &down);
    }
}

/// Receive and apply what the neighbours posted for the previous group, before this rank's
/// edge rows run the next one.
///
/// # Safety
/// Worker 0, while no other worker touches the edge rows (they run interior rows or wait).
pub(super) unsafe fn take_edges<R: Real>(ctx: &RankCtx<R>, lead: &mut RankLead, dst: &DiscSet<R>) {
    let (w, p) = (ctx.w, &ctx.pub_);
    let (lo, hi) = (p.lo.load(Relaxed), p.hi.load(Relaxed));
    let me = lead.comm.rank;
    let (above, below) = (lead.strips.above(me), lead.strips.below(me));
    let (from_above, from_below) = lead.comm.collect(above, below);
    // SAFETY: the whole function: the edge rows' supercells, and with them the halo cells
    // that `pack_changes` reads and `apply_changes` writes, are this thread's alone now.
    unsafe {
        if above.is_some() {
            apply_changes(w, dst, hi, &from_above);
        }
        if below.is_some() {
            apply_changes(w, dst, lo, &from_below);
        }
    }
}
