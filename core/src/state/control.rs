//! The team's loop-control block: the words every worker reads and the lead resets (a pass's
//! collisions, a step's candidates, the stop flag, the step's impulses and statistics), and
//! the tags of the rows claimed in a step's phases.

use atomic_float::AtomicF64;
use crossbeam::utils::CachePadded;
use std::sync::atomic::{AtomicBool, AtomicU64};

/// Loop-control words shared by the team. Slots rotate (by pass mod 3, by step mod 2) so a
/// counter is never reset while a slow worker may still read its last value.
pub struct Control {
    /// Collisions resolved in pass `p`, in slot `p % 3`.
    pub pass_hits: [CachePadded<AtomicU64>; 3],
    /// Candidates (pairs + wall discs) of step `s`, in slot `s % 2`.
    pub candidates: [CachePadded<AtomicU64>; 2],
    /// Next row to take in sub-pass `q`, in slot `q % 3` (dynamic row schedule).
    pub next_row: [CachePadded<std::sync::atomic::AtomicUsize>; 3],
    /// Overlapping pairs found so far in this step, against the budget.
    pub pairs_total: CachePadded<AtomicU64>,
    /// Verlet-list pairs listed so far in this step (a step that binned), against the budget.
    pub list_total: CachePadded<AtomicU64>,
    /// Set in detection when the pair budget was exceeded.
    pub too_dense: AtomicBool,
    /// Candidates examined in the whole step (statistics).
    pub examined: CachePadded<AtomicU64>,
    /// Rows gathered or detected this step by a worker other than their owner (claimed).
    pub helped: CachePadded<AtomicU64>,
    /// Set in the move phase of step `s` (slot `s % 2`) when some disc changed cell.
    pub moved: [AtomicBool; 2],
    /// Set by worker 0 when the run must stop (error in an observer, non-convergence).
    pub abort: AtomicBool,
    /// Sum of `vx^2 + vy^2` after the step (`--stats`), exactly: the same bits whatever the
    /// split of the discs between the workers. The lead that reads it takes it, which leaves
    /// it at zero for the next step.
    pub energy: crate::physics::sum::AtomicSum,
    /// Largest speed after the step.
    pub max_speed: AtomicF64,
    /// The step's collision impulses, added by each worker once a step (`RunConfig::observe`):
    /// virial, wall momentum, approach speeds, kept exactly, so that the order the workers
    /// add in changes no bit; then pair hits and wall hits.
    pub impulse: [crate::physics::sum::AtomicSum; 3],
    /// See `impulse`.
    pub impulse_hits: [AtomicU64; 2],
    /// Under `--observe`, on a step whose kinetic sums the workers add (`World::kinetic_due`):
    /// `sum(v^2)`, `sum(v^4)` and `sum(|r - r_0|^2)`, exactly, taken by the lead.
    pub kinetic: [crate::physics::sum::AtomicSum; 3],
    /// Under `--observe`: minus the discs' `(r - c) . v` and `v^2` after the step, which is
    /// minus their `(r - c) . v` before the next step's resolution (the move adds `v` to
    /// every `r`), so the lead moves it into the next step's virial when it takes this one's
    /// ([`Control::take_impulse_sums`]): the virial without a pass over the discs before
    /// resolution.
    pub rv_next: crate::physics::sum::AtomicSum,
}

impl Default for Control {
    fn default() -> Self {
        let z = || CachePadded::new(AtomicU64::new(0));
        Control {
            pass_hits: [z(), z(), z()],
            candidates: [z(), z()],
            examined: z(),
            helped: z(),
            pairs_total: z(),
            list_total: z(),
            too_dense: AtomicBool::new(false),
            next_row: [0, 1, 2].map(|_| CachePadded::new(std::sync::atomic::AtomicUsize::new(0))),
            abort: AtomicBool::new(false),
            moved: [AtomicBool::new(false), AtomicBool::new(false)],
            energy: Default::default(),
            impulse: Default::default(),
            impulse_hits: std::array::from_fn(|_| AtomicU64::new(0)),
            kinetic: Default::default(),
            rv_next: Default::default(),
            max_speed: AtomicF64::new(0.0),
        }
    }
}

/// Where in a step rows are claimed (see [`crate::state::world::World::claim_row`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RowPhase {
    /// Sorting and gathering a row's discs into the new order.
    Gather = 0,
    /// Finding a row's overlapping pairs.
    Detect = 1,
}

/// The claim tag of `phase` in step `step` (from 1): distinct for every phase of every step,
/// and never 0 (the value of a row never claimed).
#[inline]
pub fn claim_tag(step: u64, phase: RowPhase) -> u64 {
    2 * step + phase as u64
}

impl Control {
    /// Add one worker's impulses of this step.
    pub fn add_impulses(&self, imp: &crate::physics::model::ImpulseSum) {
        use std::sync::atomic::Ordering::Relaxed;
        for (a, s) in self.impulse.iter().zip(&imp.sums) {
            a.add(s);
        }
        self.impulse_hits[0].fetch_add(imp.pair_hits, Relaxed);
        self.impulse_hits[1].fetch_add(imp.wall_hits, Relaxed);
    }

    /// The step's kinetic sums, each rounded once, and reset them for the next step. Only
    /// after the barrier that follows every worker's adds.
    pub fn take_kinetic(&self) -> crate::physics::moments::Kinetic {
        let [v2, v4, msd] = std::array::from_fn(|k| self.kinetic[k].take().value());
        crate::physics::moments::Kinetic { v2, v4, msd }
    }

    /// The step's impulses so far, each rounded once, and reset them for the next step. Only
    /// after the barrier that follows every worker's [`Control::add_impulses`].
    pub fn take_impulses(&self, measured: bool) -> crate::physics::model::Impulses {
        self.take_impulse_sums(measured).value()
    }

    /// [`Control::take_impulses`] before the rounding: what a rank adds to the others' (the
    /// MPI engine), exactly.
    pub fn take_impulse_sums(&self, measured: bool) -> crate::physics::model::ImpulseSum {
        use std::sync::atomic::Ordering::Relaxed;
        let sums = std::array::from_fn(|k| self.impulse[k].take());
        // The next step's virial starts from this step's discs (`rv_next`).
        self.impulse[0].add(&self.rv_next.take());
        crate::physics::model::ImpulseSum {
            measured,
            pair_hits: self.impulse_hits[0].swap(0, Relaxed),
            wall_hits: self.impulse_hits[1].swap(0, Relaxed),
            sums,
        }
    }
}
