//! Detection: after the move, find every overlapping pair and every wall-overlapping disc once,
//! and file them by *unit*: the pairs inside one supercell, or between a supercell and one of
//! its four forward neighbours. A unit's pairs sit contiguously with their geometry computed
//! once, since positions do not change while resolving.

use crate::geometry::grid::FORWARD;
use crate::physics::model::{self, PairGeom};
use crate::physics::real::Real;
use crate::state::config::Shortcuts;
use crate::state::layout::Layout;
use crate::state::world::{DiscSet, World, sorted_range};
pub use crate::state::world::{RowArena, SPair, UNITS};
use crate::team::SharedSlice;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64};

/// Detection's view of the world: the layout, the box and radius, the budget, the sorted
/// order's cells, starts and homes (read), the pair arenas and lists of the rows a caller
/// detects, the supercells' stamps, and the step's pair budget counters. Nothing of the
/// binning's scratch or the scene.
pub struct DetectView<'w, R: Real> {
    /// Cells, supercells, tiles and their reach.
    pub lay: &'w Layout,
    /// Radius.
    pub r: R,
    /// Side of the box.
    pub l: R,
    /// The Verlet skin (0: detection afresh).
    pub skin: f64,
    /// The squared distance at home within which a pair is listed.
    pub list_reach2: f64,
    /// The step's pair budget.
    pub max_pairs: u64,
    /// The shortcuts in force.
    pub shortcuts: Shortcuts,
    /// The sorted order's cells (read).
    pub cell_key: &'w SharedSlice<'w, u32>,
    /// Each key's first sorted position (read).
    pub start: &'w SharedSlice<'w, u32>,
    /// The homes of the sorted order under a skin (read).
    pub home: &'w SharedSlice<'w, [R; 2]>,
    /// One pair arena per resolve task (a caller's rows').
    pub rows: &'w SharedSlice<'w, RowArena<R>>,
    /// Stamp of the last sub-pass that changed a velocity in each supercell.
    pub changed: &'w [AtomicU32],
    /// Largest `changed` stamp in each supercell row.
    pub row_changed: &'w [AtomicU32],
    /// Pairs found so far in the step, against the budget.
    pub pairs_total: &'w AtomicU64,
    /// Pairs listed so far under a skin, against the budget.
    pub list_total: &'w AtomicU64,
    /// Set when the step found more pairs than its budget.
    pub too_dense: &'w AtomicBool,
    /// Under `--observe`: each kept pair's `|d|` goes beside its geometry
    /// (`RowArena::dist`), for the approach speeds.
    pub observe: bool,
}

impl<'a, R: Real> World<'a, R> {
    /// Detection's view ([`DetectView`]).
    pub fn detect_view(&self) -> DetectView<'_, R> {
        DetectView {
            lay: self.lay,
            r: self.r,
            l: self.l,
            skin: self.skin,
            list_reach2: self.list_reach2,
            max_pairs: self.max_pairs,
            shortcuts: self.shortcuts,
            cell_key: &self.cell_key,
            start: &self.start,
            home: &self.home,
            rows: &self.rows,
            changed: self.changed,
            row_changed: self.row_changed,
            pairs_total: &self.ctl.pairs_total,
            list_total: &self.ctl.list_total,
            too_dense: &self.ctl.too_dense,
            observe: self.observe,
        }
    }
}

/// Candidate slots each disc writes inside its supercell ([`Filer::span`]): enough for most
/// discs (about 4 candidates at density 0.7, 5 at 0.9), few enough to write cheaply.
const SPAN: usize = 8;

// The x86_64 `write_span` writes two vectors of four.
const _: () = assert!(SPAN == 8);

/// Candidates tested at a time ([`Filer::span`]): a buffer that stays in the L1 cache.
const SLOTS: usize = 1024;

