//! Each worker's speed, learned from the team's own timings, and the static splits it weighs.
//!
//! A lockstep team runs every statically split phase at the pace of its slowest worker. On a
//! hybrid part an E-core does 0.5-0.7 of a P-core's work, so equal blocks run the whole team
//! at the E-cores' pace. So each worker's block is weighed by its speed, and the speed is
//! measured, not assumed: after every step each worker publishes the work units it did and the
//! busy time they took (waits for others left out) in each phase class, and the lead folds
//! them, while the others wait at the step's last barrier, into damped speeds relative to the
//! fastest worker of the step. The splits of the next step follow those speeds.
//!
//! Two classes, since they slow differently: a memory-bound move or scatter does not lose on
//! an E-core what a compute-bound resolve does.
//! - [`Class::Memory`]: move and scatter (per disc of the block), and the prefix and
//!   write-back, which split the same way by keys;
//! - [`Class::Compute`]: resolution, per candidate examined plus a floor per task visited, and
//!   the rows' balance that detection and gathering start from.
//!
//! Damping keeps one noisy step from swinging the split: an exponential average with weight
//! [`ALPHA`], and a speed in use that changes only when the average leaves it by more than
//! [`HYSTERESIS`]; so equal cores keep exactly the equal split. Splits change between steps
//! only, and no split changes a result (every schedule gives the same bits whatever rows a
//! worker is handed).

use crossbeam::utils::CachePadded;
use std::sync::atomic::AtomicU64;
use std::sync::atomic::Ordering::Relaxed;

/// A kind of phase, by what bounds it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Class {
    /// Bound by memory: move, prefix, scatter, write-back.
    Memory = 0,
    /// Bound by the core: resolution (and the balance of rows it starts from).
    Compute = 1,
}

/// Both classes, in index order.
pub const CLASSES: [Class; 2] = [Class::Memory, Class::Compute];

/// Weight of a step's measurement in the average.
pub const ALPHA: f64 = 0.25;

/// How far (relative) the average must move from the speed in use before the split follows.
pub const HYSTERESIS: f64 = 0.04;

/// Slowest speed a worker is given: a worker that measured nearly nothing (a preempted step)
/// still gets a block, so its speed can be measured again.
const FLOOR: f64 = 0.05;

/// One worker's slots: what it measured this step (its own to write, before the step's last
/// barrier), and the averaged and used speeds (the lead's to write, at the observe phase).
#[derive(Default)]
struct Slot {
    units: [AtomicU64; 2],
    ns: [AtomicU64; 2],
    avg: [AtomicU64; 2],
    used: [AtomicU64; 2],
}

/// The team's learned speeds.
pub struct Speeds {
    slots: Vec<CachePadded<Slot>>,
}

fn f(x: &AtomicU64) -> f64 {
    f64::from_bits(x.load(Relaxed))
}

fn set(x: &AtomicU64, v: f64) {
    x.store(v.to_bits(), Relaxed);
}

impl Speeds {
    /// Speeds for `workers`, starting from each one's capacity (1.0 for the fastest kind of
    /// core; [`super::Topology`]'s, or 1.0 where unknown) in both classes.
    pub fn new(start: &[f64]) -> Self {
        let slots = start
            .iter()
            .map(|&c| {
                let s = Slot::default();
                let c = c.clamp(FLOOR, 1.0);
                for k in 0..2 {
                    set(&s.avg[k], c);
                    set(&s.used[k], c);
                }
                CachePadded::new(s)
            })
            .collect();
        Speeds { slots }
    }

    /// Worker `w` did `units` of work of `class` in `ns` of busy time this step (its own slot,
    /// written before the barrier that ends the step).
    pub fn publish(&self, w: usize, class: Class, units: u64, ns: u64) {
        let s = &self.slots[w];
        s.units[class as usize].store(units, Relaxed);
        s.ns[class as usize].store(ns, Relaxed);
    }

    /// The lead, with the step's workers `0..t` waiting at a barrier: fold what they measured
    /// into their speeds, relative to the fastest of them, and clear the measurements. A
    /// class nobody measured (a step that reused its bins) leaves the speeds as they are.
    pub fn learn(&self, t: usize) {
        for k in 0..2 {
            let rate = |s: &Slot| {
                let (u, ns) = (s.units[k].load(Relaxed), s.ns[k].load(Relaxed));
                (u > 0 && ns > 0).then(|| u as f64 / ns as f64)
            };
            let rates: Vec<Option<f64>> = self.slots[..t].iter().map(|s| rate(s)).collect();
            let top = rates.iter().flatten().copied().fold(0.0, f64::max);
            if top > 0.0 && rates.iter().all(Option::is_some) {
                for (s, r) in self.slots[..t].iter().zip(&rates) {
                    let rel = (r.unwrap() / top).clamp(FLOOR, 1.0);
                    let avg = f(&s.avg[k]) * (1.0 - ALPHA) + rel * ALPHA;
                    set(&s.avg[k], avg);
                    let used = f(&s.used[k]);
                    if (avg - used).abs() > HYSTERESIS * used {
                        set(&s.used[k], avg);
                    }
                }
            }
            for s in &self.slots[..t] {
                s.units[k].store(0, Relaxed);
                s.ns[k].store(0, Relaxed);
            }
        }
    }

    /// The speeds in use of workers `0..t` in `class` (what the next step's splits follow).
    pub fn used(&self, t: usize, class: Class) -> Vec<f64> {
        self.slots[..t]
            .iter()
            .map(|s| f(&s.used[class as usize]))
            .collect()
    }

    /// Every worker's averaged speed in each class, `[memory, compute]`: what `--stats` shows.
    pub fn averages(&self) -> Vec<[f64; 2]> {
        self.slots
            .iter()
            .map(|s| [f(&s.avg[0]), f(&s.avg[1])])
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_workers_keep_equal_speeds_through_noise() {
        let s = Speeds::new(&[1.0, 1.0, 1.0]);
        for step in 0..200u64 {
            for w in 0..3 {
                // +-3% of noise on equal work.
                let ns = 1_000_000 + ((step * 7 + w as u64 * 13) % 61) * 1000 - 30_000;
                s.publish(w, Class::Compute, 1_000_000, ns);
            }
            s.learn(3);
        }
        assert_eq!(s.used(3, Class::Compute), vec![1.0, 1.0, 1.0]);
        assert_eq!(s.used(3, Class::Memory), vec![1.0, 1.0, 1.0]);
    }

    #[test]
    fn a_slow_worker_is_learned_within_a_few_steps() {
        let s = Speeds::new(&[1.0, 1.0]);
        for _ in 0..20 {
            s.publish(0, Class::Compute, 1000, 1000);
            s.publish(1, Class::Compute, 1000, 2000);
            s.publish(0, Class::Memory, 1000, 1000);
            s.publish(1, Class::Memory, 1000, 1250);
            s.learn(2);
        }
        let c = s.used(2, Class::Compute);
        assert_eq!(c[0], 1.0);
        assert!((c[1] - 0.5).abs() < 0.03, "{c:?}");
        let m = s.used(2, Class::Memory);
        assert!((m[1] - 0.8).abs() < 0.03, "{m:?}");
        // A step that measured nothing in a class (bins reused) changes nothing.
        let before = s.averages();
        s.publish(0, Class::Compute, 1000, 1000);
        s.learn(2);
        assert_eq!(s.averages(), before);
    }

    #[test]
    fn a_start_from_capacity_and_a_floor() {
        let s = Speeds::new(&[1.0, 0.44, 0.0]);
        assert_eq!(s.used(3, Class::Compute), vec![1.0, 0.44, FLOOR]);
    }
}
