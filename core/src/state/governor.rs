//! When a step's resolution stops: the pass governor every driver consults after each pass,
//! so cap and stall mean the same for the reference engine, the pinned team, rayon and MPI.

/// The stop reasons live with the errors (beneath every layer); the governor decides them.
pub use crate::error::{NonConvergence, StopReason};
use crate::physics::scene::Scene;
use crate::state::config::RunConfig;

/// The error for a step whose overlapping pairs exceed the budget.
pub fn too_dense(step: u64, limit: u64) -> crate::error::Error {
    crate::error::Error::TooDense(format!(
        "step {step}: more than {limit} overlapping pairs (--max-pairs): the discs are packed far \
         beyond any packing limit (many on one spot?), and holding every pair would exhaust memory"
    ))
}

/// Decides after each pass whether resolution goes on. Every engine uses it, so cap and stall
/// mean the same thing everywhere.
#[derive(Clone, Debug)]
pub struct PassGovernor {
    max_passes: u64,
    stall_factor: u64,
    stall_window: u64,
    stall_limit: u64,
    passes: u64,
    total: u64,
    fewest: u64,
    fewest_at: u64,
}

/// The governor's verdict after a pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Run another pass.
    Again,
    /// The pass resolved nothing: the step is done.
    Done,
    /// Stop without converging.
    Stop(StopReason),
}

impl PassGovernor {
    /// A governor for one step with `candidates` overlapping pairs and wall discs.
    pub fn new(cfg: &RunConfig, candidates: u64) -> Self {
        PassGovernor {
            max_passes: cfg.max_passes.max(1),
            stall_factor: cfg.stall_factor,
            stall_window: cfg.stall_window,
            stall_limit: cfg.stall_factor.saturating_mul(candidates.max(1)),
            passes: 0,
            total: 0,
            fewest: u64::MAX,
            fewest_at: 0,
        }
    }

    /// Record a pass that resolved `collisions` collisions.
    pub fn after_pass(&mut self, collisions: u64) -> Verdict {
        self.passes += 1;
        self.total += collisions;
        if collisions == 0 {
            return Verdict::Done;
        }
        if collisions < self.fewest {
            self.fewest = collisions;
            self.fewest_at = self.passes;
        }
        let stalled = self.stall_factor > 0
            && self.stall_window > 0
            && self.total > self.stall_limit
            && self.passes - self.fewest_at >= self.stall_window;
        if self.passes >= self.max_passes {
            Verdict::Stop(StopReason::Cap)
        } else if stalled {
            Verdict::Stop(StopReason::Stall)
        } else {
            Verdict::Again
        }
    }

    /// Passes so far.
    pub fn passes(&self) -> u64 {
        self.passes
    }

    /// Collisions resolved so far.
    pub fn collisions(&self) -> u64 {
        self.total
    }

    /// The non-convergence record for `step` with `colliding_discs` left.
    pub fn failure(&self, step: u64, reason: StopReason, colliding_discs: usize) -> NonConvergence {
        NonConvergence {
            step,
            passes: self.passes,
            colliding_discs,
            reason,
            max_passes: self.max_passes,
            stall_factor: self.stall_factor,
            stall_window: self.stall_window,
        }
    }
}

/// Count the discs that still collide (wall, or a pair in `pairs`), serially. Used only when a
/// step is cut off, so it is not on the hot path.
pub fn colliding_discs(scene: &Scene, pairs: impl Iterator<Item = (u32, u32)>, tol: f64) -> usize {
    use crate::physics::model;
    let mut hit: Vec<bool> = (0..scene.n())
        .map(|i| {
            model::wall_collides(
                scene.x[i],
                scene.y[i],
                scene.vx[i],
                scene.vy[i],
                scene.r,
                scene.l,
            )
        })
        .collect();
    for (a, b) in pairs {
        let (a, b) = (a as usize, b as usize);
        let g = model::PairGeom::new(scene.x[a], scene.y[a], scene.x[b], scene.y[b]);
        if model::pair_collides(&g, scene.vx[a], scene.vy[a], scene.vx[b], scene.vy[b], tol) {
            hit[a] = true;
            hit[b] = true;
        }
    }
    hit.iter().filter(|&&h| h).count()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn governor_stops_on_stall_and_cap() {
        // 2 candidates, factor 10, window 3: stalls once more than 20 collisions were resolved
        // and 3 passes went by without a new fewest.
        let cfg = RunConfig {
            max_passes: 100,
            stall_factor: 10,
            stall_window: 3,
            ..RunConfig::default()
        };
        let mut g = PassGovernor::new(&cfg, 2);
        for _ in 0..3 {
            assert_eq!(g.after_pass(5), Verdict::Again);
        }
        assert_eq!(g.after_pass(4), Verdict::Again); // new fewest
        assert_eq!(g.after_pass(5), Verdict::Again);
        assert_eq!(g.after_pass(5), Verdict::Again);
        assert_eq!(g.after_pass(5), Verdict::Stop(StopReason::Stall));
        // A chain resolving one collision per pass for ever never has 10 per candidate.
        let mut g = PassGovernor::new(&cfg, 1000);
        for _ in 0..99 {
            assert_eq!(g.after_pass(1), Verdict::Again);
        }
        let cfg = RunConfig {
            max_passes: 3,
            stall_factor: 0,
            ..RunConfig::default()
        };
        let mut g = PassGovernor::new(&cfg, 2);
        assert_eq!(g.after_pass(3), Verdict::Again);
        assert_eq!(g.after_pass(2), Verdict::Again);
        assert_eq!(g.after_pass(1), Verdict::Stop(StopReason::Cap));
        let mut g = PassGovernor::new(&cfg, 2);
        assert_eq!(g.after_pass(0), Verdict::Done);
    }
}
