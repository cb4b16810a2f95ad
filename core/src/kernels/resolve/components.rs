//! Connected components of the overlap graph, as in the BFS variant of the seed report (the OpenMP design in `../shared/seed/`): discs joined
//! by overlapping pairs form components that can never affect each other within a step, so each
//! component is resolved to the end by one thread, with no barrier between its passes.
//!
//! Components are found in parallel, right after detection: every worker unions the pairs of
//! the rows it detected, in a union-find on atomics that always links the larger root under the
//! smaller. A root is therefore the smallest sorted position of its component whatever the
//! interleaving, so the partition, the component numbering and the result are the same for
//! every thread count. One thread then groups the pairs by component (serially: this and the
//! largest component are what the seed found to lose on dense scenes, where one component holds
//! most of the pairs; `largest_group` reports its size every step).

use super::{Distribution, ResolveView, StepNote, Strategy, SubpassWork};
use crate::kernels::detect::SPair;
use crate::physics::model;
use crate::physics::real::Real;
use crate::state::config::RunConfig;
use crate::state::governor::{PassGovernor, StopReason, Verdict};
use crate::state::world::{DiscSet, World};
use std::cell::UnsafeCell;
use std::sync::atomic::Ordering::{AcqRel, Acquire, Relaxed};
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU32};

/// See the module documentation.
pub struct Components<R> {
    cfg: RunConfig,
    /// Union-find parents by sorted position; the identity between steps.
    parent: Vec<AtomicU32>,
    plan: UnsafeCell<Plan<R>>,
    /// 0, or 1 + the `StopReason` of a component that did not converge (1 cap, 2 stall).
    failed: AtomicU8,
}

struct Plan<R> {
    /// Component indices, most pairs first (so the dynamic hand-out starts with the longest).
    order: Vec<u32>,
    pair_start: Vec<u32>,
    pairs: Vec<SPair<R>>,
    wall_start: Vec<u32>,
    walls: Vec<u32>,
    done: Vec<AtomicBool>,
    largest: u64,
    /// Component of each root (u32::MAX: none yet), by sorted position.
    comp_of: Vec<u32>,
}

// SAFETY: `plan` is written only in `prepare`, by one thread while every other waits at a
// barrier, and only read (plus its atomics) in the resolve phase; `parent` is atomics.
unsafe impl<R: Real> Sync for Components<R> {}

impl<R: Real> Components<R> {
    /// For `n` discs.
    pub fn new(cfg: &RunConfig, n: usize) -> Self {
        Components {
            cfg: cfg.clone(),
            parent: (0..n as u32).map(AtomicU32::new).collect(),
            plan: UnsafeCell::new(Plan {
                order: Vec::new(),
                pair_start: Vec::new(),
                pairs: Vec::new(),
                wall_start: Vec::new(),
                walls: Vec::new(),
                done: Vec::new(),
                largest: 0,
                comp_of: vec![u32::MAX; n],
            }),
            failed: AtomicU8::new(0),
        }
    }

    fn find(&self, mut x: u32) -> u32 {
        loop {
            let p = self.parent[x as usize].load(Acquire);
            if p == x {
                return x;
            }
            let gp = self.parent[p as usize].load(Acquire);
            if gp != p {
                // Path halving; losing the race only leaves a longer path.
                let _ = self.parent[x as usize].compare_exchange_weak(p, gp, AcqRel, Acquire);
            }
            x = p;
        }
    }

    fn union(&self, a: u32, b: u32) {
        loop {
            let (ra, rb) = (self.find(a), self.find(b));
            if ra == rb {
                return;
            }
            let (lo, hi) = (ra.min(rb), ra.max(rb));
            // Only a root is ever re-parented, and only under a smaller one.
            if self.parent[hi as usize]
                .compare_exchange(hi, lo, AcqRel, Acquire)
                .is_ok()
            {
                return;
            }
        }
    }

    fn plan(&self) -> &Plan<R> {
        // SAFETY: read-only outside `prepare` (see the Sync impl).
        unsafe { &*self.plan.get() }
    }
}

impl<R: Real> Strategy<R> for Components<R> {
    unsafe fn after_detect(&self, w: &World<R>, _set: &DiscSet<R>, rows: std::ops::Range<usize>) {
        for row in rows {
            // SAFETY: detection phase: this worker owns these rows of the arenas.
            let arena = unsafe { &w.rows.slice(row..row + 1)[0] };
            for p in &arena.pairs {
                self.union(p.a, p.b);
            }
        }
    }

    fn has_prepare(&self) -> bool {
        true
    }

