//! The sweep: run every configuration of a study as a separate `collide run` process (so each
//! run has a fresh address space and its own pinning), after a warm-up, several times, and
//! write one CSV row per run plus a summary with median, min and max.

use super::study::{InputSpec, Study};
use collide::error::{Error, Result};
use collide::format::{AtomicFile, read_scene};
use collide::physics::scenegen;
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// What the machine is, for every row: the part, its shape (packages, NUMA nodes, L3
/// domains, cores by kind, SMT), the quota the runs ran under, the kernel and governor, and
/// the commit.
#[derive(Clone, Debug)]
pub struct Machine {
    /// CPU model name.
    pub cpu: String,
    /// Physical cores (with a usable thread).
    pub cores: usize,
    /// Hardware threads (usable).
    pub threads: usize,
    /// Packages ("?" where unknown), NUMA nodes, L3 domains.
    pub packages: String,
    /// NUMA nodes.
    pub nodes: String,
    /// L3 domains.
    pub l3s: String,
    /// P-cores and E-cores (both 0 on a part of one kind or where unknown).
    pub p_cores: usize,
    /// E-cores.
    pub e_cores: usize,
    /// Whether some core runs more than one usable hardware thread.
    pub smt: bool,
    /// The CPU quota in CPUs ("none", "unknown").
    pub quota: String,
    /// Kernel release.
    pub kernel: String,
    /// Frequency governor.
    pub governor: String,
    /// The machine's shape in one line ([`collide::team::Topology::shape`]).
    pub shape: String,
    /// Short git commit of the checkout (or "unknown").
    pub commit: String,
}

impl Machine {
    /// Read it off this machine.
    pub fn probe() -> Self {
        let topo = collide::team::Topology::live();
        let commit = Command::new("git")
            .args(["rev-parse", "--short", "HEAD"])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
            .unwrap_or_else(|| "unknown".into());
        let count = |f: &dyn Fn(&collide::team::topology::Cpu) -> Option<usize>| -> String {
            let mut v = Vec::new();
            for c in topo.usable() {
                match f(c) {
                    Some(x) => v.push(x),
                    None => return "?".into(),
                }
            }
            v.sort_unstable();
            v.dedup();
            v.len().to_string()
        };
        let of_kind = |k| {
            let mut v: Vec<usize> = topo
                .usable()
                .filter(|c| c.kind == Some(k))
                .map(collide::team::Topology::core_key)
                .collect();
            v.sort_unstable();
            v.dedup();
            v.len()
        };
        use collide::team::topology::Kind;
        let cores = topo.usable_cores().max(1);
        let threads = topo.usable().count().max(1);
        let text = |o: &Option<String>| o.clone().unwrap_or_else(|| "unknown".into());
        Machine {
            cpu: text(&topo.model).replace(',', " "),
            cores,
            threads,
            packages: count(&|c| c.package),
            nodes: count(&|c| c.node),
            l3s: count(&|c| c.l3),
            p_cores: of_kind(Kind::P),
            e_cores: of_kind(Kind::E),
            smt: threads > cores,
            quota: match &topo.quota {
                Some(q) => format!("{}", q.cpus),
                None if topo.cgroup_known => "none".into(),
                None => "unknown".into(),
            },
            kernel: text(&topo.kernel),
            governor: text(&topo.governor),
            shape: topo.shape(),
            commit,
        }
    }

    /// The lines of `machine.txt` that describe the machine (the sweep adds the study's).
    pub fn lines(&self) -> String {
        format!(
            "cpu: {}\nphysical cores: {}\nhardware threads: {}\npackages: {}\nnuma nodes: {}\n\
             l3 domains: {}\np-cores: {}\ne-cores: {}\nsmt: {}\ncpu quota: {}\nkernel: {}\n\
             governor: {}\nshape: {}\ncommit: {}\n",
            self.cpu,
            self.cores,
            self.threads,
            self.packages,
            self.nodes,
            self.l3s,
            self.p_cores,
            self.e_cores,
            if self.smt { "on" } else { "off" },
            self.quota,
            self.kernel,
            self.governor,
            self.shape,
            self.commit
        )
    }
}

