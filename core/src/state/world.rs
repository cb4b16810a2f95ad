//! The state a run shares between workers: the two disc sets (this step's order and the
//! next), the binning arrays, the per-row pair arenas and the change stamps of the resolve
//! loop, over the run's [`Layout`] and [`Control`] block. Allocated once per run ([`Buffers`])
//! and lent to a [`World`] for the steps; every driver (reference, pinned, rayon, MPI) walks
//! the one step of `engine::step` over it through its executor, and each phase's kernels
//! take the part of the world their phase may touch: binning a range of keys, detection its
//! view (`kernels::detect::DetectView`: the sorted cells and the arenas), resolution its view
//! (`kernels::resolve::ResolveView`: velocities, pairs and stamps, never the scene).

use crate::geometry::grid::FORWARD;
use crate::physics::model::PairGeom;
use crate::physics::real::Real;
use crate::physics::scene::Scene;
use crate::state::config::{RunConfig, Shortcuts};
use crate::state::control::Control;
use crate::state::layout::{Layout, list_reach};
use crate::state::start::Start;
use crate::team::{SharedSlice, Shares};
use crossbeam::utils::CachePadded;
use std::sync::atomic::{AtomicU32, AtomicU64};

/// Sub-passes of the supercell schedule: inside, then the four forward directions in two
/// parities (`crate::kernels::resolve::supercell`); the arenas keep one flag per sub-pass.
pub const SUBPASSES: usize = 1 + 2 * FORWARD.len();

/// Units per supercell: inside, then the four forward directions of [`FORWARD`].
pub const UNITS: usize = 1 + FORWARD.len();

/// An overlapping pair by sorted position, with its geometry.
#[derive(Clone, Copy, Debug)]
pub struct SPair<R = f64> {
    /// Sorted position of the first disc (in the unit's own supercell).
    pub a: u32,
    /// Sorted position of the second disc.
    pub b: u32,
    /// Geometry from `a` to `b`.
    pub g: PairGeom<R>,
}

impl<R: Real> SPair<R> {
    /// A placeholder for buffers that are filled right after they are sized.
    pub const EMPTY: SPair<R> = SPair {
        a: 0,
        b: 0,
        g: PairGeom {
            dx: R::ZERO,
            dy: R::ZERO,
            inv_d2: R::ZERO,
        },
    };
}

/// The candidates of one row of supercells: for supercell column `c`, unit `u` holds
/// `pairs[unit_end[c*UNITS + u - 1]..unit_end[c*UNITS + u]]` and walls
/// `walls[wall_end[c - 1]..wall_end[c]]`.
#[derive(Clone, Debug, Default)]
pub struct RowArena<R = f64> {
    /// Pairs of all units of the row, unit after unit.
    pub pairs: Vec<SPair<R>>,
    /// End offset of each unit in `pairs`.
    pub unit_end: Vec<u32>,
    /// Sorted positions of discs that overlap a wall, supercell after supercell.
    pub walls: Vec<u32>,
    /// End offset of each supercell's walls.
    pub wall_end: Vec<u32>,
    /// Stamp at which each unit was last found with nothing colliding (0: dirty).
    pub clean: Vec<u32>,
    /// Per sub-pass: stamp at which a scan of the whole row found nothing to resolve, so the
    /// row can be passed over until a supercell it reaches changes (0: scan it).
    pub row_clean: Vec<u32>,
    /// Per sub-pass: whether few of the pairs the row examined last time collided, so the
    /// next time it resolves them with the jumping coding (see `model::resolve_pair_as`).
    pub sparse: Vec<bool>,
    /// Under a Verlet skin: the candidate pairs of the row closer than `2r + s` where the
    /// discs were binned, unit after unit as in `pairs` (kept until the discs are binned again).
    pub list: Vec<[u32; 2]>,
    /// End offset of each unit in `list`.
    pub list_end: Vec<u32>,
    /// Detection's scratch: candidate pairs not yet tested (see `detect`).
    pub slots: Vec<[u32; 2]>,
    /// Detection's scratch: the overlapping pairs found, before their geometry is computed.
    pub kept: Vec<[u32; 2]>,
    /// Under `--observe`: each pair's `|d|` ([`crate::physics::model::distance`]),
    /// beside `pairs`. A pair's geometry is fixed through a step's passes, so detection takes
    /// the root once and resolution multiplies: a root at every examination cost 2.9 ms a step
    /// on rush-100k-0.9 at T = 1, and a store of a sum per pair at every examination 1.2 ms
    /// at T = 2 (`notes/design.md`, "Known gaps").
    pub dist: Vec<f64>,
}

