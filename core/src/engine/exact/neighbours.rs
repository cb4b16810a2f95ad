//! The exact engine's step on the team: each worker runs a block of strips optimistically, and
//! an event across a border is agreed between the blocks it touches alone.
//!
//! **Blocks and borders.** A team of `k` workers cuts the regions (strips of cell rows) into
//! `k` blocks of neighbouring regions ([`Layout`]), one a worker. A row whose 3 x 3 cells reach
//! a row of another block is a *border* row. An event is *interior* to its disc's block if its
//! discs are in non-border rows of the block and stay there ([`Hand::crosses`]); it then reads
//! and writes only the block's elements. Every other event is a *border* event: it reads or
//! writes elements of the blocks of the rows around its discs ([`Hand::touched`]).
//!
//! **Locks.** Each block has a lock. Its worker holds it while it runs the block's events, and
//! lets it go only between two events: when a neighbour asks for the block (a *request*,
//! posted with the key of the event the neighbour wants to run) at or before the block's next
//! event, or when the block has nothing left before the step's end. Whoever holds a block's
//! lock is the only thread touching the block's elements (`space.rs`).
//!
//! **A block's events.** The worker runs its block's calendars in (time, id) order, and logs
//! every event (what it changed, `Undo`). It does not wait for its neighbours: its interior
//! events may run past the next border event of a neighbour, *ahead*, and be taken back.
//!
//! **A border event** `K` (its key: time, disc id) is run by the worker of its disc's block:
//! 1. it posts a request with `K` on every block the event touches, and takes each one's lock
//!    once the block's worker has let it go with no event before `K` left in its calendars
//!    (a block behind `K` runs on up to it first); a request with a key before `K` on a block
//!    it holds or on its own makes it let everything go and try again later, so the earliest
//!    border event of all is never kept waiting by a later one;
//! 2. it takes back, newest first, every logged event of each touched block that comes after
//!    `K` in the serial order (from the first logged event with a key after `K` up; a block
//!    that stops for `K` has already taken back its own such events, in its own cache, as far
//!    as its log holds no border event: [`Hand::take_back_own`]). A taken
//!    back event that was itself a border event touched other blocks too: each of those takes
//!    back, under its lock, what it ran after that event first, and the event is then undone
//!    once, for all of them (a *cascade*, [`Hand::undo_top`]);
//! 3. it runs `K` (every touched block now stands exactly before `K`, as in the serial run),
//!    logs it in the logs of every block it touched, and lets the locks go.
//!
//! **Why that is the serial engine's run, bit for bit.** Two events conflict if one writes an
//! element the other reads. The serial engine runs events in (time, id) order; any order that
//! runs every two conflicting events in that order gives the same values. Within a block the
//! worker runs its events in that order. Events of two blocks conflict only through a border
//! event, which runs only when every block it touches has run all its events before it and
//! none after it (step 2 undid those, and what depended on them); an event that ran on values
//! a later border event changed is undone by that event's roll-back, and runs again after it.
//! A roll-back restores exactly what an event changed (discs, cell lists up to their order,
//! pending events, counts); every value an event computes is a function of its discs' records
//! and their neighbours' (ties by id, never by memory order); the impulses are summed exactly.
//! So the events that remain at the step's end are the serial engine's, on the same values.
//!
//! **Never stuck.** A worker waits only for a block whose next event is before its own event,
//! or for a lock held by a request with an earlier key (which lets go at once if it is kept
//! waiting in turn): the earliest border event of all always goes on.
//!
//! **The step's end.** A block with no event before the end lets its lock go and counts itself
//! idle; a neighbour that takes events back in it or gives it events counts it busy again. When
//! no block is busy, no one can change anything: the step is over. One barrier opens the step
//! and one ends it; there are none between.
//!
//! **Memory.** A log keeps what may still be taken back: entries before the earliest next
//! event of all blocks ([`Neighbours::floor`]) can never be, and are dropped as the step goes.

mod border;

use super::space::{Hand, TOUCH, Undo};
use super::{Kind, NIL};
use crate::error::{Error, Result};
use crossbeam::utils::CachePadded;
use std::ops::Range;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, AtomicUsize, Ordering};
use std::time::Instant;

/// An event's key, (time, id of its disc): the serial engine's order.
pub(super) type Key = (f64, u32);

