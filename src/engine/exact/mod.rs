//! The exact engine (`--engine exact`): event-driven molecular dynamics of hard discs in
//! continuous time, f64, one core. It is the ground truth the time-stepped engines are
//! measured against: their model moves every disc a whole step and then resolves what
//! overlaps, this one finds the instant of every collision.
//!
//! - **Discs keep their own clocks.** A disc's position is stored at the time of its last
//!   event and advanced only when an event touches it; everything else reads its position at
//!   `now` as `x + v (now - t)`.
//! - **One pending event per disc** (Smallenburg, EPJE 45 (2022) 22): the earliest of its
//!   wall bounce, its crossing into the next cell of a grid at least a diameter wide, and its
//!   collisions with the discs of the 3 x 3 cells around it. The events sit in a calendar
//!   of the step's time ([`calendar::Calendar`]): unsorted lists for later buckets, the
//!   current one sorted when it comes up, O(1) an insertion on average, ties by (time, id).
//! - **Stale events are dropped by counters.** Each disc counts its velocity changes; a
//!   predicted collision remembers its partner's count, and a partner that has changed since
//!   makes the event stale: it is predicted anew when it comes up. A cell crossing changes no
//!   velocity, so it leaves the other discs' predictions valid.
//! - **Stable roots** ([`predict`]), for approaching pairs only, clamped at "now" when rounding
//!   has left a pair overlapping, so time never runs backwards.
//! - **The queue lives across steps.** Predictions, cells and clocks go on through integer
//!   times; the state at step `k` is read for the observers (final state, traces,
//!   `--observe`, checkpoints) as `x + v (k - t)` without touching the engine's own. The
//!   discs stay in the order of their cells, sorted afresh when the time origin moves.
//! - **Times count from a moving origin** (the epoch), moved every [`EPOCH`] steps so that
//!   times stay below about `EPOCH + 1` and keep their precision over any run length. The
//!   move subtracts a whole number of steps `W` from every time, and never rounds one: a
//!   pending event's time is at least `W` (every earlier event has run), so `time - W` is
//!   exact (for `time < 2^53`); every disc is first advanced to the new origin (its position
//!   rounds once, as at any event: once per `EPOCH` steps at most), so its clock becomes 0.
//!   The state read at that instant is the same bits before and after the move; the unit
//!   test `the_origin_moves_without_rounding_a_time` checks both on a gas whose discs go many
//!   steps without an event.
//! - **Nothing depends on memory order**: ties go by (time, ids), a prediction's neighbours
//!   may be visited in any order. So the order of the discs, the width of the queue's buckets
//!   and the sort at each move change no bit, and a checkpoint, which holds every disc's
//!   clock, velocity, cell, pending event and counts in hex bits, continues to exactly the
//!   bytes of the run never stopped.
//!
//! The state must be one of hard discs: no two closer than a diameter, none across a wall.
//! The course's inputs (`../shared/data/`) are not (their positions are uniform, so discs
//! overlap); the engine refuses them and names the first overlapping pair (`collide gen
//! --preset gas-N-ETA` makes scenes that are).

pub mod calendar;
pub mod predict;

use super::{Engine, Impulses, RunConfig, RunStats, StepInfo, StepObserver};
use crate::config::{ExactDisc, ExactState};
use crate::error::{Error, Result};
use crate::grid::{Bins, Grid};
use crate::scene::Scene;
use calendar::Calendar;
use std::ops::RangeInclusive;

/// Steps between moves of the time origin: times stay below about `EPOCH + 1`, whose spacing
/// (2^-48 of a step at 16) is finer than a position's in any box wider than 100 (`L 2^-53`)
/// moving at a speed of order one; a move costs a pass over the discs and the queue, so a
/// step pays a sixteenth of one.
pub const EPOCH: u64 = 16;

/// See the module documentation.
pub struct ExactEngine {
    cfg: RunConfig,
    start: crate::config::Start,
}

impl ExactEngine {
    /// An exact engine; of the settings it uses only the checkpoint plan and the resume step.
    pub fn new(cfg: RunConfig, start: crate::config::Start) -> Self {
        ExactEngine { cfg, start }
    }
}