impl<R: Real> RowArena<R> {
    /// An empty arena for a row of `sd` supercells.
    pub fn new(sd: usize) -> Self {
        RowArena {
            unit_end: vec![0; sd * UNITS],
            list_end: vec![0; sd * UNITS],
            wall_end: vec![0; sd],
            clean: vec![0; sd * UNITS],
            row_clean: vec![0; SUBPASSES],
            sparse: vec![false; SUBPASSES],
            ..RowArena::default()
        }
    }

    /// Pairs of unit `u` of supercell column `c`.
    #[inline]
    pub fn unit(&self, c: usize, u: usize) -> std::ops::Range<usize> {
        let i = c * UNITS + u;
        let lo = if i == 0 {
            0
        } else {
            self.unit_end[i - 1] as usize
        };
        lo..self.unit_end[i] as usize
    }

    /// Wall discs of supercell column `c`.
    #[inline]
    pub fn walls_of(&self, c: usize) -> std::ops::Range<usize> {
        let lo = if c == 0 {
            0
        } else {
            self.wall_end[c - 1] as usize
        };
        lo..self.wall_end[c] as usize
    }
}

/// One copy of the discs in the engine's own order (cell order of some step).
pub struct SetBuf<R> {
    x: Vec<R>,
    y: Vec<R>,
    v: Vec<[R; 2]>,
    id: Vec<u32>,
    origin: Vec<[f64; 2]>,
}

impl<R: Real> SetBuf<R> {
    fn new(n: usize) -> Self {
        SetBuf {
            x: vec![R::ZERO; n],
            y: vec![R::ZERO; n],
            v: vec![[R::ZERO; 2]; n],
            id: vec![0; n],
            origin: Vec::new(),
        }
    }
}

/// Shared view of a [`SetBuf`]. Velocities are interleaved: resolution reads and writes both
/// components of a disc together, so one cache access serves both.
pub struct DiscSet<'a, R = f64> {
    /// Positions.
    pub x: SharedSlice<'a, R>,
    /// See `x`.
    pub y: SharedSlice<'a, R>,
    /// Velocities `[vx, vy]`.
    pub v: SharedSlice<'a, [R; 2]>,
    /// The id of the disc at each index.
    pub id: SharedSlice<'a, u32>,
    /// Under `--observe` in one process, where each disc was when the run started (its
    /// displacement's origin), carried with it by the gather: read in the set's own order,
    /// it costs no look-up by id. Empty elsewhere ([`Buffers::keep_origin`]).
    pub origin: SharedSlice<'a, [f64; 2]>,
}

impl<'a, R: Real> DiscSet<'a, R> {
    /// Move the discs at indices `from` to start at index `at` (the two may overlap), every
    /// column: a distributed rank's set closing the gaps its leavers left.
    ///
    /// # Safety
    /// No other thread touches these indices of the set meanwhile.
    pub unsafe fn copy_within(&self, from: std::ops::Range<usize>, at: usize) {
        let end = from.end.max(at + from.len());
        // SAFETY: the function's contract.
        unsafe {
            self.x.slice_mut(0..end).copy_within(from.clone(), at);
            self.y.slice_mut(0..end).copy_within(from.clone(), at);
            self.v.slice_mut(0..end).copy_within(from.clone(), at);
            self.id.slice_mut(0..end).copy_within(from.clone(), at);
            if !self.origin.is_empty() {
                self.origin.slice_mut(0..end).copy_within(from, at);
            }
        }
    }

