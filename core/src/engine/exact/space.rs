//! The exact engine's state as its team shares it: the discs, the cells' lists, each disc's
//! region and pending event, one calendar a region, and each region's tally, all in vectors
//! the team reaches through views ([`Space`]).
//!
//! **Who touches what.** The box is cut into regions of whole cell rows
//! ([`crate::geometry::decompose::Strips`]). A row is a *border* row if the 3 x 3 cells around one of
//! its cells reach a row of another region. A disc belongs to the region of its cell's row
//! (`home`), and its pending event lies in that region's calendar. Work alternates between
//! two kinds of phase, separated by the team's barrier:
//!
//! - **regions' phase:** each region is run by one worker, and runs only *interior* events:
//!   events whose discs are in its own rows but not in a border row, and stay so
//!   ([`Space::border_event`] says which are not). Such an event writes only its region's
//!   non-border discs, the heads of its non-border rows, its calendar and tally, and the
//!   pending records of its discs; it reads only its region's discs (those of its border rows
//!   included, which no event of this phase writes) and `home`, `id`, which no one writes in
//!   this phase. So no two workers ever touch the same element, and no worker reads an
//!   element another writes.
//! - **the lead's phase:** the other workers wait at the barrier; the lead alone reads and
//!   writes everything (border events, roll-backs, the moves of the time origin, the
//!   observers' reads).
//!
//! The elements are reached only through a [`Hand`], which [`Space::hand`] gives out under
//! this contract (`unsafe`, once a thread and phase entry: a region's worker, the lead); the
//! accessors rest on it, so the engine's few hundred reads need not each repeat it.

use super::calendar::Calendar;
use super::sum::ExactSum;
use super::{Disc, EventCounts, NIL};
use crate::error::Error;
use crate::geometry::grid::Grid;
use crate::team::SharedSlice;
use crossbeam::utils::CachePadded;

/// The impulses of a region's events since the step began, summed exactly
/// ([`ExactSum`]), so that any split of the events between regions gives the same bits.
#[derive(Clone, Debug, Default)]
pub(super) struct Sums {
    pub virial: ExactSum,
    pub approach: ExactSum,
    pub wall: ExactSum,
    pub pair_hits: u64,
    pub wall_hits: u64,
}

impl Sums {
    /// The step's impulses, each sum rounded once.
    pub fn impulses(&self) -> crate::physics::model::Impulses {
        crate::physics::model::Impulses {
            measured: true,
            pair_hits: self.pair_hits,
            wall_hits: self.wall_hits,
            virial: self.virial.value(),
            wall_momentum: self.wall.value(),
            approach: self.approach.value(),
        }
    }

    /// Add `o` into these sums.
    pub fn merge(&mut self, o: &Sums) {
        self.virial.merge(&o.virial);
        self.approach.merge(&o.approach);
        self.wall.merge(&o.wall);
        self.pair_hits += o.pair_hits;
        self.wall_hits += o.wall_hits;
    }
}

/// What an event of a regions' phase changed, for its roll-back: the discs as they were,
/// the pending events they had, the counts before, and the impulses it added.
#[derive(Clone, Copy, Debug)]
pub(super) struct Undo {
    /// The disc whose event it was, and the event (its time and word).
    pub i: u32,
    pub time: f64,
    pub word: u32,
    pub di: Disc,
    /// The partner of a collision (NIL if none), as it was, and its pending event.
    pub j: u32,
    pub dj: Disc,
    pub jtime: f64,
    pub jword: u32,
    pub counts: EventCounts,
    /// The impulses added (virial, approach, wall momentum) and which hit was counted.
    pub terms: [f64; 3],
    pub pair_hit: bool,
    pub wall_hit: bool,
    /// Whether the event moved disc `i` to another cell.
    pub crossed: bool,
}