/// What the exact engine did, summed over a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct EventCounts {
    /// Pair collisions.
    pub collisions: u64,
    /// Wall bounces.
    pub walls: u64,
    /// Cell crossings.
    pub cells: u64,
    /// Predicted collisions found stale (the partner had changed) when they came up.
    pub stale: u64,
    /// Pairs whose collision time was computed.
    pub pair_tests: u64,
}

impl EventCounts {
    fn to_array(self) -> [u64; 5] {
        [
            self.collisions,
            self.walls,
            self.cells,
            self.stale,
            self.pair_tests,
        ]
    }

    fn from_array(c: [u64; 5]) -> Self {
        EventCounts {
            collisions: c[0],
            walls: c[1],
            cells: c[2],
            stale: c[3],
            pair_tests: c[4],
        }
    }
}

/// The kinds of a disc's pending event; their codes are a checkpoint's.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[repr(u8)]
enum Kind {
    #[default]
    None,
    Pair,
    WallX,
    WallY,
    CellX,
    CellY,
}

impl Kind {
    const ALL: [Kind; 6] = [
        Kind::None,
        Kind::Pair,
        Kind::WallX,
        Kind::WallY,
        Kind::CellX,
        Kind::CellY,
    ];
}

/// Events at one instant before the engine calls the state jammed (time stopped advancing):
/// far more than any real cascade of simultaneous contacts.
fn stuck_limit(n: usize) -> u64 {
    100 * n as u64 + 10_000
}

/// One disc as the engine holds it: position at its own clock `t`, velocity, its count of
/// velocity changes, the next disc of its cell's list, and its pending event (kind, partner
/// and the partner's count when predicted). One cache line (64 bytes) holds both what a
/// neighbour's prediction reads and what the disc's own event needs: at 10^5 discs the
/// engine waits on memory, and every line saved is time.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(64))]
struct Disc {
    x: f64,
    y: f64,
    vx: f64,
    vy: f64,
    t: f64,
    count: u32,
    next: u32,
    partner: u32,
    pcount: u32,
    cx: u16,
    cy: u16,
    kind: Kind,
}

/// The simulation state between events. Discs are held in the order of their cells when the
/// time origin last moved (ids breaking ties), so that a cell's neighbours lie close in
/// memory; `id` maps back.
struct Sim<'s> {
    s: &'s mut Scene,
    d: Vec<Disc>,
    id: Vec<u32>,
    /// The cells (the project's grid: at least a diameter wide, with the margin that keeps a
    /// rounding from putting two touching discs two cells apart), each the head of a list;
    /// `bins` sorts the discs by cell at the start and whenever the origin moves.
    grid: Grid,
    bins: Bins,
    head: Vec<u32>,
    queue: Calendar,
    /// Every disc's pending event, for the queue's rebuild: times and partners.
    times: Vec<f64>,
    partners: Vec<u32>,
    sigma2: f64,
    events: EventCounts,
    /// The step at time 0.
    epoch: u64,
    /// The step at which the queue was last rebuilt, and the insertions per unit of time
    /// before (its buckets' width follows them).
    rebuilt: u64,
    rate: f64,
    /// The cell crossings counted when the discs were last sorted by cell.
    sorted_at: u64,
}

const NIL: u32 = u32::MAX;

/// Ask the memory system for the cache line of `x` ahead of its use: a hint, no effect on
/// any value.
#[inline(always)]
fn prefetch<T>(x: &T) {
    #[cfg(all(target_arch = "x86_64", not(miri)))]
    // SAFETY: a prefetch reads nothing into the program and cannot fault; the address comes
    // from a live reference, and `_mm_prefetch` needs only SSE, which every x86_64 has.
    unsafe {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        _mm_prefetch::<_MM_HINT_T0>((x as *const T).cast());
    }
    #[cfg(not(all(target_arch = "x86_64", not(miri))))]
    let _ = x;
}

/// `n` default discs in memory the kernel is asked to back with huge pages: the engine reads
/// discs at random, and with 4 KB pages a scene past a few MB misses the TLB on most of them.
fn huge(n: usize) -> Vec<Disc> {
    let mut v: Vec<Disc> = Vec::with_capacity(n);
    #[cfg(all(target_os = "linux", not(miri)))]
    if n > 0 {
        let bytes = n * std::mem::size_of::<Disc>();
        let start = v.as_mut_ptr() as usize;
        // The 2 MB pages wholly inside the buffer.
        let (lo, hi) = (
            start.next_multiple_of(1 << 21),
            (start + bytes) & !((1 << 21) - 1),
        );
        if hi > lo {
            // SAFETY: the range lies inside the buffer this function owns and no one has
            // touched yet; MADV_HUGEPAGE only changes how the kernel backs the pages, never
            // their contents or who may use them. A refusal (an old kernel, THP off) is
            // harmless and ignored.
            unsafe {
                libc::madvise(lo as *mut libc::c_void, hi - lo, libc::MADV_HUGEPAGE);
            }
        }
    }
    v.resize(n, Disc::default());
    v
}