/// Write the `SPAN` slots `[a, b]` of [`Filer::span`] at `out`: `b = lo1 + j` for `j < n1`,
/// then `lo2 + j - n1` (wrapping: the slots past the counts are written but not counted).
///
/// # Safety
/// `out` has room for `SPAN` slots; `n1 <= SPAN`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn write_span(out: *mut [u32; 2], a: u32, lo1: u32, n1: u32, lo2: u32) {
    use std::arch::x86_64::*;
    // SAFETY: SSE2 is part of the x86_64 baseline; the caller gives room for the 8 slots
    // (4 unaligned 16-byte stores). `n1 <= 8`, so the signed compare is exact.
    unsafe {
        let av = _mm_set1_epi32(a as i32);
        let n1v = _mm_set1_epi32(n1 as i32);
        let first = _mm_set1_epi32(lo1 as i32);
        let second = _mm_set1_epi32(lo2.wrapping_sub(n1) as i32);
        let out = out as *mut __m128i;
        for (h, j) in [_mm_setr_epi32(0, 1, 2, 3), _mm_setr_epi32(4, 5, 6, 7)]
            .into_iter()
            .enumerate()
        {
            let in_first = _mm_cmplt_epi32(j, n1v);
            let b = _mm_or_si128(
                _mm_and_si128(in_first, _mm_add_epi32(first, j)),
                _mm_andnot_si128(in_first, _mm_add_epi32(second, j)),
            );
            _mm_storeu_si128(out.add(2 * h), _mm_unpacklo_epi32(av, b));
            _mm_storeu_si128(out.add(2 * h + 1), _mm_unpackhi_epi32(av, b));
        }
    }
}

/// Portable [`write_span`] (see the x86_64 one).
///
/// # Safety
/// `out` has room for `SPAN` slots.
#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
unsafe fn write_span(out: *mut [u32; 2], a: u32, lo1: u32, n1: u32, lo2: u32) {
    for j in 0..SPAN as u32 {
        let b = if j < n1 {
            lo1.wrapping_add(j)
        } else {
            lo2.wrapping_add(j.wrapping_sub(n1))
        };
        // SAFETY: the caller gives room for `SPAN` slots.
        unsafe { out.add(j as usize).write([a, b]) };
    }
}

/// Detection for the step: afresh from the cells, or, under the Verlet skin
/// ([`crate::state::config::Shortcuts::skin`]), from the row's list, which is first rebuilt if
/// `rebinned` (the discs were binned this step, or the run starts with a binning but no list).
/// Returns the number of candidates (pairs + wall discs); see [`detect_row`].
///
/// # Safety
/// As [`detect_row`]; with a skin, the caller also owns row `row`'s list.
pub unsafe fn detect<R: Real>(
    w: &DetectView<R>,
    set: &DiscSet<R>,
    row: usize,
    rebinned: bool,
) -> u64 {
    if w.skin == 0.0 {
        // SAFETY: the caller's contract.
        return unsafe { detect_row(w, set, row) };
    }
    // SAFETY: the caller's contract.
    unsafe {
        if rebinned && !list_row(w, row) {
            return 0;
        }
        scan_row(w, set, row)
    }
}

/// Where the cell walk of [`walk_supercell`] files its candidates: `test(a, b)` makes the
/// item of a candidate pair and says whether to keep it; kept items go to `items`, unit after
/// unit, with each unit's end in `ends[at + u]`.
struct Filer<'s, T, F> {
    items: &'s mut Vec<T>,
    /// Candidate pairs written by [`Filer::span`] and not yet tested.
    slots: &'s mut Vec<[u32; 2]>,
    ends: &'s mut [u32],
    /// `local * UNITS`: where this supercell's units start in `ends`.
    at: usize,
    /// Most items the row may hold (checked once per disc).
    max: u64,
    test: F,
}

