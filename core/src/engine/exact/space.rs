//! The exact engine's state as its team shares it: the discs, the cells' lists, each disc's
//! region and pending event, one calendar a region, each region's tally and each block's log,
//! all in vectors the team reaches through views ([`Space`]).
//!
//! **Who touches what.** The box is cut into regions of whole cell rows
//! ([`crate::geometry::decompose::Strips`]), and each worker of a team runs a *block* of
//! neighbouring regions (`neighbours.rs`). A disc belongs to the region of its cell's row
//! (`home`), and its pending event lies in that region's calendar. A block's elements are its
//! rows' discs and cell heads, its regions' calendars and tallies, those discs' pending records
//! and the block's log. Every block has a lock (`neighbours.rs`), held by its own worker while
//! it runs its events, and taken by a neighbour that runs an event across their border or
//! takes back what the block ran ahead: **a thread touches a block's elements only while it
//! holds the block's lock**, whose acquisition (Acquire) sees every write of the holder
//! before (Release). Outside the steps, the lead alone touches everything while the team
//! waits at the barrier (the start, the moves of the time origin, the observers' reads,
//! checkpoints). Two elements are read without a lock: `id`, written by the lead alone
//! between steps, and `home`, atomic, which a worker reads of another block's disc only to
//! learn whose lock to take (and reads again once it holds it).
//!
//! The elements are reached only through a [`Hand`], which [`Space::hand`] gives out under
//! this contract (`unsafe`, once a thread: each worker, the lead); the accessors rest on it,
//! so the engine's few hundred reads need not each repeat it. Discs, ids, heads and records
//! are read and written by value, so no two references to one of them can exist; the
//! calendars, tallies and logs are reached by `&mut`, through `unsafe` accessors whose
//! callers say why no other reference to the same element is in use.

use super::calendar::Calendar;
use super::sum::ExactSum;
use super::{Disc, EventCounts};
use crate::error::Error;
use crate::geometry::grid::Grid;
use crate::team::SharedSlice;
use crossbeam::utils::CachePadded;
use std::sync::atomic::{AtomicU16, Ordering};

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

/// A disc's next event as found, before it is given to the disc (`Hand::find`).
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Found {
    pub t: f64,
    pub partner: u32,
    pub pcount: u32,
    pub kind: super::Kind,
}

/// The most blocks one event touches (`neighbours.rs`): the rows of its disc, of a crossing's
/// new row and of a partner's, one either side (at most five rows with blocks of one row), and
/// the partner's block.
pub(super) const TOUCH: usize = 8;

/// What an event changed, for its roll-back: the discs as they were, the pending events they
/// had, the counts before, and the impulses it added.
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
    /// On a team (`neighbours.rs`): a border event's number over the step (0 for an interior
    /// event), and the blocks whose logs hold it (`n` of them: its own block first).
    pub seq: u64,
    pub with: [u16; TOUCH],
    pub n: u8,
}

/// A region's counts and sums; one more tally holds the lead's (the predictions of a start).
#[derive(Debug, Default)]
pub(super) struct Tally {
    pub events: EventCounts,
    pub sums: Sums,
    /// Events in a row at one time, and that time: a jam guard.
    pub still: (u64, f64),
    pub error: Option<Error>,
    /// Events rolled back, over the run.
    pub rolled_back: u64,
}

/// The vectors behind a [`Space`].
pub(super) struct Store {
    pub d: super::pages::Pages<Disc>,
    pub id: Vec<u32>,
    pub head: Vec<u32>,
    pub home: Vec<AtomicU16>,
    /// Each disc's pending event as last set (time, word), side by side: a set writes one
    /// line, not two.
    pub pending: Vec<(f64, u32)>,
    /// Padded: each region's worker writes its calendar's and tally's counters at every
    /// event, and two of them in one cache line would make the workers take turns at it.
    pub queues: Vec<CachePadded<Calendar>>,
    pub tallies: Vec<CachePadded<Tally>>,
    /// Each disc's event found at a start on the team, before it is given to the disc.
    pub found: Vec<Found>,
    /// Each worker's block's log of the events it may still take back.
    pub logs: Vec<CachePadded<std::collections::VecDeque<Undo>>>,
}