impl<'s> Sim<'s> {
    fn new(s: &'s mut Scene) -> Self {
        let n = s.n();
        // A disc whose tracked cell lags its position by a rounding still meets every partner
        // in the 3 x 3 around it (the grid's margin); cell coordinates fit 16 bits.
        let grid = Grid::new(s.l, (2.0 * s.r).max(s.l / u16::MAX as f64), n);
        Sim {
            d: huge(n),
            id: vec![0; n],
            head: vec![NIL; grid.cells()],
            grid,
            bins: Bins::default(),
            queue: Calendar::default(),
            times: vec![0.0; n],
            partners: vec![NIL; n],
            sigma2: 4.0 * s.r * s.r,
            events: EventCounts::default(),
            epoch: 0,
            rebuilt: 0,
            rate: 0.0,
            sorted_at: 0,
            s,
        }
    }

    #[inline]
    fn at(&self, i: usize, now: f64) -> (f64, f64) {
        let d = &self.d[i];
        let dt = now - d.t;
        (d.x + d.vx * dt, d.y + d.vy * dt)
    }

    /// Move disc `i`'s stored position and clock to `now`.
    #[inline]
    fn advance(&mut self, i: usize, now: f64) {
        let (x, y) = self.at(i, now);
        let d = &mut self.d[i];
        (d.x, d.y, d.t) = (x, y, now);
    }

    fn cell_index(&self, i: usize) -> usize {
        self.d[i].cy as usize * self.grid.dim + self.d[i].cx as usize
    }

    fn link(&mut self, i: usize) {
        let c = self.cell_index(i);
        self.d[i].next = self.head[c];
        self.head[c] = i as u32;
    }

    /// Take disc `i` out of its cell's list: a walk, but a cell holds a few discs at most
    /// (it is about a diameter wide), and a back link would cost a cache line per disc.
    fn unlink(&mut self, i: usize) {
        let c = self.cell_index(i);
        let nx = self.d[i].next;
        if self.head[c] == i as u32 {
            self.head[c] = nx;
            return;
        }
        let mut k = self.head[c] as usize;
        while self.d[k].next != i as u32 {
            k = self.d[k].next as usize;
        }
        self.d[k].next = nx;
    }

    /// The start of a run at step `epoch` from the scene's state: the discs sorted by cell
    /// (the grid's counting sort, stable in id; cells clamp a disc that rounding left a hair
    /// outside the box), every clock at 0, every event predicted.
    fn start(&mut self, epoch: u64) {
        let n = self.s.n();
        (self.epoch, self.rebuilt) = (epoch, epoch);
        self.bins.rebuild(&self.grid, &self.s.x, &self.s.y);
        for k in 0..n {
            let i = self.bins.order[k] as usize;
            self.id[k] = i as u32;
            self.d[k] = Disc {
                x: self.s.x[i],
                y: self.s.y[i],
                vx: self.s.vx[i],
                vy: self.s.vy[i],
                t: 0.0,
                count: 0,
                next: NIL,
                cx: self.grid.coord(self.s.x[i]) as u16,
                cy: self.grid.coord(self.s.y[i]) as u16,
                ..Disc::default()
            };
        }
        self.relink();
        for k in 0..n {
            self.times[k] = self.predict(k, 0.0);
            self.partners[k] = self.partner_of(k);
        }
        self.rebuild_queue();
    }

    /// Every cell's list made afresh from the discs' cells; linked at the head in falling
    /// order, so every list runs in rising order.
    fn relink(&mut self) {
        self.head.fill(NIL);
        for k in (0..self.d.len()).rev() {
            self.link(k);
        }
    }

