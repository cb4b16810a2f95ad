//! The exact engine's whole-state operations, all run by the lead while the team waits: the
//! start, the moves of the time origin and the new orders of the discs, the queues' rebuilds,
//! the state read for the observers, and checkpoints.

use super::space::Hand;
use super::{Disc, EventCounts, Kind, NIL};
use crate::error::{Error, Result};
use crate::geometry::grid::Bins;
use crate::physics::scene::Scene;
use crate::state::start::{ExactDisc, ExactState};

/// The lead's side of the engine: the scene the state is read into, and the clocks and
/// counts of the state's upkeep.
pub(super) struct Sim<'s, 'a> {
    pub s: &'s mut Scene,
    /// The lead's hand of the space: its phases are the lead's (the team waits).
    pub sp: Hand<'s, 'a>,
    bins: Bins,
    /// Whether `bins` holds the scene's discs as they are now (binned on the engine's grid
    /// for the check of the scene, which the start then need not repeat).
    binned: bool,
    /// The step at time 0.
    pub epoch: u64,
    /// The step at which the queues were last rebuilt, and the insertions per unit of time
    /// before (their buckets' width follows them).
    rebuilt: u64,
    rate: f64,
    /// The insertions counted at the last rebuild ([`Sim::insertions`]).
    inserted_at: u64,
    /// The cell crossings counted when the discs were last sorted by cell.
    sorted_at: u64,
}

/// The scene by id and its discs by cell (the grid's counting sort, stable in id), read by
/// every worker at a start on the team while no one writes them.
pub(super) struct Layout<'a> {
    pub x: &'a [f64],
    pub y: &'a [f64],
    pub vx: &'a [f64],
    pub vy: &'a [f64],
    /// `cells + 1` offsets into `order`.
    pub start: &'a [u32],
    /// Disc ids, by cell.
    pub order: &'a [u32],
}

impl Layout<'_> {
    /// The discs of cell rows `rows`, as indices of the engine's order.
    pub fn discs_of(&self, dim: usize, rows: &std::ops::Range<usize>) -> std::ops::Range<usize> {
        self.start[rows.start * dim] as usize..self.start[rows.end * dim] as usize
    }
}

/// The discs of cell rows `rows` laid out (the sorted order's, each clock at 0) and those
/// rows' cell lists linked, in rising order: everything of a start that a row's discs and
/// cells hold before any event is predicted, and nothing of any other row. Cells clamp a
/// disc that rounding left a hair outside the box, as the binning did.
pub(super) fn lay_out_rows(sp: Hand, lay: &Layout, rows: std::ops::Range<usize>) {
    let dim = sp.grid.dim;
    let discs = lay.discs_of(dim, &rows);
    for k in discs.clone() {
        let i = lay.order[k] as usize;
        sp.set_id(k, i as u32);
        let (cx, cy) = (sp.grid.coord(lay.x[i]), sp.grid.coord(lay.y[i]));
        sp.put(
            k,
            Disc {
                x: lay.x[i],
                y: lay.y[i],
                vx: lay.vx[i],
                vy: lay.vy[i],
                t: 0.0,
                count: 0,
                next: NIL,
                cx: cx as u16,
                cy: cy as u16,
                ..Disc::default()
            },
        );
        sp.set_home(k, sp.row_region[cy] as usize);
    }
    link_cells(sp, rows.start * dim..rows.end * dim, discs);
}

/// The lists of cells `cells` made afresh from the cells of discs `discs` (all the discs in
/// those cells); linked at the head in falling order, so every list runs in rising order.
fn link_cells(sp: Hand, cells: std::ops::Range<usize>, discs: std::ops::Range<usize>) {
    for c in cells {
        sp.set_head(c, NIL);
    }
    for k in discs.rev() {
        sp.link(k);
    }
}

impl<'s, 'a> Sim<'s, 'a> {
    /// The lead's side over `s`, with `bins` the scene's discs binned on the space's grid
    /// if they were (empty otherwise).
    pub fn new(s: &'s mut Scene, sp: Hand<'s, 'a>, bins: Option<Bins>) -> Self {
        Sim {
            s,
            sp,
            binned: bins.is_some(),
            bins: bins.unwrap_or_default(),
            epoch: 0,
            rebuilt: 0,
            rate: 0.0,
            inserted_at: 0,
            sorted_at: 0,
        }
    }

