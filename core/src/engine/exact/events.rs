//! One event of the exact engine, through a thread's [`Hand`] of the space: its prediction,
//! its collision or bounce or crossing, and (on a team) what it changed and its roll-back.
//! The loops that run events are the blocks' (`neighbours.rs`).

use super::space::{Found, Hand, Tally, Undo};
use super::{Disc, Kind, NIL, predict, readable_time, stuck_limit};
use crate::error::{Error, Result};
use std::ops::RangeInclusive;

impl Hand<'_, '_> {
    /// Move disc `i`'s stored position and clock to `now`.
    #[inline]
    pub fn advance(&self, i: usize, now: f64) {
        self.edit(i, |d| ((d.x, d.y), d.t) = (d.at(now), now));
    }

    #[inline]
    pub fn cell_index(&self, i: usize) -> usize {
        let d = self.d(i);
        d.cy as usize * self.grid.dim + d.cx as usize
    }

    pub fn link(&self, i: usize) {
        let c = self.cell_index(i);
        let head = self.head(c);
        self.edit(i, |d| d.next = head);
        self.set_head(c, i as u32);
    }

    /// Take disc `i` out of its cell's list: a walk, but a cell holds a few discs at most
    /// (it is about a diameter wide), and a back link would cost a cache line per disc.
    pub fn unlink(&self, i: usize) {
        let c = self.cell_index(i);
        let nx = self.d(i).next;
        if self.head(c) == i as u32 {
            self.set_head(c, nx);
            return;
        }
        let mut k = self.head(c) as usize;
        while self.d(k).next != i as u32 {
            k = self.d(k).next as usize;
        }
        self.edit(k, |d| d.next = nx);
    }

    /// The cells of the 3 x 3 around disc `i`: its rows and its columns.
    #[inline]
    fn around(&self, i: usize) -> (RangeInclusive<usize>, RangeInclusive<usize>) {
        let d = self.d(i);
        let (cx, cy, m) = (d.cx as usize, d.cy as usize, self.grid.dim);
        (
            cy.saturating_sub(1)..=(cy + 1).min(m - 1),
            cx.saturating_sub(1)..=(cx + 1).min(m - 1),
        )
    }

    /// Ask for the lines of the list heads of the cells around disc `i`: each row's three
    /// heads are side by side, in one line or two.
    #[inline]
    pub fn warm_heads(&self, i: usize) {
        let (rows, cols) = self.around(i);
        let m = self.grid.dim;
        for ny in rows {
            self.warm_head(ny * m + cols.start());
            self.warm_head(ny * m + cols.end());
        }
    }

    /// Ask for the first disc of each cell around disc `i`, and hand each to `f`.
    #[inline(always)]
    fn warm_discs(&self, i: usize, mut f: impl FnMut(u32)) {
        let (rows, cols) = self.around(i);
        let m = self.grid.dim;
        for ny in rows {
            for c in ny * m + cols.start()..=ny * m + cols.end() {
                let h = self.head(c);
                if h != NIL {
                    self.warm_disc(h as usize);
                    f(h);
                }
            }
        }
    }

    /// The partner of disc `i`'s pending event, if a collision (NIL if not): the queue's word.
    #[inline]
    pub fn partner_of(&self, i: usize) -> u32 {
        let d = self.d(i);
        if d.kind == Kind::Pair { d.partner } else { NIL }
    }

    /// Disc `i`'s earliest event from `now` on: records its kind and partner, returns its time.
    pub fn predict(&self, i: usize, now: f64, tally: &mut Tally) -> f64 {
        let f = self.find(i, now, tally);
        self.apply(i, f)
    }

    /// Give disc `i` the event `f` found for it: its kind and partner; returns its time.
    pub fn apply(&self, i: usize, f: Found) -> f64 {
        self.edit(i, |d| {
            if f.kind == Kind::Pair {
                (d.pcount, d.partner) = (f.pcount, f.partner);
            }
            d.kind = f.kind;
        });
        f.t
    }