    /// The queue made afresh from `times` and `partners`, sized by the insertions since the
    /// last rebuild.
    fn rebuild_queue(&mut self) {
        let steps = self.epoch.saturating_sub(self.rebuilt);
        if steps > 0 {
            self.rate = self.queue.inserted() as f64 / steps as f64;
        }
        self.rebuilt = self.epoch;
        self.queue
            .rebuild(&self.times, &self.partners, &self.id, self.rate);
    }

    /// The discs put in the order of their cells (ids breaking ties), with every index that
    /// names a disc (partners, the queue's entries) carried over; the cells' lists are made
    /// afresh.
    fn reorder(&mut self) {
        let n = self.d.len();
        let mut cells = vec![0u32; n];
        for k in 0..n {
            cells[self.id[k] as usize] = self.cell_index(k) as u32;
        }
        self.bins.rebuild_cells(self.grid.cells(), &cells);
        // Where each id's disc is now, then where each disc goes.
        let mut at = vec![0u32; n];
        for k in 0..n {
            at[self.id[k] as usize] = k as u32;
        }
        let mut to = vec![0u32; n];
        for (m, &i) in self.bins.order.iter().enumerate() {
            to[at[i as usize] as usize] = m as u32;
        }
        let old = self.d.clone();
        for k in 0..n {
            let m = to[k] as usize;
            let mut d = old[k];
            if d.kind == Kind::Pair {
                d.partner = to[d.partner as usize];
            }
            self.d[m] = d;
            self.id[m] = self.bins.order[m];
        }
        self.relink();
        self.queue.renumber(&to, &self.id);
    }

    /// Every disc's pending event from the queue into `times` and `partners`, its time less
    /// `shift` (infinite: none).
    fn collect_pending(&mut self, shift: f64) {
        self.times.fill(f64::INFINITY);
        self.partners.fill(NIL);
        for (k, t, w) in self.queue.pending() {
            self.times[k] = t - shift;
            self.partners[k] = w;
        }
    }

    /// Move the time origin to step `epoch` (every event before it has run): each time less
    /// the whole steps between, exactly (the module documentation says why). The discs are
    /// sorted by cell again once they have crossed about a cell each since the last sort,
    /// and the queue is sized afresh when its buckets are far from the rate of insertions.
    fn shift(&mut self, epoch: u64) {
        let w = (epoch - self.epoch) as f64;
        // Every clock is at or before `w`: each disc is advanced there, its clock then 0.
        for k in 0..self.d.len() {
            self.advance(k, w);
            self.d[k].t = 0.0;
        }
        self.queue.shift(w);
        self.epoch = epoch;
        let n = self.d.len() as u64;
        if self.events.cells - self.sorted_at >= n {
            self.sorted_at = self.events.cells;
            self.reorder();
        }
        let rate = self.queue.inserted() as f64 / (epoch - self.rebuilt).max(1) as f64;
        if self.queue.wants_rebuild(rate) {
            self.collect_pending(0.0);
            self.rebuild_queue();
        }
    }

    /// The state at `now` into the scene, in id order; the engine's own is left as it is.
    fn read_state(&mut self, now: f64) {
        for k in 0..self.d.len() {
            let (x, y) = self.at(k, now);
            let (i, d) = (self.id[k] as usize, &self.d[k]);
            (self.s.x[i], self.s.y[i], self.s.vx[i], self.s.vy[i]) = (x, y, d.vx, d.vy);
        }
    }

    /// The engine's state, as a checkpoint holds it.
    fn saved(&mut self) -> ExactState {
        self.collect_pending(0.0);
        let mut discs = vec![ExactDisc::default(); self.d.len()];
        for (k, d) in self.d.iter().enumerate() {
            let partner = if d.kind == Kind::Pair {
                self.id[d.partner as usize]
            } else {
                NIL
            };
            discs[self.id[k] as usize] = ExactDisc {
                x: d.x,
                y: d.y,
                vx: d.vx,
                vy: d.vy,
                t: d.t,
                time: self.times[k],
                count: d.count,
                kind: d.kind as u8,
                partner,
                pcount: d.pcount,
                cx: d.cx,
                cy: d.cy,
            };
        }
        ExactState {
            epoch: self.epoch,
            counts: self.events.to_array(),
            rate: self.rate,
            discs,
        }
    }