impl Store {
    /// Room for `n` discs on `cells` cells in `regions` regions run by `workers` workers.
    pub fn new(n: usize, cells: usize, regions: usize, workers: usize) -> Self {
        // Every disc's id, cell, home and pending record, every cell's head and every start
        // record is written by a start (the lay-out, its predictions) or a restore before
        // anything reads it: zero bytes until then, touched first by the worker that
        // writes them.
        use super::zeroed;
        // SAFETY: all-zero bytes are a valid u32.
        let head = unsafe { zeroed(cells) };
        // SAFETY: an `AtomicU16` has the bytes of a u16.
        let home = unsafe { zeroed(n) };
        // SAFETY: all-zero bytes are a valid f64 and u32.
        let pending = unsafe { zeroed(n) };
        let found = if workers > 1 && regions > 1 {
            // SAFETY: a `Found`'s fields are numbers and a `Kind`, whose `None` is 0
            // (`repr(u8)`).
            unsafe { zeroed(n) }
        } else {
            Vec::new()
        };
        Store {
            // SAFETY: every field of a disc is a number or a `Kind`, whose `None` is 0
            // (`repr(u8)`); a start or a restore lays every disc out before it is read.
            d: unsafe { super::pages::Pages::zeroed(n) },
            id: vec![0; n],
            head,
            home,
            pending,
            queues: (0..regions).map(|_| CachePadded::default()).collect(),
            tallies: (0..=regions).map(|_| CachePadded::default()).collect(),
            found,
            logs: (0..workers.max(1))
                .map(|_| CachePadded::default())
                .collect(),
        }
    }
}

/// Views of a [`Store`] shared by the team, and the geometry (see the module documentation).
pub(super) struct Space<'a> {
    d: SharedSlice<'a, Disc>,
    id: SharedSlice<'a, u32>,
    head: SharedSlice<'a, u32>,
    home: &'a [AtomicU16],
    pending: SharedSlice<'a, (f64, u32)>,
    queues: SharedSlice<'a, CachePadded<Calendar>>,
    tallies: SharedSlice<'a, CachePadded<Tally>>,
    logs: SharedSlice<'a, CachePadded<std::collections::VecDeque<Undo>>>,
    found: SharedSlice<'a, Found>,
    pub grid: Grid,
    pub r: f64,
    pub l: f64,
    pub sigma2: f64,
    /// Each cell row's region.
    pub row_region: Vec<u16>,
    pub regions: usize,
    /// Whether events may be taken back: then each disc's pending event is kept in
    /// `pending` as it changes. Off with one region.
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
    /// The thread acts by the module documentation's rules: during a step it touches through
    /// the hand only the elements of blocks whose locks it holds (`neighbours.rs`), and
    /// `home` and `id` as said there; between steps only the lead uses its hand, while every
    /// other worker waits at the barrier. It holds no reference an accessor gave (a
    /// calendar, a tally, a log) past the release of the lock under which it took it. Every
    /// index it passes is in range (checked in debug builds only: the accessors are the
    /// engine's inner loops).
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
        Space {
            n: st.d.len(),
            // SAFETY: the discs are the store's, borrowed mutably for `'a`: no one else
            // reaches them while the view lives.
            d: unsafe { SharedSlice::from_raw_parts(st.d.as_mut_ptr(), st.d.len()) },
            id: SharedSlice::from_vec(&mut st.id),
            head: SharedSlice::from_vec(&mut st.head),
            home: &st.home,
            pending: SharedSlice::from_vec(&mut st.pending),
            queues: SharedSlice::from_vec(&mut st.queues),
            tallies: SharedSlice::from_vec(&mut st.tallies),
            logs: SharedSlice::from_vec(&mut st.logs),
            found: SharedSlice::from_vec(&mut st.found),
            grid,
            r,
            l,
            sigma2: 4.0 * r * r,
            row_region,
            live: regions > 1,
            regions,
        }
    }

    /// Ask for the line of cell `c`'s head.
    #[inline(always)]
    pub fn warm_head(&self, c: usize) {
        super::prefetch_at(self.head.place(c));
    }

    /// Ask for the line of disc `k`: by address, for it may be another block's (the partner
    /// of a collision across a border).
    #[inline(always)]
    pub fn warm_disc(&self, k: usize) {
        super::prefetch_at(self.d.place(k));
    }

    /// Ask for the lines of disc `k`'s region and pending record, which the regions' loop
    /// reads and writes at its events (none with one region).
    #[inline(always)]
    pub fn warm_records(&self, k: usize) {
        if self.live {
            super::prefetch_at(&self.home[k]);
            super::prefetch_at(self.pending.place(k));
        }
    }
}

