//! Supercell passes, as in the seed report: first every supercell resolves the pairs inside it
//! (and its wall discs), then the pairs between neighbouring supercells, one forward direction
//! at a time, in two parities so that the units running together share no supercell.
//!
//! For direction `(dc, dr)` the unit of supercell `S` is `{S, S + d}`. Taking parity on the
//! column (`dc != 0`) or the row (`dc == 0`), a supercell is the first member of a unit only at
//! one parity and the second only at the other, so within a sub-pass no disc is in two units.
//! The order of units inside a sub-pass then cannot change the result: the outcome is the same
//! for every number of threads and every split of rows.
//!
//! A unit is skipped when it was found quiet and none of its supercells has changed since:
//! examining it again could only find the same nothing. Dense scenes need hundreds of passes,
//! almost all of them touching a small active front, so this is most of the speed.

use super::{Strategy, SubpassWork};
use crate::detect::UNITS;
use crate::engine::world::World;
use crate::grid::FORWARD;
use crate::model;
use std::sync::atomic::Ordering::Relaxed;

/// See the module documentation.
#[derive(Clone, Copy, Debug, Default)]
pub struct Supercell;

/// Sub-passes per pass: inside, then the four forward directions in two parities.
pub const SUBPASSES: usize = 1 + 2 * FORWARD.len();

impl Strategy for Supercell {
    fn subpasses(&self) -> usize {
        SUBPASSES
    }

    unsafe fn run_row(&self, w: &World, row: usize, sub: usize, stamp: u32) -> SubpassWork {
        let sd = w.lay.sd;
        // SAFETY: the caller owns this row's arena in this sub-pass.
        let arena = unsafe { &mut w.rows.slice_mut(row..row + 1)[0] };
        let mut work = SubpassWork::default();
        let (unit, dc, dr, parity) = if sub == 0 {
            (0, 0, 0, None)
        } else {
            let (dc, dr) = FORWARD[(sub - 1) / 2];
            (1 + (sub - 1) / 2, dc, dr, Some((sub - 1) % 2))
        };
        if let (Some(p), 0) = (parity, dc) {
            if row % 2 != p {
                return work;
            }
        }
        let (r, l, tol) = (w.r, w.l, w.tol);
        for sc in 0..sd {
            if let (Some(p), true) = (parity, dc != 0) {
                if sc % 2 != p {
                    continue;
                }
            }
            let pairs = arena.unit(sc, unit);
            let walls = if unit == 0 { arena.walls_of(sc) } else { 0..0 };
            if pairs.is_empty() && walls.is_empty() {
                continue;
            }
            let s = row * sd + sc;
            // A unit with pairs towards `d` has a neighbour there, so `t` is inside the grid.
            let t = ((row as isize + dr) as usize) * sd + (sc as isize + dc) as usize;
            let ci = sc * UNITS + unit;
            let last_change = w.changed[s].load(Relaxed).max(w.changed[t].load(Relaxed));
            if arena.clean[ci] >= last_change {
                continue;
            }
            let mut hits = 0u64;
            // SAFETY: resolve phase, this sub-pass: the discs of supercells `s` and `t` belong
            // to this unit alone (see the module documentation), so no other worker reads or
            // writes their sorted velocities; positions are read-only while resolving.
            unsafe {
                for &a in &arena.walls[walls.clone()] {
                    let a = a as usize;
                    let (mut vx, mut vy) = (w.svx.get(a), w.svy.get(a));
                    if model::resolve_wall(w.sx.get(a), w.sy.get(a), &mut vx, &mut vy, r, l) {
                        w.svx.set(a, vx);
                        w.svy.set(a, vy);
                        hits += 1;
                    }
                }
                for p in &arena.pairs[pairs.clone()] {
                    let (a, b) = (p.a as usize, p.b as usize);
                    let (mut ax, mut ay, mut bx, mut by) = (w.svx.get(a), w.svy.get(a), w.svx.get(b), w.svy.get(b));
                    if model::resolve_pair(&p.g, (&mut ax, &mut ay), (&mut bx, &mut by), tol) {
                        w.svx.set(a, ax);
                        w.svy.set(a, ay);
                        w.svx.set(b, bx);
                        w.svy.set(b, by);
                        hits += 1;
                    }
                }
            }
            work.examined += (pairs.len() + walls.len()) as u64;
            if hits > 0 {
                // Only this unit touches `s` and `t` in this sub-pass, so these stores race
                // with nothing; the barrier publishes them to the next sub-pass.
                w.changed[s].store(stamp, Relaxed);
                w.changed[t].store(stamp, Relaxed);
                arena.clean[ci] = 0;
                work.hits += hits;
            } else {
                arena.clean[ci] = stamp;
            }
        }
        work
    }
}
