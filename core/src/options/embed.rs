//! The command line's options for programs that embed collide (the Python module): the same
//! parser, checks and messages as `collide run` and `collide gen`, without a process around
//! them, so an embedded run is the command line's run.

use super::{GenArgs, RunArgs};
use crate::engine::{EngineKind, RunConfig};
use crate::error::{Error, Result};
use crate::physics::scene::Scene;
use clap::Parser;

/// A run as `collide run SCENE ARGS...` would make it.
#[derive(Clone, Debug)]
pub struct RunRequest {
    /// The engine.
    pub engine: EngineKind,
    /// Its settings.
    pub config: RunConfig,
    /// Validate every step (`--check`).
    pub check: bool,
    /// The options as parsed, for `--max-error`'s choice (`crate::budget::planned`).
    pub args: RunArgs,
}

/// The message of a clap error, as the command line prints it (without its usage lines).
fn clap_message(e: &clap::Error) -> String {
    let text = e.render().to_string();
    let first = text
        .lines()
        .take_while(|l| !l.starts_with("Usage:"))
        .collect::<Vec<_>>()
        .join("\n");
    first.trim().trim_start_matches("error: ").to_string()
}

/// The run that `collide run SCENE ARGS...` makes of `args` (options only: the scene comes
/// from the embedder). Options that name files the command line writes after the run
/// (`--out`, `--trace`, `--stats-json`, `--task-log`) are refused: an embedder gets the
/// state, the observables and the statistics as values.
pub fn run_request(args: &[String]) -> Result<RunRequest> {
    request(&embedded_args(args)?)
}

/// A checkpoint's continuation as `collide run CHECKPOINT ARGS...` would make it: the run
/// (under the engine that wrote the checkpoint unless `--engine` names another), the scene
/// as saved, and where it starts. The same refusals as [`run_request`], and those of a
/// checkpoint (`--substeps`, a time-stepped state the exact engine cannot take).
pub fn resume_request(
    path: &std::path::Path,
    args: &[String],
) -> Result<(RunRequest, Scene, crate::engine::Start)> {
    use super::resume::{check_physics, read_input, resume_config, with_checkpoint_engine};
    let a = embedded_args(args)?;
    std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    if !crate::format::checkpoint::is_checkpoint(path) {
        return Err(Error::Usage(format!(
            "{}: not a checkpoint (collide run --checkpoint writes them); a scene file is \
             read by Scene.load",
            path.display()
        )));
    }
    let a = with_checkpoint_engine(&a, Some(path))?;
    let req = request(&a)?;
    let (scene, resume) = read_input(path)?;
    check_physics(req.engine, &scene, resume.as_ref())?;
    let (config, start) = resume_config(req.config, resume)?;
    Ok((RunRequest { config, ..req }, scene, start))
}

/// The run options `args`, with those that name the command line's files refused.
fn embedded_args(args: &[String]) -> Result<RunArgs> {
    #[derive(Parser)]
    #[command(name = "collide run")]
    struct Only {
        #[command(flatten)]
        a: RunArgs,
    }
    let parsed =
        Only::try_parse_from(std::iter::once("run".to_string()).chain(args.iter().cloned()))
            .map_err(|e| Error::Usage(clap_message(&e)))?;
    let a = parsed.a;
    let files = [
        ("--out", a.out.is_some()),
        ("--trace", a.trace.is_some()),
        ("--stats-json", a.stats_json.is_some()),
        ("--task-log", a.task_log.is_some()),
        ("an input file", a.input.is_some()),
        ("--preset", a.preset.is_some()),
    ];
    if let Some((name, _)) = files.iter().find(|(_, set)| *set) {
        return Err(Error::Usage(format!(
            "{name} is the command line's; an embedded run takes its scene as a value and \
             returns the state, observables and statistics as values"
        )));
    }
    Ok(a)
}

/// The request of parsed, embeddable options: MPI is the command line's.
pub fn request_of(a: &RunArgs) -> Result<RunRequest> {
    request(a)
}

fn request(a: &RunArgs) -> Result<RunRequest> {
    if a.engine().caps().ranks {
        return Err(Error::Usage(format!(
            "the {} engine runs under mpirun, from the command line",
            a.engine().name()
        )));
    }
    Ok(RunRequest {
        engine: a.engine(),
        config: a.config()?,
        check: a.check,
        args: a.clone(),
    })
}

/// The scene `collide gen ARGS...` would write (its `--out` is refused: the scene is the
/// value returned).
pub fn gen_scene(args: &[String]) -> Result<Scene> {
    #[derive(Parser)]
    #[command(name = "collide gen")]
    struct Only {
        #[command(flatten)]
        a: GenArgs,
    }
    let parsed =
        Only::try_parse_from(std::iter::once("gen".to_string()).chain(args.iter().cloned()))
            .map_err(|e| Error::Usage(clap_message(&e)))?;
    if parsed.a.out.is_some() || parsed.a.list {
        return Err(Error::Usage(
            "--out and --list are the command line's; the scene is the value returned".into(),
        ));
    }
    super::gen_scene(&parsed.a, false)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(a: &[&str]) -> Vec<String> {
        a.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn options_parse_as_on_the_command_line() {
        let r = run_request(&args(&["--engine", "rayon", "-t", "3", "--check"])).unwrap();
        assert_eq!(
            (r.engine, r.config.threads, r.check),
            (EngineKind::Rayon, 3, true)
        );
        let e = run_request(&args(&["--strategy", "nope"]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("invalid value 'nope'"), "{e}");
        let e = run_request(&args(&["--threads", "0"]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("between 1 and 1024"), "{e}");
        let e = run_request(&args(&["--out", "x"])).unwrap_err().to_string();
        assert!(e.contains("--out is the command line's"), "{e}");
        let s = gen_scene(&args(&["--preset", "gas-1k-0.3", "--steps", "3"])).unwrap();
        assert_eq!((s.n(), s.steps), (1000, 3));
        assert!(gen_scene(&args(&["--preset", "nope"])).is_err());
    }
}
