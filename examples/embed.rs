//! collide as a library inside another program: build a scene in code (a Newton's cradle
//! beside a hot gas), run it on the pinned team with an observer that logs the energy of the
//! cradle every step, validate every step, and check that the rayon baseline gives the same
//! bits. `cargo run --release --example embed [STEPS]`; prints a CSV of step, passes,
//! collisions, cradle energy.

use collide::engine::{self, EngineKind, RunConfig, StepInfo, StepObserver};
use collide::error::Result;
use collide::measure::validate::Validator;
use collide::physics::scene::Scene;

/// Logs what a user of the library might want per step, and validates as it goes.
struct Log {
    cradle: std::ops::Range<usize>,
    validator: Validator,
    rows: Vec<(u64, u64, u64, f64)>,
}

impl StepObserver for Log {
    fn after_step(&mut self, s: &Scene, info: &StepInfo) -> Result<()> {
        self.validator.check(info.step, s);
        let e: f64 = self
            .cradle
            .clone()
            .map(|i| s.vx[i] * s.vx[i] + s.vy[i] * s.vy[i])
            .sum();
        self.rows.push((info.step, info.passes, info.collisions, e));
        Ok(())
    }
}

fn scene(steps: u64) -> Scene {
    let mut s = Scene::new(400.0, 2.0, steps);
    // The cradle: five touching discs in a row, the first one swinging in.
    for k in 0..5 {
        s.push(
            100.0 + 4.0 * k as f64,
            200.0,
            if k == 0 { 1.5 } else { 0.0 },
            0.0,
        );
    }
    // A gas of 2000 discs in the top half, on a lattice with pseudo-random velocities.
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut rand = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0
    };
    for k in 0..2000 {
        let (col, row) = ((k % 50) as f64, (k / 50) as f64);
        s.push(10.0 + 7.6 * col, 250.0 + 3.6 * row, rand(), rand());
    }
    s
}

fn main() -> std::result::Result<(), Box<dyn std::error::Error>> {
    let steps = std::env::args().nth(1).map_or(Ok(200), |a| a.parse())?;
    let start = scene(steps);
    let cfg = RunConfig {
        threads: 2,
        ..RunConfig::default()
    };
    let mut pinned = start.clone();
    let mut log = Log {
        cradle: 0..5,
        validator: Validator::new(&start, 10),
        rows: Vec::new(),
    };
    engine::make(EngineKind::Pinned, &cfg).run(&mut pinned, &mut log)?;
    if let Some(report) = log.validator.report() {
        return Err(format!("invalid result: {report}").into());
    }
    let mut rayon = start.clone();
    engine::make(EngineKind::Rayon, &cfg).run(&mut rayon, &mut engine::NoObserver)?;
    if pinned != rayon {
        return Err("the rayon baseline and the pinned team disagree".into());
    }
    println!("step,passes,collisions,cradle_energy");
    for (step, passes, collisions, e) in &log.rows {
        println!("{step},{passes},{collisions},{e:.6}");
    }
    eprintln!(
        "embed: {} discs, {steps} steps, every step valid; pinned and rayon bit-identical",
        start.n()
    );
    Ok(())
}