    fn new(b: &'a mut SetBuf<R>) -> Self {
        DiscSet {
            x: SharedSlice::new(&mut b.x),
            y: SharedSlice::new(&mut b.y),
            v: SharedSlice::new(&mut b.v),
            id: SharedSlice::new(&mut b.id),
            origin: SharedSlice::new(&mut b.origin),
        }
    }
}

/// Owned buffers behind a [`World`].
pub struct Buffers<R = f64> {
    pub(crate) key_of: Vec<u32>,
    pub(crate) rank: Vec<u32>,
    pub(crate) cell_key: Vec<u32>,
    pub(crate) counts: Vec<AtomicU32>,
    pub(crate) start: Vec<u32>,
    pub(crate) order: Vec<u32>,
    pub(crate) sets: [SetBuf<R>; 2],
    pub(crate) home: Vec<[R; 2]>,
    pub(crate) rows: Vec<RowArena<R>>,
    pub(crate) changed: Vec<AtomicU32>,
    pub(crate) row_changed: Vec<AtomicU32>,
    pub(crate) work: Vec<AtomicU64>,
    pub(crate) pass_work: Vec<AtomicU64>,
    pub(crate) claimed: Vec<AtomicU64>,
    pub(crate) chunk_sum: Vec<CachePadded<AtomicU64>>,
    pub(crate) strays: Vec<u32>,
    pub(crate) stray_count: Vec<CachePadded<AtomicU64>>,
    pub(crate) zone_count: Vec<CachePadded<AtomicU64>>,
}

impl<R: Real> Buffers<R> {
    /// Buffers for `n` discs on `lay`, for `threads` workers (under a skin, with each disc's
    /// home position).
    pub fn new(n: usize, lay: &Layout, threads: usize) -> Self {
        Buffers {
            home: vec![[R::ZERO; 2]; if lay.skin > 0.0 { n } else { 0 }],
            key_of: vec![0; n],
            rank: vec![0; n],
            cell_key: vec![0; n],
            counts: zeroed_counters(lay.keys()),
            start: vec![0; lay.keys() + 1],
            order: vec![0; n],
            sets: [SetBuf::new(n), SetBuf::new(n)],
            rows: (0..lay.tasks())
                .map(|t| RowArena::new(lay.tile_cols(t % lay.tiles).len()))
                .collect(),
            changed: (0..lay.supercells()).map(|_| AtomicU32::new(0)).collect(),
            row_changed: (0..lay.sdy).map(|_| AtomicU32::new(0)).collect(),
            work: (0..2 * lay.sdy).map(|_| AtomicU64::new(0)).collect(),
            pass_work: (0..2 * lay.tasks()).map(|_| AtomicU64::new(0)).collect(),
            claimed: (0..lay.sdy).map(|_| AtomicU64::new(0)).collect(),
            chunk_sum: (0..threads.max(1))
                .map(|_| CachePadded::new(AtomicU64::new(0)))
                .collect(),
            strays: vec![0; n],
            stray_count: (0..threads.max(1))
                .map(|_| CachePadded::new(AtomicU64::new(0)))
                .collect(),
            zone_count: (0..threads.max(1))
                .map(|_| CachePadded::new(AtomicU64::new(0)))
                .collect(),
        }
    }

    /// Under `--observe`, room in both sets for each of `n` discs' start, which the sets
    /// carry with the discs (the gather, and a distributed rank's migrations), so that the
    /// workers add the displacements of the observables in the set's own order and the state
    /// needs no write-back for them. Filled with the first step's set ([`World::fill_first`],
    /// or a rank's first fill).
    pub fn keep_origin(&mut self, n: usize, cfg: &RunConfig) {
        let n = if cfg.observe { n } else { 0 };
        for set in &mut self.sets {
            set.origin = vec![[0.0; 2]; n];
        }
    }
}

