//! `collide run` and the course's form `collide INPUT NUM_THREADS`: the scene to run (a file,
//! a checkpoint or a preset), the MPI job's start and end when `--engine mpi`, the run, and
//! the files it leaves (final state, statistics, task log); and stdout as the summary and the
//! course form write it.

use collide::engine::{EngineKind, RunConfig};
use collide::error::{Error, Result};
use collide::format::checkpoint::Resume;
use collide::format::{AtomicFile, write_state};
use collide::options::resume::{check_physics, read_input, resume_config, with_checkpoint_engine};
use collide::options::{RunArgs, preset_recipe, recipe_scene};
use collide::physics::real::Precision;
use collide::physics::scene::{Frame, Scene};
use collide::run;

/// The scene to run: an input file, a checkpoint (with where to resume), or a preset.
pub(super) fn load_scene(a: &RunArgs) -> Result<(Scene, Option<Resume>)> {
    match (&a.input, &a.preset) {
        (Some(p), _) => read_input(p),
        (None, Some(name)) => Ok((recipe_scene(&preset_recipe(name)?, name)?, None)),
        (None, None) => Err(Error::Usage(
            "collide run needs an INPUT file or --preset NAME".into(),
        )),
    }
}

/// [`load_scene`], and how long reading it took (zero for a preset, which is generated).
fn load_timed(a: &RunArgs) -> Result<(Scene, Option<Resume>, std::time::Duration)> {
    let t0 = std::time::Instant::now();
    let (scene, resume) = load_scene(a)?;
    let read = if a.input.is_some() {
        t0.elapsed()
    } else {
        std::time::Duration::ZERO
    };
    Ok((scene, resume, read))
}

pub(super) fn cmd_run(a: &RunArgs) -> Result<()> {
    let a = &*with_checkpoint_engine(a, a.input.as_deref())?;
    let cfg = a.config()?;
    a.check_outputs()?;
    if let Some(e) = a.max_error {
        return cmd_run_budget(a, e);
    }
    #[cfg(feature = "mpi")]
    if a.engine().caps().ranks {
        return cmd_run_mpi(a, &cfg);
    }
    if !a.engine().caps().ranks && !one_rank_runs(a.engine()) {
        return Ok(());
    }
    let (mut scene, resume, read) = load_timed(a)?;
    check_physics(a.engine(), &scene, resume.as_ref())?;
    let (cfg, start) = resume_config(cfg, resume)?;
    warn_precision(&scene, &cfg)?;
    let (trace, check) = (a.trace.as_deref(), a.check);
    let out = run::simulate_from(&mut scene, a.engine(), &cfg, &start, trace, check, None)?;
    write_run_files(a, &cfg, &scene, &out, read)
}

/// `collide run --max-error E`: the pilot and the choice (`collide::budget`), then the chosen
/// setting's run of the whole scene, with every output as that setting alone would write it
/// and the budget's record in the summary and `--stats-json`. Refusals come before any
/// output file exists.
fn cmd_run_budget(a: &RunArgs, e: f64) -> Result<()> {
    if !one_rank_runs(a.engine()) {
        return Ok(());
    }
    let (mut scene, resume, read) = load_timed(a)?;
    if resume.is_some() {
        return Err(Error::Usage(
            "a checkpoint continues the setting that wrote it; --max-error chooses one for a \
             run from its start"
                .into(),
        ));
    }
    let budget = collide::budget::choose(&scene, a, e)?;
    let a = &collide::budget::apply(a, &budget);
    let cfg = a.config()?;
    let (cfg, start) = resume_config(cfg, None)?;
    warn_precision(&scene, &cfg)?;
    let (trace, check) = (a.trace.as_deref(), a.check);
    let mut out = run::simulate_from(&mut scene, a.engine(), &cfg, &start, trace, check, None)?;
    out.budget = Some(budget);
    write_run_files(a, &cfg, &scene, &out, read)
}

/// Whether this process runs a one-process `engine`'s scene: not if it is one of several MPI
/// ranks other than rank 0 (`launch.rs` says why; rank 0 warns).
fn one_rank_runs(engine: EngineKind) -> bool {
    super::launch::runs_here(super::launch::launch().as_ref(), engine.name())
}

