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
use crate::engine::world::{DiscSet, World};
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

    unsafe fn run_row(
        &self,
        w: &World,
        set: &DiscSet,
        row: usize,
        sub: usize,
        stamp: u32,
        backward: bool,
    ) -> SubpassWork {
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
        if let (Some(p), 0) = (parity, dc)
            && row % 2 != p
        {
            return work;
        }
        // The units of this row reach rows `row` and `row + dr`; if neither changed since the
        // row was last found quiet in this sub-pass, there is nothing to look at.
        let reach = w.row_changed[row]
            .load(Relaxed)
            .max(if dr > 0 && row + 1 < sd {
                w.row_changed[row + 1].load(Relaxed)
            } else {
                0
            });
        if arena.row_clean[sub] >= reach {
            return work;
        }
        let (r, l, tol) = (w.r, w.l, w.tol);
        for i in 0..sd {
            let sc = if backward { sd - 1 - i } else { i };
            if let (Some(p), true) = (parity, dc != 0)
                && sc % 2 != p
            {
                continue;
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
            let wall = |a: &u32| {
                let a = *a as usize;
                // SAFETY: see below.
                unsafe {
                    let [mut vx, mut vy] = set.v.get(a);
                    let hit =
                        model::resolve_wall(set.x.get(a), set.y.get(a), &mut vx, &mut vy, r, l);
                    if hit {
                        set.v.set(a, [vx, vy]);
                    }
                    hit as u64
                }
            };
            let pair = |p: &crate::detect::SPair| {
                let (a, b) = (p.a as usize, p.b as usize);
                // SAFETY: see below.
                unsafe {
                    let ([mut ax, mut ay], [mut bx, mut by]) = (set.v.get(a), set.v.get(b));
                    let hit =
                        model::resolve_pair(&p.g, (&mut ax, &mut ay), (&mut bx, &mut by), tol);
                    if hit {
                        set.v.set(a, [ax, ay]);
                        set.v.set(b, [bx, by]);
                    }
                    hit as u64
                }
            };
            // SAFETY (the closures above): resolve phase, this sub-pass: the discs of
            // supercells `s` and `t` belong to this unit alone (see the module documentation),
            // so no other worker reads or writes their sorted velocities; positions are
            // read-only while resolving.
            let (walls, pairs) = (&arena.walls[walls.clone()], &arena.pairs[pairs.clone()]);
            hits += if backward {
                pairs.iter().rev().map(pair).sum::<u64>()
                    + walls.iter().rev().map(wall).sum::<u64>()
            } else {
                walls.iter().map(wall).sum::<u64>() + pairs.iter().map(pair).sum::<u64>()
            };
            work.examined += (pairs.len() + walls.len()) as u64;
            if hits > 0 {
                // Only this unit touches `s` and `t` in this sub-pass, so these stores race
                // with nothing; the barrier publishes them to the next sub-pass.
                w.changed[s].store(stamp, Relaxed);
                w.changed[t].store(stamp, Relaxed);
                w.row_changed[row].fetch_max(stamp, Relaxed);
                if t / sd != row {
                    w.row_changed[t / sd].fetch_max(stamp, Relaxed);
                }
                arena.clean[ci] = 0;
                work.hits += hits;
            } else {
                arena.clean[ci] = stamp;
            }
        }
        arena.row_clean[sub] = if work.hits == 0 { stamp } else { 0 };
        work
    }
}