/// Whether key `a` comes before key `b`.
#[inline]
pub(super) fn before(a: Key, b: Key) -> bool {
    a.0 < b.0 || (a.0 == b.0 && a.1 < b.1)
}

/// A block publishes its next event's time every this many events (for [`Neighbours::floor`]).
const PUBLISH: u32 = 32;

/// A log is cut to what may still be taken back once it holds this many entries.
const TRIM_AT: usize = 256;

impl Undo {
    /// The blocks whose logs hold a border event, its own block first (none for an interior
    /// event, which only its own block's log holds).
    fn with(&self) -> &[u16] {
        &self.with[..self.n as usize]
    }
}

/// The blocks of a team of `k`: each block's regions, each cell row's block, and which rows
/// are border rows.
pub(super) struct Layout {
    pub blocks: Vec<Range<usize>>,
    region_block: Vec<u16>,
    row_block: Vec<u16>,
    border: Vec<bool>,
}

impl Layout {
    /// The layout of `k` blocks over the regions of `row_region` (each cell row's region).
    pub fn new(row_region: &[u16], regions: usize, k: usize) -> Self {
        let blocks: Vec<Range<usize>> = (0..k).map(|w| crate::team::block(regions, k, w)).collect();
        let mut region_block = vec![0u16; regions];
        for (w, b) in blocks.iter().enumerate() {
            for r in b.clone() {
                region_block[r] = w as u16;
            }
        }
        let row_block: Vec<u16> = row_region
            .iter()
            .map(|&r| region_block[r as usize])
            .collect();
        let m = row_block.len();
        let border = (0..m)
            .map(|y| {
                let other = |z: usize| row_block[z] != row_block[y];
                (y > 0 && other(y - 1)) || (y + 1 < m && other(y + 1))
            })
            .collect();
        Layout {
            blocks,
            region_block,
            row_block,
            border,
        }
    }
}

/// A block's lock and requests, in one line: its worker reads `requests` at every event.
#[derive(Default)]
struct Gate {
    /// 0: free; `w + 1`: held by worker `w`.
    lock: AtomicU32,
    /// Requests posted on the block and not yet withdrawn.
    requests: AtomicU32,
    /// Whether the block's worker found nothing left before the step's end.
    idle: AtomicBool,
}

/// Where a block stands, as last published: a lower bound of its next event's time (f64
/// bits), and that event's id.
#[derive(Default)]
struct Mark {
    time: AtomicU64,
    id: AtomicU32,
}

/// A request one worker posted on one block: the key of its event (time bits; `u64::MAX` for
/// none).
struct Slot {
    time: AtomicU64,
    id: AtomicU32,
}

/// What each worker counted (its own; the lead reads them after the run).
#[derive(Default)]
struct Counted {
    border_events: AtomicU64,
    waited_ns: AtomicU64,
    retries: AtomicU64,
    parks: AtomicU64,
    undone_borders: AtomicU64,
}

/// The team's shared state for the protocol (the module documentation).
pub(super) struct Neighbours {
    workers: usize,
    layouts: Vec<Layout>,
    gates: Vec<CachePadded<Gate>>,
    marks: Vec<CachePadded<Mark>>,
    /// `slots[x * workers + w]`: worker `w`'s request on block `x`.
    slots: Vec<Slot>,
    busy: CachePadded<AtomicUsize>,
    /// Counts the lowerings of a block's mark, so that a reading of every mark can tell
    /// whether one moved back while it read ([`Neighbours::floor`]).
    lowered: CachePadded<AtomicU64>,
    abort: AtomicBool,
    seq: AtomicU64,
    counted: Vec<CachePadded<Counted>>,
    /// Whether the team has more workers than this process may run at once.
    oversubscribed: bool,
}

/// Why a border event was not run now.
pub(super) enum Retry {
    /// An earlier request, or another worker's error: let go, and try again later.
    Again,
    /// This worker's error.
    Fail(Error),
}

/// How a worker waits for a neighbour: a few spins while the wait is short (the neighbour is
/// running on another core and lets go within microseconds), then yields, then short sleeps,
/// so that a waiter never holds a core a late neighbour needs (more workers than cores, or
/// another program beside them). With more workers than cores it yields from the start.
struct Pause {
    rounds: u32,
    shared: bool,
}

impl Pause {
    fn new(nb: &Neighbours) -> Self {
        Pause {
            rounds: 0,
            shared: nb.oversubscribed,
        }
    }