    /// The lead's tally (the border events, and the predictions of the start).
    ///
    /// # Safety
    /// Between steps (the lead's alone), with no other reference to it in use.
    #[allow(clippy::mut_from_ref)]
    unsafe fn lead_tally(&self) -> &mut super::space::Tally {
        // SAFETY: the function's contract.
        unsafe { self.sp.tally(self.sp.regions) }
    }

    /// Every event so far, summed over the regions and the lead.
    pub fn total(&self) -> EventCounts {
        let mut sum = [0u64; 5];
        for k in 0..=self.sp.regions {
            // SAFETY: between steps, the lead's; the reference lives for the read only.
            let counts = unsafe { self.sp.tally(k) }.events.to_array();
            for (a, b) in sum.iter_mut().zip(counts) {
                *a += b;
            }
        }
        EventCounts::from_array(sum)
    }

    /// The start of a run at step `epoch` from the scene's state: the discs sorted by cell
    /// (the grid's counting sort, stable in id; cells clamp a disc that rounding left a hair
    /// outside the box), every clock at 0, every event predicted.
    pub fn start(&mut self, epoch: u64) {
        self.lay_out(epoch);
        let sp = self.sp;
        for k in 0..sp.n {
            // SAFETY: the start, the lead's alone; predictions touch no tally but the one
            // they are given.
            let t = sp.predict(k, 0.0, unsafe { self.lead_tally() });
            sp.record(k, t, sp.partner_of(k));
        }
        self.rebuild_queues();
    }

    /// The first part of a start: the discs sorted by cell, in their cells' lists, every
    /// clock at 0; no event predicted yet.
    pub fn lay_out(&mut self, epoch: u64) {
        self.bin(epoch);
        lay_out_rows(self.sp, &self.layout(), 0..self.sp.grid.dim);
    }

    /// The start's sort by cell, at step `epoch`: the scene binned on the space's grid
    /// (unless it was, for the check of the scene).
    pub fn bin(&mut self, epoch: u64) {
        (self.epoch, self.rebuilt) = (epoch, epoch);
        if !std::mem::take(&mut self.binned) {
            self.bins.rebuild(&self.sp.grid, &self.s.x, &self.s.y);
        }
    }

