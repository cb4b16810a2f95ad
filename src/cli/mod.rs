//! The command line: `collide run|gen|check|sweep|plot|chart|render|report`, the course's
//! `collide INPUT NUM_THREADS`, and a bare `collide` that runs the built-in default scene.
//! This file parses and dispatches; `args.rs` holds the options, `simulate.rs` runs a scene
//! (and the MPI job around it), `generate.rs` writes scenes.

use clap::{Parser, Subcommand};
use collide::error::{Error, Result};
use collide::format::destination::{check_file, check_folder};
use collide::format::{read_scene, read_trace};
use collide::measure::validate::{Validator, check_ids};
use std::path::PathBuf;

mod args;
mod generate;
mod launch;
mod simulate;
mod topology;

use args::{ChartArgs, RenderArgs, TopologyArgs};
use collide::options::{GenArgs, RunArgs};
use generate::cmd_gen;
pub(crate) use simulate::say;
use simulate::{cmd_course, cmd_run};

/// The built-in default scene: about 10 000 discs, density 0.9, 100 steps.
pub const DEFAULT_PRESET: &str = "rush-10k-0.9";

#[derive(Parser, Debug)]
#[command(
    name = "collide",
    version,
    about = "Lock-free parallel simulator of elastic hard discs in a square box.",
    after_help = "Also: `collide INPUT NUM_THREADS` (the course's form: prints the final state), and `collide` alone runs a built-in scene."
)]
struct Cli {
    #[command(subcommand)]
    cmd: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Simulate a scene.
    Run(Box<RunArgs>),
    /// Generate a scene file.
    Gen(GenArgs),
    /// Run a study (experiments/*.toml): every configuration, warm-up, repetitions; CSV out.
    Sweep {
        /// The study definition.
        study: PathBuf,
        /// Output folder (CSV, per-run statistics, inputs).
        #[arg(long)]
        out: PathBuf,
        /// Also draw the charts into OUT.
        #[arg(long)]
        plot: bool,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Draw the charts of a sweep (its summary.csv) as PNG files.
    Plot {
        /// A sweep's summary.csv.
        summary: PathBuf,
        /// Output folder (default: beside the CSV).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Draw a line chart of two columns of any CSV, one line per value of a third.
    Chart(ChartArgs),
    /// Render a run as PNG snapshots and an animated GIF.
    Render(RenderArgs),
    /// Turn a sweep's results (or a folder of sweeps) into one self-contained HTML page,
    /// DIR/report.html: machine, pinning, commands, tables, charts and fits. Given two or more
    /// sweeps (an i7's and a Xeon's), one page puts them side by side: each machine's shape,
    /// and the speed-up and time of every configuration they share, a line per machine.
    Report {
        /// A sweep's output folder, or a folder of them (what `make lab` writes); or several
        /// sweeps to compare.
        #[arg(required = true, num_args = 1..)]
        dirs: Vec<PathBuf>,
        /// Where the page goes (default: DIR/report.html for one, comparison.html for several).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// The machine as the team sees it: packages, NUMA nodes, L3s, L2 clusters, cores with
    /// their kind (P/E) and threads, the usable CPUs and the CPU quota, and the CPUs a team
    /// pinned by `--pin` would get (`--sysroot DIR` reads another machine's copied files).
    Topology(TopologyArgs),
    /// Validate a trace against its input, step by step.
    Check {
        /// The input scene.
        input: PathBuf,
        /// The trace (every step 1..S), in any format `collide run --trace` writes: the
        /// course's text, or by the extension `.npy` or `.xyz`.
        trace: PathBuf,
    },
}

fn cmd_check(input: &std::path::Path, trace: &std::path::Path) -> Result<()> {
    let scene = read_scene(input)?;
    let mut reader = read_trace(trace, &scene)?;
    let mut v = Validator::new(&scene, 20);
    while let Some(step) = reader.next_step()? {
        v.record(check_ids(step.step, &step.counts));
        v.check(step.step, &step.scene);
    }
    match v.report() {
        None => say(format!("valid: {} steps of {} discs\n", v.steps, scene.n())),
        Some(r) => Err(Error::Invalid(r)),
    }
}

fn cmd_sweep(
    study: &std::path::Path,
    out: &std::path::Path,
    plot: bool,
    quiet: bool,
) -> Result<()> {
    check_folder("--out", out)?;
    let s = collide_lab::experiment::study::Study::load(study)?;
    let t0 = std::time::Instant::now();
    let summary = collide_lab::experiment::sweep::sweep(study, &s, out, !quiet && !cfg!(test))?;
    say(format!(
        "sweep '{}': {} in {:.1} s\n",
        s.name,
        summary.display(),
        t0.elapsed().as_secs_f64()
    ))?;
    if plot {
        cmd_plot(&summary, Some(out))?;
    }
    Ok(())
}

fn cmd_plot(summary: &std::path::Path, out: Option<&std::path::Path>) -> Result<()> {
    let out = out.unwrap_or_else(|| summary.parent().unwrap_or(std::path::Path::new(".")));
    let out = if out.as_os_str().is_empty() {
        std::path::Path::new(".")
    } else {
        out
    };
    check_folder("--out", out)?;
    let (files, fits) = collide_lab::experiment::plot::plot_summary(summary, out)?;
    for f in &files {
        say(format!("wrote {}\n", f.display()))?;
    }
    say(&fits)
}

fn cmd_report(dirs: &[PathBuf], out: Option<&std::path::Path>) -> Result<()> {
    if let [dir] = dirs {
        let path = out.map_or_else(|| dir.join("report.html"), |o| o.to_path_buf());
        check_file("--out", &path)?;
        let (path, charts) = collide_lab::experiment::report::report(dir, &path)?;
        return say(format!("wrote {} ({charts} charts)\n", path.display()));
    }
    let path = out.unwrap_or(std::path::Path::new("comparison.html"));
    check_file("--out", path)?;
    let charts = collide_lab::experiment::compare::compare(dirs, path)?;
    say(format!(
        "wrote {} ({} sweeps side by side, {charts} charts)\n",
        path.display(),
        dirs.len()
    ))
}

fn cmd_chart(a: &ChartArgs) -> Result<()> {
    use collide_lab::experiment::plot::{Extras, line_chart, read_csv};
    check_file("--out", &a.out)?;
    let (csv, x, y, series) = (&a.csv, a.x.as_str(), a.y.as_str(), a.series.as_deref());
    let rows = read_csv(csv)?;
    for c in [
        Some(x),
        Some(y),
        series,
        a.labels.as_deref(),
        a.yerr.as_deref(),
    ]
    .into_iter()
    .flatten()
    {
        if rows.first().is_some_and(|r| !r.contains_key(c)) {
            return Err(Error::Usage(format!("{}: no column '{c}'", csv.display())));
        }
    }
    type Points = Vec<((f64, f64), String, f64)>;
    let mut by: std::collections::BTreeMap<String, Points> = Default::default();
    for r in &rows {
        let v = |c: &str| r[c].parse::<f64>().unwrap_or(f64::NAN);
        let label = a.labels.as_ref().map_or(String::new(), |l| r[l].clone());
        // A row without a value (an empty field, NaN) has no point to draw.
        if !(v(x).is_finite() && v(y).is_finite()) {
            continue;
        }
        let err = a.yerr.as_ref().map_or(f64::NAN, |e| v(e));
        by.entry(series.map_or(String::new(), |s| r[s].clone()))
            .or_default()
            .push(((v(x), v(y)), label, err));
    }
    let (mut labels, mut errs) = (Vec::new(), Vec::new());
    let series: Vec<(String, Vec<(f64, f64)>)> = by
        .into_iter()
        .map(|(k, mut v)| {
            v.sort_by(|a, b| a.0.0.total_cmp(&b.0.0));
            labels.push(v.iter().map(|p| p.1.clone()).collect());
            errs.push(v.iter().map(|p| p.2).collect());
            (k, v.into_iter().map(|p| p.0).collect())
        })
        .collect();
    let extras = Extras {
        labels: a.labels.is_some().then_some(labels),
        front: a.front,
        yerr: a.yerr.is_some().then_some(errs),
        points: a.points,
        ..Extras::default()
    };
    let (xd, yd) = (
        a.xdesc.as_deref().unwrap_or(x),
        a.ydesc.as_deref().unwrap_or(y),
    );
    line_chart(
        &a.out, &a.title, xd, yd, &series, a.diagonal, a.logx, a.logy, &extras,
    )?;
    say(format!("wrote {}\n", a.out.display()))
}

/// Whether `arg`, the first argument, is the course form's INPUT rather than a subcommand
/// or an option.
fn is_course_input(arg: &str) -> bool {
    const COMMANDS: [&str; 10] = [
        "run", "gen", "check", "help", "sweep", "plot", "render", "chart", "report", "topology",
    ];
    !arg.starts_with('-') && !COMMANDS.contains(&arg)
}

/// Entry point; returns the process exit code.
pub fn main() -> i32 {
    // An interrupted run leaves no temporary output behind (exit 130, as shells expect).
    let _ = ctrlc::set_handler(|| {
        // With --checkpoint the run stops at the end of its step, after saving it.
        if collide::interrupt::on_signal() {
            collide::format::remove_pending();
            eprintln!("collide: interrupted; no output written");
            std::process::exit(130);
        }
    });
    // A worker's panic (a bug) ends the run as a main-thread panic would, output removed.
    collide::team::set_on_panic(|| {
        collide::format::remove_pending();
        std::process::exit(101)
    });
    let args: Vec<String> = std::env::args().collect();
    let result = match args.len() {
        1 => {
            let mut a = RunArgs::defaults();
            a.preset = Some(DEFAULT_PRESET.to_string());
            a.check = true;
            say(format!(
                "collide: running the built-in scene '{DEFAULT_PRESET}' (see `collide --help`)\n"
            ))
            .and_then(|()| cmd_run(&a))
        }
        3 if is_course_input(&args[1]) => cmd_course(&args[1], &args[2]),
        n if n > 3 && is_course_input(&args[1]) && std::path::Path::new(&args[1]).is_file() => {
            // `collide FILE 2 -q` becomes `collide run FILE -t 2 -q`; `collide FILE -q`,
            // `collide run FILE -q`. A word that is no option (`collide FILE 2 3`) has no
            // place in either form, so the hint names it instead of carrying it over.
            let stray = args[2..].iter().enumerate().find(|&(k, a)| {
                let thread_count = k == 0 && a.parse::<i64>().is_ok();
                let option_value = k > 0 && args[1 + k].starts_with('-');
                !a.starts_with('-') && !thread_count && !option_value
            });
            if let Some((_, word)) = stray {
                Err(Error::Usage(format!(
                    "the course's form is `collide INPUT NUM_THREADS`, two arguments; '{word}' \
                     is one too many (with options: `collide run {} -t {} ...`, see `collide \
                     run --help`)",
                    args[1],
                    args[2]
                        .parse::<i64>()
                        .map_or("N".to_string(), |t| t.to_string())
                )))
            } else {
                let rest = if args[2].parse::<i64>().is_ok() {
                    format!("-t {}", args[2..].join(" "))
                } else {
                    args[2..].join(" ")
                };
                Err(Error::Usage(format!(
                    "the course's form `collide INPUT NUM_THREADS` takes no options; with \
                     options, run `collide run {} {rest}` (see `collide run --help`)",
                    args[1]
                )))
            }
        }
        2 if is_course_input(&args[1]) => Err(Error::Usage(format!(
            "the course's form needs a thread count: `collide {0} NUM_THREADS`; \
             or `collide run {0}` for a summary (see `collide --help`)",
            args[1]
        ))),
        _ => match Cli::try_parse() {
            Ok(cli) => match &cli.cmd {
                Command::Run(a) => cmd_run(a),
                Command::Gen(a) => cmd_gen(a),
                Command::Check { input, trace } => cmd_check(input, trace),
                Command::Sweep {
                    study,
                    out,
                    plot,
                    quiet,
                } => cmd_sweep(study, out, *plot, *quiet),
                Command::Plot { summary, out } => cmd_plot(summary, out.as_deref()),
                Command::Render(a) => check_folder("--out", &a.out)
                    .and_then(|()| collide_lab::render::render(&a.job()))
                    .and_then(|r| {
                        say(format!(
                            "wrote {} frames and {} to {}\n",
                            r.frames,
                            r.gif.display(),
                            r.dir.display()
                        ))
                    }),
                Command::Report { dirs, out } => cmd_report(dirs, out.as_deref()),
                Command::Chart(a) => cmd_chart(a),
                Command::Topology(a) => topology::cmd_topology(a),
            },
            Err(e) => {
                let _ = e.print();
                return if e.use_stderr() { 2 } else { 0 };
            }
        },
    };
    match result {
        Ok(()) => 0,
        Err(e) => {
            // One write for the whole line: `eprintln!` writes its pieces one by one, and
            // under mpirun the ranks' pieces interleaved ("collide: error: collide: error: ...").
            use std::io::Write;
            let line = format!("collide: error: {e}\n");
            let _ = std::io::stderr().lock().write_all(line.as_bytes());
            e.exit_code()
        }
    }
}
