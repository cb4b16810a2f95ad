//! The exact engine (`--engine exact`): event-driven molecular dynamics of hard discs in
//! continuous time, f64: serial at `-t 1`, on the team in strips of the box above it
//! (`team.rs`), the same events and bits at any team size. It is the ground truth the
//! time-stepped engines are measured against: their model moves every disc a whole step and
//! then resolves what overlaps, this one finds the instant of every collision.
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
mod events;
mod neighbours;
mod pages;
pub mod predict;
mod sim;
mod space;
pub use crate::physics::sum;
mod team;

pub use team::TeamCounts;

use super::{Engine, RunConfig, RunStats, StepInfo, StepObserver};
use crate::error::{Error, Result};
use crate::geometry::grid::{Bins, Grid};
use crate::physics::scene::Scene;
use sim::Sim;
use space::{Space, Store};

/// Steps between moves of the time origin: times stay below about `EPOCH + 1`, whose spacing
/// (2^-48 of a step at 16) is finer than a position's in any box wider than 100 (`L 2^-53`)
/// moving at a speed of order one; a move costs a pass over the discs and the queue, so a
/// step pays a sixteenth of one.
pub const EPOCH: u64 = 16;

/// See the module documentation.
pub struct ExactEngine {
    cfg: RunConfig,
    start: crate::state::start::Start,
}