    /// The engine's state from a checkpoint written after step `step`; an error says what
    /// does not fit this scene.
    fn restore(&mut self, st: &ExactState, step: u64) -> Result<()> {
        let n = self.d.len();
        let bad = |what: String| Error::Usage(format!("the exact engine's checkpoint: {what}"));
        if st.discs.len() != n || st.epoch > step {
            return Err(bad(format!(
                "{} discs from epoch {}, for a scene of {n} after step {step}",
                st.discs.len(),
                st.epoch
            )));
        }
        let now = (step - st.epoch) as f64;
        let m = self.grid.dim;
        let mut cells = vec![0u32; n];
        for (i, e) in st.discs.iter().enumerate() {
            let kind = Kind::ALL.get(e.kind as usize).copied();
            let partner_ok =
                kind != Some(Kind::Pair) || (e.partner as usize) < n && e.partner as usize != i;
            let ok = (e.cx as usize) < m
                && (e.cy as usize) < m
                && e.t <= now
                && e.time >= now
                && partner_ok
                && kind.is_some_and(|k| (k == Kind::None) == (e.time == f64::INFINITY));
            if !ok {
                return Err(bad(format!(
                    "disc {i}'s cell, clock or pending event does not fit this scene's grid \
                     ({m} x {m} cells) after step {step}"
                )));
            }
            cells[i] = e.cy as u32 * m as u32 + e.cx as u32;
        }
        self.bins.rebuild_cells(self.grid.cells(), &cells);
        let mut at = vec![0u32; n];
        for (k, &i) in self.bins.order.iter().enumerate() {
            at[i as usize] = k as u32;
        }
        for k in 0..n {
            let i = self.bins.order[k] as usize;
            let e = &st.discs[i];
            let kind = Kind::ALL[e.kind as usize];
            let partner = if kind == Kind::Pair {
                at[e.partner as usize]
            } else {
                NIL
            };
            self.id[k] = i as u32;
            self.d[k] = Disc {
                x: e.x,
                y: e.y,
                vx: e.vx,
                vy: e.vy,
                t: e.t,
                count: e.count,
                next: NIL,
                partner,
                pcount: e.pcount,
                cx: e.cx,
                cy: e.cy,
                kind,
            };
            self.times[k] = e.time;
            self.partners[k] = partner;
        }
        self.relink();
        self.events = EventCounts::from_array(st.counts);
        self.sorted_at = self.events.cells;
        (self.epoch, self.rebuilt, self.rate) = (st.epoch, step, st.rate);
        self.queue
            .rebuild(&self.times, &self.partners, &self.id, self.rate);
        Ok(())
    }

