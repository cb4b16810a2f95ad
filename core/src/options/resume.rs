//! Continuing a checkpoint, for the command line and the programs that embed collide alike:
//! the engine it goes on under, what it cannot carry on, and where the run starts. One copy,
//! so that `collide run x.ckpt` and Python's `collide.resume("x.ckpt")` continue a file the
//! same way, to the same bits.

use super::RunArgs;
use crate::engine::{EngineKind, RunConfig, Start};
use crate::error::{Error, Result};
use crate::format::checkpoint::{Resume, is_checkpoint, read_checkpoint, writer_of};
use crate::physics::scene::Scene;
use std::path::Path;

/// An input file or a checkpoint (told apart by its first line): the scene, and where to
/// resume if it is a checkpoint.
pub fn read_input(p: &Path) -> Result<(Scene, Option<Resume>)> {
    if is_checkpoint(p) {
        let (scene, resume) = read_checkpoint(p)?;
        Ok((scene, Some(resume)))
    } else {
        Ok((crate::format::read_scene(p)?, None))
    }
}

/// `a` with the engine the checkpoint at `input` names, where `--engine` names none: a
/// continued run keeps its physics.
pub fn with_checkpoint_engine<'a>(
    a: &'a RunArgs,
    input: Option<&Path>,
) -> Result<std::borrow::Cow<'a, RunArgs>> {
    if a.engine.is_none()
        && let Some(p) = input
        && is_checkpoint(p)
        && let Some(writer) = writer_of(p)?
    {
        let mut b = a.clone();
        b.engine = Some(writer);
        return Ok(std::borrow::Cow::Owned(b));
    }
    Ok(std::borrow::Cow::Borrowed(a))
}

/// Refuse to continue a time-stepped run's checkpoint under the exact engine when its state
/// is not one of hard discs: the physics would change, and cannot hold.
pub fn check_physics(engine: EngineKind, scene: &Scene, resume: Option<&Resume>) -> Result<()> {
    let Some(r) = resume.filter(|r| engine.caps().own_state && r.exact.is_none()) else {
        return Ok(());
    };
    match crate::engine::exact::refusal(scene) {
        None => Ok(()),
        Some(why) => Err(Error::Usage(format!(
            "this checkpoint was written by the {} engine (the time-stepped model, whose discs \
             may overlap after a step), and its state after step {} cannot be continued by \
             the exact engine: {why}",
            r.engine.map_or("time-stepped", EngineKind::name),
            r.step
        ))),
    }
}

/// The settings and the start of a run that resumes `resume` (if any): refuses what a
/// checkpoint cannot carry on, and lets an interrupt wait for the step's end when checkpoints
/// are written.
pub fn resume_config(mut cfg: RunConfig, resume: Option<Resume>) -> Result<(RunConfig, Start)> {
    if resume.is_some() && cfg.substeps > 1 {
        return Err(Error::Usage(
            "a checkpoint continues the exact model; not with --substeps".into(),
        ));
    }
    if let Some(r) = &resume {
        // The checkpoint's type is the run's: the same bits need the same arithmetic.
        cfg.precision = r.precision;
    }
    if cfg.checkpoint.is_some() {
        crate::interrupt::defer();
    }
    Ok((cfg, resume.map_or_else(Start::default, Start::resuming)))
}