impl ExactEngine {
    /// An exact engine; of the settings it uses only the checkpoint plan and the resume step.
    pub fn new(cfg: RunConfig, start: crate::state::start::Start) -> Self {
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
    pub(super) fn to_array(self) -> [u64; 5] {
        [
            self.collisions,
            self.walls,
            self.cells,
            self.stale,
            self.pair_tests,
        ]
    }

    pub(super) fn from_array(c: [u64; 5]) -> Self {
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
pub(super) enum Kind {
    #[default]
    None,
    Pair,
    WallX,
    WallY,
    CellX,
    CellY,
}

impl Kind {
    pub(super) const ALL: [Kind; 6] = [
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
pub(super) fn stuck_limit(n: usize) -> u64 {
    100 * n as u64 + 10_000
}

/// One disc as the engine holds it: position at its own clock `t`, velocity, its count of
/// velocity changes, the next disc of its cell's list, and its pending event (kind, partner
/// and the partner's count when predicted). One cache line (64 bytes) holds both what a
/// neighbour's prediction reads and what the disc's own event needs: at 10^5 discs the
/// engine waits on memory, and every line saved is time.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(64))]
pub(super) struct Disc {
    pub x: f64,
    pub y: f64,
    pub vx: f64,
    pub vy: f64,
    pub t: f64,
    pub count: u32,
    pub next: u32,
    pub partner: u32,
    pub pcount: u32,
    pub cx: u16,
    pub cy: u16,
    pub kind: Kind,
}

impl Disc {
    /// Where the disc is at time `now` on its straight line from its clock.
    #[inline]
    pub fn at(&self, now: f64) -> (f64, f64) {
        let dt = now - self.t;
        (self.x + self.vx * dt, self.y + self.vy * dt)
    }
}

pub(super) const NIL: u32 = u32::MAX;

/// Ask the memory system for the cache line of `x` ahead of its use: a hint, no effect on
/// any value.
#[inline(always)]
pub(super) fn prefetch<T>(x: &T) {
    prefetch_at(x as *const T);
}

/// [`prefetch`] by address: for an element another worker may be writing, to which no
/// reference may be made.
#[inline(always)]
pub(super) fn prefetch_at<T>(p: *const T) {
    #[cfg(all(target_arch = "x86_64", not(miri)))]
    // SAFETY: a prefetch reads nothing into the program and cannot fault, whatever the
    // address; `_mm_prefetch` needs only SSE, which every x86_64 has.
    unsafe {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        _mm_prefetch::<_MM_HINT_T0>(p.cast());
    }
    #[cfg(not(all(target_arch = "x86_64", not(miri))))]
    let _ = p;
}

/// `n` values of `T` whose bytes are all zero, in memory the allocator takes from the
/// kernel already zeroed (blocks below glibc's mmap threshold, 32 MB at most: the discs'
/// buffer is mapped apart, `pages.rs`): no page is touched until it is first written, so
/// the start's workers, each writing its own block's part, fault the pages in side by side.
/// A 10^6-disc gas's pending records, start records and cell heads (46 MB) cost the lead
/// 55-90 ms filled with their defaults before the team started (2026-12-25, the 2-vCPU KVM
/// guest, whose every first touch of a page is slow), and every value was written again by
/// the start.
///
/// # Safety
///
/// All-zero bytes must be a valid `T`.
pub(super) unsafe fn zeroed<T>(n: usize) -> Vec<T> {
    let layout = std::alloc::Layout::array::<T>(n).expect("a buffer the address space holds");
    if layout.size() == 0 {
        return Vec::new();
    }
    // SAFETY: the layout's size is not zero; the buffer's `n` elements are valid `T`s by the
    // caller's promise, and it was allocated by the global allocator with the layout of
    // `n` of them, as `Vec` allocates its buffer, so the vector may own it and free it.
    unsafe {
        let p = std::alloc::alloc_zeroed(layout).cast::<T>();
        if p.is_null() {
            std::alloc::handle_alloc_error(layout);
        }
        Vec::from_raw_parts(p, n, n)
    }
}

/// Why `s` cannot be run by the exact engine, if it cannot.
pub fn refusal(s: &Scene) -> Option<String> {
    crate::physics::scenegen::gas::first_violation(s).map(refusal_text)
}

/// [`refusal`], with the discs binned in `bins` on `grid` (cells at least a diameter wide).
fn refusal_binned(s: &Scene, grid: &Grid, bins: &Bins) -> Option<String> {
    crate::physics::scenegen::gas::first_violation_binned(s, grid, bins).map(refusal_text)
}

/// What [`refusal`] says of a scene that is no hard-disc state, `why` naming the culprit.
fn refusal_text(why: String) -> String {
    format!(
        "the exact engine runs hard discs, and this scene is not a state of them: {why}. \
         Hard-disc scenes come from `collide gen --preset gas-N-ETA` (e.g. gas-10k-0.5; \
         `collide gen --list`)"
    )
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
pub(super) fn readable_time(epoch: u64, now: f64) -> String {
    let t = epoch as f64 + now;
    if t == 0.0 || (1e-3..1e9).contains(&t.abs()) {
        let s = format!("{t:.6}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        format!("{t:.3e}")
    }
}

impl ExactEngine {
    /// The regions and workers of a run on a scene with `rows` cell rows: `--regions`, or
    /// one a worker; never more than the rows, nor than the region numbers fit.
    fn split(&self, rows: usize) -> (usize, usize) {
        let workers = self.cfg.threads.max(1);
        let asked = if self.cfg.regions > 0 {
            self.cfg.regions
        } else {
            workers
        };
        (asked.clamp(1, rows.clamp(1, u16::MAX as usize)), workers)
    }

    /// The run's steps, on the lead (`ctl`'s worker 0): the state's start or restore, each
    /// step's events, the observers and the checkpoints. Returns the events the run ran.
    fn lead(
        &self,
        sim: &mut Sim,
        ctl: &team::Control,
        mut adapt: Option<crate::team::adapt::Adapt>,
        obs: &mut dyn StepObserver,
        counts: &mut TeamCounts,
    ) -> Result<EventCounts> {
        let mut delay = adapt.is_some().then(crate::team::adapt::RunDelay::open);
        let first = self.start.first_step();
        match self.start.resume().and_then(|r| r.exact.as_ref()) {
            Some(st) => sim.restore(st, first - 1)?,
            None => sim.start_on(first - 1, ctl),
        }
        // The state counts every event since step 1; the run reports its own.
        let before = sim.total().to_array();
        let steps = sim.s.steps;
        for step in first..=steps {
            if step - 1 - sim.epoch >= EPOCH {
                sim.shift(step - 1);
            }
            let end = (step - sim.epoch) as f64;
            let (began, k) = (std::time::Instant::now(), ctl.roster.next().team);
            let imp = sim.step(step, end, ctl, counts)?.impulses();
            let plan = self.cfg.checkpoint.as_ref().filter(|p| p.due(step));
            if obs.needs_state() || step == steps || plan.is_some() {
                sim.read_state(end);
            }
            let info = StepInfo {
                step,
                passes: 0,
                collisions: imp.pair_hits + imp.wall_hits,
                impulses: imp,
                kinetic: None,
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
            counts.team_steps[k - 1] += 1;
            let own = delay.as_mut().map_or(0, |d| d.take());
            ctl.end_step(
                step,
                k,
                began.elapsed(),
                step == steps,
                adapt.as_mut().map(|a| (a, own)),
            );
        }
        let mut ran = sim.total().to_array();
        for (r, b) in ran.iter_mut().zip(before) {
            *r -= b;
        }
        Ok(EventCounts::from_array(ran))
    }
}

impl Engine for ExactEngine {
    fn run(&mut self, s: &mut Scene, obs: &mut dyn StepObserver) -> Result<RunStats> {
        let first = self.start.first_step();
        let saved = self.start.resume().and_then(|r| r.exact.as_ref());
        // A disc whose tracked cell lags its position by a rounding still meets every partner
        // in the 3 x 3 around it (the grid's margin); cell coordinates fit 16 bits.
        let grid = Grid::new(s.l, (2.0 * s.r).max(s.l / u16::MAX as f64), s.n());
        // A start from the scene bins it once, for the check and the start's sort by cell.
        let bins = saved.is_none().then(|| Bins::build(&grid, &s.x, &s.y));
        if let Some(b) = &bins
            && let Some(why) = refusal_binned(s, &grid, b)
        {
            return Err(Error::Usage(why));
        }
        let steps = s.steps;
        if let Some(why) = too_fast(s, (steps + 1).saturating_sub(first)) {
            return Err(Error::TooDense(why));
        }
        let (regions, workers) = self.split(grid.dim);
        let strips = crate::geometry::decompose::Strips::equal(grid.dim, regions);
        let rows: Vec<_> = (0..regions).map(|p| strips.rows(p)).collect();
        let mut store = Store::new(s.n(), grid.cells(), regions, workers);
        let (r, l) = (s.r, s.l);
        let sp = Space::new(&mut store, grid, r, l, &rows);
        let (ctl, adapt) =
            team::Control::new(workers, regions, &sp.row_region, first, &self.cfg.team);
        let mut counts = TeamCounts {
            regions,
            workers,
            team_steps: vec![0; workers],
            ..TeamCounts::default()
        };
        // SAFETY: the lead's hand: it runs its block of regions in the regions' phases, by
        // the module's rules, and everything else while the team waits at the barrier (the
        // protocol of `team.rs`); the other workers make their own.
        let mut sim = Sim::new(s, unsafe { sp.hand() }, bins);
        let lead = |_core| {
            let ran = self.lead(&mut sim, &ctl, adapt, obs, &mut counts);
            // Where no last step ended the team (an error, or nothing left to run), the
            // workers wait for a window, and the sleepers for a step.
            ctl.finish(ctl.roster.next().team.max(1));
            ran
        };
        // One worker is the calling thread, as the serial engine always was: not pinned.
        let pin_plan = if workers > 1 {
            crate::team::plan(&self.cfg.pin, workers)
        } else {
            Vec::new()
        };
        let (ran, pinned) = if workers == 1 {
            (lead(None), Vec::new())
        } else {
            let (ran, _, pinned) = crate::team::run(&pin_plan, lead, |w, _core| {
                ctl.worker(&sp, w);
                Ok(EventCounts::default())
            });
            (ran, pinned)
        };
        let ran = ran?;
        // The team has ended: the lead reads alone.
        // SAFETY: the team has ended; each reference lives for its read.
        counts.rolled_back = (0..regions)
            .map(|k| unsafe { sim.sp.tally(k) }.rolled_back)
            .sum();
        (
            counts.border_events,
            counts.retries,
            counts.stops,
            counts.undone_borders,
            counts.neighbour_waits,
        ) = ctl.nb.counted();
        counts.neighbour_wait_seconds = counts.neighbour_waits.iter().sum();
        counts.wait_seconds = ctl.waited();
        (counts.global_barriers, counts.start_barriers) = ctl.barriers();
        Ok(RunStats {
            events: Some(ran),
            team_steps: counts.team_steps.clone(),
            exact_team: (regions > 1 || workers > 1).then_some(counts),
            pinned_to: pinned,
            pin_plan,
            ..RunStats::default()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::scenegen::gas::{GasParams, Speeds, generate};
    use space::Hand;

    /// The move of the time origin rounds no time and changes no observed state: the state
    /// read at the move's instant before it is the state read at time 0 after it, bit for
    /// bit, and every pending event keeps its time less the steps moved, exactly. On a slow
    /// gas, where most discs have had no event since long before the move, and a fast one.
    /// Every pending event of every region's calendar: (id, time less `w`, as bits).
    fn pending(sp: Hand, w: f64) -> Vec<(u32, u64)> {
        let mut all: Vec<(u32, u64)> = (0..sp.regions)
            // SAFETY: the test's one thread; each calendar is read alone.
            .flat_map(|r| unsafe { sp.queue(r) }.pending())
            .map(|(k, t, _)| (sp.id(k), (t - w).to_bits()))
            .collect();
        all.sort_unstable();
        all
    }

    #[test]
    fn the_origin_moves_without_rounding_a_time() {
        for (kt, regions) in [(1e-6, 1), (4.0, 1), (4.0, 3)] {
            let mut s = generate(&GasParams {
                n: 400,
                eta: 0.3,
                kt: Some(kt),
                steps: 40,
                seed: 5,
                speeds: Speeds::Maxwell,
            })
            .unwrap();
            let grid = Grid::new(s.l, 2.0 * s.r, s.n());
            let strips = crate::geometry::decompose::Strips::equal(grid.dim, regions);
            let rows: Vec<_> = (0..regions).map(|p| strips.rows(p)).collect();
            let mut store = Store::new(s.n(), grid.cells(), regions, 1);
            let (r, l) = (s.r, s.l);
            let space = Space::new(&mut store, grid, r, l, &rows);
            // SAFETY: one thread, the lead of a team of one: every phase is its own.
            let sp = unsafe { space.hand() };
            let (ctl, _) = team::Control::new(
                1,
                regions,
                &space.row_region,
                1,
                &crate::state::config::TeamPolicy::Fixed,
            );
            let mut counts = TeamCounts::default();
            let mut sim = Sim::new(&mut s, sp, None);
            sim.start(0);
            for step in 1..=EPOCH {
                sim.step(step, step as f64, &ctl, &mut counts).unwrap();
            }
            let w = EPOCH as f64;
            sim.read_state(w);
            let before = (sim.s.x.clone(), sim.s.y.clone(), sim.s.vx.clone());
            let pending_before = pending(sp, w);
            let stale_clocks = (0..sp.n).filter(|&k| sp.d(k).t < w / 2.0).count();
            sim.shift(EPOCH);
            sim.read_state(0.0);
            let after = (sim.s.x.clone(), sim.s.y.clone(), sim.s.vx.clone());
            let same =
                |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(p, q)| p.to_bits() == q.to_bits());
            assert!(
                same(&before.0, &after.0) && same(&before.1, &after.1) && same(&before.2, &after.2)
            );
            assert_eq!(
                pending_before,
                pending(sp, 0.0),
                "kT {kt}, {regions} region(s): the pending events' times"
            );
            // Every clock was at or before the new origin, and is moved to it.
            assert!((0..sp.n).all(|k| sp.d(k).t == 0.0));
            if kt < 1e-3 {
                assert!(
                    stale_clocks > 100,
                    "the slow gas has old clocks: {stale_clocks}"
                );
            }
            // And the run goes on from there.
            sim.step(EPOCH + 1, 1.0, &ctl, &mut counts).unwrap();
        }
    }

    /// The team's protocol at odd thread counts and strips of a row or two, against the
    /// serial engine: the same final bits. Small enough for Miri, which checks the views'
    /// accesses (Stacked Borrows, data races) along the way.
    #[test]
    fn the_team_runs_the_serial_engines_events() {
        let (n, steps) = if cfg!(miri) { (40, 2) } else { (400, 6) };
        let s = generate(&GasParams {
            n,
            eta: 0.3,
            kt: Some(30.0),
            steps,
            seed: 3,
            speeds: Speeds::Maxwell,
        })
        .unwrap();
        let run = |threads: usize, regions: usize| {
            let mut s = s.clone();
            let cfg = RunConfig {
                threads,
                regions,
                pin: crate::team::Pinning::None,
                team: crate::state::config::TeamPolicy::Fixed,
                ..RunConfig::default()
            };
            let stats = ExactEngine::new(cfg, crate::state::start::Start::default())
                .run(&mut s, &mut crate::engine::NoObserver)
                .unwrap();
            (s, stats.events.unwrap(), stats.exact_team)
        };
        let (serial, events, _) = run(1, 1);
        let rows = Grid::new(s.l, 2.0 * s.r, s.n()).dim;
        for (threads, regions) in [(2, 2), (3, rows), (3, rows.div_ceil(3)), (5, 5)] {
            let (got, e, team) = run(threads, regions);
            let bits = |s: &Scene| -> Vec<u64> {
                s.x.iter()
                    .chain(&s.y)
                    .chain(&s.vx)
                    .chain(&s.vy)
                    .map(|v| v.to_bits())
                    .collect()
            };
            assert!(
                bits(&got) == bits(&serial),
                "T {threads}, {regions} regions"
            );
            assert_eq!(e, events, "T {threads}, {regions} regions");
            assert!(team.unwrap().border_events > 0);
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