    /// Disc `i`'s earliest event from `now` on: records its kind and partner, returns its time.
    fn predict(&mut self, i: usize, now: f64) -> f64 {
        let (x, y) = self.at(i, now);
        let Disc { vx, vy, cx, cy, .. } = self.d[i];
        let (r, l) = (self.s.r, self.s.l);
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
                let dj = &self.d[ju];
                if ju != i {
                    tests += 1;
                    let dt = now - dj.t;
                    if let Some(dt) = predict::pair(
                        dj.x + dj.vx * dt - x,
                        dj.y + dj.vy * dt - y,
                        dj.vx - vx,
                        dj.vy - vy,
                        self.sigma2,
                        horizon,
                    ) {
                        let te = now + dt;
                        // Ties to the lower id, whatever the order of the lists.
                        if te < best
                            || (te == best
                                && kind == Kind::Pair
                                && self.id[ju] < self.id[partner as usize])
                        {
                            (best, kind, partner) = (te, Kind::Pair, j);
                            horizon = reach(best);
                        }
                    }
                }
                j = dj.next;
            }
        }
        self.events.pair_tests += tests;
        if kind == Kind::Pair {
            self.d[i].pcount = self.d[partner as usize].count;
            self.d[i].partner = partner;
        }
        self.d[i].kind = kind;
        best
    }

    /// The cells of the 3 x 3 around disc `i`: its rows and its columns.
    #[inline]
    fn around(&self, i: usize) -> (RangeInclusive<usize>, RangeInclusive<usize>) {
        let (cx, cy, m) = (self.d[i].cx as usize, self.d[i].cy as usize, self.grid.dim);
        (
            cy.saturating_sub(1)..=(cy + 1).min(m - 1),
            cx.saturating_sub(1)..=(cx + 1).min(m - 1),
        )
    }

    /// Ask for the lines of the list heads of the cells around disc `i`: each row's three
    /// heads are side by side, in one line or two.
    #[inline]
    fn warm_heads(&self, i: usize) {
        let (rows, cols) = self.around(i);
        let m = self.grid.dim;
        for ny in rows {
            prefetch(&self.head[ny * m + cols.start()]);
            prefetch(&self.head[ny * m + cols.end()]);
        }
    }

    /// Ask for the first disc of each cell around disc `i`, and hand each to `f`.
    #[inline(always)]
    fn warm_discs(&self, i: usize, mut f: impl FnMut(u32)) {
        let (rows, cols) = self.around(i);
        let m = self.grid.dim;
        for ny in rows {
            for &h in &self.head[ny * m + cols.start()..=ny * m + cols.end()] {
                if h != NIL {
                    prefetch(&self.d[h as usize]);
                    f(h);
                }
            }
        }
    }

    /// The partner of disc `i`'s pending event, if a collision (NIL if not): the queue's word.
    #[inline]
    fn partner_of(&self, i: usize) -> u32 {
        if self.d[i].kind == Kind::Pair {
            self.d[i].partner
        } else {
            NIL
        }
    }

    fn repredict(&mut self, i: usize, now: f64) {
        let t = self.predict(i, now);
        self.queue.set(i, t, self.partner_of(i));
    }

    /// Run the events of step `step`, those before `end` (the step's end from the epoch).
    fn step(&mut self, step: u64, end: f64, imp: &mut Impulses) -> Result<()> {
        let mut still = (0u64, f64::NEG_INFINITY);
        while let Some((i, now, partner)) = self.queue.take_before(end) {
            // Both discs of a collision are at random places in memory: ask for the partner's
            // line before the disc's own is read, so the two waits overlap.
            if partner != NIL {
                prefetch(&self.d[partner as usize]);
                self.queue.warm(partner as usize);
            }
            // The events to come are fetched in a pipeline, a stage an event: the discs of
            // the one after next, and the cell heads of the next (its discs came during the
            // last event). What an event's own handling then waits for is mostly in the
            // cache already.
            if let Some((a, with)) = self.queue.ahead(1) {
                prefetch(&self.d[a]);
                if with != NIL {
                    prefetch(&self.d[with as usize]);
                }
            }
            if let Some((a, with)) = self.queue.ahead(0) {
                self.warm_heads(a);
                if with != NIL {
                    self.warm_heads(with as usize);
                }
            }
            if now > still.1 {
                still = (0, now);
            } else {
                still.0 += 1;
                if still.0 > stuck_limit(self.s.n()) {
                    return Err(Error::TooDense(format!(
                        "exact engine, step {step}: {} events at time {} without time moving \
                         on (disc {}); the state is jammed",
                        still.0,
                        readable_time(self.epoch, now),
                        self.id[i]
                    )));
                }
            }
            let kind = self.d[i].kind;
            match kind {
                Kind::Pair => {
                    let j = self.d[i].partner as usize;
                    if self.d[j].count != self.d[i].pcount {
                        self.events.stale += 1;
                    } else {
                        // Both discs' predictions follow: their cells' lines are asked for
                        // together, then the discs those cells start with, so the two
                        // predictions' waits overlap instead of following one another.
                        self.warm_heads(i);
                        self.warm_heads(j);
                        self.warm_discs(i, |_| ());
                        self.warm_discs(j, |_| ());
                        self.collide(i, j, now, imp);
                        self.repredict(j, now);
                    }
                }
                Kind::WallX | Kind::WallY => {
                    self.advance(i, now);
                    let half = 0.5 * self.s.l;
                    let d = &mut self.d[i];
                    let (p, v) = if kind == Kind::WallX {
                        (d.x, &mut d.vx)
                    } else {
                        (d.y, &mut d.vy)
                    };
                    imp.wall_momentum += 2.0 * v.abs();
                    *v = if p < half { v.abs() } else { -v.abs() };
                    d.count = d.count.wrapping_add(1);
                    imp.wall_hits += 1;
                    self.events.walls += 1;
                }
                Kind::CellX | Kind::CellY => {
                    self.unlink(i);
                    let d = &mut self.d[i];
                    if kind == Kind::CellX {
                        d.cx = if d.vx > 0.0 { d.cx + 1 } else { d.cx - 1 };
                    } else {
                        d.cy = if d.vy > 0.0 { d.cy + 1 } else { d.cy - 1 };
                    }
                    self.link(i);
                    self.events.cells += 1;
                }
                Kind::None => unreachable!("a disc with no event has an infinite time"),
            }
            self.repredict(i, now);
        }
        Ok(())
    }

    /// The elastic collision of discs `i` and `j` at `now`.
    fn collide(&mut self, i: usize, j: usize, now: f64, imp: &mut Impulses) {
        self.advance(i, now);
        self.advance(j, now);
        let (a, b) = (self.d[i], self.d[j]);
        let (dx, dy) = (b.x - a.x, b.y - a.y);
        let dot = dx * (b.vx - a.vx) + dy * (b.vy - a.vy);
        // Approaching when predicted; rounding may have made a grazing pair part already.
        if dot < 0.0 {
            let d2 = dx * dx + dy * dy;
            let k = dot / d2;
            let (a, b) = (&mut self.d[i], k);
            a.vx += b * dx;
            a.vy += b * dy;
            let c = &mut self.d[j];
            c.vx -= k * dx;
            c.vy -= k * dy;
            // r_ij . dp_i with r_ij = r_i - r_j: -(d . k d) = -dot.
            imp.virial -= dot;
            imp.approach += -dot / d2.sqrt();
            imp.pair_hits += 1;
            self.events.collisions += 1;
        }
        self.d[i].count = self.d[i].count.wrapping_add(1);
        self.d[j].count = self.d[j].count.wrapping_add(1);
    }
}