/// `n` counters at zero, from zeroed memory: a page of them is faulted in only when a worker
/// first counts into it, so a rank of the distributed engine, which counts the keys of its
/// strip only, holds those pages and not the whole grid's.
fn zeroed_counters(n: usize) -> Vec<AtomicU32> {
    let mut zeros = std::mem::ManuallyDrop::new(vec![0u32; n]);
    let (ptr, len, cap) = (zeros.as_mut_ptr(), zeros.len(), zeros.capacity());
    // SAFETY: `AtomicU32` has the size, alignment and bit validity of `u32`, so the vector's
    // allocation (taken over from `zeros`, which is never dropped) holds `len` valid counters
    // at zero, and frees with the same layout.
    unsafe { Vec::from_raw_parts(ptr.cast::<AtomicU32>(), len, cap) }
}

/// Shared views of the scene and the buffers for one run.
pub struct World<'a, R = f64> {
    /// Layout of cells and supercells.
    pub lay: &'a Layout,
    /// Radius.
    pub r: R,
    /// Side of the box.
    pub l: R,
    /// Approach tolerance.
    pub tol: R,
    /// Whether the kernels add up the collisions' impulses (`RunConfig::observe`).
    pub observe: bool,
    /// Number of discs.
    pub n: usize,
    /// Pair budget of a step.
    pub max_pairs: u64,
    /// The shortcuts in force.
    pub shortcuts: Shortcuts,
    /// The first step of this run (1, or the step after the checkpoint it resumes): it always
    /// sorts, since the disc set has no cell order of this run yet (unless it resumes a
    /// binning, `binned_at_start`).
    pub first_step: u64,
    /// The Verlet skin `s` (0: detection afresh every step; [`Shortcuts::skin`]).
    pub skin: f64,
    /// `(s / 2)^2`: a disc moved farther than `s / 2` from its home makes the step bin again.
    pub half_skin2: f64,
    /// The squared distance at home within which a pair is listed ([`list_reach`]).
    pub list_reach2: f64,
    /// Under a skin, where each disc of the current order was when it was last binned.
    pub home: SharedSlice<'a, [R; 2]>,
    /// The run resumes a checkpoint's binning (its skin, home positions and order): its first
    /// step sorts only if a disc has moved too far, as the run that was stopped would have.
    pub binned_at_start: bool,

    scene: SceneRef,
    /// Scene arrays, by id.
    pub x: SharedSlice<'a, f64>,
    /// See `x`.
    pub y: SharedSlice<'a, f64>,
    /// See `x`.
    pub vx: SharedSlice<'a, f64>,
    /// See `x`.
    pub vy: SharedSlice<'a, f64>,
    /// Key of each disc's cell, by index in the set being moved (written in the move phase).
    pub key_of: SharedSlice<'a, u32>,
    /// Each disc's arrival number at its key's count (the value its `fetch_add` returned), by
    /// index in the set being moved: its slot inside the key, before the key is sorted.
    pub rank: SharedSlice<'a, u32>,
    /// Key of the cell of each sorted position of the current order (written in the gather
    /// phase, or from a resumed binning), so the move can tell whether a disc left its cell and
    /// detection where each disc's candidates are.
    pub cell_key: SharedSlice<'a, u32>,
    /// Per-key counts (zeroed again in the prefix phase).
    pub counts: &'a [AtomicU32],
    /// Start of each key's discs in the sorted order (`keys + 1` entries).
    pub start: SharedSlice<'a, u32>,
    /// For each sorted position, the index of its disc in the source set (the previous
    /// step's order), by key, ascending within a key.
    pub order: SharedSlice<'a, u32>,
    /// The discs in the engine's order: two copies that swap roles each time a step sorts
    /// (see [`Order`]).
    pub sets: [DiscSet<'a, R>; 2],
    /// One pair arena per resolve task: per supercell row, or per tile of one
    /// ([`Layout::tiles`]; arena `row * tiles + k`).
    pub rows: SharedSlice<'a, RowArena<R>>,
    /// Stamp of the last sub-pass that changed a velocity in each supercell.
    pub changed: &'a [AtomicU32],
    /// Largest `changed` stamp in each supercell row (updated with `fetch_max`: units of two
    /// rows may touch one row in the same sub-pass).
    pub row_changed: &'a [AtomicU32],
    /// Resolution work per supercell row, slot `step % 2`, for balancing the next step.
    pub work: &'a [AtomicU64],
    /// The weight of each resolve task (supercell row, or tile) for splitting pass `p` of a
    /// step (the rebalanced row schedule), slot `p % 2` (`tasks` entries each): written during
    /// the pass before (pass 0: in detection), read after the barrier that ends it.
    pub pass_work: &'a [AtomicU64],
    /// The last tag each supercell row was claimed with ([`World::claim_row`]).
    pub claimed: &'a [AtomicU64],
    /// Per-worker partial sums of the prefix-sum phase.
    pub chunk_sum: &'a [CachePadded<AtomicU64>],
    /// Under [`crate::kernels::binning::Counting::Zoned`]: the indices of the discs each counting block
    /// moved out of its zone, in the block's own range of indices (written in the move, read
    /// in the count phase after it).
    pub strays: SharedSlice<'a, u32>,
    /// How many strays each counting block left (see `strays`).
    pub stray_count: &'a [CachePadded<AtomicU64>],
    /// How many discs each counting block counted into its own zone in the move.
    pub zone_count: &'a [CachePadded<AtomicU64>],
    /// The steps whose kinetic sums the workers add are the multiples of this (the
    /// sub-steps `k` of a model step, whose velocities are `k` times the engine's); 0: none.
    pub kinetic_every: u64,
    /// Loop control.
    pub ctl: Control,
}