/// A region's counts and sums, the log of its events in the current regions' phase, and
/// where it stopped; one more tally holds the lead's border events.
#[derive(Debug, Default)]
pub(super) struct Tally {
    pub events: EventCounts,
    pub sums: Sums,
    /// Events in a row at one time, and that time: a jam guard.
    pub still: (u64, f64),
    pub log: Vec<Undo>,
    /// The (time, id) of the border event the region stopped at in this phase.
    pub stop: Option<(f64, u32)>,
    pub error: Option<Error>,
    /// Events rolled back, over the run.
    pub rolled_back: u64,
}

/// The vectors behind a [`Space`].
pub(super) struct Store {
    pub d: Vec<Disc>,
    pub id: Vec<u32>,
    pub head: Vec<u32>,
    pub home: Vec<u16>,
    /// Each disc's pending event as last set (time, word), side by side: a set writes one
    /// line, not two.
    pub pending: Vec<(f64, u32)>,
    /// Padded: each region's worker writes its calendar's and tally's counters at every
    /// event, and two of them in one cache line would make the workers take turns at it.
    pub queues: Vec<CachePadded<Calendar>>,
    pub tallies: Vec<CachePadded<Tally>>,
}

impl Store {
    /// Room for `n` discs on `cells` cells in `regions` regions.
    pub fn new(n: usize, cells: usize, regions: usize) -> Self {
        Store {
            d: super::huge(n),
            id: vec![0; n],
            head: vec![NIL; cells],
            home: vec![0; n],
            pending: vec![(f64::INFINITY, NIL); n],
            queues: (0..regions).map(|_| CachePadded::default()).collect(),
            tallies: (0..=regions).map(|_| CachePadded::default()).collect(),
        }
    }
}

/// Views of a [`Store`] shared by the team, and the geometry (see the module documentation).
pub(super) struct Space<'a> {
    d: SharedSlice<'a, Disc>,
    id: SharedSlice<'a, u32>,
    head: SharedSlice<'a, u32>,
    home: SharedSlice<'a, u16>,
    pending: SharedSlice<'a, (f64, u32)>,
    queues: SharedSlice<'a, CachePadded<Calendar>>,
    tallies: SharedSlice<'a, CachePadded<Tally>>,
    pub grid: Grid,
    pub r: f64,
    pub l: f64,
    pub sigma2: f64,
    /// Each cell row's region, and whether it is a border row.
    pub row_region: Vec<u16>,
    pub row_border: Vec<bool>,
    pub regions: usize,
    /// Whether regions' phases may roll back: then each disc's pending event is kept in
    /// `pending` as it changes, and events are logged. Off with one region.
    pub live: bool,
    pub n: usize,
}

/// The way to a [`Space`]'s elements for one thread in the phases it runs: the accessors of
/// the discs, lists, records, calendars and tallies, and the event code built on them
/// (`events.rs`). Made only by [`Space::hand`], whose contract they rest on; everything else
/// of the space (its geometry, the prefetches) it passes through.
#[derive(Clone, Copy)]
pub(super) struct Hand<'s, 'a> {
    sp: &'s Space<'a>,
}

impl<'a> std::ops::Deref for Hand<'_, 'a> {
    type Target = Space<'a>;

    fn deref(&self) -> &Space<'a> {
        self.sp
    }
}

impl<'a> Space<'a> {
    /// The hand of a thread of the team.
    ///
    /// # Safety
    /// The thread acts by the module documentation's rules in every phase it uses the hand in:
    /// in a regions' phase it is the one worker running its region, and touches through the
    /// hand only what that region's interior events may; in the lead's phase it is the lead,
    /// and every other worker waits at the barrier; a worker that is not the lead uses its
    /// hand in no lead's phase. It holds no reference an accessor gave (a disc, a calendar, a
    /// tally) past its next use of the same element.
    pub unsafe fn hand(&self) -> Hand<'_, 'a> {
        Hand { sp: self }
    }