impl<T: Copy, F: FnMut(usize, usize) -> (T, bool)> Filer<'_, T, F> {
    /// Whether the row holds more than its budget.
    #[inline(always)]
    fn full(&self) -> bool {
        self.items.len() as u64 > self.max
    }
    /// Room for [`Filer::span`]'s writes (call once before them); false if out of memory.
    fn reserve_span(&mut self) -> bool {
        self.slots.clear();
        self.slots.try_reserve(SLOTS + SPAN).is_ok()
    }

    /// The candidates of disc `a` (in order): `n1` discs from `lo1`, then `n2` from `lo2`.
    /// Writes `SPAN` slots whatever the counts, so the common case has no branch on them.
    #[inline(always)]
    fn span(&mut self, a: u32, lo1: u32, n1: u32, lo2: u32, n2: u32) {
        let n = n1 as usize + n2 as usize;
        let len = self.slots.len();
        if n <= SPAN {
            // SAFETY: `len <= SLOTS` (a full buffer is tested before the next disc, see
            // `add`) and the room is `SLOTS + SPAN` (`reserve_span`); `[u32; 2]` is `Copy`.
            unsafe {
                write_span(self.slots.as_mut_ptr().add(len), a, lo1, n1, lo2);
                self.slots.set_len(len + n);
            }
        } else {
            // Rare (a crowded neighbourhood): the slots in pieces, tested as they fill.
            for b in (lo1..lo1 + n1).chain(lo2..lo2 + n2) {
                if self.slots.len() == self.slots.capacity() {
                    self.test_pending();
                }
                self.slots.push([a, b]);
            }
        }
    }

    /// [`Filer::span`], then the test of the slots once they are full enough (before the next
    /// disc's span); false if the row is then over its budget.
    #[inline(always)]
    fn add(&mut self, a: u32, lo1: u32, n1: u32, lo2: u32, n2: u32) -> bool {
        self.span(a, lo1, n1, lo2, n2);
        self.slots.len() < SLOTS || self.test_spans()
    }

    /// Test the pending slots, in order; false if the row is over its budget.
    #[inline(always)]
    fn test_spans(&mut self) -> bool {
        self.test_pending();
        !self.full()
    }

    #[inline(always)]
    fn test_pending(&mut self) {
        let test = &mut self.test;
        keep_if(self.items, self.slots, |[a, b]| {
            test(a as usize, b as usize)
        });
        self.slots.clear();
    }

    /// Unit `u` of the supercell has had all its candidates.
    #[inline(always)]
    fn unit_done(&mut self, u: usize) {
        self.ends[self.at + u] = self.items.len() as u32;
    }
}