/// The whole scene behind a world, for the phases that read it in one piece (the observe
/// phase: the lead's observer, checkpoint and validator). The workers write the scene only
/// through the world's columns (`x`, `y`, `vx`, `vy`), in the write-back.
struct SceneRef(*const Scene);

// SAFETY: the pointer is dereferenced only by `World::scene`, whose contract confines it to
// phases in which no thread writes the scene (between the write-back barrier and the next
// move): shared between threads, it gives only reads that no write races. Every other field
// of `World` is Sync by its own argument: atomics, shared references, and `SharedSlice`s
// (`team::shared`: each phase's kernels write disjoint parts, their `# Safety` sections say
// which).
unsafe impl Sync for SceneRef {}

impl<'a, R: Real> World<'a, R> {
    /// Views of `scene` and `buf`, with the scene copied (rounded to `R`) into the source set
    /// of the first step, in id order or, resuming a checkpoint, in `start`'s saved order. The
    /// scene's vectors must not be resized while the world lives.
    pub fn new(
        scene: &'a mut Scene,
        buf: &'a mut Buffers<R>,
        lay: &'a Layout,
        cfg: &RunConfig,
        start: &Start,
        tol: f64,
    ) -> Self {
        let n = scene.n();
        let w = Self::over(scene, n, buf, lay, cfg, start, tol);
        // SAFETY: one thread, before any step: nobody else holds the world yet.
        unsafe { w.fill_first(0..n, start.resume().map(|r| &r.order[..])) };
        w
    }