    unsafe fn prepare(&self, w: &World<R>, _set: &DiscSet<R>) {
        // SAFETY: one thread, everyone else at a barrier (the function's contract).
        let plan = unsafe { &mut *self.plan.get() };
        // SAFETY: as above: detection, which writes the pair lists, is over, and no worker
        // resolves (writing the arenas' flags) until the barrier after this call.
        let rows = unsafe { w.rows.slice(0..w.rows.len()) };
        self.failed.store(0, Relaxed);
        // Number components by first appearance in detection order (deterministic).
        let mut counts: Vec<(u32, u32)> = Vec::new(); // (pairs, walls) per component
        let id = |plan: &mut Plan<R>, counts: &mut Vec<(u32, u32)>, disc: u32| -> usize {
            let root = self.find(disc) as usize;
            if plan.comp_of[root] == u32::MAX {
                plan.comp_of[root] = counts.len() as u32;
                counts.push((0, 0));
            }
            plan.comp_of[root] as usize
        };
        for a in rows {
            for p in &a.pairs {
                let c = id(plan, &mut counts, p.a);
                counts[c].0 += 1;
            }
            for &d in &a.walls {
                let c = id(plan, &mut counts, d);
                counts[c].1 += 1;
            }
        }
        let nc = counts.len();
        plan.pair_start.clear();
        plan.wall_start.clear();
        let (mut ps, mut ws) = (0u32, 0u32);
        for &(p, wl) in &counts {
            plan.pair_start.push(ps);
            plan.wall_start.push(ws);
            ps += p;
            ws += wl;
        }
        plan.pair_start.push(ps);
        plan.wall_start.push(ws);
        plan.pairs.clear();
        plan.pairs.resize(ps as usize, SPair::EMPTY);
        plan.walls.clear();
        plan.walls.resize(ws as usize, 0);
        let mut next_p: Vec<u32> = plan.pair_start[..nc].to_vec();
        let mut next_w: Vec<u32> = plan.wall_start[..nc].to_vec();
        for a in rows {
            for p in &a.pairs {
                let c = plan.comp_of[self.find(p.a) as usize] as usize;
                plan.pairs[next_p[c] as usize] = *p;
                next_p[c] += 1;
            }
            for &d in &a.walls {
                let c = plan.comp_of[self.find(d) as usize] as usize;
                plan.walls[next_w[c] as usize] = d;
                next_w[c] += 1;
            }
        }
        plan.order = (0..nc as u32).collect();
        plan.order
            .sort_by_key(|&c| std::cmp::Reverse(counts[c as usize].0));
        plan.largest = counts.iter().map(|c| c.0 as u64).max().unwrap_or(0);
        plan.done.clear();
        plan.done.resize_with(nc, || AtomicBool::new(false));
        // Ready for the next step: identity parents, no component numbers.
        for (i, p) in self.parent.iter().enumerate() {
            p.store(i as u32, Relaxed);
        }
        plan.comp_of.fill(u32::MAX);
    }

    fn subpasses(&self) -> usize {
        1
    }

    fn tasks(&self, _w: &World<R>, _sub: usize) -> usize {
        self.plan().order.len()
    }

    fn distribution(&self) -> Distribution {
        Distribution::Dynamic
    }

    unsafe fn run_task(
        &self,
        w: &ResolveView<R>,
        set: &DiscSet<R>,
        _sub: usize,
        task: usize,
        _stamp: u32,
        _backward: bool,
    ) -> SubpassWork {
        let plan = self.plan();
        let c = plan.order[task] as usize;
        let mut work = SubpassWork::default();
        if plan.done[c].load(Relaxed) {
            return work;
        }
        let pairs = &plan.pairs[plan.pair_start[c] as usize..plan.pair_start[c + 1] as usize];
        let walls = &plan.walls[plan.wall_start[c] as usize..plan.wall_start[c + 1] as usize];
        let (r, l, tol) = (w.r, w.l, w.tol);
        let mut gov = PassGovernor::new(&self.cfg, (pairs.len() + walls.len()) as u64);
        loop {
            let mut hits = 0u64;
            // SAFETY: resolve phase: the discs of component `c` belong to this task alone
            // (components share no disc, and each is handed to one worker); positions are
            // read-only while resolving.
            unsafe {
                for &a in walls {
                    let a = a as usize;
                    let [mut vx, mut vy] = set.v.get(a);
                    let (x, y) = (set.x.get(a), set.y.get(a));
                    if if w.observe {
                        model::resolve_wall_observed(x, y, &mut vx, &mut vy, r, l, &mut work.imp)
                    } else {
                        model::resolve_wall(x, y, &mut vx, &mut vy, r, l)
                    } {
                        set.v.set(a, [vx, vy]);
                        hits += 1;
                    }
                }
                // The pair impulses in registers for the loop (see `model::PairAcc`).
                let mut acc = model::PairAcc::from(&work.imp);
                let walls_hit = hits;
                for p in pairs {
                    let (a, b) = (p.a as usize, p.b as usize);
                    let ([mut ax, mut ay], [mut bx, mut by]) = (set.v.get(a), set.v.get(b));
                    let (va, vb) = ((&mut ax, &mut ay), (&mut bx, &mut by));
                    hits += if w.observe {
                        model::resolve_pair_observed_as::<R, true>(
                            &p.g,
                            va,
                            vb,
                            tol,
                            || model::distance(&p.g),
                            &mut acc,
                        )
                    } else {
                        model::resolve_pair(&p.g, va, vb, tol)
                    } as u64;
                    set.v.set(a, [ax, ay]);
                    set.v.set(b, [bx, by]);
                }
                if w.observe {
                    acc.store(&mut work.imp, hits - walls_hit);
                }
            }
            work.hits += hits;
            work.examined += (pairs.len() + walls.len()) as u64;
            match gov.after_pass(hits) {
                Verdict::Again => {}
                Verdict::Done => break,
                Verdict::Stop(reason) => {
                    let code = match reason {
                        StopReason::Cap => 1,
                        StopReason::Stall => 2,
                    };
                    self.failed.store(code, Relaxed);
                    break;
                }
            }
        }
        plan.done[c].store(true, Relaxed);
        work
    }

    fn stopped(&self) -> Option<StopReason> {
        match self.failed.load(Relaxed) {
            1 => Some(StopReason::Cap),
            2 => Some(StopReason::Stall),
            _ => None,
        }
    }

    fn note(&self) -> StepNote {
        StepNote {
            largest_group: self.plan().largest,
            subpasses: 1,
        }
    }
}
