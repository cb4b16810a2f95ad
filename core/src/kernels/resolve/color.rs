//! Graph colouring (not in the seed report, the OpenMP design in `../shared/seed/`): colour the overlapping pairs so that no two pairs
//! of one colour share a disc, then resolve colour by colour. All pairs of a colour can run at
//! once on any number of workers, so there is no coarse unit that one busy region can hold up;
//! the price is more sub-passes (one per colour, separated by barriers) and a colouring per
//! step. Wall discs go in a sub-pass of their own, before the colours.
//!
//! The colouring is greedy in detection order, 64 colours per round with a bit mask per disc;
//! pairs that find all 64 taken wait for the next round. It runs on one thread (about one
//! pass over the pairs). A pair is examined again only if one of its discs changed since it was
//! last found quiet (a stamp per disc and per pair), so quiet regions cost a comparison.

use super::{Distribution, ResolveView, StepNote, Strategy, SubpassWork};
use crate::kernels::detect::SPair;
use crate::physics::model;
use crate::physics::real::Real;
use crate::state::world::{DiscSet, World};
use std::cell::UnsafeCell;
use std::sync::atomic::AtomicPtr;
use std::sync::atomic::Ordering::Relaxed;

/// Pairs (or wall discs) per task.
const CHUNK: usize = 1024;

/// See the module documentation.
pub struct GraphColor<R> {
    plan: UnsafeCell<Plan<R>>,
    /// `plan.clean` and `plan.changed`, taken once per step in `prepare` so that workers write
    /// elements through raw pointers and never form references to the vectors.
    clean: AtomicPtr<u32>,
    changed: AtomicPtr<u32>,
}

struct Plan<R> {
    /// Colour `c` holds `pairs[start[c]..start[c + 1]]`.
    start: Vec<u32>,
    pairs: Vec<SPair<R>>,
    walls: Vec<u32>,
    /// Per pair, then per wall disc: stamp when last found quiet (0: examine).
    clean: Vec<u32>,
    /// Per disc (sorted position): stamp of its last velocity change.
    changed: Vec<u32>,
    used: Vec<u64>,
    color: Vec<u32>,
}

// SAFETY: `plan` is written only in `prepare` (one thread, the others at a barrier); in the
// resolve phase its vectors are read, and `clean`/`changed` are written element-wise through
// raw pointers by the one task that owns the element in that sub-pass (see `run_task`).
unsafe impl<R: Real> Sync for GraphColor<R> {}

impl<R: Real> GraphColor<R> {
    /// For `n` discs.
    pub fn new(_cfg: &crate::state::config::RunConfig, n: usize) -> Self {
        GraphColor {
            plan: UnsafeCell::new(Plan {
                start: Vec::new(),
                pairs: Vec::new(),
                walls: Vec::new(),
                clean: Vec::new(),
                changed: vec![0; n],
                used: vec![0; n],
                color: Vec::new(),
            }),
            clean: AtomicPtr::new(std::ptr::null_mut()),
            changed: AtomicPtr::new(std::ptr::null_mut()),
        }
    }

    fn plan(&self) -> &Plan<R> {
        // SAFETY: only read outside `prepare`; `clean` and `changed` are never read through it.
        unsafe { &*self.plan.get() }
    }

    fn colors(&self) -> usize {
        self.plan().start.len().saturating_sub(1)
    }
}

impl<R: Real> Strategy<R> for GraphColor<R> {
    fn has_prepare(&self) -> bool {
        true
    }

    unsafe fn prepare(&self, w: &World<R>, _set: &DiscSet<R>) {
        // SAFETY: one thread, everyone else at a barrier (the function's contract).
        let plan = unsafe { &mut *self.plan.get() };
        // SAFETY: as above: detection, which writes the pair lists, is over, and no worker
        // resolves (writing the arenas' flags) until the barrier after this call.
        let rows = unsafe { w.rows.slice(0..w.rows.len()) };
        let all: Vec<SPair<R>> = rows.iter().flat_map(|a| a.pairs.iter().copied()).collect();
        plan.walls.clear();
        plan.walls
            .extend(rows.iter().flat_map(|a| a.walls.iter().copied()));
        plan.color.clear();
        plan.color.resize(all.len(), 0);
        let mut pending: Vec<u32> = (0..all.len() as u32).collect();
        let mut base = 0u32;
        while !pending.is_empty() {
            plan.used.fill(0);
            let mut later = Vec::new();
            for &i in &pending {
                let p = &all[i as usize];
                let (a, b) = (p.a as usize, p.b as usize);
                let taken = plan.used[a] | plan.used[b];
                if taken == u64::MAX {
                    later.push(i);
                    continue;
                }
                let c = (!taken).trailing_zeros();
                plan.used[a] |= 1 << c;
                plan.used[b] |= 1 << c;
                plan.color[i as usize] = base + c;
            }
            pending = later;
            base += 64;
        }
        // Dense colour numbers, then a stable counting sort of the pairs by colour.
        let top = plan
            .color
            .iter()
            .copied()
            .max()
            .map_or(0, |c| c as usize + 1);
        let mut count = vec![0u32; top];
        for &c in &plan.color {
            count[c as usize] += 1;
        }
        let dense: Vec<usize> = count
            .iter()
            .scan(0, |k, &n| {
                let d = *k;
                *k += (n > 0) as usize;
                Some(d)
            })
            .collect();
        let colors = count.iter().filter(|&&n| n > 0).count();
        plan.start.clear();
        plan.start.resize(colors + 1, 0);
        for (c, &n) in count.iter().enumerate() {
            if n > 0 {
                plan.start[dense[c] + 1] = n;
            }
        }
        for c in 0..colors {
            plan.start[c + 1] += plan.start[c];
        }
        let mut next: Vec<u32> = plan.start[..colors].to_vec();
        plan.pairs.clear();
        plan.pairs.resize(all.len(), SPair::EMPTY);
        for (i, p) in all.iter().enumerate() {
            let c = dense[plan.color[i] as usize];
            plan.pairs[next[c] as usize] = *p;
            next[c] += 1;
        }
        plan.clean.clear();
        plan.clean.resize(all.len() + plan.walls.len(), 0);
        plan.changed.fill(1);
        self.clean.store(plan.clean.as_mut_ptr(), Relaxed);
        self.changed.store(plan.changed.as_mut_ptr(), Relaxed);
    }