    /// Copy the scene (rounded to `R`) into set 0's slots `slots`, in id order or, resuming,
    /// in the saved `order`: the source set of the first step. [`World::new`] fills every
    /// slot on its caller's thread; the pinned team fills each worker's own block of the first
    /// step's move, so that each page of the set is first written, and so placed by Linux, on
    /// the NUMA node of the worker that moves its discs (`--numa on`).
    ///
    /// # Safety
    /// Before the first step, by one worker per slot (disjoint `slots` across workers), with
    /// a barrier between the fill and the first move; nobody writes the scene meanwhile.
    pub unsafe fn fill_first(&self, slots: std::ops::Range<usize>, order: Option<&[u32]>) {
        let first = &self.sets[0];
        for k in slots {
            let i = order.map_or(k, |o| o[k] as usize);
            // SAFETY: the contract: slot k of set 0 is this caller's alone before the first
            // step, and the scene's columns are only read.
            unsafe {
                first.x.set(k, R::from_f64(self.x.get(i)));
                first.y.set(k, R::from_f64(self.y.get(i)));
                first.v.set(
                    k,
                    [R::from_f64(self.vx.get(i)), R::from_f64(self.vy.get(i))],
                );
                first.id.set(k, i as u32);
                if first.origin.len() > k {
                    first.origin.set(k, [self.x.get(i), self.y.get(i)]);
                }
            }
        }
    }

    /// Views of `scene` and `buf` for a run of `n` discs whose first disc set the caller
    /// fills: the distributed engine's rank, which holds some of the discs and keeps `scene`
    /// (its box, and the whole state only where an observer on rank 0 needs it) apart.
    pub fn over(
        scene: &'a mut Scene,
        n: usize,
        buf: &'a mut Buffers<R>,
        lay: &'a Layout,
        cfg: &RunConfig,
        start: &Start,
        tol: f64,
    ) -> Self {
        let (max_pairs, shortcuts) = (cfg.pair_limit(n), cfg.shortcuts);
        let skin = lay.skin;
        let reach = list_reach(scene.r, scene.l, skin);
        // A resumed skin brings its binning: the home positions, in the saved order, which is
        // sorted by their keys (as it was when the stopped run binned).
        let resumed = start.resume().filter(|r| skin > 0.0 && r.home.len() == n);
        let binned_at_start = resumed.is_some_and(|r| {
            for (k, &[hx, hy]) in r.home.iter().enumerate() {
                buf.home[k] = [R::from_f64(hx), R::from_f64(hy)];
            }
            bin_homes(lay, &buf.home, &mut buf.start, &mut buf.cell_key)
        });
        let (r, l) = (R::from_f64(scene.r), R::from_f64(scene.l));
        let tol = R::from_f64(tol);
        // Every view of the scene comes from this one raw pointer, and the columns' views from
        // `Vec::as_mut_ptr`: reading the scene later through `scene()` (the observe phase) then
        // leaves the columns' views valid. Views made from `&mut scene.x` were invalidated by
        // that read (Miri, Stacked Borrows, on the engine test of every strategy).
        let sp: *mut Scene = scene;
        World {
            skin,
            half_skin2: (skin / 2.0) * (skin / 2.0),
            list_reach2: reach * reach,
            home: SharedSlice::new(&mut buf.home),
            binned_at_start,
            lay,
            r,
            l,
            tol,
            observe: cfg.observe,
            n,
            max_pairs,
            shortcuts,
            first_step: start.first_step(),
            scene: SceneRef(sp),
            // SAFETY: `sp` is the `&mut Scene` borrowed for 'a; each `&mut` below lives only
            // for the call and touches one field's header.
            x: SharedSlice::from_vec(unsafe { &mut (*sp).x }),
            // SAFETY: as above.
            y: SharedSlice::from_vec(unsafe { &mut (*sp).y }),
            // SAFETY: as above.
            vx: SharedSlice::from_vec(unsafe { &mut (*sp).vx }),
            // SAFETY: as above.
            vy: SharedSlice::from_vec(unsafe { &mut (*sp).vy }),
            key_of: SharedSlice::new(&mut buf.key_of),
            rank: SharedSlice::new(&mut buf.rank),
            cell_key: SharedSlice::new(&mut buf.cell_key),
            counts: &buf.counts,
            start: SharedSlice::new(&mut buf.start),
            order: SharedSlice::new(&mut buf.order),
            sets: {
                let [a, b] = &mut buf.sets;
                [DiscSet::new(a), DiscSet::new(b)]
            },
            rows: SharedSlice::new(&mut buf.rows),
            changed: &buf.changed,
            row_changed: &buf.row_changed,
            work: &buf.work,
            pass_work: &buf.pass_work,
            claimed: &buf.claimed,
            chunk_sum: &buf.chunk_sum,
            strays: SharedSlice::new(&mut buf.strays),
            stray_count: &buf.stray_count,
            zone_count: &buf.zone_count,
            kinetic_every: if cfg.observe { cfg.substeps.max(1) } else { 0 },
            ctl: Control::default(),
        }
    }

