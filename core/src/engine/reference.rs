//! The reference engine: single-threaded, plainly correct, deliberately simple. It is the
//! yardstick that speed targets are ratios against, so it is not optimised further.
//!
//! Each step: move; bin into a grid of cells at least 2r wide; collect the overlapping pairs and
//! the wall-overlapping discs once; then full passes over all of them, in the order found, until
//! a pass resolves nothing.

use super::schedule::{checkpoint, stopped_early};
use super::{
    Engine, PassGovernor, RunConfig, RunStats, StepInfo, StepObserver, Verdict, colliding_discs,
};
use crate::error::Result;
use crate::geometry::grid::{Bins, Grid};
use crate::physics::model::{self, PairGeom};
use crate::physics::moments::rv_term;
use crate::physics::scene::Scene;

/// See the module documentation.
pub struct ReferenceEngine {
    cfg: RunConfig,
    start: crate::state::start::Start,
}

impl ReferenceEngine {
    /// A reference engine with these settings (threads, supercells and pinning are ignored).
    pub fn new(cfg: RunConfig, start: crate::state::start::Start) -> Self {
        ReferenceEngine { cfg, start }
    }
}

impl Engine for ReferenceEngine {
    fn run(&mut self, s: &mut Scene, obs: &mut dyn StepObserver) -> Result<RunStats> {
        let grid = Grid::new(s.l, 2.0 * s.r, s.n());
        let mut bins = Bins::default();
        let mut pairs: Vec<(u32, u32)> = Vec::new();
        let mut walls: Vec<u32> = Vec::new();
        let (r, l, tol) = (s.r, s.l, self.start.tolerance::<f64>(&self.cfg, s));
        let limit = self.cfg.pair_limit(s.n());
        // Its order is derived from the positions every step, so a checkpoint's is id order.
        let ids: Vec<u32> = (0..s.n() as u32).collect();
        for step in self.start.first_step()..=s.steps {
            for i in 0..s.n() {
                s.x[i] += s.vx[i];
                s.y[i] += s.vy[i];
            }
            bins.rebuild(&grid, &s.x, &s.y);
            walls.clear();
            for &i in &bins.order {
                if model::overlaps_wall(s.x[i as usize], s.y[i as usize], r, l) {
                    walls.push(i);
                }
            }
            pairs.clear();
            let mut over = false;
            bins.for_each_candidate(&grid, |a, b| {
                if model::overlap_geom(
                    s.x[a as usize],
                    s.y[a as usize],
                    s.x[b as usize],
                    s.y[b as usize],
                    r,
                )
                .is_some()
                {
                    if pairs.len() as u64 >= limit {
                        over = true;
                    } else {
                        pairs.push((a, b));
                    }
                }
            });
            if over {
                return Err(super::too_dense(step, limit));
            }
            let mut gov = PassGovernor::new(&self.cfg, (pairs.len() + walls.len()) as u64);
            let mut unresolved = 0;
            let observe = self.cfg.observe;
            let mut imp = super::Impulses {
                measured: observe,
                ..Default::default()
            };
            // The virial from the discs' velocity changes (`Impulses::virial`): their
            // `(r - c) . v` before resolution taken from the one after.
            let c = model::centre(l);
            let rv_of = |s: &Scene| -> f64 {
                (0..s.n())
                    .map(|i| rv_term(s.x[i], s.y[i], s.vx[i], s.vy[i], c))
                    .sum()
            };
            let before = if observe { rv_of(s) } else { 0.0 };
            loop {
                let mut hits = 0u64;
                for &i in &walls {
                    let i = i as usize;
                    let (mut vx, mut vy) = (s.vx[i], s.vy[i]);
                    let hit = if observe {
                        model::resolve_wall_observed(
                            s.x[i], s.y[i], &mut vx, &mut vy, r, l, &mut imp,
                        )
                    } else {
                        model::resolve_wall(s.x[i], s.y[i], &mut vx, &mut vy, r, l)
                    };
                    hits += hit as u64;
                    s.vx[i] = vx;
                    s.vy[i] = vy;
                }
                for &(a, b) in &pairs {
                    let (a, b) = (a as usize, b as usize);
                    let g = PairGeom::new(s.x[a], s.y[a], s.x[b], s.y[b]);
                    let (mut v1x, mut v1y, mut v2x, mut v2y) = (s.vx[a], s.vy[a], s.vx[b], s.vy[b]);
                    // The plain coding with a jump: the yardstick stays the straightforward
                    // program (and on its random order the mask gains nothing, measured).
                    let (v1, v2) = ((&mut v1x, &mut v1y), (&mut v2x, &mut v2y));
                    let hit = if observe {
                        model::resolve_pair_observed(&g, v1, v2, tol, &mut imp)
                    } else {
                        model::resolve_pair_as::<f64, false>(&g, v1, v2, tol)
                    };
                    hits += hit as u64;
                    s.vx[a] = v1x;
                    s.vy[a] = v1y;
                    s.vx[b] = v2x;
                    s.vy[b] = v2y;
                }
                match gov.after_pass(hits) {
                    Verdict::Again => {}
                    Verdict::Done => break,
                    Verdict::Stop(reason) => {
                        let left = colliding_discs(s, pairs.iter().copied(), tol);
                        unresolved = stopped_early(&self.cfg, &gov, step, reason, left)?;
                        break;
                    }
                }
            }
            if observe {
                imp.virial += rv_of(s) - before;
            }
            let info = StepInfo {
                step,
                passes: gov.passes(),
                pairs: pairs.len() as u64,
                wall_discs: walls.len() as u64,
                collisions: gov.collisions(),
                unresolved,
                largest_group: 0,
                helped: 0,
                rebinned: true,
                impulses: imp,
                kinetic: None,
            };
            obs.after_step(s, &info)?;
            if let Some(plan) = self.cfg.checkpoint.as_ref().filter(|p| p.due(step)) {
                checkpoint(
                    plan,
                    s,
                    step,
                    &ids,
                    tol,
                    self.cfg.precision,
                    Default::default(),
                )?;
            }
        }
        Ok(RunStats::default())
    }
}