/// The accessors. Those that read or write a value are safe, as the hand's making
/// ([`Space::hand`]) took on their contract of who may touch which element. A disc is read
/// and written by value, never through a reference, so no two views of one disc can
/// overlap in time. The calendars, tallies and logs are larger than a value a read should
/// copy: their accessors return `&mut`, and are `unsafe`, for no two of those to one element
/// may be used at once.
impl Hand<'_, '_> {
    /// Disc `i`, a copy.
    #[inline(always)]
    pub fn d(&self, i: usize) -> Disc {
        // SAFETY: `Space::hand`'s contract: during a step the caller holds the lock of disc
        // `i`'s block, so no other thread writes it; between steps only the lead runs. A
        // read by value makes no reference.
        unsafe { self.sp.d.get(i) }
    }

    /// Make disc `i` `d`.
    #[inline(always)]
    pub fn put(&self, i: usize, d: Disc) {
        // SAFETY: as for `d`: the holder of disc `i`'s block's lock is the only thread that
        // reads or writes it; a write by value makes no reference.
        unsafe { self.sp.d.set(i, d) }
    }

    /// Change disc `i` by `f`, which works on a copy written back after it; returns what
    /// `f` returns.
    #[inline(always)]
    pub fn edit<T>(&self, i: usize, f: impl FnOnce(&mut Disc) -> T) -> T {
        let mut d = self.d(i);
        let out = f(&mut d);
        self.put(i, d);
        out
    }

    /// Disc `k`'s id (its index in the scene).
    #[inline(always)]
    pub fn id(&self, k: usize) -> u32 {
        // SAFETY: ids change only between steps, by the lead while the team waits (a new
        // order of the discs).
        unsafe { self.sp.id.get(k) }
    }

    /// Set disc `k`'s id (between steps, by the lead).
    pub fn set_id(&self, k: usize, v: u32) {
        // SAFETY: called by the lead while the team waits (`Space::hand`'s contract).
        unsafe { self.sp.id.set(k, v) }
    }

    /// The head of cell `c`'s list.
    #[inline(always)]
    pub fn head(&self, c: usize) -> u32 {
        // SAFETY: a cell's head belongs to the block of its row, whose lock the caller holds
        // during a step (`Space::hand`'s contract).
        unsafe { self.sp.head.get(c) }
    }

    /// Set the head of cell `c`'s list.
    #[inline(always)]
    pub fn set_head(&self, c: usize, v: u32) {
        // SAFETY: as for `head`.
        unsafe { self.sp.head.set(c, v) }
    }

    /// Disc `k`'s region: atomic, as a worker reads it of another block's disc to learn
    /// whose lock to take; a value it then relies on it reads again under that lock.
    #[inline(always)]
    pub fn home(&self, k: usize) -> usize {
        if self.regions == 1 {
            return 0;
        }
        self.sp.home[k].load(Ordering::Relaxed) as usize
    }

    /// Set disc `k`'s region (by the holder of the locks of the blocks it leaves and enters).
    pub fn set_home(&self, k: usize, r: usize) {
        self.sp.home[k].store(r as u16, Ordering::Relaxed)
    }