    /// What a start lays out: the scene and its discs by cell ([`Sim::bin`] first).
    pub fn layout(&self) -> Layout<'_> {
        Layout {
            x: &self.s.x,
            y: &self.s.y,
            vx: &self.s.vx,
            vy: &self.s.vy,
            start: &self.bins.start,
            order: &self.bins.order,
        }
    }

    /// The start's upkeep once the team has predicted every event and filled the queues
    /// (`team.rs`).
    pub fn started(&mut self) {
        (self.rebuilt, self.inserted_at) = (self.epoch, self.insertions());
    }

    /// Every cell's list made afresh from the discs' cells ([`link_cells`]).
    fn relink(&mut self) {
        link_cells(self.sp, 0..self.sp.grid.cells(), 0..self.sp.n);
    }

    /// The predictions put in the queues so far, as the counts tell them (every event
    /// predicts its disc again, a collision its partner too): the same at any split into
    /// regions, unlike the queues' own counts, which include the events rolled back.
    fn insertions(&self) -> u64 {
        let e = self.total();
        2 * e.collisions + e.walls + e.cells + e.stale
    }

    /// The queues made afresh from the recorded pending events, sized by the insertions
    /// since the last rebuild.
    fn rebuild_queues(&mut self) {
        let steps = self.epoch.saturating_sub(self.rebuilt);
        let inserted = self.insertions();
        if steps > 0 {
            self.rate = (inserted - self.inserted_at) as f64 / steps as f64;
        }
        (self.rebuilt, self.inserted_at) = (self.epoch, inserted);
        self.fill_queues();
    }

    /// The insertions a region's queue is sized for, per unit of time.
    pub fn queue_rate(&self) -> f64 {
        if self.rate > 0.0 {
            self.rate / self.sp.regions as f64
        } else {
            4.0 * self.sp.n as f64 / self.sp.regions as f64
        }
    }

    /// Each region's queue made afresh from its discs' recorded pending events.
    fn fill_queues(&self) {
        self.sp
            .fill_queues(0..self.sp.regions, 0..self.sp.n, self.queue_rate());
    }

    /// The discs put in the order of their cells (ids breaking ties), with every index that
    /// names a disc (partners, the queues' entries, the records) carried over; the cells'
    /// lists are made afresh.
    fn reorder(&mut self) {
        let (sp, n) = (self.sp, self.sp.n);
        let mut cells = vec![0u32; n];
        for k in 0..n {
            cells[sp.id(k) as usize] = sp.cell_index(k) as u32;
        }
        self.bins.rebuild_cells(sp.grid.cells(), &cells);
        // Where each id's disc is now, then where each disc goes.
        let mut at = vec![0u32; n];
        for k in 0..n {
            at[sp.id(k) as usize] = k as u32;
        }
        let mut to = vec![0u32; n];
        for (m, &i) in self.bins.order.iter().enumerate() {
            to[at[i as usize] as usize] = m as u32;
        }
        let old: Vec<(Disc, usize, (f64, u32))> = (0..n)
            .map(|k| (sp.d(k), sp.home(k), sp.pending_of(k)))
            .collect();
        for (k, &(mut d, home, (t, w))) in old.iter().enumerate() {
            let m = to[k] as usize;
            if d.kind == Kind::Pair {
                d.partner = to[d.partner as usize];
            }
            sp.put(m, d);
            sp.set_home(m, home);
            sp.record(m, t, if w == NIL { NIL } else { to[w as usize] });
            sp.set_id(m, self.bins.order[m]);
        }
        self.relink();
        let ids: Vec<u32> = (0..n).map(|k| sp.id(k)).collect();
        for r in 0..sp.regions {
            // SAFETY: between steps, the lead's; used for this call only.
            unsafe { sp.queue(r) }.renumber(&to, &ids);
        }
    }

    /// Every disc's pending event in the records. With several regions they are kept as
    /// the events go; with one they are collected from the queue.
    fn collect_pending(&mut self) {
        let sp = self.sp;
        if sp.live {
            return;
        }
        for k in 0..sp.n {
            sp.record(k, f64::INFINITY, NIL);
        }
        for r in 0..sp.regions {
            // SAFETY: between steps, the lead's; the calendar is only read in this loop, which
            // writes records alone.
            for (k, t, w) in unsafe { sp.queue(r) }.pending() {
                sp.record(k, t, w);
            }
        }
    }

    /// Move the time origin to step `epoch` (every event before it has run): each time less
    /// the whole steps between, exactly (the module documentation of the engine says why).
    /// The discs are sorted by cell again once they have crossed about a cell each since the
    /// last sort, and the queues are sized afresh when their buckets are far from the rate
    /// of insertions.
    pub fn shift(&mut self, epoch: u64) {
        let sp = self.sp;
        let w = (epoch - self.epoch) as f64;
        // Every clock is at or before `w`: each disc is advanced there, its clock then 0.
        for k in 0..sp.n {
            sp.edit(k, |d| ((d.x, d.y), d.t) = (d.at(w), 0.0));
        }
        for r in 0..sp.regions {
            // SAFETY: between steps, the lead's; used for this call only.
            unsafe { sp.queue(r) }.shift(w);
        }
        if sp.live {
            // The records follow the queues' entries: their times less `w`, exactly.
            for k in 0..sp.n {
                let (t, word) = sp.pending_of(k);
                sp.record(k, t - w, word);
            }
        }
        self.epoch = epoch;
        let cells = self.total().cells;
        if cells - self.sorted_at >= sp.n as u64 {
            self.sorted_at = cells;
            self.reorder();
        }
        let steps = (epoch - self.rebuilt).max(1) as f64;
        let rate = (self.insertions() - self.inserted_at) as f64 / steps;
        // SAFETY: between steps, the lead's; each reference lives for its call.
        let wants =
            (0..sp.regions).any(|r| unsafe { sp.queue(r) }.wants_rebuild(rate / sp.regions as f64));
        if wants {
            self.collect_pending();
            self.rebuild_queues();
        }
    }

    /// The state at `now` into the scene, in id order; the engine's own is left as it is.
    pub fn read_state(&mut self, now: f64) {
        let sp = self.sp;
        for k in 0..sp.n {
            let d = sp.d(k);
            let i = sp.id(k) as usize;
            ((self.s.x[i], self.s.y[i]), self.s.vx[i], self.s.vy[i]) = (d.at(now), d.vx, d.vy);
        }
    }

    /// The engine's state, as a checkpoint holds it.
    pub fn saved(&mut self) -> ExactState {
        let sp = self.sp;
        self.collect_pending();
        let mut discs = vec![ExactDisc::default(); sp.n];
        for k in 0..sp.n {
            let d = sp.d(k);
            let partner = if d.kind == Kind::Pair {
                sp.id(d.partner as usize)
            } else {
                NIL
            };
            discs[sp.id(k) as usize] = ExactDisc {
                x: d.x,
                y: d.y,
                vx: d.vx,
                vy: d.vy,
                t: d.t,
                time: sp.pending_of(k).0,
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
            counts: self.total().to_array(),
            rate: self.rate,
            discs,
        }
    }

    /// The engine's state from a checkpoint written after step `step`; an error says what
    /// does not fit this scene.
    pub fn restore(&mut self, st: &ExactState, step: u64) -> Result<()> {
        let (sp, n) = (self.sp, self.sp.n);
        let bad = |what: String| Error::Usage(format!("the exact engine's checkpoint: {what}"));
        if st.discs.len() != n || st.epoch > step {
            return Err(bad(format!(
                "{} discs from epoch {}, for a scene of {n} after step {step}",
                st.discs.len(),
                st.epoch
            )));
        }
        let now = (step - st.epoch) as f64;
        let m = sp.grid.dim;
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
        self.bins.rebuild_cells(sp.grid.cells(), &cells);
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
            sp.set_id(k, i as u32);
            sp.put(
                k,
                Disc {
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
                },
            );
            sp.set_home(k, sp.row_region[e.cy as usize] as usize);
            sp.record(k, e.time, partner);
        }
        self.relink();
        // The counts so far are the lead's: any split of them sums to the same.
        for k in 0..=sp.regions {
            // SAFETY: between steps, the lead's; used for this write only.
            unsafe { sp.tally(k) }.events = EventCounts::default();
        }
        // SAFETY: as above.
        unsafe { self.lead_tally() }.events = EventCounts::from_array(st.counts);
        self.sorted_at = st.counts[2];
        (self.epoch, self.rebuilt, self.rate) = (st.epoch, step, st.rate);
        self.inserted_at = self.insertions();
        self.fill_queues();
        Ok(())
    }
}

impl Hand<'_, '_> {
    /// The queues of `regions` made afresh, sized for `rate`, from the recorded pending events
    /// of their discs among `discs` (all of each region's: every disc, or a block's run of
    /// them at a start on the team).
    pub fn fill_queues(
        &self,
        regions: std::ops::Range<usize>,
        discs: std::ops::Range<usize>,
        rate: f64,
    ) {
        let ids: Vec<u32> = (0..self.n).map(|k| self.id(k)).collect();
        let mut times = vec![f64::INFINITY; self.n];
        let mut words = vec![NIL; self.n];
        for r in regions {
            for k in discs.clone() {
                (times[k], words[k]) = if self.home(k) == r {
                    self.pending_of(k)
                } else {
                    (f64::INFINITY, NIL)
                };
            }
            // SAFETY: the caller's regions (the lead's between steps, or a worker's own at a
            // start); used for this call only.
            unsafe { self.queue(r) }.rebuild(&times, &words, &ids, rate);
        }
    }
}