/// Walk every candidate pair of supercell `sc` of row `row` (discs in cells that touch), unit
/// by unit: inside the supercell (by ascending `a`, then `b`), then towards each forward
/// neighbour of [`FORWARD`]. False if the sink filled up.
///
/// Works in supercell-local cell coordinates: the key of local cell `(lc, lr)` of supercell
/// `S` is `S kx ky + lr kx + lc`, and the padding cells past the grid's edge are simply empty, so
/// the loops need neither divisions nor bounds checks on cells.
///
/// # Safety
/// Detection phase: `start` is stable (after the prefix phase of the binning in force).
#[inline(always)]
unsafe fn walk_supercell<R: Real, T: Copy, F: FnMut(usize, usize) -> (T, bool)>(
    w: &DetectView<R>,
    row: usize,
    sc: usize,
    sink: &mut Filer<T, F>,
) -> bool {
    let lay = w.lay;
    let (sdx, sdy) = (lay.sdx, lay.sdy);
    let kk = lay.group();
    let cell = |key: usize| {
        // SAFETY: detection phase (the function's contract): the sorted arrays and `start`
        // were written by the prefix and scatter phases before their barriers and are only
        // read until the next step's binning.
        unsafe { sorted_range(w.start, key..key + 1) }
    };
    let s = row * sdx + sc;
    let base = s * kk;
    // SAFETY: as above.
    let discs = unsafe { sorted_range(w.start, base..base + kk) };
    // Inside the supercell: pairs in a cell and with the forward neighbours inside it.
    // Keys run row by row inside a supercell, so "the rest of this cell and the cell to
    // the right" is one contiguous range of sorted positions, and so are the three cells
    // of the row above: two ranges per disc, read off its cell's key (`inner_reach`), with
    // no loop over cells. Cells hold about one disc, so a loop per cell and per range ends
    // after 0-4 turns, and each end is a mispredicted branch (3 a disc, most of detection's
    // time; cachegrind). Instead each disc writes a fixed `SPAN` of candidate slots, of which
    // the first `n` count, and the tests run over the slots in one long loop.
    if !discs.is_empty() {
        if !sink.reserve_span() {
            return false;
        }
        for a in discs.clone() {
            // SAFETY: as above (`cell_key` is written in the gather phase only).
            let lk = unsafe { w.cell_key.get(a) } as usize - base;
            let [e, lo, hi] = lay.inner_reach(lk);
            // SAFETY: as above; the keys are inside the supercell or its end.
            let (e, lo, hi) = unsafe {
                (
                    w.start.get(base + e as usize),
                    w.start.get(base + lo as usize),
                    w.start.get(base + hi as usize),
                )
            };
            let first = a as u32 + 1;
            // One crowded cell alone can hold N^2/2 pairs: `add` checks as they grow.
            if !sink.add(a as u32, first, e - first, lo, hi - lo) {
                return false;
            }
        }
        if !sink.test_spans() {
            return false;
        }
    }
    sink.unit_done(0);
    // Towards each forward neighbour supercell: every border cell with the runs of cells it
    // touches across the border, from the layout's table of them (`border_reach`). The pairs
    // go cell pair by cell pair, every disc of the border cell against one cell across, then
    // the next; a border cell of one disc gives them in that order with one span for the
    // three cells above it, where a span per cell pair cost three. (One span per disc for
    // every border cell would change the pairs' order, and with it the bits: tried, it also
    // raised collisions by 3-5% on the dense scenes.)
    for (di, &(dc, dr)) in FORWARD.iter().enumerate() {
        let target = step2(sc, row, dc, dr, sdx, sdy);
        if let (Some((tc, tr)), false) = (target, discs.is_empty()) {
            let tbase = (tr * sdx + tc) * kk;
            // SAFETY: as above; the table's keys are inside the neighbour or its end.
            let start = |k: u32| unsafe { w.start.get(tbase + k as usize) };
            for &[h, lo1, hi1, lo2, hi2] in lay.border(di) {
                let here = cell(base + h as usize);
                match here.len() {
                    0 => {}
                    1 => {
                        let (s1, s2) = (start(lo1), start(lo2));
                        let (n1, n2) = (start(hi1) - s1, start(hi2) - s2);
                        if !sink.add(here.start as u32, s1, n1, s2, n2) {
                            return false;
                        }
                    }
                    _ => {
                        for t in (lo1..hi1).chain(lo2..hi2) {
                            let there = cell(tbase + t as usize);
                            let (lo, n) = (there.start as u32, there.len() as u32);
                            for a in here.clone() {
                                if !sink.add(a as u32, lo, n, 0, 0) {
                                    return false;
                                }
                            }
                        }
                    }
                }
            }
            if !sink.test_spans() {
                return false;
            }
        }
        sink.unit_done(1 + di);
    }
    true
}

/// Whether candidate pair `a`, `b` overlaps at the current positions of `set` (`contact`:
/// the squared contact distance), with the pair, for [`keep_if`].
///
/// # Safety
/// Detection phase: positions are read-only.
#[inline(always)]
unsafe fn pair_at<R: Real>(set: &DiscSet<R>, contact: f64, a: usize, b: usize) -> ([u32; 2], bool) {
    // SAFETY: the function's contract.
    let d2 = unsafe { gap(set, a, b).2 };
    ([a as u32, b as u32], d2 <= contact)
}