    /// Disc `i`'s earliest event from `now` on, changing no disc: what the neighbours'
    /// records say (the start runs these on the team while every disc is only read).
    pub fn find(&self, i: usize, now: f64, tally: &mut Tally) -> Found {
        let d = self.d(i);
        let (x, y) = d.at(now);
        let Disc { vx, vy, cx, cy, .. } = d;
        let (r, l) = (self.r, self.l);
        let mut best = f64::INFINITY;
        let mut kind = Kind::None;
        let mut partner = NIL;
        let mut offer = |dt: Option<f64>, k: Kind| {
            if let Some(dt) = dt
                && now + dt < best
            {
                (best, kind) = (now + dt, k);
            }
        };
        offer(predict::wall(x, vx, r, l), Kind::WallX);
        offer(predict::wall(y, vy, r, l), Kind::WallY);
        let (cx, cy) = (cx as usize, cy as usize);
        let (w, m) = (self.grid.cell, self.grid.dim);
        offer(predict::cell(x, vx, cx, w, m), Kind::CellX);
        offer(predict::cell(y, vy, cy, w, m), Kind::CellY);
        // The first disc of each of the 3 x 3 cells is asked for at once, so the waits for
        // their lines overlap instead of following one another down the lists.
        let mut heads = [NIL; 9];
        let mut found = 0;
        self.warm_discs(i, |h| {
            heads[found] = h;
            found += 1;
        });
        // A tie with the best so far must still be seen (ids decide it), so the horizon is
        // a hair past it.
        let reach = |best: f64| (best - now) * (1.0 + 1e-12) + 1e-300;
        let mut horizon = reach(best);
        let mut tests = 0;
        for &h in &heads[..found] {
            let mut j = h;
            while j != NIL {
                let ju = j as usize;
                let dj = self.d(ju);
                if ju != i {
                    tests += 1;
                    let (xj, yj) = dj.at(now);
                    if let Some(dt) =
                        predict::pair(xj - x, yj - y, dj.vx - vx, dj.vy - vy, self.sigma2, horizon)
                    {
                        let te = now + dt;
                        // Ties to the lower id, whatever the order of the lists.
                        if te < best
                            || (te == best
                                && kind == Kind::Pair
                                && self.id(ju) < self.id(partner as usize))
                        {
                            (best, kind, partner) = (te, Kind::Pair, j);
                            horizon = reach(best);
                        }
                    }
                }
                j = dj.next;
            }
        }
        tally.events.pair_tests += tests;
        let pcount = if kind == Kind::Pair {
            self.d(partner as usize).count
        } else {
            0
        };
        Found {
            t: best,
            partner,
            pcount,
            kind,
        }
    }

    fn repredict(&self, i: usize, now: f64, tally: &mut Tally) {
        let t = self.predict(i, now, tally);
        self.set(i, t, self.partner_of(i));
    }

    /// The jam guard: too many events at one time.
    pub fn watch(
        &self,
        tally: &mut Tally,
        step: u64,
        epoch: u64,
        now: f64,
        i: usize,
    ) -> Result<()> {
        if now > tally.still.1 {
            tally.still = (0, now);
            return Ok(());
        }
        tally.still.0 += 1;
        if tally.still.0 > stuck_limit(self.n) {
            return Err(Error::TooDense(format!(
                "exact engine, step {step}: {} events at time {} without time moving on (disc \
                 {}); the state is jammed",
                tally.still.0,
                readable_time(epoch, now),
                self.id(i)
            )));
        }
        Ok(())
    }

    /// The earliest event before `end` of the calendars of `regions`, left in place: its
    /// region, disc, time and word.
    #[inline]
    pub fn next_event(
        &self,
        regions: std::ops::Range<usize>,
        end: f64,
    ) -> Option<(usize, usize, f64, u32)> {
        let mut next: Option<(usize, usize, f64, u32)> = None;
        for r in regions {
            // SAFETY: the calendar is used for this call only.
            if let Some((i, t, w)) = unsafe { self.queue(r) }.peek_before(end) {
                let earlier =
                    next.is_none_or(|(_, k, tk, _)| t < tk || (t == tk && self.id(i) < self.id(k)));
                if earlier {
                    next = Some((r, i, t, w));
                }
            }
        }
        next
    }

    /// Run disc `i`'s event at `now` (taken from its calendar, with its word `partner`);
    /// what it changed, for a roll-back, if `log`.
    #[inline]
    pub fn run_event(
        &self,
        i: usize,
        now: f64,
        partner: u32,
        tally: &mut Tally,
        log: bool,
    ) -> Option<Undo> {
        let mut undo = log.then(|| Undo {
            i: i as u32,
            time: now,
            word: partner,
            di: self.d(i),
            j: NIL,
            dj: Disc::default(),
            jtime: f64::INFINITY,
            jword: NIL,
            counts: tally.events,
            terms: [0.0; 3],
            pair_hit: false,
            wall_hit: false,
            crossed: false,
            seq: 0,
            with: [0; super::space::TOUCH],
            n: 0,
        });
        let kind = self.d(i).kind;
        match kind {
            Kind::Pair => {
                let j = self.d(i).partner as usize;
                if self.d(j).count != self.d(i).pcount {
                    tally.events.stale += 1;
                } else {
                    // Both discs' predictions follow: their cells' lines are asked for
                    // together, then the discs those cells start with, so the two
                    // predictions' waits overlap instead of following one another.
                    self.warm_heads(i);
                    self.warm_heads(j);
                    self.warm_discs(i, |_| ());
                    self.warm_discs(j, |_| ());
                    if let Some(u) = &mut undo {
                        (u.j, u.dj) = (j as u32, self.d(j));
                        (u.jtime, u.jword) = self.pending_of(j);
                    }
                    self.collide(i, j, now, tally, undo.as_mut());
                    self.repredict(j, now, tally);
                }
            }
            Kind::WallX | Kind::WallY => {
                self.advance(i, now);
                let half = 0.5 * self.l;
                let term = self.edit(i, |d| {
                    let (p, v) = if kind == Kind::WallX {
                        (d.x, &mut d.vx)
                    } else {
                        (d.y, &mut d.vy)
                    };
                    let term = 2.0 * v.abs();
                    *v = if p < half { v.abs() } else { -v.abs() };
                    d.count = d.count.wrapping_add(1);
                    term
                });
                tally.sums.wall.add(term);
                tally.sums.wall_hits += 1;
                tally.events.walls += 1;
                if let Some(u) = &mut undo {
                    (u.terms[2], u.wall_hit) = (term, true);
                }
            }
            Kind::CellX | Kind::CellY => {
                self.unlink(i);
                let (from, to) = self.edit(i, |d| {
                    let from = self.row_region[d.cy as usize];
                    if kind == Kind::CellX {
                        d.cx = if d.vx > 0.0 { d.cx + 1 } else { d.cx - 1 };
                    } else {
                        d.cy = if d.vy > 0.0 { d.cy + 1 } else { d.cy - 1 };
                    }
                    (from, self.row_region[d.cy as usize])
                });
                self.link(i);
                // Into another region: its calendar from now on. The rows say so; `home` is
                // written, never read, on this path.
                if to != from {
                    self.set_home(i, to as usize);
                }
                tally.events.cells += 1;
                if let Some(u) = &mut undo {
                    u.crossed = true;
                }
            }
            Kind::None => unreachable!("a disc with no event has an infinite time"),
        }
        self.repredict(i, now, tally);
        undo
    }