/// One configuration of a study.
#[derive(Clone, Debug)]
struct Config {
    input: String,
    path: PathBuf,
    engine: String,
    strategy: String,
    /// MPI ranks (1 for the engines that run as one process).
    ranks: usize,
    threads: usize,
    pin: String,
    cell: Option<f64>,
    supercell: Option<usize>,
}

impl Config {
    fn key(&self) -> String {
        let ranks = if self.ranks > 1 || super::runs_ranks(&self.engine) {
            format!("p{}", self.ranks)
        } else {
            String::new()
        };
        format!(
            "{}-{}{}-{}-t{}-{}-c{}-k{}",
            self.input,
            self.engine,
            ranks,
            self.strategy,
            self.threads,
            self.pin.replace(',', "+"),
            self.cell.map_or("d".into(), |c| c.to_string()),
            self.supercell.map_or("d".into(), |k| k.to_string())
        )
    }
}

/// Columns of `runs.csv` before the per-phase ones.
const HEAD: &str = "study,commit,cpu,cores,hw_threads,packages,numa_nodes,l3s,p_cores,e_cores,smt,quota_cpus,kernel,governor,mpi_library,input,n,density,steps,engine,strategy,ranks,threads,pin,pinned_to,pinned_places,supercell,cell_radii,rep,wall_s,passes_mean,pairs_mean,collisions_mean,largest_share_mean";

fn prepare_inputs(study: &Study, file: &Path, out: &Path) -> Result<Vec<(String, PathBuf)>> {
    let dir = out.join("inputs");
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let mut v = Vec::new();
    for input in &study.inputs {
        let (name, mut scene) = match study.resolve_input(file, input) {
            InputSpec::Preset(p) => {
                let recipe = scenegen::recipe(&p).ok_or_else(|| {
                    Error::Usage(format!("{}: unknown preset '{p}'", file.display()))
                })?;
                let scene = recipe
                    .scene()
                    .map_err(|e| Error::Usage(format!("{}: {p}: {e}", file.display())))?;
                (p.clone(), scene)
            }
            InputSpec::File(path) => {
                let stem = path
                    .file_stem()
                    .map_or("input".into(), |s| s.to_string_lossy().into_owned());
                (stem, read_scene(&path)?)
            }
        };
        if let Some(s) = study.steps {
            scene.steps = s;
        }
        let path = dir.join(format!("{name}.in"));
        let mut f = AtomicFile::create(&path)?;
        f.write_all(scenegen::scene_text(&scene).as_bytes())?;
        f.commit()?;
        v.push((name, path));
    }
    Ok(v)
}

