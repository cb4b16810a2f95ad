//! `collide._collide`: the Rust half of the Python module. It calls the `collide` library as
//! the command line does (the same option parser, engines and observables), and moves states
//! between NumPy arrays and the library's scenes. The Python half (`collide/__init__.py`)
//! gives it its classes and keyword arguments.
//!
//! States cross as (N, 4) float64 arrays of `x, y, vx, vy` in id order. The engine runs with
//! the GIL released; after every step the run takes the GIL back for a moment to see whether
//! Python has a signal pending (Ctrl-C), and ends with that exception if so.

use collide::engine::{Start, StepInfo, StepObserver};
use collide::error::Error;
use collide::physics::scene::{Frame, Scene};
use crossbeam::channel::{Receiver, RecvTimeoutError, Sender as Channel};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2};
use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::Mutex;
use std::time::Duration;

/// The exception of the Python package that stands for `e`, with the command line's message.
fn to_py(py: Python<'_>, e: Error) -> PyErr {
    let name = match &e {
        Error::Io { .. } | Error::Unwritable(_) => "IOError",
        Error::Parse { .. } => "InputError",
        Error::Usage(_) => "UsageError",
        Error::NonConvergence(_) | Error::TooDense(_) => "JamError",
        Error::Invalid(_) => "ValidationError",
        Error::Interrupted(_) => return PyKeyboardInterrupt::new_err(e.to_string()),
        Error::Rank { .. } => "Error",
    };
    exception(py, name, e.to_string())
}

/// An instance of the Python package's exception class `name` with message `msg`.
fn exception(py: Python<'_>, name: &str, msg: String) -> PyErr {
    match py
        .import("collide")
        .and_then(|m| m.getattr(name))
        .and_then(|c| c.call1((msg,)))
    {
        Ok(exc) => PyErr::from_value(exc),
        Err(lookup) => lookup,
    }
}

/// A scene from its frame and an (N, 4) state, held to what the course's format can say:
/// L and r positive integers, every value finite, ids that fit the format.
fn scene_of(
    py: Python<'_>,
    l: f64,
    r: f64,
    steps: u64,
    state: &PyReadonlyArray2<'_, f64>,
) -> PyResult<Scene> {
    let bad = |what: String| exception(py, "InputError", format!("Scene: {what}"));
    let a = state.as_array();
    if a.ncols() != 4 {
        return Err(bad(format!(
            "a state is an (N, 4) array of x, y, vx, vy, not {:?}",
            a.shape()
        )));
    }
    for (name, v) in [("L", l), ("r", r)] {
        // The format writes L and r as integers (MODEL.md), so a scene holds nothing else.
        if !(v > 0.0 && v.fract() == 0.0 && v <= 9.007_199_254_740_992e15) {
            return Err(bad(format!("{name} must be a positive integer, not {v}")));
        }
    }
    if a.nrows() > u32::MAX as usize {
        return Err(bad(format!(
            "{} discs are more than ids can number",
            a.nrows()
        )));
    }
    if let Some(((i, k), v)) = a.indexed_iter().find(|(_, v)| !v.is_finite()) {
        let col = ["x", "y", "vx", "vy"][k];
        return Err(bad(format!("disc {i}: {col} is {v}, not a finite number")));
    }
    let mut s = Scene::new(l, r, steps);
    s.x = a.column(0).to_vec();
    s.y = a.column(1).to_vec();
    s.vx = a.column(2).to_vec();
    s.vy = a.column(3).to_vec();
    Ok(s)
}

/// The state of `s` as N rows of x, y, vx, vy, in id order.
fn interleaved(s: &Scene) -> Vec<f64> {
    let mut v = Vec::with_capacity(4 * s.n());
    for i in 0..s.n() {
        v.extend_from_slice(&[s.x[i], s.y[i], s.vx[i], s.vy[i]]);
    }
    v
}

/// The (N, 4) state of a scene, as a new array.
fn state_of<'py>(py: Python<'py>, s: &Scene) -> Bound<'py, PyArray2<f64>> {
    PyArray1::from_vec(py, interleaved(s))
        .reshape([s.n(), 4])
        .expect("N x 4 values make an (N, 4) array")
}

/// A scene as the Python half holds it: (L, r, steps, state).
type Parts<'py> = (f64, f64, u64, Bound<'py, PyArray2<f64>>);