/// Why `s` cannot be run by the exact engine, if it cannot.
pub fn refusal(s: &Scene) -> Option<String> {
    crate::scenegen::gas::first_violation(s).map(|why| {
        format!(
            "the exact engine runs hard discs, and this scene is not a state of them: {why}. \
             Hard-disc scenes come from `collide gen --preset gas-N-ETA` (e.g. gas-10k-0.5; \
             `collide gen --list`)"
        )
    })
}

/// Events beyond which the exact engine refuses a run up front: at its 10^6 events a second,
/// ten days of work. Only the speeds of a scene can ask for that many (a disc of speed 1e300
/// in a box of 10 bounces 1e299 times a step), and such a run would look like a hang.
const EVENT_BUDGET: f64 = 1e12;

/// Why the exact engine will not run `steps` steps of `s`: its wall bounces alone, about
/// (|vx| + |vy|) / (L - 2r) a disc and step, would exceed [`EVENT_BUDGET`].
fn too_fast(s: &Scene, steps: u64) -> Option<String> {
    let span = s.l - 2.0 * s.r;
    let (mut sum, mut top, mut who) = (0.0f64, 0.0f64, 0);
    for i in 0..s.n() {
        let c = (s.vx[i].abs() + s.vy[i].abs()) / span;
        sum += c;
        if c > top {
            (top, who) = (c, i);
        }
    }
    let total = sum * steps as f64;
    (total > EVENT_BUDGET).then(|| {
        format!(
            "exact engine: these speeds ask for about {} wall bounces in {steps} step(s)              (disc {who} alone crosses the box {} times a step), more than the {:.0e} events              it takes on; a time-stepped engine (--engine pinned) runs this scene",
            readable_time(0, total),
            readable_time(0, top),
            EVENT_BUDGET
        )
    })
}

