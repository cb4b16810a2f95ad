//! Where a run starts ([`Start`]): at step 1, or where a checkpoint stopped ([`Resume`], with
//! the exact engine's own state, [`ExactState`]). State beside the settings of `config`,
//! never inside them.

use super::config::{EngineKind, RunConfig};

/// Where a run resumes: what a checkpoint holds beside the scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Resume {
    /// Steps already done; the run continues with step `step + 1`.
    pub step: u64,
    /// The engine's disc order after that step (ids, each once).
    pub order: Vec<u32>,
    /// The approach tolerance the engine resolved with (f32 raises it from the scene's
    /// speeds at the start; the continued run must use the same one).
    pub tolerance: f64,
    /// The type the engine stored and computed in.
    pub precision: crate::physics::real::Precision,
    /// The Verlet skin the engine detected with (0: none); the continued run keeps it.
    pub skin: f64,
    /// With a skin, where each disc of `order` was when the discs were last binned (in the
    /// order of `order`); empty without.
    pub home: Vec<[f64; 2]>,
    /// The engine that wrote the checkpoint (None: a checkpoint older than the line that
    /// names it, written by a time-stepped engine).
    pub engine: Option<EngineKind>,
    /// The exact engine's own state, if it wrote the checkpoint.
    pub exact: Option<ExactState>,
}

/// The exact engine's state after a step, as its checkpoints hold it: everything its later
/// events depend on, bit for bit, so that a continued run makes the same events.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ExactState {
    /// The step at the engine's time origin: its times are counted from there.
    pub epoch: u64,
    /// Events so far: collisions, wall bounces, cell crossings, stale predictions, pair tests.
    pub counts: [u64; 5],
    /// Insertions per unit of time in the queue (sizes its buckets: speed only).
    pub rate: f64,
    /// Every disc, in id order.
    pub discs: Vec<ExactDisc>,
}

/// One disc of [`ExactState`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ExactDisc {
    /// Position at the disc's own clock `t`, and velocity.
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// See `x`.
    pub vx: f64,
    /// See `x`.
    pub vy: f64,
    /// The disc's clock (from the epoch).
    pub t: f64,
    /// The time of its pending event (from the epoch; infinite: none).
    pub time: f64,
    /// Its count of velocity changes.
    pub count: u32,
    /// Its pending event's kind (the engine's code).
    pub kind: u8,
    /// The partner of a pending collision (an id; `u32::MAX`: none), and the partner's count
    /// when it was predicted.
    pub partner: u32,
    /// See `partner`.
    pub pcount: u32,
    /// Its cell.
    pub cx: u16,
    /// See `cx`.
    pub cy: u16,
}

/// Where a run starts: the scene as it is, at step 1, or a checkpoint's state after its step
/// (the disc order, binning and tolerance of the run that wrote it). It is state, not a
/// setting, so it travels beside the [`RunConfig`] (to [`crate::engine::make_from`] and
/// [`crate::run::simulate_from`]), never inside it.
#[derive(Clone, Debug, Default)]
pub struct Start(pub Option<std::sync::Arc<Resume>>);

impl Start {
    /// The start of a run that continues `resume`.
    pub fn resuming(resume: Resume) -> Self {
        Start(Some(std::sync::Arc::new(resume)))
    }

    /// The checkpoint this run continues, if any.
    pub fn resume(&self) -> Option<&Resume> {
        self.0.as_deref()
    }

    /// The first step this run runs (after the checkpoint it resumes from, if any).
    pub fn first_step(&self) -> u64 {
        self.resume().map_or(1, |r| r.step + 1)
    }

    /// The steps this run runs of a scene of `steps`, and so the frames of its trace: all of
    /// them, or those after the checkpoint it resumes.
    pub fn steps_left(&self, steps: u64) -> u64 {
        (steps + 1).saturating_sub(self.first_step())
    }

    /// The Verlet skin `s` for `scene` at the start of the run under `cfg` (0: detection
    /// afresh every step). A resumed run keeps the skin it was checkpointed with, since its
    /// binning is part of the state.
    pub fn skin(&self, cfg: &RunConfig, scene: &crate::physics::scene::Scene) -> f64 {
        match self.resume() {
            Some(res) => res.skin,
            None => cfg.skin(scene),
        }
    }

    /// The approach tolerance an engine in `R` resolves `scene` with under `cfg`: the
    /// checkpoint's, when resuming (f32 derives it from the speeds at the start of the whole
    /// run).
    pub fn tolerance<R: crate::physics::real::Real>(
        &self,
        cfg: &RunConfig,
        scene: &crate::physics::scene::Scene,
    ) -> f64 {
        match self.resume() {
            Some(r) => r.tolerance,
            None => crate::physics::real::engine_tolerance::<R>(cfg.tolerance, scene),
        }
    }
}