    /// Disc `k`'s pending event as last set (time, word), while `live`.
    #[inline]
    pub fn pending_of(&self, k: usize) -> (f64, u32) {
        // SAFETY: disc `k`'s record belongs to its block, whose lock the caller holds.
        unsafe { self.sp.pending.get(k) }
    }

    /// Record disc `k`'s pending event (time, word).
    #[inline]
    pub fn record(&self, k: usize, t: f64, w: u32) {
        // SAFETY: as for `pending_of`.
        unsafe { self.sp.pending.set(k, (t, w)) }
    }

    /// Region `r`'s calendar.
    ///
    /// # Safety
    /// No other reference to region `r`'s calendar is used while this one lives (who may
    /// touch it at all is the hand's contract).
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn queue(&self, r: usize) -> &mut Calendar {
        // SAFETY: region `r`'s calendar belongs to its block, whose lock the caller holds
        // (between steps, the lead), and the caller uses no other reference to it meanwhile.
        unsafe { self.sp.queues.at_mut(r) }
    }

    /// Tally `k` (regions `0..regions`, then the lead's).
    ///
    /// # Safety
    /// No other reference to tally `k` is used while this one lives.
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn tally(&self, k: usize) -> &mut Tally {
        // SAFETY: a region's tally belongs to its block, whose lock the caller holds (between
        // steps, the lead); the lead's tally is the lead's alone; the caller uses no other
        // reference to it meanwhile.
        unsafe { self.sp.tallies.at_mut(k) }
    }

    /// Disc `k`'s event as found at a start on the team.
    #[inline]
    pub fn found(&self, k: usize) -> Found {
        // SAFETY: disc `k`'s entry is written and read by the worker whose block holds the
        // disc, in the phases of a start on the team (`team.rs`), and by no one else.
        unsafe { self.sp.found.get(k) }
    }

    /// Keep disc `k`'s event as found.
    #[inline]
    pub fn set_found(&self, k: usize, f: Found) {
        // SAFETY: as for `found`.
        unsafe { self.sp.found.set(k, f) }
    }

    /// Block `b`'s log (of the team's current size).
    ///
    /// # Safety
    /// No other reference to block `b`'s log is used while this one lives (the safe
    /// `log_back`, `log_push` and `log_pop` make one each).
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn log(&self, b: usize) -> &mut std::collections::VecDeque<Undo> {
        // SAFETY: the log belongs to block `b`, whose lock the caller holds (between steps,
        // the lead), and the caller uses no other reference to it meanwhile.
        unsafe { self.sp.logs.at_mut(b) }
    }

    /// The newest entry of block `b`'s log, a copy.
    #[inline]
    pub fn log_back(&self, b: usize) -> Option<Undo> {
        // SAFETY: the reference lives in this call only, and a caller of `log` keeps none
        // across a call to another accessor of the logs (`log`'s contract).
        unsafe { self.log(b) }.back().copied()
    }

    /// Add `u` to block `b`'s log.
    #[inline]
    pub fn log_push(&self, b: usize, u: Undo) {
        // SAFETY: as for `log_back`.
        unsafe { self.log(b) }.push_back(u)
    }

    /// Take the newest entry of block `b`'s log.
    #[inline]
    pub fn log_pop(&self, b: usize) -> Option<Undo> {
        // SAFETY: as for `log_back`.
        unsafe { self.log(b) }.pop_back()
    }

    /// Give disc `k` the pending event (time `t`, word `w`), in its region's calendar (the
    /// region of its row, which is `home` but in a line the event has just read).
    #[inline]
    pub fn set(&self, k: usize, t: f64, w: u32) {
        let r = if self.regions == 1 {
            0
        } else {
            self.row_region[self.d(k).cy as usize] as usize
        };
        debug_assert_eq!(r, self.home(k));
        // SAFETY: the calendar is used for this call only, and nothing else of it is live:
        // every caller holds calendar references only across calls that do not set events.
        unsafe { self.queue(r) }.set(k, t, w);
        if self.live {
            self.record(k, t, w);
        }
    }
}