    fn wait(&mut self) {
        self.rounds += 1;
        if !self.shared && self.rounds < SPINS {
            for _ in 0..8 {
                std::hint::spin_loop();
            }
        } else if self.rounds < SPINS + 1000 {
            std::thread::yield_now();
        } else {
            std::thread::sleep(std::time::Duration::from_micros(20));
        }
    }
}

/// Rounds of a wait spent spinning (each a look and a few pauses: about 50 µs in all), while
/// the worker waited for runs on a core of its own.
const SPINS: u32 = 2000;

impl Neighbours {
    /// The protocol's state for up to `workers` workers on the regions of `row_region`.
    pub fn new(workers: usize, regions: usize, row_region: &[u16]) -> Self {
        Neighbours {
            workers,
            layouts: (1..=workers)
                .map(|k| Layout::new(row_region, regions, k))
                .collect(),
            gates: (0..workers).map(|_| CachePadded::default()).collect(),
            marks: (0..workers).map(|_| CachePadded::default()).collect(),
            slots: (0..workers * workers)
                .map(|_| Slot {
                    time: AtomicU64::new(u64::MAX),
                    id: AtomicU32::new(0),
                })
                .collect(),
            busy: CachePadded::new(AtomicUsize::new(0)),
            lowered: CachePadded::new(AtomicU64::new(0)),
            abort: AtomicBool::new(false),
            seq: AtomicU64::new(0),
            counted: (0..workers).map(|_| CachePadded::default()).collect(),
            oversubscribed: crate::team::oversubscribed(workers),
        }
    }

    /// Ready for a step of a team of `k` (by the lead, before the barrier that opens it).
    pub fn begin_step(&self, k: usize) {
        let lay = &self.layouts[k - 1];
        for w in 0..k {
            let g = &self.gates[w];
            g.lock.store(0, Ordering::Relaxed);
            g.requests.store(0, Ordering::Relaxed);
            g.idle.store(false, Ordering::Relaxed);
            self.marks[w].time.store(0, Ordering::Relaxed);
        }
        let busy = lay.blocks.iter().filter(|b| !b.is_empty()).count();
        self.busy.store(busy, Ordering::Relaxed);
        self.abort.store(false, Ordering::Relaxed);
    }

    /// The regions of worker `w`'s block in a team of `k`.
    pub fn regions_of(&self, k: usize, w: usize) -> Range<usize> {
        self.layouts[k - 1].blocks[w].clone()
    }

    /// What the workers counted: border events (those that stand), retries, stops for a
    /// neighbour, border events taken back, and each worker's seconds waiting for neighbours.
    pub fn counted(&self) -> (u64, u64, u64, u64, Vec<f64>) {
        let sum = |f: fn(&Counted) -> &AtomicU64| {
            self.counted
                .iter()
                .map(|c| f(c).load(Ordering::Relaxed))
                .sum::<u64>()
        };
        let waits = self
            .counted
            .iter()
            .map(|c| c.waited_ns.load(Ordering::Relaxed) as f64 * 1e-9)
            .collect();
        // The border events that stand: those run, less those taken back (each taken back is
        // run again), so the count is the run's, not the timing's.
        (
            sum(|c| &c.border_events) - sum(|c| &c.undone_borders),
            sum(|c| &c.retries),
            sum(|c| &c.parks),
            sum(|c| &c.undone_borders),
            waits,
        )
    }

    fn try_take(&self, x: usize, w: usize) -> bool {
        self.gates[x]
            .lock
            .compare_exchange(0, w as u32 + 1, Ordering::Acquire, Ordering::Relaxed)
            .is_ok()
    }

    fn release(&self, x: usize) {
        self.gates[x].lock.store(0, Ordering::Release);
    }

    fn post(&self, x: usize, w: usize, key: Key) {
        let s = &self.slots[x * self.workers + w];
        s.id.store(key.1, Ordering::Relaxed);
        s.time.store(key.0.to_bits(), Ordering::Release);
        self.gates[x].requests.fetch_add(1, Ordering::Release);
    }

    fn withdraw(&self, x: usize, w: usize) {
        self.slots[x * self.workers + w]
            .time
            .store(u64::MAX, Ordering::Release);
        self.gates[x].requests.fetch_sub(1, Ordering::Release);
    }