/// `(dx, dy, d2)` from `a` to `b` at the positions of `set`.
///
/// The contact test is in f64 whatever `R` is (for f64 the conversions are no-ops). The
/// difference of two stored values is exact in f64, so in f32 the test decides exactly as the
/// validator does on the same state; its overlap margins are 1e-7 on a squared distance of
/// 4r^2, far inside f32 rounding (8e-4 for r = 34), and a pair resolved across a margin breaks
/// its conservation rule (measured: 8 violations on rush-100k-0.9 with the test in f32).
///
/// # Safety
/// Detection phase: positions are read-only.
#[inline(always)]
unsafe fn gap<R: Real>(set: &DiscSet<R>, a: usize, b: usize) -> (f64, f64, f64) {
    // SAFETY: the function's contract.
    let ((xa, ya), (xb, yb)) =
        unsafe { ((set.x.get(a), set.y.get(a)), (set.x.get(b), set.y.get(b))) };
    let (dx, dy) = (xb.to_f64() - xa.to_f64(), yb.to_f64() - ya.to_f64());
    (dx, dy, dx * dx + dy * dy)
}

/// The arena of task `task` (a row, or a tile of one).
///
/// # Safety
/// Detection phase: the caller owns the task's supercell row.
#[allow(clippy::mut_from_ref)]
unsafe fn arena_of<'w, R: Real>(w: &DetectView<'w, R>, task: usize) -> &'w mut RowArena<R> {
    // SAFETY: the caller owns this task's row, and with it the arena, in the detection phase.
    unsafe { &mut w.rows.slice_mut(task..task + 1)[0] }
}

/// Reset the arena of task `task` of row `row` for a new step, so every unit is examined in
/// the first pass.
///
/// # Safety
/// Detection phase: the caller owns row `row` of the arenas.
#[allow(clippy::mut_from_ref)]
unsafe fn open_task<'w, R: Real>(
    w: &DetectView<'w, R>,
    row: usize,
    task: usize,
) -> &'w mut RowArena<R> {
    // SAFETY: the function's contract.
    let arena = unsafe { arena_of(w, task) };
    arena.pairs.clear();
    arena.kept.clear();
    arena.walls.clear();
    arena.dist.clear();
    arena.clean.fill(0);
    arena.row_clean.fill(0);
    arena.sparse.fill(false);
    // Supercells changed at stamp 1: everything is new to the first pass.
    w.row_changed[row].store(1, Relaxed);
    arena
}

/// File the wall-overlapping discs of supercell `sc` of `row` (current positions of `set`),
/// the arena's column `local`.
///
/// # Safety
/// Detection phase: `start` is stable, `set` read-only.
#[inline]
unsafe fn walls_of<R: Real>(
    w: &DetectView<R>,
    set: &DiscSet<R>,
    arena: &mut RowArena<R>,
    row: usize,
    sc: usize,
    local: usize,
) {
    let lay = w.lay;
    let s = row * lay.sdx + sc;
    let base = s * lay.group();
    // Cells are at least 2r wide (2r + s under a skin, while no disc has moved s / 2 since
    // it was binned) and discs outside the box are binned into its edge cells, so only a
    // supercell on the edge can hold a disc that overlaps a wall.
    let on_edge = row == 0 || row + 1 == lay.sdy || sc == 0 || sc + 1 == lay.sdx;
    if on_edge || !w.shortcuts.edge_walls {
        // SAFETY: the function's contract.
        for a in unsafe { sorted_range(w.start, base..base + lay.group()) } {
            // SAFETY: as above.
            let (x, y) = unsafe { (set.x.get(a), set.y.get(a)) };
            if model::overlaps_wall(x, y, w.r, w.l) {
                arena.walls.push(a as u32);
            }
        }
    }
    arena.wall_end[local] = arena.walls.len() as u32;
}

/// Count `added` pairs into the step's total; false (setting `ctl.too_dense`) past `max`.
fn within_budget<R: Real>(
    w: &DetectView<R>,
    total: &std::sync::atomic::AtomicU64,
    added: u64,
    max: u64,
) -> bool {
    if total.fetch_add(added, Relaxed) + added > max {
        w.too_dense.store(true, Relaxed);
        return false;
    }
    true
}