    /// The elastic collision of discs `i` and `j` at `now`.
    fn collide(&self, i: usize, j: usize, now: f64, tally: &mut Tally, undo: Option<&mut Undo>) {
        debug_assert_ne!(i, j);
        // Both moved to `now` as `advance` moves them, each written back once at the end.
        let (mut a, mut b) = (self.d(i), self.d(j));
        for d in [&mut a, &mut b] {
            ((d.x, d.y), d.t) = (d.at(now), now);
        }
        let (dx, dy) = (b.x - a.x, b.y - a.y);
        let dot = dx * (b.vx - a.vx) + dy * (b.vy - a.vy);
        // Approaching when predicted; rounding may have made a grazing pair part already.
        if dot < 0.0 {
            let d2 = dx * dx + dy * dy;
            let k = dot / d2;
            a.vx += k * dx;
            a.vy += k * dy;
            b.vx -= k * dx;
            b.vy -= k * dy;
            // r_ij . dp_i with r_ij = r_i - r_j: -(d . k d) = -dot.
            let approach = -dot / d2.sqrt();
            tally.sums.virial.add(-dot);
            tally.sums.approach.add(approach);
            tally.sums.pair_hits += 1;
            tally.events.collisions += 1;
            if let Some(u) = undo {
                (u.terms[0], u.terms[1], u.pair_hit) = (-dot, approach, true);
            }
        }
        a.count = a.count.wrapping_add(1);
        b.count = b.count.wrapping_add(1);
        self.put(i, a);
        self.put(j, b);
    }

    /// Take back the logged event `u` (newest first, by the holder of the locks of the
    /// blocks it touched): its discs, cells, pending events, counts and impulses as they
    /// were before it, the counts and impulses in the tally of its region.
    pub fn roll_back(&self, u: &Undo) {
        let i = u.i as usize;
        // SAFETY: the only reference to this tally while it lives: what follows changes
        // discs, lists and calendars, never a tally.
        let tally = unsafe { self.tally(self.row_region[u.di.cy as usize] as usize) };
        if u.crossed {
            // Out of the list it was put at the head of, and back into its old cell's (at
            // the head: the order of a list changes no result).
            self.unlink(i);
            let (now, was) = (
                self.row_region[self.d(i).cy as usize] as usize,
                self.row_region[u.di.cy as usize] as usize,
            );
            if now != was {
                // Its event in the calendar of the region it had entered is no more.
                // SAFETY: the calendar is used for this call only.
                unsafe { self.queue(now) }.set(i, f64::INFINITY, NIL);
                self.set_home(i, was);
            }
            self.put(i, u.di);
            self.link(i);
        } else {
            // The disc as it was, but in its list as it is now: the roll-back of a later
            // crossing may have put another disc at the head of this one's cell.
            self.restore_in_place(i, u.di);
        }
        self.set(i, u.time, u.word);
        if u.j != NIL {
            let j = u.j as usize;
            self.restore_in_place(j, u.dj);
            self.set(j, u.jtime, u.jword);
        }
        tally.events = u.counts;
        let s = &mut tally.sums;
        s.virial.sub(u.terms[0]);
        s.approach.sub(u.terms[1]);
        s.wall.sub(u.terms[2]);
        s.pair_hits -= u.pair_hit as u64;
        s.wall_hits -= u.wall_hit as u64;
        tally.rolled_back += 1;
    }

    /// Disc `k` set to `was`, keeping its link in its cell's list.
    fn restore_in_place(&self, k: usize, was: Disc) {
        let next = self.d(k).next;
        self.put(k, Disc { next, ..was });
    }
}