    /// Views of `st` for a box of side `l` and discs of radius `r`, on `grid`, cut into the
    /// regions `rows` gives (each region's cell rows).
    pub fn new(
        st: &'a mut Store,
        grid: Grid,
        r: f64,
        l: f64,
        rows: &[std::ops::Range<usize>],
    ) -> Self {
        let regions = st.queues.len();
        let mut row_region = vec![0u16; grid.dim];
        for (k, range) in rows.iter().enumerate() {
            for row in range.clone() {
                row_region[row] = k as u16;
            }
        }
        let row_border = (0..grid.dim)
            .map(|y| {
                let other = |z: usize| row_region[z] != row_region[y];
                (y > 0 && other(y - 1)) || (y + 1 < grid.dim && other(y + 1))
            })
            .collect();
        Space {
            n: st.d.len(),
            d: SharedSlice::from_vec(&mut st.d),
            id: SharedSlice::from_vec(&mut st.id),
            head: SharedSlice::from_vec(&mut st.head),
            home: SharedSlice::from_vec(&mut st.home),
            pending: SharedSlice::from_vec(&mut st.pending),
            queues: SharedSlice::from_vec(&mut st.queues),
            tallies: SharedSlice::from_vec(&mut st.tallies),
            grid,
            r,
            l,
            sigma2: 4.0 * r * r,
            row_region,
            row_border,
            live: regions > 1,
            regions,
        }
    }

    /// Disc `i`.
    #[inline(always)]
    fn d(&self, i: usize) -> &Disc {
        // SAFETY: reached only through a `Hand` (`Space::hand`'s contract, the module
        // documentation): in a regions' phase, `i` is a disc of the caller's region, which no
        // other worker touches; in the lead's, only the lead runs.
        unsafe { self.d.at(i) }
    }

    /// Disc `i`, to change.
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    fn dm(&self, i: usize) -> &mut Disc {
        // SAFETY: as for `d`; in a regions' phase `i` is moreover not in a border row (an
        // interior event's disc), which only its own region reads. The callers hold no other
        // reference to disc `i` while this one is used.
        unsafe { self.d.at_mut(i) }
    }

    /// Disc `k`'s id (its index in the scene).
    #[inline(always)]
    fn id(&self, k: usize) -> u32 {
        // SAFETY: ids change only in the lead's phase (a new order of the discs).
        unsafe { self.id.get(k) }
    }

    /// Set disc `k`'s id (the lead's phase only).
    fn set_id(&self, k: usize, v: u32) {
        // SAFETY: called by the lead while the team waits.
        unsafe { self.id.set(k, v) }
    }

    /// The head of cell `c`'s list.
    #[inline(always)]
    fn head(&self, c: usize) -> u32 {
        // SAFETY: a regions' phase reads the heads of its own rows only, and writes those of
        // its non-border rows only (crossings between them).
        unsafe { self.head.get(c) }
    }

    /// Set the head of cell `c`'s list.
    #[inline(always)]
    fn set_head(&self, c: usize, v: u32) {
        // SAFETY: as for `head`.
        unsafe { self.head.set(c, v) }
    }

    /// Ask for the line of cell `c`'s head.
    #[inline(always)]
    pub fn warm_head(&self, c: usize) {
        super::prefetch_at(self.head.place(c));
    }

    /// Ask for the line of disc `k`: by address, for it may be another worker's (the partner
    /// of a collision the next border event will stop at).
    #[inline(always)]
    pub fn warm_disc(&self, k: usize) {
        super::prefetch_at(self.d.place(k));
    }

    /// Disc `k`'s region.
    #[inline(always)]
    fn home(&self, k: usize) -> usize {
        if self.regions == 1 {
            return 0;
        }
        // SAFETY: `home` is written in the lead's phase only.
        unsafe { self.home.get(k) as usize }
    }

    /// Set disc `k`'s region (the lead's phase only).
    fn set_home(&self, k: usize, r: usize) {
        // SAFETY: called by the lead while the team waits.
        unsafe { self.home.set(k, r as u16) }
    }

    /// Disc `k`'s pending event as last set (time, word), while `live`.
    #[inline]
    fn pending_of(&self, k: usize) -> (f64, u32) {
        // SAFETY: disc `k`'s records are written with its events, by whoever may run them.
        unsafe { self.pending.get(k) }
    }