/// The order in which a unit's `n` pairs are resolved, from `streams` streams: the unit cut
/// into `streams` runs, then the first pair of each run, the second of each, and so on.
///
/// Detection finds a disc's pairs one after another, and each pair's new velocities are the
/// next one's input, so in that order a core runs one dependency chain (about 30 cycles a
/// pair) where it could run several. Pairs a run apart lie far apart in the supercell and
/// rarely share a disc. `streams` 1 (or 0) is detection's order.
///
/// Calls `f` with each index in turn: plain loops, where an iterator of the same order
/// (`flat_map` of `step_by`) was not inlined and took 8% of a 10k-disc run.
#[inline(always)]
pub fn stream_order(n: usize, streams: usize, mut f: impl FnMut(usize)) {
    let run = n.div_ceil(streams.max(1)).max(1);
    for j in 0..run.min(n) {
        let mut i = j;
        while i < n {
            f(i);
            i += run;
        }
    }
}

/// The kept pairs of the arena with their geometry (computed for them alone: detection tests
/// six candidates for each it keeps), each unit's in [`stream_order`] for `streams`, and the
/// number of candidates (pairs + wall discs). `width`: the arena's supercell columns. With
/// `observe`, each pair's `|d|` too (`RowArena::dist`): its root taken once a step here,
/// where the pass over the pairs is already paid, rather than at every examination.
///
/// # Safety
/// Detection phase: positions are read-only.
unsafe fn finish_pairs<R: Real>(
    set: &DiscSet<R>,
    arena: &mut RowArena<R>,
    width: usize,
    streams: usize,
    observe: bool,
) -> u64 {
    arena.pairs.clear();
    arena.pairs.reserve(arena.kept.len());
    arena.dist.clear();
    if observe {
        arena.dist.reserve(arena.kept.len());
    }
    // Written through a local length, as in `keep_if`.
    let (out, cap, mut len) = (arena.pairs.as_mut_ptr(), arena.pairs.capacity(), 0);
    let squares = arena.dist.as_mut_ptr();
    let mut lo = 0;
    for &end in &arena.unit_end[..width * UNITS] {
        let kept = &arena.kept[lo..end as usize];
        lo = end as usize;
        stream_order(kept.len(), streams, |i| {
            let [a, b] = kept[i];
            // SAFETY: the function's contract.
            let (dx, dy, d2) = unsafe { gap(set, a as usize, b as usize) };
            let pair = SPair {
                a,
                b,
                g: PairGeom {
                    dx: R::from_f64(dx),
                    dy: R::from_f64(dy),
                    inv_d2: model::inv_d2(R::from_f64(d2)),
                },
            };
            // Never fails: the units' runs add up to at most the kept pairs, and
            // `stream_order` visits each index once (its test); the check keeps a bug there
            // from writing out of bounds.
            assert!(len < cap);
            // SAFETY: `len < cap`, so `out + len` is allocated; `SPair` is `Copy`.
            unsafe { out.add(len).write(pair) };
            if observe {
                // SAFETY: `dist` has room for the kept pairs too (reserved above), and
                // `len` is below their count as for `pairs`.
                unsafe { squares.add(len).write(model::distance2(&pair.g)) };
            }
            len += 1;
        });
    }
    // SAFETY: the first `len` pairs are written above.
    unsafe { arena.pairs.set_len(len) };
    debug_assert_eq!(arena.pairs.len(), arena.kept.len());
    if observe {
        // SAFETY: the first `len` squares are written above.
        unsafe { arena.dist.set_len(len) };
        // The squares were written beside the pairs, the roots come in a loop of their own,
        // which the compiler turns into packed square roots (two an instruction): the bits of
        // `model::distance`.
        arena.dist.iter_mut().for_each(|d| *d = d.sqrt());
    }
    (arena.pairs.len() + arena.walls.len()) as u64
}