/// The time `now` steps after step `epoch`, for a message: a few significant digits, in
/// scientific notation where plain decimals would be long (a stop at 1e-90 into a run).
fn readable_time(epoch: u64, now: f64) -> String {
    let t = epoch as f64 + now;
    if t == 0.0 || (1e-3..1e9).contains(&t.abs()) {
        let s = format!("{t:.6}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        format!("{t:.3e}")
    }
}

impl Engine for ExactEngine {
    fn run(&mut self, s: &mut Scene, obs: &mut dyn StepObserver) -> Result<RunStats> {
        let first = self.start.first_step();
        let saved = self.start.resume().and_then(|r| r.exact.as_ref());
        if saved.is_none()
            && let Some(why) = refusal(s)
        {
            return Err(Error::Usage(why));
        }
        let steps = s.steps;
        if let Some(why) = too_fast(s, (steps + 1).saturating_sub(first)) {
            return Err(Error::TooDense(why));
        }
        let mut sim = Sim::new(s);
        match saved {
            Some(st) => sim.restore(st, first - 1)?,
            None => sim.start(first - 1),
        }
        // The state counts every event since step 1; the run reports its own.
        let before = sim.events.to_array();
        for step in first..=steps {
            if step - 1 - sim.epoch >= EPOCH {
                sim.shift(step - 1);
            }
            let end = (step - sim.epoch) as f64;
            let mut imp = Impulses {
                measured: true,
                ..Impulses::default()
            };
            sim.step(step, end, &mut imp)?;
            let plan = self.cfg.checkpoint.as_ref().filter(|p| p.due(step));
            if obs.needs_state() || step == steps || plan.is_some() {
                sim.read_state(end);
            }
            let info = StepInfo {
                step,
                passes: 0,
                collisions: imp.pair_hits + imp.wall_hits,
                impulses: imp,
                rebinned: true,
                ..StepInfo::default()
            };
            obs.after_step(sim.s, &info)?;
            if let Some(plan) = plan {
                let state = sim.saved();
                crate::format::checkpoint::write_exact_checkpoint(
                    &plan.path,
                    sim.s,
                    step,
                    self.cfg.tolerance,
                    &state,
                )?;
                if crate::interrupt::requested() {
                    return Err(super::schedule::checkpoint_done(plan, step));
                }
            }
        }
        let mut ran = sim.events.to_array();
        for (r, b) in ran.iter_mut().zip(before) {
            *r -= b;
        }
        Ok(RunStats {
            events: Some(EventCounts::from_array(ran)),
            ..RunStats::default()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenegen::gas::{GasParams, Speeds, generate};

    /// The move of the time origin rounds no time and changes no observed state: the state
    /// read at the move's instant before it is the state read at time 0 after it, bit for
    /// bit, and every pending event keeps its time less the steps moved, exactly. On a slow
    /// gas, where most discs have had no event since long before the move, and a fast one.
    #[test]
    fn the_origin_moves_without_rounding_a_time() {
        for kt in [1e-6, 4.0] {
            let mut s = generate(&GasParams {
                n: 400,
                eta: 0.3,
                kt: Some(kt),
                steps: 40,
                seed: 5,
                speeds: Speeds::Maxwell,
            })
            .unwrap();
            let mut sim = Sim::new(&mut s);
            sim.start(0);
            let mut imp = Impulses::default();
            for step in 1..=EPOCH {
                sim.step(step, step as f64, &mut imp).unwrap();
            }
            let w = EPOCH as f64;
            sim.read_state(w);
            let before = (sim.s.x.clone(), sim.s.y.clone(), sim.s.vx.clone());
            let mut pending: Vec<(u32, u64)> = sim
                .queue
                .pending()
                .into_iter()
                .map(|(k, t, _)| (sim.id[k], (t - w).to_bits()))
                .collect();
            let stale_clocks = sim.d.iter().filter(|d| d.t < w / 2.0).count();
            sim.shift(EPOCH);
            sim.read_state(0.0);
            let after = (sim.s.x.clone(), sim.s.y.clone(), sim.s.vx.clone());
            let same =
                |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(p, q)| p.to_bits() == q.to_bits());
            assert!(
                same(&before.0, &after.0) && same(&before.1, &after.1) && same(&before.2, &after.2)
            );
            let mut now: Vec<(u32, u64)> = sim
                .queue
                .pending()
                .into_iter()
                .map(|(k, t, _)| (sim.id[k], t.to_bits()))
                .collect();
            pending.sort_unstable();
            now.sort_unstable();
            assert_eq!(pending, now, "kT {kt}: the pending events' times");
            // Every clock was at or before the new origin, and is moved to it.
            assert!(sim.d.iter().all(|d| d.t == 0.0));
            if kt < 1e-3 {
                assert!(
                    stale_clocks > 100,
                    "the slow gas has old clocks: {stale_clocks}"
                );
            }
            // And the run goes on from there.
            sim.step(EPOCH + 1, 1.0, &mut imp).unwrap();
        }
    }

    #[test]
    fn times_are_written_readably() {
        assert_eq!(readable_time(3, 0.5), "3.5");
        assert_eq!(readable_time(0, 0.0), "0");
        assert_eq!(readable_time(0, 1.18e-298), "1.180e-298");
        assert_eq!(readable_time(0, 1e12), "1.000e12");
    }
}