    /// Disc set `i` (0 or 1). Set 0 holds the scene before step 1. A step moves the set
    /// holding the current order and, if it sorts, gathers it into the other one, which then
    /// holds the current order; see [`Order`].
    #[inline]
    pub fn set(&self, i: usize) -> &DiscSet<'a, R> {
        &self.sets[i]
    }

    /// Whether the workers add the kinetic sums after step `step` (`kinetic_every`).
    pub fn kinetic_due(&self, step: u64) -> bool {
        self.kinetic_every > 0 && step.is_multiple_of(self.kinetic_every)
    }

    /// The scene, in id order.
    ///
    /// # Safety
    /// Only in a phase in which no worker writes the scene arrays (between the write-back
    /// barrier and the barrier that starts the next move).
    pub unsafe fn scene(&self) -> &Scene {
        // SAFETY: the pointer came from a live `&mut Scene` borrowed for 'a; the caller
        // guarantees no concurrent writes, and the SharedSlices hold no references.
        unsafe { &*self.scene.0 }
    }

    /// The range of sorted positions holding keys `keys`.
    ///
    /// # Safety
    /// Only after the prefix-sum phase of this step (and, on an MPI rank, after the halo
    /// phase, which writes the halo rows' `start`), when nobody writes `start` again until
    /// the next step's prefix.
    #[inline]
    pub unsafe fn sorted_range(&self, keys: std::ops::Range<usize>) -> std::ops::Range<usize> {
        // SAFETY: the function's contract.
        unsafe { sorted_range(&self.start, keys) }
    }

    /// Zero what step `step` adds up: the pass and candidate counters, the pair budgets, the
    /// row counters of the dynamic schedule, each row's work of this step and the
    /// diagnostics. Every driver calls it once a step on one thread, before the step's move
    /// barrier (nobody reads these before it) and after the barrier that ended the last
    /// step's observe phase (where the last of the old values were read). The slots of the
    /// step before (`candidates`, `work`) are kept: this step's balance reads them.
    pub fn begin_step(&self, step: u64) {
        use std::sync::atomic::Ordering::Relaxed;
        let cur = (step % 2) as usize;
        let c = &self.ctl;
        for slot in c.pass_hits.iter().chain(c.candidates.get(cur)) {
            slot.store(0, Relaxed);
        }
        for slot in [&c.examined, &c.helped, &c.pairs_total, &c.list_total] {
            slot.store(0, Relaxed);
        }
        for slot in &c.next_row {
            slot.store(0, Relaxed);
        }
        let sd = self.lay.sdy;
        for slot in &self.work[cur * sd..(cur + 1) * sd] {
            slot.store(0, Relaxed);
        }
        c.max_speed.store(0.0, Relaxed);
    }

    /// Claim supercell row `row` under `tag` (see [`crate::state::control::claim_tag`] and [`crate::team::claim`]):
    /// true for exactly one caller per row and tag. A worker takes its own rows first and then
    /// the rows nobody has reached yet, so a worker slowed down (by a busier stretch of the
    /// scene, or by the host taking its CPU) is helped instead of waited for. What a row's
    /// gather or detection writes does not depend on who does it.
    #[inline]
    pub fn claim_row(&self, row: usize, tag: u64) -> bool {
        crate::team::claim(&self.claimed[row], tag)
    }

    /// Split supercell rows into one contiguous block per worker, the blocks' expected work
    /// (discs in the row plus the resolution work the row cost in the previous step) in
    /// proportion to the workers' `shares` of their cores. Every
    /// worker computes the same split from the same data, so no one has to publish it.
    ///
    /// # Safety
    /// Only after the prefix-sum phase of step `step` (reads `start`).
    pub unsafe fn balance(&self, step: u64, shares: &Shares) -> Vec<usize> {
        let lay = self.lay;
        let prev = ((step + 1) % 2) as usize * lay.sdy;
        let weight: Vec<u64> = (0..lay.sdy)
            .map(|row| {
                let work = self.work[prev + row].load(std::sync::atomic::Ordering::Relaxed);
                // SAFETY: see the function's contract.
                unsafe { self.row_weight(row, work) }
            })
            .collect();
        shares.split(&weight)
    }

    /// What supercell row `row` weighs in a split of rows: its discs, plus `work`, what the row
    /// cost to resolve in the step before. The one weight of every split of rows: the team's
    /// blocks ([`World::balance`]), an MPI rank's workers and the MPI strips' balance.
    ///
    /// # Safety
    /// Only after the prefix-sum phase of the step (reads `start`).
    pub unsafe fn row_weight(&self, row: usize, work: u64) -> u64 {
        let per_row = self.lay.group() * self.lay.sdx;
        // SAFETY: see the function's contract.
        unsafe { self.sorted_range(row * per_row..(row + 1) * per_row) }.len() as u64 + work
    }
}