/// Fill the arena of supercell row `row` from the cells, and mark its supercells changed
/// (stamp 1), so every unit is examined in the first pass. Returns the number of candidates
/// (pairs + wall discs). Stops early, setting `ctl.too_dense`, once the step's pairs exceed
/// the budget.
///
/// # Safety
/// Detection phase, after gather into `set`: the calling worker owns row `row` of the arenas
/// and of `changed`; `set` is read-only.
pub unsafe fn detect_row<R: Real>(w: &DetectView<R>, set: &DiscSet<R>, row: usize) -> u64 {
    let contact = model::contact_d2(w.r.to_f64());
    // SAFETY: the function's contract.
    unsafe {
        fill_row(w, set, row, |arena, sc, local| {
            let mut sink = Filer {
                items: &mut arena.kept,
                slots: &mut arena.slots,
                ends: &mut arena.unit_end,
                at: local * UNITS,
                max: w.max_pairs,
                // Positions are read-only in the detection phase (the function's contract).
                test: |a, b| pair_at(set, contact, a, b),
            };
            walk_supercell(w, row, sc, &mut sink)
        })
    }
}

/// Fill the arenas of row `row` supercell by supercell, tile by tile: each supercell's wall
/// discs, then `pairs(arena, sc, local)` adds its units' pairs (`local`: its column in the
/// tile's arena; false: too many). Marks the supercells changed (stamp 1) and keeps the
/// step's pair budget; returns the row's candidates, 0 (with `ctl.too_dense` set) past it.
///
/// # Safety
/// As [`detect_row`].
#[inline(always)]
unsafe fn fill_row<R: Real>(
    w: &DetectView<R>,
    set: &DiscSet<R>,
    row: usize,
    mut pairs: impl FnMut(&mut RowArena<R>, usize, usize) -> bool,
) -> u64 {
    let lay = w.lay;
    let mut found = 0;
    for k in 0..lay.tiles {
        // SAFETY: the function's contract.
        let arena = unsafe { open_task(w, row, row * lay.tiles + k) };
        let cols = lay.tile_cols(k);
        for sc in cols.clone() {
            let local = sc - cols.start;
            let before = arena.kept.len();
            w.changed[row * lay.sdx + sc].store(1, Relaxed);
            // SAFETY: the function's contract.
            unsafe { walls_of(w, set, arena, row, sc, local) };
            if !pairs(arena, sc, local) {
                w.too_dense.store(true, Relaxed);
                return 0;
            }
            let added = (arena.kept.len() - before) as u64;
            if !within_budget(w, w.pairs_total, added, w.max_pairs) {
                return 0;
            }
        }
        // SAFETY: the function's contract.
        found += unsafe { finish_pairs(set, arena, cols.len(), lay.streams, w.observe) };
    }
    found
}

/// Rebuild row `row`'s Verlet list: every candidate pair closer than `2r + s` at the home
/// positions (where the discs were binned), unit by unit in the order [`detect_row`] walks
/// them. False (with `ctl.too_dense` set) if the step's lists exceed four times the pair
/// budget.
///
/// # Safety
/// Detection phase of a step that binned (or the first step of a resumed run): the caller owns
/// row `row`'s list; `start` and the home positions are read-only.
unsafe fn list_row<R: Real>(w: &DetectView<R>, row: usize) -> bool {
    let max = w.max_pairs.saturating_mul(4);
    let lay = w.lay;
    for k in 0..lay.tiles {
        // SAFETY: the caller owns this row's arenas in the detection phase.
        let arena = unsafe { arena_of(w, row * lay.tiles + k) };
        arena.list.clear();
        let cols = lay.tile_cols(k);
        for sc in cols.clone() {
            let before = arena.list.len();
            let reach2 = w.list_reach2;
            let mut sink = Filer {
                items: &mut arena.list,
                slots: &mut arena.slots,
                ends: &mut arena.list_end,
                at: (sc - cols.start) * UNITS,
                max,
                // The pairs closer than the list's reach at the positions the discs were binned
                // at.
                test: |a, b| {
                    // SAFETY: the home positions are read-only in the detection phase.
                    let ([xa, ya], [xb, yb]) = unsafe { (w.home.get(a), w.home.get(b)) };
                    let (dx, dy) = (xb.to_f64() - xa.to_f64(), yb.to_f64() - ya.to_f64());
                    ([a as u32, b as u32], dx * dx + dy * dy <= reach2)
                },
            };
            // SAFETY: the function's contract.
            if !unsafe { walk_supercell(w, row, sc, &mut sink) } {
                w.too_dense.store(true, Relaxed);
                return false;
            }
            if !within_budget(w, w.list_total, (arena.list.len() - before) as u64, max) {
                return false;
            }
        }
    }
    true
}