    /// The earliest request on block `x`, and who posted it.
    fn min_request(&self, x: usize) -> Option<(Key, usize)> {
        if self.gates[x].requests.load(Ordering::Acquire) == 0 {
            return None;
        }
        let mut best: Option<(Key, usize)> = None;
        for w in 0..self.workers {
            let s = &self.slots[x * self.workers + w];
            let t = s.time.load(Ordering::Acquire);
            if t == u64::MAX {
                continue;
            }
            let id = s.id.load(Ordering::Acquire);
            // A slot rewritten between the two loads is read again at the next look.
            if s.time.load(Ordering::Acquire) != t {
                continue;
            }
            let key = (f64::from_bits(t), id);
            if best.is_none_or(|(b, _)| before(key, b)) {
                best = Some((key, w));
            }
        }
        best
    }

    /// Whether another worker's request on block `x` comes before `key`.
    fn earlier_request(&self, x: usize, w: usize, key: Key) -> bool {
        self.min_request(x)
            .is_some_and(|(k, who)| who != w && before(k, key))
    }

    /// Publish block `x`'s next event (none: past the step's end).
    fn publish(&self, x: usize, next: Option<Key>) {
        let (t, id) = next.map_or((f64::INFINITY.to_bits(), 0), |(t, i)| (t.to_bits(), i));
        self.marks[x].id.store(id, Ordering::Relaxed);
        self.marks[x].time.store(t, Ordering::Release);
    }

    fn published(&self, x: usize) -> Key {
        (
            f64::from_bits(self.marks[x].time.load(Ordering::Acquire)),
            self.marks[x].id.load(Ordering::Relaxed),
        )
    }

    /// Block `x` may move back to `key` (its holder takes events back or gives it earlier
    /// ones): its mark is lowered first, so that it stays a lower bound.
    fn lower(&self, x: usize, key: Key) {
        self.lowered.fetch_add(1, Ordering::SeqCst);
        self.marks[x]
            .time
            .fetch_min((key.0 + 0.0).to_bits(), Ordering::SeqCst);
    }

    /// A time no event of the step's team can be taken back to, if one is read: the least
    /// mark, read with no mark lowered meanwhile. Every roll-back goes back to the key of a
    /// worker's own next event, which is at least its block's mark; marks only rise but where
    /// a holder lowers one, and it lowers it no lower than its own next event: so the least
    /// mark never falls, and a reading it did not see fall bounds every roll-back to come.
    fn floor(&self, k: usize) -> Option<u64> {
        let lay = &self.layouts[k - 1];
        let seen = self.lowered.load(Ordering::SeqCst);
        let least = (0..k)
            .filter(|&x| !lay.blocks[x].is_empty())
            .map(|x| self.marks[x].time.load(Ordering::SeqCst))
            .min()?;
        (self.lowered.load(Ordering::SeqCst) == seen).then_some(least)
    }
}

impl Hand<'_, '_> {
    /// The key of the next event of `regions` before `end`.
    fn next_key(&self, regions: Range<usize>, end: f64) -> Option<Key> {
        self.next_event(regions, end)
            .map(|(_, i, t, _)| (t + 0.0, self.id(i)))
    }

    /// Whether disc `i`'s event (of block `w`) is a border event.
    #[inline]
    fn crosses(&self, lay: &Layout, w: usize, i: usize) -> bool {
        let d = self.d(i);
        let row = d.cy as usize;
        if lay.border[row] {
            return true;
        }
        match d.kind {
            Kind::Pair => {
                let j = d.partner as usize;
                // A partner in another block (it moved there since the prediction) is not
                // read without that block's lock.
                if lay.region_block[self.home(j)] as usize != w {
                    return true;
                }
                let dj = self.d(j);
                dj.count == d.pcount && lay.border[dj.cy as usize]
            }
            Kind::CellY => {
                let next = if d.vy > 0.0 { row + 1 } else { row - 1 };
                lay.border[next] || lay.row_block[next] as usize != w
            }
            Kind::WallX | Kind::WallY | Kind::CellX | Kind::None => false,
        }
    }