/// Write `start` and `cell_key` for discs binned at `home` in this order, as the gather
/// would have; false if the order is not sorted by the homes' keys (a checkpoint edited by
/// hand: the run then bins afresh).
fn bin_homes<R: Real>(
    lay: &Layout,
    home: &[[R; 2]],
    start: &mut [u32],
    cell_key: &mut [u32],
) -> bool {
    let mut prev = 0;
    let mut key = 0;
    start[0] = 0;
    for (p, &[x, y]) in home.iter().enumerate() {
        let k = lay.key_of(x, y);
        if k < prev {
            return false;
        }
        cell_key[p] = k as u32;
        while key < k {
            key += 1;
            start[key] = p as u32;
        }
        prev = k;
    }
    while key < lay.keys() {
        key += 1;
        start[key] = home.len() as u32;
    }
    true
}

/// The range of sorted positions holding keys `keys`, from the keys' starts `start` (the
/// world's, or a phase view's copy of the same reference).
///
/// # Safety
/// As [`World::sorted_range`].
#[inline]
pub unsafe fn sorted_range(
    start: &SharedSlice<u32>,
    keys: std::ops::Range<usize>,
) -> std::ops::Range<usize> {
    // SAFETY: `start` is written only in the prefix phase and the MPI halo phase, each ended
    // by a barrier before the caller's phase (the function's contract).
    unsafe { start.get(keys.start) as usize..start.get(keys.end) as usize }
}

/// Which disc set holds the current order, as every worker (or the rayon driver) tracks it
/// itself: every one takes the same decisions from the same shared flags, so they agree.
#[derive(Clone, Copy, Debug, Default)]
pub struct Order {
    cur: usize,
}

impl Order {
    /// The order whose current set is `set` (0 or 1), as a worker rejoining a team learns it.
    pub fn at(set: usize) -> Self {
        Order { cur: set }
    }

    /// The set the step moves (the current order).
    pub fn moved(self) -> usize {
        self.cur
    }

    /// The set detection and resolution use: the other set if the step sorted, else the same.
    pub fn resolved(self, sorted: bool) -> usize {
        if sorted { 1 - self.cur } else { self.cur }
    }

    /// After a step that sorted (or not).
    pub fn advance(&mut self, sorted: bool) {
        self.cur = self.resolved(sorted);
    }
}
