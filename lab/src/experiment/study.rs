//! A study: which inputs, engines, strategies, thread counts, pinnings, cell and supercell sizes
//! to run, how often. Written in TOML under `experiments/`.

use collide::error::{Error, Result};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Thread counts: a list, or `"auto"` for 1, 2, 3, ... up to twice the hardware threads (so
/// that oversubscription shows).
#[derive(Clone, Debug, Deserialize)]
#[serde(untagged)]
pub enum Threads {
    /// Explicit counts.
    List(Vec<usize>),
    /// `"auto"`.
    Auto(String),
}

/// Largest study file read (1 MiB).
pub const MAX_STUDY: usize = 1 << 20;

/// A study definition.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Study {
    /// Name (used in file names and CSV rows).
    pub name: String,
    /// What it shows.
    #[serde(default)]
    pub description: String,
    /// Inputs: `preset:NAME` (generated), `data:REL` (the course's inputs: under
    /// `$COLLIDE_DATA`, by default the checkout's copy `tests/data` for a study in its
    /// `experiments/`, else the course's `shared/data` beside the checkout), or a path
    /// relative to the study file.
    pub inputs: Vec<String>,
    /// Override the number of steps of every input.
    pub steps: Option<u64>,
    /// Engines (`reference` runs once, at 1 thread).
    #[serde(default = "default_engines")]
    pub engines: Vec<String>,
    /// Strategies (ignored by the reference engine).
    #[serde(default = "default_strategies")]
    pub strategies: Vec<String>,
    /// Thread counts.
    #[serde(default = "default_threads")]
    pub threads: Threads,
    /// Pinning modes.
    #[serde(default = "default_pins")]
    pub pins: Vec<String>,
    /// Detection cell sizes, in radii (default: the engine's).
    #[serde(default)]
    pub cell_sizes: Vec<f64>,
    /// Supercell sides (default: the engine's).
    #[serde(default)]
    pub supercells: Vec<usize>,
    /// Measured repetitions per configuration (at least 3 for a median worth the name).
    #[serde(default = "default_reps")]
    pub reps: usize,
    /// Unmeasured warm-up runs per configuration.
    #[serde(default = "default_warmup")]
    pub warmup: usize,
    /// MPI ranks for the `mpi` engine (each run is launched with `mpirun -n P`; the other
    /// engines run once per configuration, as one process).
    #[serde(default = "default_ranks")]
    pub ranks: Vec<usize>,
    /// Extra arguments for `mpirun` (default: each rank bound to `threads` cores of its own
    /// when `ranks x threads` fits the hardware threads, else unbound and oversubscribed).
    #[serde(default)]
    pub mpirun_args: Option<Vec<String>>,
    /// Extra arguments for `collide run`.
    #[serde(default)]
    pub args: Vec<String>,
}

fn default_engines() -> Vec<String> {
    vec![collide::state::config::EngineKind::Pinned.name().into()]
}
fn default_strategies() -> Vec<String> {
    vec!["supercell".into()]
}
fn default_threads() -> Threads {
    Threads::Auto("auto".into())
}
fn default_pins() -> Vec<String> {
    vec!["compact".into()]
}
fn default_ranks() -> Vec<usize> {
    vec![1]
}
fn default_reps() -> usize {
    3
}
fn default_warmup() -> usize {
    1
}

impl Study {
    /// Read a study file (at most [`MAX_STUDY`] bytes: a study is a page of TOML, and an
    /// endless or huge input must end with an error, not fill memory).
    pub fn load(path: &Path) -> Result<Self> {
        use std::io::Read;
        let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        let mut bytes = Vec::new();
        f.take(MAX_STUDY as u64 + 1)
            .read_to_end(&mut bytes)
            .map_err(|e| Error::io(path, e))?;
        if bytes.len() > MAX_STUDY {
            return Err(Error::parse(
                path,
                0,
                format!("a study file is at most {MAX_STUDY} bytes; this one is longer"),
            ));
        }
        let text = String::from_utf8(bytes)
            .map_err(|_| Error::parse(path, 0, "the file is not text (invalid UTF-8)"))?;
        let s: Study = toml::from_str(&text).map_err(|e| {
            let line = e
                .span()
                .map_or(0, |sp| 1 + text[..sp.start].matches('\n').count());
            Error::parse(path, line, e.message().to_string())
        })?;
        if s.reps == 0 {
            return Err(Error::parse(path, 0, "reps must be at least 1"));
        }
        if s.ranks.is_empty() || s.ranks.contains(&0) {
            return Err(Error::parse(
                path,
                0,
                "ranks must list counts of at least 1",
            ));
        }
        if let Threads::Auto(a) = &s.threads
            && a != "auto"
        {
            return Err(Error::parse(
                path,
                0,
                format!("threads must be a list or \"auto\", not \"{a}\""),
            ));
        }
        Ok(s)
    }

    /// The thread counts on a machine with `hw` hardware threads.
    pub fn thread_counts(&self, hw: usize) -> Vec<usize> {
        match &self.threads {
            Threads::List(v) => v.clone(),
            Threads::Auto(_) => {
                let top = 2 * hw.max(1);
                let mut v: Vec<usize> = (1..=hw.min(8)).collect();
                let mut t = hw.min(8);
                while t < top {
                    t = (t * 3 / 2).max(t + 1).min(top);
                    v.push(t);
                }
                v.dedup();
                v
            }
        }
    }

    /// Where an input lives (`preset:` inputs have no file until the sweep writes one).
    pub fn resolve_input(&self, study_file: &Path, input: &str) -> InputSpec {
        if let Some(name) = input.strip_prefix("preset:") {
            InputSpec::Preset(name.to_string())
        } else if let Some(rel) = input.strip_prefix("data:") {
            // $COLLIDE_DATA; or the checkout's copy of the course's inputs (`tests/data`) for a
            // study in its `experiments/`; or the course's own folder beside that checkout.
            let base = std::env::var_os("COLLIDE_DATA")
                .map(PathBuf::from)
                .unwrap_or_else(|| {
                    let dir = study_file.parent().unwrap_or(Path::new("."));
                    let ours = dir.join("../tests/data");
                    if ours.is_dir() {
                        ours
                    } else {
                        dir.join("../../shared/data")
                    }
                });
            InputSpec::File(base.join(rel))
        } else {
            InputSpec::File(study_file.parent().unwrap_or(Path::new(".")).join(input))
        }
    }
}

/// An input of a study.
#[derive(Clone, Debug)]
pub enum InputSpec {
    /// A generator preset.
    Preset(String),
    /// A scene file.
    File(PathBuf),
}