/// `collide run --engine mpi` on every rank. No rank reads or writes the whole scene: every
/// rank reads its byte range of the input and writes its part of every output file
/// (`engine::mpi::input`, `output`); a failure on any rank ends every rank with the same
/// message and exit code, and leaves no output behind.
#[cfg(feature = "mpi")]
pub(super) fn cmd_run_mpi(a: &RunArgs, cfg: &RunConfig) -> Result<()> {
    use collide::engine::mpi;
    let (rank, ranks) = mpi::init(cfg.stats, cfg.threads)?;
    // A rank's readers and writers use its team's threads, not the whole node.
    collide::format::limit_io_threads(cfg.threads.max(1));
    // The input's cost to the job: every rank's read, and the checks over them.
    let t0 = std::time::Instant::now();
    let (holding, resume) = mpi::with_comm(|c| mpi_input(a, c))??;
    let read = t0.elapsed();
    let frame = Frame {
        n: holding.n,
        l: holding.l,
        r: holding.r,
    };
    // Every rank finds the same; rank 0 says it.
    let warnings = collide::measure::accuracy::precision_check_of(
        holding.r,
        holding.top,
        holding.vmax,
        cfg.precision,
    )
    .map_err(Error::Usage)?;
    if rank == 0 {
        for w in warnings {
            eprintln!("collide: {w}");
        }
    }
    let (cfg, start) = resume_config(cfg.clone(), resume)?;
    let cfg = &cfg;
    if rank == 0 {
        let lay = collide::state::layout::Layout::of_box(frame.l, frame.r, frame.n, 0.0, cfg)?;
        if ranks > lay.sdy {
            eprintln!(
                "collide: {ranks} ranks but only {} supercell rows: ranks {}..{} stay idle \
                 (smaller --supercell gives more rows)",
                lay.sdy,
                lay.sdy,
                ranks - 1
            );
        }
    }
    // The files, made before any rank starts: the final state and the trace by every rank
    // (under temporary names until the end), the others by rank 0 alone.
    let io = mpi::with_comm(|c| -> Result<mpi::Io> {
        let mut io = mpi::Io::default();
        if let Some(p) = &a.out {
            io.out = Some(mpi::output::open_shared(c, p)?);
        }
        if let Some(p) = &a.trace {
            let file = mpi::output::open_shared(c, p)?;
            let format = collide::format::TraceFormat::of(p);
            // A resumed run's trace holds the steps after its checkpoint.
            let frames = start.steps_left(holding.steps);
            let pre = collide::format::trace_preamble(format, frames, holding.n);
            let at = if c.rank == 0 { pre.as_slice() } else { &[] };
            let len = mpi::output::write_pieces(c, &file, 0, at)?;
            io.trace = Some((file, format, len));
        }
        let mut tried = Ok(());
        if c.rank == 0 {
            for path in [&a.stats_json, &a.checkpoint, &a.observe]
                .into_iter()
                .flatten()
            {
                tried = tried.and_then(|()| AtomicFile::create(path).map(drop));
            }
        }
        mpi::input::agreed(c, tried)?;
        Ok(io)
    })??;
    // Observers that need the whole state (a check, accuracy, observables) get it on rank 0
    // alone; every other run keeps each rank to its own discs.
    let whole = rank == 0 && (a.check || cfg.accuracy || cfg.observe);
    let mut wanted = vec![u8::from(whole)];
    mpi::with_comm(|c| c.max_u8(&mut wanted))?;
    let mut scene = Scene::new(frame.l, frame.r, holding.steps);
    if wanted[0] != 0 {
        mpi::with_comm(|c| mpi::input::gather_scene(c, &holding, &mut scene))?;
    }
    mpi::stage(holding, io);
    let check = a.check && rank == 0;
    let done = run::simulate_from(&mut scene, EngineKind::Mpi, cfg, &start, None, check, None);
    let io = mpi::unstage();
    // Rank 0 alone validates: its verdict joins every rank's.
    let out = mpi::with_comm(|c| mpi::input::agreed(c, done))??;
    let mut io = io.unwrap_or_default();
    let written = io.written;
    mpi::with_comm(|c| -> Result<()> {
        if let Some(f) = io.out.take() {
            mpi::output::commit_shared(c, f)?;
        }
        if let Some((f, _, _)) = io.trace.take() {
            mpi::output::commit_shared(c, f)?;
        }
        Ok(())
    })??;
    let reported = if rank == 0 {
        write_reports(a, cfg, &frame, &out, read, written)
    } else {
        Ok(())
    };
    mpi::agree(reported)
}

/// This rank's share of the input and the checkpoint it resumes, if any: a scene file read by
/// every rank at once, anything else (a preset, a checkpoint, a pipe) read whole on rank 0 and
/// handed out.
#[cfg(feature = "mpi")]
fn mpi_input(
    a: &RunArgs,
    c: &mut collide::engine::mpi::Comm,
) -> Result<(collide::engine::mpi::input::Holding, Option<Resume>)> {
    use collide::engine::mpi::input;
    let mut split = vec![0u8];
    if c.rank == 0
        && let Some(p) = &a.input
    {
        split[0] = u8::from(!collide::format::checkpoint::is_checkpoint(p));
    }
    c.max_u8(&mut split);
    if split[0] != 0
        && let Some(p) = &a.input
        && let Some(h) = input::read_file(c, p)?
    {
        return Ok((h, None));
    }
    input::read_whole(c, || load_scene(a))
}

pub(super) fn warn_precision(scene: &Scene, cfg: &RunConfig) -> Result<()> {
    for w in
        collide::measure::accuracy::precision_check(scene, cfg.precision).map_err(Error::Usage)?
    {
        eprintln!("collide: {w}");
    }
    if cfg.precision == Precision::F32 {
        let tol = collide::physics::real::engine_tolerance::<f32>(cfg.tolerance, scene);
        if tol > cfg.tolerance {
            eprintln!(
                "collide: f32: approach tolerance raised from {} to {} (f32 spacing x radius x \
                 largest speed), below which rounding keeps pairs colliding for ever",
                collide::format::decimal::human(cfg.tolerance),
                collide::format::decimal::human(tol)
            );
        }
    }
    Ok(())
}

