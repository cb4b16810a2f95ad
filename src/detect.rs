//! Detection: after the move, find every overlapping pair and every wall-overlapping disc once,
//! and file them by *unit*: the pairs inside one supercell, or between a supercell and one of
//! its four forward neighbours. A unit's pairs sit contiguously with their geometry computed
//! once, since positions do not change while resolving.

use crate::grid::FORWARD;
use crate::model::{self, PairGeom};
use crate::real::Real;
use crate::world::{DiscSet, World};
pub use crate::world::{RowArena, SPair, UNITS};
use std::sync::atomic::Ordering::Relaxed;

/// All eight neighbour offsets.
const AROUND: [(isize, isize); 8] = [
    (-1, -1),
    (0, -1),
    (1, -1),
    (-1, 0),
    (1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
];

/// Fill the arena of supercell row `row` and mark its supercells changed (stamp 1), so every
/// unit is examined in the first pass. Returns the number of candidates (pairs + wall discs).
/// Stops early, setting `ctl.too_dense`, once the step's pairs exceed the budget.
///
/// Works in supercell-local cell coordinates: the key of local cell `(lc, lr)` of supercell
/// `S` is `S kx ky + lr kx + lc`, and the padding cells past the grid's edge are simply empty, so
/// the loops need neither divisions nor bounds checks on cells.
///
/// # Safety
/// Detection phase, after gather into `set`: the calling worker owns row `row` of the arenas
/// and of `changed`; `set` is read-only.
pub unsafe fn detect_row<R: Real>(w: &World<R>, set: &DiscSet<R>, row: usize) -> u64 {
    let lay = w.lay;
    let (kx, ky, sdx, sdy) = (lay.kx, lay.ky, lay.sdx, lay.sdy);
    let kk = lay.group();
    // SAFETY: the caller owns this row's arena in the detection phase.
    let arena = unsafe { &mut w.rows.slice_mut(row..row + 1)[0] };
    arena.pairs.clear();
    arena.walls.clear();
    arena.clean.fill(0);
    arena.row_clean.fill(0);
    arena.sparse.fill(false);
    w.row_changed[row].store(1, Relaxed);
    let (r, l) = (w.r, w.l);
    let (kxi, kyi) = (kx as isize, ky as isize);
    // SAFETY (all reads below): the sorted arrays and `start` are read-only in this phase.
    let cell = |key: usize| unsafe { w.sorted_range(key..key + 1) };
    let pos = |p: usize| unsafe { (set.x.get(p), set.y.get(p)) };
    let contact = model::contact_d2(r.to_f64());
    // 10-30% of candidates overlap, often enough for a branch on the test to mispredict
    // costly: write every candidate and let the test decide whether the length covers it
    // (measured: 2.6 ms against 3.3 ms per step on rush-100k-0.7). `1/d2` is filled in
    // afterwards, for the pairs kept only.
    //
    // The contact test is in f64 whatever `R` is (for f64 the conversions are no-ops). The
    // difference of two stored values is exact in f64, so in f32 the test decides exactly as
    // the validator does on the same state; its overlap margins are 1e-7 on a squared distance
    // of 4r^2, far inside f32 rounding (8e-4 for r = 34), and a pair resolved across a margin
    // breaks its conservation rule (measured: 8 violations on rush-100k-0.9 with the test in
    // f32).
    let try_pair = |pairs: &mut Vec<SPair<R>>, a: usize, b: usize| {
        let ((xa, ya), (xb, yb)) = (pos(a), pos(b));
        let (dx, dy) = (xb.to_f64() - xa.to_f64(), yb.to_f64() - ya.to_f64());
        let d2 = dx * dx + dy * dy;
        // `inv_d2` holds d2 until the pairs are kept; see the end of the function.
        let g = PairGeom {
            dx: R::from_f64(dx),
            dy: R::from_f64(dy),
            inv_d2: R::from_f64(d2),
        };
        push_if(
            pairs,
            SPair {
                a: a as u32,
                b: b as u32,
                g,
            },
            d2 <= contact,
        );
    };
    for sc in 0..sdx {
        let before = arena.pairs.len();
        let s = row * sdx + sc;
        w.changed[s].store(1, Relaxed);
        let base = s * kk;
        // SAFETY: as above.
        let discs = unsafe { w.sorted_range(base..base + kk) };
        // Cells are at least 2r wide and discs outside the box are binned into its edge cells,
        // so only a supercell on the edge can hold a disc that overlaps a wall.
        let on_edge = row == 0 || row + 1 == sdy || sc == 0 || sc + 1 == sdx;
        if on_edge || !w.shortcuts.edge_walls {
            for a in discs.clone() {
                let (x, y) = pos(a);
                if model::overlaps_wall(x, y, r, l) {
                    arena.walls.push(a as u32);
                }
            }
        }
        arena.wall_end[sc] = arena.walls.len() as u32;
        // Inside the supercell: pairs in a cell and with the forward neighbours inside it.
        // Keys run row by row inside a supercell, so "the rest of this cell and the cell to
        // the right" is one contiguous range of sorted positions, and so are the three cells
        // of the row above: two tight loops per disc instead of five cell look-ups.
        if !discs.is_empty() {
            // SAFETY: as above.
            let at = |lc: isize, lr: isize| unsafe {
                w.start.get(base + (lr * kxi + lc) as usize) as usize
            };
            for lr in 0..kyi {
                for lc in 0..kxi {
                    let here = cell(base + (lr * kxi + lc) as usize);
                    if here.is_empty() {
                        continue;
                    }
                    let right_end = at((lc + 1).min(kxi - 1) + 1, lr);
                    let above = if lr + 1 < kyi {
                        at((lc - 1).max(0), lr + 1)..at((lc + 1).min(kxi - 1) + 1, lr + 1)
                    } else {
                        0..0
                    };
                    for a in here {
                        for b in a + 1..right_end {
                            try_pair(&mut arena.pairs, a, b);
                        }
                        for b in above.clone() {
                            try_pair(&mut arena.pairs, a, b);
                        }
                        // One crowded cell alone can hold N^2/2 pairs: check as they grow.
                        if arena.pairs.len() as u64 > w.max_pairs {
                            w.ctl.too_dense.store(true, Relaxed);
                            return 0;
                        }
                    }
                }
            }
        }
        arena.unit_end[sc * UNITS] = arena.pairs.len() as u32;
        // Towards each forward neighbour supercell: every cell pair straddling the border.
        for (di, &(dc, dr)) in FORWARD.iter().enumerate() {
            let target = step2(sc, row, dc, dr, sdx, sdy);
            if let (Some((tc, tr)), false) = (target, discs.is_empty()) {
                let tbase = (tr * sdx + tc) * kk;
                // Only the cells on the border facing the neighbour can reach into it.
                let edge = |d: isize, k: isize| match d {
                    1 => k - 1..k,
                    -1 => 0..1,
                    _ => 0..k,
                };
                for lr in edge(dr, kyi) {
                    for lc in edge(dc, kxi) {
                        let here = cell(base + (lr * kxi + lc) as usize);
                        if here.is_empty() {
                            continue;
                        }
                        for &(oc, or) in &AROUND {
                            let (nc, nr) = (lc + oc, lr + or);
                            let side = |v: isize, k: isize| {
                                if v < 0 {
                                    -1
                                } else if v >= k {
                                    1
                                } else {
                                    0
                                }
                            };
                            if (side(nc, kxi), side(nr, kyi)) != (dc, dr) {
                                continue;
                            }
                            let there =
                                cell(tbase + ((nr - dr * kyi) * kxi + (nc - dc * kxi)) as usize);
                            for a in here.clone() {
                                for b in there.clone() {
                                    try_pair(&mut arena.pairs, a, b);
                                }
                            }
                        }
                    }
                }
            }
            arena.unit_end[sc * UNITS + 1 + di] = arena.pairs.len() as u32;
        }
        let added = (arena.pairs.len() - before) as u64;
        if w.ctl.pairs_total.fetch_add(added, Relaxed) + added > w.max_pairs {
            w.ctl.too_dense.store(true, Relaxed);
            return 0;
        }
    }
    for p in &mut arena.pairs {
        p.g.inv_d2 = model::inv_d2(p.g.inv_d2);
    }
    (arena.pairs.len() + arena.walls.len()) as u64
}

/// Append `p`, but count it only if `keep`.
#[inline(always)]
fn push_if<R: Real>(pairs: &mut Vec<SPair<R>>, p: SPair<R>, keep: bool) {
    if pairs.len() == pairs.capacity() {
        pairs.reserve(256);
    }
    let len = pairs.len();
    // SAFETY: `len < capacity` (ensured above), so the slot is allocated; it is written before
    // the length is extended over it, and `SPair` is `Copy` (nothing to drop or leak).
    unsafe {
        pairs.as_mut_ptr().add(len).write(p);
        pairs.set_len(len + keep as usize);
    }
}

/// `(col + dc, row + dr)` if inside `0..cols` and `0..rows`.
#[inline]
pub fn step2(
    col: usize,
    row: usize,
    dc: isize,
    dr: isize,
    cols: usize,
    rows: usize,
) -> Option<(usize, usize)> {
    let c = col.checked_add_signed(dc)?;
    let r = row.checked_add_signed(dr)?;
    (c < cols && r < rows).then_some((c, r))
}
