//! Helpers shared by the integration tests.
#![allow(dead_code)]

use collide::engine::{EngineKind, RunConfig};
use collide::format::read_scene;
use collide::physics::scene::Scene;
use collide::physics::scenegen::{GenParams, generate};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The course's public inputs, as the course published them, in the repository's own
/// `tests/data/` (so a clone anywhere has them; `tests/course_data.rs` checks the copy against
/// the course's folder `../shared/data` wherever that folder sits beside the checkout).
pub fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(rel)
}

/// Every `.in` file of a data folder.
pub fn inputs(dir: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(data(dir))
        .unwrap_or_else(|e| panic!("the course inputs must be at tests/data/{dir}: {e}"))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "in"))
        .collect();
    v.sort();
    assert!(!v.is_empty(), "no inputs in {dir}");
    v
}

/// A fresh, empty temporary directory for one test.
pub fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("collide-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Run the `collide` binary.
pub fn collide(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_collide"))
        .args(args)
        .output()
        .expect("the collide binary runs")
}

/// Run the `collide` binary and insist that it succeeds (the message shows its stderr).
pub fn collide_ok(args: &[&str]) -> Output {
    let o = collide(args);
    assert!(
        o.status.success(),
        "collide {}: {}",
        args.join(" "),
        stderr(&o)
    );
    o
}

/// Standard error as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Load an input.
pub fn load(p: &Path) -> Scene {
    read_scene(p).unwrap_or_else(|e| panic!("{e}"))
}

/// Settings for `threads` workers, pinning off (tests share the machine), every worker in
/// every step (`--team fixed`: the adaptive team would run 5 workers on 2 cores as 2, and the
/// tests at odd thread counts are there to run all 5).
pub fn cfg(threads: usize) -> RunConfig {
    RunConfig {
        threads,
        pin: collide::team::Pinning::None,
        team: collide::state::config::TeamPolicy::Fixed,
        ..RunConfig::default()
    }
}

/// Run a scene with validation of every step; panics with the validator's report on failure.
pub fn run_checked(s: &Scene, kind: EngineKind, cfg: &RunConfig) -> Scene {
    let mut s = s.clone();
    collide::run::simulate(&mut s, kind, cfg, None, true)
        .unwrap_or_else(|e| panic!("{kind:?} x{}: {e}", cfg.threads));
    s
}

/// Run a scene without validation.
pub fn run(s: &Scene, kind: EngineKind, cfg: &RunConfig) -> Scene {
    let mut s = s.clone();
    collide::run::simulate(&mut s, kind, cfg, None, false)
        .unwrap_or_else(|e| panic!("{kind:?} x{}: {e}", cfg.threads));
    s
}

/// Bit-for-bit equality of two states, with the first difference in the message.
pub fn assert_same(a: &Scene, b: &Scene, what: &str) {
    assert_eq!(a.n(), b.n());
    for i in 0..a.n() {
        let (p, q) = (
            [a.x[i], a.y[i], a.vx[i], a.vy[i]],
            [b.x[i], b.y[i], b.vx[i], b.vy[i]],
        );
        assert!(
            p.iter().zip(&q).all(|(u, v)| u.to_bits() == v.to_bits()),
            "{what}: disc {i} differs: {p:?} vs {q:?}"
        );
    }
}

/// A dense corner rush, small enough for a test: 4000 discs, density 0.9, 40 steps.
pub fn dense() -> Scene {
    let p = GenParams {
        n: 4000,
        l: 2830,
        r: 24,
        steps: 40,
        vmin: 2.0,
        vmax: 5.0,
        seed: 3,
    };
    let s = generate(&p);
    assert!(s.density() > 0.85, "density {}", s.density());
    s
}

/// Write a scene far beyond the packing limit (300 discs of radius 2 in a 10 x 10 box, every
/// pair overlapping) with `steps` steps to `dir/jam.in`, through `collide gen`.
pub fn jammed_input(dir: &Path, steps: u64) -> PathBuf {
    // 300 discs of radius 2 in a box of side 10 (density 38): no scene `collide gen` makes
    // (it refuses more disc than box), but a file the model allows, which jams at once.
    use collide::physics::scenegen::{GenParams, generate, scene_text};
    let input = dir.join("jam.in");
    let s = generate(&GenParams {
        n: 300,
        l: 10,
        r: 2,
        steps,
        vmin: -0.5,
        vmax: 0.5,
        seed: 1,
    });
    std::fs::write(&input, scene_text(&s)).unwrap();
    input
}

/// Wait for `child` at most `secs` seconds; past that, kill it and fail with `what`.
#[allow(dead_code)]
pub fn wait_within(
    child: &mut std::process::Child,
    secs: u64,
    what: &str,
) -> std::process::ExitStatus {
    let t0 = std::time::Instant::now();
    loop {
        if let Some(st) = child.try_wait().unwrap() {
            return st;
        }
        if t0.elapsed() > std::time::Duration::from_secs(secs) {
            let _ = child.kill();
            panic!("{what}");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// Wait until the output `name` of a run writing into `dir` holds at least `bytes` bytes under
/// its temporary name (`.NAME.tmpPID`, see `format::AtomicFile`): the observable sign that the
/// run is under way (a trace has bytes once its first step is done). Fails with `what` after
/// `secs` seconds, so a test waits for an event, not for a guessed time.
#[allow(dead_code)]
pub fn wait_for_output(dir: &Path, name: &str, bytes: u64, secs: u64, what: &str) {
    let prefix = format!(".{name}.tmp");
    let t0 = std::time::Instant::now();
    loop {
        let written = std::fs::read_dir(dir)
            .into_iter()
            .flatten()
            .flatten()
            .any(|e| {
                e.file_name().to_string_lossy().starts_with(&prefix)
                    && e.metadata().is_ok_and(|m| m.len() >= bytes)
            });
        if written {
            return;
        }
        assert!(
            t0.elapsed() < std::time::Duration::from_secs(secs),
            "{what}"
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}