/// The files and the summary of a finished run.
/// `read` is how long reading the input took (shown in the summary; zero: not measured).
pub(super) fn write_run_files(
    a: &RunArgs,
    cfg: &RunConfig,
    scene: &Scene,
    out: &run::Outcome,
    read: std::time::Duration,
) -> Result<()> {
    for w in run::pin_warnings(&out.stats) {
        eprintln!("collide: {w}");
    }
    let t0 = std::time::Instant::now();
    if let Some(path) = &a.out {
        write_state(path, scene.steps, scene)?;
    }
    write_reports(a, cfg, &Frame::of(scene), out, read, t0.elapsed())
}

/// The summary and the reports of a finished run whose final state took `written` to write.
pub(super) fn write_reports(
    a: &RunArgs,
    cfg: &RunConfig,
    frame: &Frame,
    out: &run::Outcome,
    read: std::time::Duration,
    written: std::time::Duration,
) -> Result<()> {
    if !a.quiet {
        say(run::summary(frame, a.engine(), cfg, out))?;
        let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
        match (read.is_zero(), &a.out) {
            (false, Some(_)) => say(format!(
                "I/O: input read in {:.1} ms, final state written in {:.1} ms\n",
                ms(read),
                ms(written)
            ))?,
            (false, None) => say(format!("I/O: input read in {:.1} ms\n", ms(read)))?,
            _ => {}
        }
    }
    if let (Some(ph), false) = (&out.stats.phases, a.quiet) {
        say(ph.table())?;
    }
    if let (Some(path), Some(rec)) = (&a.observe, &out.observed) {
        let mut f = AtomicFile::create(path)?;
        f.write_all(rec.csv().as_bytes())?;
        f.commit()?;
    }
    if let Some(path) = &a.task_log {
        let mut f = AtomicFile::create(path)?;
        let mut text = String::from("step,pass,index,sub,row,tile,examined,hits\n");
        for t in &out.stats.tasks {
            use std::fmt::Write as _;
            let _ = writeln!(
                text,
                "{},{},{},{},{},{},{},{}",
                t.step, t.pass, t.index, t.sub, t.row, t.tile, t.examined, t.hits
            );
        }
        f.write_all(text.as_bytes())?;
        f.commit()?;
    }
    if let Some(path) = &a.stats_json {
        let mut doc = out
            .stats
            .phases
            .as_ref()
            .map_or_else(|| serde_json::json!({}), |ph| ph.to_json());
        doc["summary"] = run::summary_json(frame, a.engine(), cfg, out);
        let mut f = AtomicFile::create(path)?;
        let text = serde_json::to_string_pretty(&doc).expect("statistics serialise");
        f.write_all(text.as_bytes())?;
        f.commit()?;
    }
    Ok(())
}

/// The course's form: `collide INPUT NUM_THREADS`, printing the final state.
pub(super) fn cmd_course(input: &str, threads: &str) -> Result<()> {
    let max = collide::options::MAX_THREADS;
    let threads: usize = threads
        .parse()
        .ok()
        .filter(|n| (1..=max).contains(n))
        .ok_or_else(|| {
            Error::Usage(format!(
                "NUM_THREADS must be a whole number between 1 and {max}, not '{threads}'"
            ))
        })?;
    let mut a = RunArgs::defaults();
    a.threads = Some(threads);
    if !one_rank_runs(EngineKind::Pinned) {
        return Ok(());
    }
    let (mut scene, resume) = read_input(std::path::Path::new(input))?;
    // A checkpoint goes on under the engine that wrote it.
    let engine = resume
        .as_ref()
        .and_then(|r| r.engine)
        .unwrap_or(EngineKind::Pinned);
    a.engine = Some(engine);
    let (cfg, start) = resume_config(a.config()?, resume)?;
    run::simulate_from(&mut scene, engine, &cfg, &start, None, false, None)?;
    // Printed piece by piece as the pieces are formatted; every piece ends a line, so the
    // line-buffered stdout passes each on whole. A closed pipe is no error (see `say`).
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    stdout_result(collide::format::stream_state(scene.steps, &scene, |p| {
        out.write_all(p)
    }))
}

/// Write text (a summary, a scene, the course form's state) on stdout. A closed pipe
/// (`collide run ... | head -1`) is not an error: the reader took what it wanted, and the
/// run's files (`--out`, `--stats-json`, `--task-log`) must still be written. Any other
/// failure is one.
pub(crate) fn say(text: impl AsRef<[u8]>) -> Result<()> {
    use std::io::Write;
    stdout_result(std::io::stdout().lock().write_all(text.as_ref()))
}

/// A write to stdout as [`say`] judges it: a closed pipe is no error.
pub(super) fn stdout_result(written: std::io::Result<()>) -> Result<()> {
    match written {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(Error::io(std::path::Path::new("<stdout>"), e))
        }
        _ => Ok(()),
    }
}