    /// Record disc `k`'s pending event (time, word).
    #[inline]
    fn record(&self, k: usize, t: f64, w: u32) {
        // SAFETY: as for `pending_of`.
        unsafe { self.pending.set(k, (t, w)) }
    }

    /// Ask for the lines of disc `k`'s region and pending record, which the regions' loop
    /// reads and writes at its events (none with one region).
    #[inline(always)]
    pub fn warm_records(&self, k: usize) {
        if self.live {
            super::prefetch_at(self.home.place(k));
            super::prefetch_at(self.pending.place(k));
        }
    }

    /// Region `r`'s calendar.
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    fn queue(&self, r: usize) -> &mut Calendar {
        // SAFETY: a regions' phase uses its own region's calendar only, the lead's phase any;
        // the callers use one calendar reference at a time.
        unsafe { self.queues.at_mut(r) }
    }

    /// Tally `k` (regions `0..regions`, then the lead's).
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    fn tally(&self, k: usize) -> &mut Tally {
        // SAFETY: a region's tally is used by the worker running the region in a regions'
        // phase, and by the lead in its own phase; the lead's tally by the lead alone.
        unsafe { self.tallies.at_mut(k) }
    }

    /// Give disc `k` the pending event (time `t`, word `w`), in its region's calendar (the
    /// region of its row, which is `home` but in a line the event has just read).
    #[inline]
    fn set(&self, k: usize, t: f64, w: u32) {
        let r = if self.regions == 1 {
            0
        } else {
            self.row_region[self.d(k).cy as usize] as usize
        };
        debug_assert_eq!(r, self.home(k));
        self.queue(r).set(k, t, w);
        if self.live {
            self.record(k, t, w);
        }
    }
}

/// The accessors: safe, as the hand's making ([`Space::hand`]) took on their contract.
impl Hand<'_, '_> {
    /// Disc `i`.
    #[inline(always)]
    pub fn d(&self, i: usize) -> &Disc {
        self.sp.d(i)
    }

    /// Disc `i`, to change.
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    pub fn dm(&self, i: usize) -> &mut Disc {
        self.sp.dm(i)
    }

    /// Disc `k`'s id (its index in the scene).
    #[inline(always)]
    pub fn id(&self, k: usize) -> u32 {
        self.sp.id(k)
    }

    /// Set disc `k`'s id (the lead's phase only).
    pub fn set_id(&self, k: usize, v: u32) {
        self.sp.set_id(k, v)
    }

    /// The head of cell `c`'s list.
    #[inline(always)]
    pub fn head(&self, c: usize) -> u32 {
        self.sp.head(c)
    }

    /// Set the head of cell `c`'s list.
    #[inline(always)]
    pub fn set_head(&self, c: usize, v: u32) {
        self.sp.set_head(c, v)
    }

    /// Disc `k`'s region.
    #[inline(always)]
    pub fn home(&self, k: usize) -> usize {
        self.sp.home(k)
    }

    /// Set disc `k`'s region (the lead's phase only).
    pub fn set_home(&self, k: usize, r: usize) {
        self.sp.set_home(k, r)
    }

    /// Disc `k`'s pending event as last set (time, word), while `live`.
    #[inline]
    pub fn pending_of(&self, k: usize) -> (f64, u32) {
        self.sp.pending_of(k)
    }

    /// Record disc `k`'s pending event (time, word).
    #[inline]
    pub fn record(&self, k: usize, t: f64, w: u32) {
        self.sp.record(k, t, w)
    }

    /// Region `r`'s calendar.
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    pub fn queue(&self, r: usize) -> &mut Calendar {
        self.sp.queue(r)
    }

    /// Tally `k` (regions `0..regions`, then the lead's).
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    pub fn tally(&self, k: usize) -> &mut Tally {
        self.sp.tally(k)
    }

    /// Give disc `k` the pending event (time `t`, word `w`), in its region's calendar.
    #[inline]
    pub fn set(&self, k: usize, t: f64, w: u32) {
        self.sp.set(k, t, w)
    }
}