/// `collide.Scene.load`: a scene file in the course's format.
#[pyfunction]
fn load(py: Python<'_>, path: std::path::PathBuf) -> PyResult<Parts<'_>> {
    if collide::format::checkpoint::is_checkpoint(&path) {
        return Err(exception(
            py,
            "UsageError",
            format!(
                "{}: a checkpoint, not a scene file: collide.resume(path) continues it where \
                 it stopped",
                path.display()
            ),
        ));
    }
    let s = py
        .detach(|| collide::format::read_scene(&path))
        .map_err(|e| to_py(py, e))?;
    Ok((s.l, s.r, s.steps, state_of(py, &s)))
}

/// `collide.Scene.save`: the scene in the course's format, written whole or not at all.
#[pyfunction]
fn save(
    py: Python<'_>,
    path: std::path::PathBuf,
    l: f64,
    r: f64,
    steps: u64,
    state: PyReadonlyArray2<'_, f64>,
) -> PyResult<()> {
    let s = scene_of(py, l, r, steps, &state)?;
    let text = collide::physics::scenegen::scene_text(&s);
    let written = (|| {
        let mut f = collide::format::AtomicFile::create(&path)?;
        f.write_all(text.as_bytes())?;
        f.commit()
    })();
    written.map_err(|e| to_py(py, e))
}

/// `collide.gen`: the scene `collide gen ARGS...` would write.
#[pyfunction]
fn generate(py: Python<'_>, args: Vec<String>) -> PyResult<Parts<'_>> {
    let s = py
        .detach(|| collide::options::embed::gen_scene(&args))
        .map_err(|e| to_py(py, e))?;
    Ok((s.l, s.r, s.steps, state_of(py, &s)))
}

/// The presets of `collide gen --list`, then its families: (name, what it is).
#[pyfunction]
fn presets() -> Vec<(String, String)> {
    use collide::physics::scenegen::{FAMILIES, PRESETS};
    PRESETS
        .iter()
        .map(|p| (p.name.to_string(), p.about.to_string()))
        .chain(FAMILIES.iter().map(|(n, a)| (n.to_string(), a.to_string())))
        .collect()
}

/// After every step: a pending Python signal (Ctrl-C) ends the run with its exception.
struct Signals {
    raised: Option<PyErr>,
}

impl StepObserver for Signals {
    fn after_step(&mut self, _: &Scene, info: &StepInfo) -> collide::error::Result<()> {
        if let Err(e) = Python::attach(|py| py.check_signals()) {
            self.raised = Some(e);
            return Err(Error::Interrupted(format!("after step {}", info.step)));
        }
        Ok(())
    }

    fn needs_state(&self) -> bool {
        false
    }
}

/// The observables of a run (`--observe`) as a dict of arrays: the command line's CSV
/// columns, from the same function, with the values the CSV rounds to 10 digits whole.
fn observables<'py>(
    py: Python<'py>,
    rec: &collide::measure::observe::Recorder,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, col) in rec.columns() {
        d.set_item(name, PyArray1::from_vec(py, col))?;
    }
    Ok(d)
}

/// The run `req` asks for, of `scene` from `start`, with `watch` after every step.
fn simulate(
    scene: &mut Scene,
    req: &collide::options::embed::RunRequest,
    start: &Start,
    watch: &mut dyn StepObserver,
) -> collide::error::Result<collide::run::Outcome> {
    let (kind, cfg, check) = (req.engine, &req.config, req.check);
    collide::run::simulate_from(scene, kind, cfg, start, None, check, Some(watch))
}

/// What `run` and `resume` give back: (state, observables or None, statistics as JSON, the
/// summary's text).
type Ran<'py> = (
    Bound<'py, PyArray2<f64>>,
    Option<Bound<'py, PyDict>>,
    String,
    String,
);

/// Run `req` on `scene` from `start` with the GIL released, Ctrl-C watched, and the results
/// as `run` returns them.
fn run_and_report<'py>(
    py: Python<'py>,
    mut scene: Scene,
    req: &collide::options::embed::RunRequest,
    start: &Start,
    budget: Option<collide::measure::budget::Budget>,
) -> PyResult<Ran<'py>> {
    let mut signals = Signals { raised: None };
    let out = py.detach(|| simulate(&mut scene, req, start, &mut signals));
    let mut out = match (out, signals.raised.take()) {
        (_, Some(raised)) => return Err(raised),
        (Err(e), None) => return Err(to_py(py, e)),
        (Ok(o), None) => o,
    };
    out.budget = budget;
    let frame = Frame::of(&scene);
    let mut doc = out
        .stats
        .phases
        .as_ref()
        .map_or_else(|| serde_json::json!({}), |ph| ph.to_json());
    doc["summary"] = collide::run::summary_json(&frame, req.engine, &req.config, &out);
    let mut summary = collide::run::summary(&frame, req.engine, &req.config, &out);
    if let Some(ph) = &out.stats.phases {
        summary += &ph.table();
    }
    let obs = out
        .observed
        .as_ref()
        .map(|rec| observables(py, rec))
        .transpose()?;
    Ok((state_of(py, &scene), obs, doc.to_string(), summary))
}

/// `collide.run`: the run `collide run ARGS...` makes of the scene; returns (state,
/// observables or None, statistics as JSON, the summary's text).
#[pyfunction]
fn run<'py>(
    py: Python<'py>,
    l: f64,
    r: f64,
    steps: u64,
    state: PyReadonlyArray2<'py, f64>,
    args: Vec<String>,
) -> PyResult<Ran<'py>> {
    let req = collide::options::embed::run_request(&args).map_err(|e| to_py(py, e))?;
    let scene = scene_of(py, l, r, steps, &state)?;
    drop(state);
    // Under max_error=, the budget's pilot and choice first (`collide::budget`).
    let (req, budget) = py
        .detach(|| collide::budget::planned(req, &scene))
        .map_err(|e| to_py(py, e))?;
    run_and_report(py, scene, &req, &Start::default(), budget)
}