/// Fill the arena of row `row` from its Verlet list: the listed pairs that overlap now, in the
/// list's order, and the wall discs (see [`detect_row`]).
///
/// # Safety
/// As [`detect_row`], with the row's list built since the discs were last binned.
unsafe fn scan_row<R: Real>(w: &DetectView<R>, set: &DiscSet<R>, row: usize) -> u64 {
    let contact = model::contact_d2(w.r.to_f64());
    // SAFETY: the function's contract.
    unsafe {
        fill_row(w, set, row, |arena, _, local| {
            let mut lo = match local {
                0 => 0,
                _ => arena.list_end[local * UNITS - 1] as usize,
            };
            for u in 0..UNITS {
                let hi = arena.list_end[local * UNITS + u] as usize;
                keep_if(&mut arena.kept, &arena.list[lo..hi], |[a, b]| {
                    pair_at(set, contact, a as usize, b as usize)
                });
                lo = hi;
                arena.unit_end[local * UNITS + u] = arena.kept.len() as u32;
            }
            true
        })
    }
}

/// Append `test(c)` for each candidate `c` of `from`, in order, keeping the items it says to.
///
/// 10-30% of candidates overlap, often enough for a branch on the test to mispredict costly:
/// every item is written and the test decides whether the length covers it (measured: 2.6 ms
/// against 3.3 ms per step on rush-100k-0.7; and 1.11 against 1.67 ms for the list's scan with
/// a skin of 2 r, where only one listed pair in eight overlaps). The length and the end
/// pointer live in registers for the loop: pushed one by one, the `Vec`'s length went to
/// memory and came back for every candidate (LLVM cannot tell the item stores from the
/// `Vec`'s fields), a store-to-load chain in detection's hottest loop; cachegrind counted 6%
/// of a rush-100k-0.7 run's instructions for it (`notes/design.md`, "Detection's test loop,
/// border cells and the move's coordinates").
#[inline(always)]
fn keep_if<S: Copy, T: Copy>(items: &mut Vec<T>, from: &[S], mut test: impl FnMut(S) -> (T, bool)) {
    items.reserve(from.len());
    let mut len = items.len();
    let out = items.as_mut_ptr();
    for &c in from {
        let (item, keep) = test(c);
        // SAFETY: room for every candidate was reserved above and `len` grows by at most one
        // a candidate, so `out + len` is allocated; the item is written before the length
        // covers it, and `T` is `Copy` (nothing to drop or leak).
        unsafe { out.add(len).write(item) };
        len += keep as usize;
    }
    // SAFETY: the first `len` items are written (above, or before this call).
    unsafe { items.set_len(len) };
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

#[cfg(test)]
mod tests {
    use super::stream_order;

    fn order(n: usize, streams: usize) -> Vec<usize> {
        let mut v = Vec::new();
        stream_order(n, streams, |i| v.push(i));
        v
    }

    #[test]
    fn stream_order_is_a_permutation_that_interleaves_runs() {
        for n in 0..70 {
            for streams in 1..9 {
                let order = order(n, streams);
                let mut seen = order.clone();
                seen.sort_unstable();
                assert_eq!(seen, (0..n).collect::<Vec<_>>(), "n {n}, streams {streams}");
                let run = n.div_ceil(streams).max(1);
                // Consecutive pairs come from different runs, except where the last run is
                // short and the order wraps to the next position of the first run.
                for w in order.windows(2) {
                    assert!(w[1] == w[0] + run || w[1] % run == w[0] % run + 1 && w[1] < run);
                }
            }
        }
        assert_eq!(order(10, 1), (0..10).collect::<Vec<_>>());
        assert_eq!(order(10, 4), [0, 3, 6, 9, 1, 4, 7, 2, 5, 8]);
    }
}