    fn subpasses(&self) -> usize {
        1 + self.colors()
    }

    fn tasks(&self, _w: &World<R>, sub: usize) -> usize {
        let p = self.plan();
        let len = if sub == 0 {
            p.walls.len()
        } else {
            (p.start[sub] - p.start[sub - 1]) as usize
        };
        len.div_ceil(CHUNK)
    }

    fn distribution(&self) -> Distribution {
        Distribution::Cyclic
    }

    unsafe fn run_task(
        &self,
        w: &ResolveView<R>,
        set: &DiscSet<R>,
        sub: usize,
        task: usize,
        stamp: u32,
        _backward: bool,
    ) -> SubpassWork {
        let p = self.plan();
        let (clean, changed) = (self.clean.load(Relaxed), self.changed.load(Relaxed));
        let (r, l, tol) = (w.r, w.l, w.tol);
        let skip = w.shortcuts.skip_quiet;
        let mut work = SubpassWork::default();
        // SAFETY: every access below: resolve phase. In the wall sub-pass each wall disc is in
        // one task only; in a colour's sub-pass no two pairs share a disc. So the velocities,
        // the `changed` stamp of every disc touched and the `clean` stamp of every pair or wall
        // touched belong to this task alone; the pointers point into vectors that `prepare`
        // sized for this step and nobody resizes until the next `prepare`.
        // SAFETY: as the paragraph above says.
        unsafe {
            if sub == 0 {
                let lo = task * CHUNK;
                let hi = (lo + CHUNK).min(p.walls.len());
                for k in lo..hi {
                    let a = p.walls[k] as usize;
                    let slot = clean.add(p.pairs.len() + k);
                    if skip && *slot >= *changed.add(a) {
                        continue;
                    }
                    work.examined += 1;
                    let [mut vx, mut vy] = set.v.get(a);
                    let (x, y) = (set.x.get(a), set.y.get(a));
                    if if w.observe {
                        model::resolve_wall_observed(x, y, &mut vx, &mut vy, r, l, &mut work.imp)
                    } else {
                        model::resolve_wall(x, y, &mut vx, &mut vy, r, l)
                    } {
                        set.v.set(a, [vx, vy]);
                        *changed.add(a) = stamp;
                        *slot = 0;
                        work.hits += 1;
                    } else {
                        *slot = stamp;
                    }
                }
            } else {
                let lo = p.start[sub - 1] as usize + task * CHUNK;
                let hi = (lo + CHUNK).min(p.start[sub] as usize);
                for k in lo..hi {
                    let q = &p.pairs[k];
                    let (a, b) = (q.a as usize, q.b as usize);
                    let slot = clean.add(k);
                    if skip && *slot >= (*changed.add(a)).max(*changed.add(b)) {
                        continue;
                    }
                    work.examined += 1;
                    let ([mut ax, mut ay], [mut bx, mut by]) = (set.v.get(a), set.v.get(b));
                    let (va, vb) = ((&mut ax, &mut ay), (&mut bx, &mut by));
                    if if w.observe {
                        model::resolve_pair_observed(&q.g, va, vb, tol, &mut work.imp)
                    } else {
                        model::resolve_pair(&q.g, va, vb, tol)
                    } {
                        set.v.set(a, [ax, ay]);
                        set.v.set(b, [bx, by]);
                        *changed.add(a) = stamp;
                        *changed.add(b) = stamp;
                        *slot = 0;
                        work.hits += 1;
                    } else {
                        *slot = stamp;
                    }
                }
            }
        }
        work
    }

    fn note(&self) -> StepNote {
        StepNote {
            largest_group: 0,
            subpasses: self.subpasses() as u64,
        }
    }
}