/// `collide.resume`: the run `collide run CHECKPOINT ARGS...` makes, continuing the
/// checkpoint where it stopped; returns the scene's frame (L, r, steps) and what `run`
/// returns.
#[pyfunction]
fn resume<'py>(
    py: Python<'py>,
    path: std::path::PathBuf,
    args: Vec<String>,
) -> PyResult<(f64, f64, u64, Ran<'py>)> {
    let (req, scene, start) = py
        .detach(|| collide::options::embed::resume_request(&path, &args))
        .map_err(|e| to_py(py, e))?;
    let (l, r, steps) = (scene.l, scene.r, scene.steps);
    Ok((l, r, steps, run_and_report(py, scene, &req, &start, None)?))
}

/// Sends each step's state to the stream; a stream that is gone ends the run.
struct Sender {
    tx: Channel<Sent>,
}

impl StepObserver for Sender {
    fn after_step(&mut self, s: &Scene, info: &StepInfo) -> collide::error::Result<()> {
        self.tx
            .send((info.step, interleaved(s)))
            .map_err(|_| Error::Interrupted("the stream was closed".into()))
    }
}

/// `collide.steps`: each step's (t, state) of a run on a thread of its own. One state is
/// in flight at most (the run waits for the reader), so memory stays O(N) at any step count.
/// A step's time and state, as the run sends it to the stream.
type Sent = (u64, Vec<f64>);

#[pyclass]
struct Stream {
    rx: Mutex<Option<Receiver<Sent>>>,
    run: Mutex<Option<std::thread::JoinHandle<collide::error::Result<()>>>>,
    n: usize,
}

impl Stream {
    /// Close the stream and wait for its run to end (it stops at its next step).
    fn close_and_join(&self) -> Option<collide::error::Result<()>> {
        self.rx.lock().expect("the stream's lock").take();
        let handle = self.run.lock().expect("the stream's lock").take()?;
        Some(
            handle
                .join()
                .unwrap_or_else(|_| Err(Error::Usage("the run ended in a panic (a bug)".into()))),
        )
    }
}

impl Drop for Stream {
    fn drop(&mut self) {
        let _ = self.close_and_join();
    }
}

#[pymethods]
impl Stream {
    #[new]
    fn new(
        py: Python<'_>,
        l: f64,
        r: f64,
        steps: u64,
        state: PyReadonlyArray2<'_, f64>,
        args: Vec<String>,
    ) -> PyResult<Self> {
        let req = collide::options::embed::run_request(&args).map_err(|e| to_py(py, e))?;
        let mut scene = scene_of(py, l, r, steps, &state)?;
        let n = scene.n();
        let (tx, rx) = crossbeam::channel::bounded(1);
        let handle = std::thread::spawn(move || {
            let mut send = Sender { tx };
            simulate(&mut scene, &req, &Start::default(), &mut send).map(|_| ())
        });
        Ok(Stream {
            rx: Mutex::new(Some(rx)),
            run: Mutex::new(Some(handle)),
            n,
        })
    }

    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__<'py>(&self, py: Python<'py>) -> PyResult<Option<(u64, Bound<'py, PyArray2<f64>>)>> {
        loop {
            let got = {
                let rx = self.rx.lock().expect("the stream's lock");
                let Some(rx) = rx.as_ref() else {
                    return Ok(None);
                };
                py.detach(|| rx.recv_timeout(Duration::from_millis(50)))
            };
            match got {
                Ok((t, v)) => {
                    let a = PyArray1::from_vec(py, v)
                        .reshape([self.n, 4])
                        .expect("N x 4 values make an (N, 4) array");
                    return Ok(Some((t, a)));
                }
                Err(RecvTimeoutError::Timeout) => {
                    if let Err(e) = py.check_signals() {
                        py.detach(|| self.close_and_join());
                        return Err(e);
                    }
                }
                Err(RecvTimeoutError::Disconnected) => {
                    return match py.detach(|| self.close_and_join()) {
                        Some(Err(e)) => Err(to_py(py, e)),
                        _ => Ok(None),
                    };
                }
            }
        }
    }

    /// End the run now (it stops at its next step) and wait for its thread.
    fn close(&self, py: Python<'_>) -> PyResult<()> {
        match py.detach(|| self.close_and_join()) {
            Some(Err(Error::Interrupted(_))) | Some(Ok(())) | None => Ok(()),
            Some(Err(e)) => Err(to_py(py, e)),
        }
    }
}

/// The Rust half of the `collide` package.
#[pymodule]
fn _collide(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_function(wrap_pyfunction!(save, m)?)?;
    m.add_function(wrap_pyfunction!(generate, m)?)?;
    m.add_function(wrap_pyfunction!(presets, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(resume, m)?)?;
    m.add_class::<Stream>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