    /// The blocks besides `w` that disc `i`'s event touches: those of the rows around the
    /// disc and around a crossing's new row, the partner's block and (once that block is
    /// held, or `w`'s) the rows around the partner.
    fn touched(&self, lay: &Layout, w: usize, i: usize, held: &[usize]) -> Vec<usize> {
        let d = self.d(i);
        let m = self.grid.dim;
        let ri = d.cy as usize;
        let (mut lo, mut hi) = (ri.saturating_sub(1), (ri + 1).min(m - 1));
        if d.kind == Kind::CellY {
            let rn = if d.vy > 0.0 {
                (ri + 1).min(m - 1)
            } else {
                ri.saturating_sub(1)
            };
            (lo, hi) = (lo.min(rn.saturating_sub(1)), hi.max((rn + 1).min(m - 1)));
        }
        let mut out: Vec<usize> = Vec::with_capacity(TOUCH);
        let add = |b: usize, out: &mut Vec<usize>| {
            if b != w && !out.contains(&b) {
                out.push(b);
            }
        };
        for y in lo..=hi {
            add(lay.row_block[y] as usize, &mut out);
        }
        if d.kind == Kind::Pair {
            let j = d.partner as usize;
            let bj = lay.region_block[self.home(j)] as usize;
            add(bj, &mut out);
            if bj == w || held.contains(&bj) {
                let rj = self.d(j).cy as usize;
                for y in rj.saturating_sub(1)..=(rj + 1).min(m - 1) {
                    add(lay.row_block[y] as usize, &mut out);
                }
            }
        }
        out
    }

    /// Worker `w`'s block of a team of `k`: its events before `end`, until no block of the
    /// team has any left (the module documentation). Returns with the block's lock let go.
    pub fn run_block(
        &self,
        nb: &Neighbours,
        k: usize,
        w: usize,
        end: f64,
        at: (u64, u64),
    ) -> Result<()> {
        let lay = &nb.layouts[k - 1];
        let regions = lay.blocks[w].clone();
        if regions.is_empty() {
            return Ok(());
        }
        let team = k > 1;
        // Free at a step's start, unless a neighbour took it before this worker began.
        let mut pause = Pause::new(nb);
        while !nb.try_take(w, w) {
            pause.wait();
        }
        let mut since = 0;
        loop {
            if nb.abort.load(Ordering::Relaxed) {
                nb.release(w);
                return Ok(());
            }
            let next = self.next_event(regions.clone(), end);
            if team {
                // The key needs the disc's id, a line of its own: read only when asked for.
                let key = || next.map(|(_, i, t, _)| (t + 0.0, self.id(i)));
                if nb.gates[w].requests.load(Ordering::Acquire) > 0
                    && let Some((asked, _)) = nb.min_request(w)
                    && key().is_none_or(|key| !before(key, asked))
                {
                    // What this block ran after the asked event it takes back itself, where
                    // its lines are in its own cache, as far as its own events go (a border
                    // event it shares is the asker's to take back).
                    self.take_back_own(nb, w, asked);
                    let next = self.next_key(regions.clone(), end);
                    if !self.park(nb, regions.clone(), w, next, end) {
                        return Ok(());
                    }
                    continue;
                }
                since += 1;
                if since >= PUBLISH {
                    since = 0;
                    nb.publish(w, key());
                    self.trim(nb, k, w);
                }
            }
            let Some((r, i, now, partner)) = next else {
                if team && !self.idle(nb, w) {
                    continue;
                }
                if !team {
                    nb.release(w);
                }
                return Ok(());
            };
            if team && self.crosses(lay, w, i) {
                match self.border(nb, lay, w, (r, i, now, partner), end, at) {
                    Ok(()) => {}
                    Err(Retry::Again) => {
                        nb.counted[w].retries.fetch_add(1, Ordering::Relaxed);
                    }
                    Err(Retry::Fail(e)) => {
                        nb.abort.store(true, Ordering::Relaxed);
                        nb.release(w);
                        return Err(e);
                    }
                }
                continue;
            }
            // SAFETY: block `w` holds region `r`: this loop's tally and calendar references
            // are the only ones to them; the calendar's is last used before the event (which
            // sets events through calendars of its own), and the event uses the tally it is
            // given, never another reference to it.
            let (tally, q) = unsafe { (self.tally(r), self.queue(r)) };
            q.take();
            // Both discs of a collision are at random places in memory: ask for the partner's
            // line before the disc's own is read, so the two waits overlap.
            if partner != NIL {
                self.warm_disc(partner as usize);
                q.warm(partner as usize);
            }
            // The events to come are fetched in a pipeline, a stage an event: the discs of
            // the one after next, and the cell heads of the next (its discs came during the
            // last event). What an event's own handling then waits for is mostly in the
            // cache already. Another block's disc is fetched by address only.
            if let Some((a, with)) = q.ahead(1) {
                self.warm_disc(a);
                self.warm_records(a);
                if with != NIL {
                    self.warm_disc(with as usize);
                    self.warm_records(with as usize);
                }
            }
            if let Some((a, with)) = q.ahead(0) {
                self.warm_heads(a);
                if with != NIL
                    && (!team || lay.region_block[self.home(with as usize)] as usize == w)
                {
                    self.warm_heads(with as usize);
                }
            }
            if let Err(e) = self.watch(tally, at.0, at.1, now, i) {
                nb.abort.store(true, Ordering::Relaxed);
                nb.release(w);
                return Err(e);
            }
            if let Some(undo) = self.run_event(i, now, partner, tally, team) {
                self.log_push(w, undo);
            }
        }
    }