fn configs(study: &Study, inputs: &[(String, PathBuf)], hw: usize) -> Vec<Config> {
    let cells: Vec<Option<f64>> = if study.cell_sizes.is_empty() {
        vec![None]
    } else {
        study.cell_sizes.iter().map(|&c| Some(c)).collect()
    };
    let supers: Vec<Option<usize>> = if study.supercells.is_empty() {
        vec![None]
    } else {
        study.supercells.iter().map(|&k| Some(k)).collect()
    };
    let mut v = Vec::new();
    for (input, path) in inputs {
        for engine in &study.engines {
            let reference = super::one_thread(engine);
            // An engine without strategies runs once, with none named.
            let strategies = if super::takes_strategy(engine) {
                study.strategies.clone()
            } else {
                vec![String::new()]
            };
            let threads = if reference {
                vec![1]
            } else {
                study.thread_counts(hw)
            };
            let pins = if reference {
                vec!["none".to_string()]
            } else {
                study.pins.clone()
            };
            let ranks = if super::runs_ranks(engine) {
                study.ranks.clone()
            } else {
                vec![1]
            };
            for strategy in &strategies {
                for &ranks in &ranks {
                    for &t in &threads {
                        for pin in &pins {
                            for &cell in &cells {
                                for &supercell in &supers {
                                    v.push(Config {
                                        input: input.clone(),
                                        path: path.clone(),
                                        engine: engine.clone(),
                                        strategy: strategy.clone(),
                                        ranks,
                                        threads: t,
                                        pin: pin.clone(),
                                        cell,
                                        supercell,
                                    });
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    v
}

/// The `mpirun` launch of a configuration of the `mpi` engine on a machine of `hw` hardware
/// threads: each rank bound to `threads` cores of its own when they fit (the team then pins
/// inside them), else unbound and oversubscribed.
fn mpirun_args(c: &Config, study_args: Option<&[String]>, hw: usize) -> Vec<String> {
    let mut v = vec!["-n".to_string(), c.ranks.to_string()];
    match study_args {
        Some(a) => v.extend(a.iter().cloned()),
        None if c.ranks * c.threads <= hw => v.extend(
            [
                "--map-by",
                &format!("slot:PE={}", c.threads),
                "--bind-to",
                "core",
            ]
            .map(String::from),
        ),
        None => v.extend(["--oversubscribe", "--bind-to", "none"].map(String::from)),
    }
    v
}

fn run_once(exe: &Path, c: &Config, study: &Study, hw: usize, json: &Path) -> Result<Value> {
    let extra = &study.args;
    let mut cmd = if super::runs_ranks(&c.engine) {
        let mut m = Command::new("mpirun");
        m.args(mpirun_args(c, study.mpirun_args.as_deref(), hw))
            .arg(exe);
        m
    } else {
        Command::new(exe)
    };
    cmd.arg("run")
        .arg(&c.path)
        .args(["--engine", &c.engine, "--pin", &c.pin, "-q"]);
    if !c.strategy.is_empty() {
        cmd.args(["--strategy", &c.strategy]);
    }
    cmd.args(["--threads", &c.threads.to_string(), "--stats-json"])
        .arg(json);
    if let Some(cell) = c.cell {
        cmd.args(["--cell-size", &cell.to_string()]);
    }
    if let Some(k) = c.supercell {
        cmd.args(["--supercell", &k.to_string()]);
    }
    cmd.args(extra);
    let out = cmd.output().map_err(|e| {
        let what = if super::runs_ranks(&c.engine) {
            Path::new("mpirun")
        } else {
            exe
        };
        Error::io(what, e)
    })?;
    if !out.status.success() {
        return Err(Error::Usage(format!(
            "run {} failed: {}",
            c.key(),
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    let text = std::fs::read_to_string(json).map_err(|e| Error::io(json, e))?;
    serde_json::from_str(&text).map_err(|e| Error::parse(json, e.line(), e.to_string()))
}

/// The MPI library a run reported (the `mpi` engine's rank 0), or "-".
fn mpi_library(summary: &Value) -> String {
    summary["ranks"][0]["mpi_library"]
        .as_str()
        .map_or("-".into(), |v| v.replace(',', " "))
}

fn num(v: &Value, path: &[&str]) -> f64 {
    let mut v = v;
    for p in path {
        v = &v[*p];
    }
    v.as_f64().unwrap_or(f64::NAN)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// The time now as `2026-12-22 07:40 UTC` (days to a civil date: Hinnant's algorithm), so a
/// results folder says when it was made without a date crate.
fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs() as i64);
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y}-{m:02}-{d:02} {:02}:{:02} UTC",
        rem / 3600,
        rem % 3600 / 60
    )
}

/// Remove what an older sweep in `out` drew from its results (its charts and report), so that
/// no chart stands beside a CSV it was not drawn from; the files a sweep writes are replaced
/// anyway. Says so on stderr. A folder without a `summary.csv` is left as it is.
fn clear_older_sweep(out: &Path) -> Result<()> {
    if !out.join("summary.csv").is_file() {
        return Ok(());
    }
    let mut removed = 0;
    for e in std::fs::read_dir(out)
        .map_err(|e| Error::io(out, e))?
        .flatten()
    {
        let p = e.path();
        let drawn = p.extension().is_some_and(|x| x == "png")
            || p.file_name().is_some_and(|n| n == "report.html");
        if drawn && p.is_file() {
            std::fs::remove_file(&p).map_err(|e| Error::io(&p, e))?;
            removed += 1;
        }
    }
    let runs = out.join("runs");
    if runs.is_dir() {
        for e in std::fs::read_dir(&runs)
            .map_err(|e| Error::io(&runs, e))?
            .flatten()
        {
            if e.path().extension().is_some_and(|x| x == "json") {
                std::fs::remove_file(e.path()).map_err(|err| Error::io(&e.path(), err))?;
            }
        }
    }
    eprintln!(
        "collide: {} held an older sweep: its results are replaced, and its {removed} charts \
         and report removed",
        out.display()
    );
    Ok(())
}

/// Run `study` (read from `file`), writing `runs.csv`, `summary.csv` and the median run's
/// statistics per configuration (`runs/*.json`) into `out`. Returns the summary path.
pub fn sweep(file: &Path, study: &Study, out: &Path, progress: bool) -> Result<PathBuf> {
    let exe = std::env::current_exe().map_err(|e| Error::io(Path::new("collide"), e))?;
    clear_older_sweep(out)?;
    std::fs::create_dir_all(out.join("runs")).map_err(|e| Error::io(out, e))?;
    let m = Machine::probe();
    let inputs = prepare_inputs(study, file, out)?;
    let cfgs = configs(study, &inputs, m.threads);
    let total = (cfgs.len() * (study.reps + study.warmup)) as u64;
    let bar = if progress {
        ProgressBar::new(total)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:40} {pos}/{len} runs, {elapsed} spent, about {eta} left  {msg}",
        )
        .expect("a valid template")
        .progress_chars("=> "),
    );
    let phases = collide::engine::stats::PHASE_NAMES;
    let mut head = HEAD.to_string();
    for p in phases {
        head.push_str(&format!(",{p}_p50_us"));
    }
    head.push_str(",resolve_wait_p50_us\n");
    let mut runs = head.clone();
    let mut summary = String::from(
        "study,commit,cpu,cores,hw_threads,packages,numa_nodes,l3s,p_cores,e_cores,smt,quota_cpus,kernel,governor,mpi_library,input,n,density,steps,engine,strategy,ranks,threads,pin,supercell,cell_radii,reps,wall_median_s,wall_min_s,wall_max_s,speedup,efficiency,passes_mean,largest_share_mean",
    );
    for p in phases {
        summary.push_str(&format!(",{p}_p50_us"));
    }
    summary.push_str(",json\n");
    let mut one_thread: BTreeMap<String, f64> = BTreeMap::new();
    let tmp = out.join("runs").join("current.json");
    for c in &cfgs {
        bar.set_message(c.key());
        for _ in 0..study.warmup {
            run_once(&exe, c, study, m.threads, &tmp)?;
            bar.inc(1);
        }
        let mut docs = Vec::new();
        for rep in 0..study.reps {
            let d = run_once(&exe, c, study, m.threads, &tmp)?;
            let s = &d["summary"];
            let pinned = s["pinned_to"]
                .as_array()
                .map(|v| {
                    v.iter()
                        .map(|x| x.as_u64().map_or("-".into(), |c| c.to_string()))
                        .collect::<Vec<_>>()
                        .join(" ")
                })
                .unwrap_or_default();
            // Each worker's kind, L3 and node: "P-core, L3 #0, node 0 | ...".
            let places = s["pinned_places"]
                .as_array()
                .map(|v| {
                    v.iter()
                        .map(|x| x.as_str().unwrap_or("-").to_string())
                        .collect::<Vec<_>>()
                        .join(" | ")
                })
                .unwrap_or_default();
            let mut fields = run_fields(&study.name, &m, c, s);
            fields.extend([
                pinned.to_string(),
                places,
                s["supercell"].to_string(),
                s["cell_radii"].to_string(),
                rep.to_string(),
                format!("{:.6}", num(s, &["wall_s"])),
                format!("{:.2}", num(s, &["passes_mean"])),
                format!("{:.1}", num(s, &["pairs_mean"])),
                format!("{:.1}", num(s, &["collisions_mean"])),
                format!("{:.4}", num(s, &["largest_share_mean"])),
            ]);
            for p in phases {
                fields.push(format!("{:.1}", num(&d, &["phases", p, "busy", "p50_us"])));
            }
            fields.push(format!(
                "{:.1}",
                num(&d, &["phases", "resolve", "barrier_wait", "p50_us"])
            ));
            runs.push_str(&csv_record(&fields));
            docs.push(d);
            bar.inc(1);
        }
        let mut walls: Vec<f64> = docs
            .iter()
            .map(|d| num(&d["summary"], &["wall_s"]))
            .collect();
        let (lo, hi) = walls
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &w| (a.min(w), b.max(w)));
        let med = median(&mut walls);
        // Keep the run closest to the median for latency curves.
        let pick = docs
            .iter()
            .min_by(|a, b| {
                (num(&a["summary"], &["wall_s"]) - med)
                    .abs()
                    .total_cmp(&(num(&b["summary"], &["wall_s"]) - med).abs())
            })
            .expect("reps >= 1");
        let json_name = format!("{}.json", c.key());
        std::fs::write(
            out.join("runs").join(&json_name),
            serde_json::to_string_pretty(pick).expect("serialises"),
        )
        .map_err(|e| Error::io(out, e))?;
        let base_key = Config {
            threads: 1,
            ranks: 1,
            ..c.clone()
        }
        .key();
        if c.threads == 1 && c.ranks == 1 {
            one_thread.insert(base_key.clone(), med);
        }
        let t1 = one_thread.get(&base_key).copied().unwrap_or(f64::NAN);
        let s = &pick["summary"];
        let mut fields = run_fields(&study.name, &m, c, s);
        fields.extend([
            s["supercell"].to_string(),
            s["cell_radii"].to_string(),
            study.reps.to_string(),
            format!("{:.6}", med),
            format!("{:.6}", lo),
            format!("{:.6}", hi),
            format!("{:.4}", t1 / med),
            format!("{:.4}", t1 / med / (c.threads * c.ranks) as f64),
            format!("{:.2}", num(s, &["passes_mean"])),
            format!("{:.4}", num(s, &["largest_share_mean"])),
        ]);
        for p in phases {
            fields.push(format!(
                "{:.1}",
                num(pick, &["phases", p, "busy", "p50_us"])
            ));
        }
        fields.push(json_name);
        summary.push_str(&csv_record(&fields));
    }
    bar.finish_and_clear();
    let _ = std::fs::remove_file(&tmp);
    let write = |name: &str, text: &str| -> Result<PathBuf> {
        let p = out.join(name);
        let mut f = AtomicFile::create(&p)?;
        f.write_all(text.as_bytes())?;
        f.commit()?;
        Ok(p)
    };
    write("runs.csv", &runs)?;
    // What made these results, for the lab report: the command line and the study itself.
    let argv: Vec<String> = std::env::args().collect();
    write("command.txt", &format!("{}\n", argv.join(" ")))?;
    if let Ok(text) = std::fs::read_to_string(file) {
        write("study.toml", &text)?;
    }
    write(
        "machine.txt",
        &format!(
            "{}study: {} ({})\nfinished: {}\n",
            m.lines(),
            study.name,
            file.display(),
            utc_now()
        ),
    )?;
    write("summary.csv", &summary)
}

/// The fields every row of `runs.csv` and `summary.csv` opens with: the study, the machine,
/// the scene and the configuration (its pin list with spaces, as the tables have always had
/// it). `s` is the run's `--stats-json` summary.
fn run_fields(study: &str, m: &Machine, c: &Config, s: &Value) -> Vec<String> {
    vec![
        study.to_string(),
        m.commit.to_string(),
        m.cpu.to_string(),
        m.cores.to_string(),
        m.threads.to_string(),
        m.packages.clone(),
        m.nodes.clone(),
        m.l3s.clone(),
        m.p_cores.to_string(),
        m.e_cores.to_string(),
        if m.smt { "on" } else { "off" }.to_string(),
        m.quota.clone(),
        m.kernel.clone(),
        m.governor.clone(),
        mpi_library(s).to_string(),
        c.input.to_string(),
        s["n"].to_string(),
        format!("{:.4}", num(s, &["density"])),
        s["steps"].to_string(),
        c.engine.to_string(),
        c.strategy.to_string(),
        c.ranks.to_string(),
        c.threads.to_string(),
        c.pin.replace(',', " "),
    ]
}

/// One record of a results table, as the `csv` crate writes it: a field holding a comma, a
/// quote or a line break (a CPU's name, a label) is quoted, so every reader splits it back.
fn csv_record(fields: &[String]) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(fields)
        .expect("writing to memory cannot fail");
    String::from_utf8(w.into_inner().expect("writing to memory cannot fail"))
        .expect("the fields are UTF-8")
}