    /// Block `w` lets its lock go for a request at or before its next event `key`, and takes
    /// it back once no request is at or before its (perhaps changed) next event. False if
    /// the step was ended by an error meanwhile (the lock not taken back).
    fn park(
        &self,
        nb: &Neighbours,
        regions: Range<usize>,
        w: usize,
        key: Option<Key>,
        end: f64,
    ) -> bool {
        let began = Instant::now();
        nb.publish(w, key);
        nb.release(w);
        let mut pause = Pause::new(nb);
        let back = loop {
            if nb.abort.load(Ordering::Relaxed) {
                break false;
            }
            let free = nb.gates[w].lock.load(Ordering::Relaxed) == 0;
            let clear = |at: Option<Key>| {
                nb.min_request(w)
                    .is_none_or(|(asked, _)| at.is_some_and(|at| before(at, asked)))
            };
            if free && clear(Some(nb.published(w))) && nb.try_take(w, w) {
                let next = self.next_key(regions.clone(), end);
                if clear(next) {
                    break true;
                }
                nb.publish(w, next);
                nb.release(w);
            }
            pause.wait();
        };
        nb.counted[w]
            .waited_ns
            .fetch_add(began.elapsed().as_nanos() as u64, Ordering::Relaxed);
        nb.counted[w].parks.fetch_add(1, Ordering::Relaxed);
        back
    }

    /// Take back block `w`'s newest events, its own (interior) ones, while they come after
    /// `key` in time: the asker would take them back (`roll_back_to`), and only their own
    /// block's state depends on them. The block's mark is lowered first, as a holder's is.
    fn take_back_own(&self, nb: &Neighbours, w: usize, key: Key) {
        if self.log_back(w).is_none_or(|u| u.n != 0 || u.time <= key.0) {
            return;
        }
        nb.lower(w, key);
        while let Some(u) = self.log_back(w)
            && u.n == 0
            && u.time > key.0
        {
            self.roll_back(&u);
            self.log_pop(w);
        }
    }

    /// Block `w` has no event left before the step's end: it lets its lock go, counted idle,
    /// until a neighbour makes it busy again (false: it holds its lock again) or no block is
    /// busy (true: the step is over).
    fn idle(&self, nb: &Neighbours, w: usize) -> bool {
        let g = &nb.gates[w];
        g.idle.store(true, Ordering::Relaxed);
        nb.publish(w, None);
        nb.release(w);
        nb.busy.fetch_sub(1, Ordering::AcqRel);
        let mut pause = Pause::new(nb);
        loop {
            if nb.abort.load(Ordering::Relaxed) || nb.busy.load(Ordering::Acquire) == 0 {
                return true;
            }
            if !g.idle.load(Ordering::Acquire)
                && g.lock.load(Ordering::Relaxed) == 0
                && nb.try_take(w, w)
            {
                return false;
            }
            pause.wait();
        }
    }

    /// Drop the entries of block `w`'s log that no roll-back can reach any more.
    fn trim(&self, nb: &Neighbours, k: usize, w: usize) {
        // SAFETY: the only reference to the log while the function runs.
        let log = unsafe { self.log(w) };
        if log.len() < TRIM_AT {
            return;
        }
        let Some(floor) = nb.floor(k) else {
            return;
        };
        // A block's log runs in time order (a worker's own events do, and a neighbour logs
        // an event in it only once it stands before that event).
        let cut = log.partition_point(|e| e.time.to_bits() < floor);
        log.drain(..cut);
    }
}
