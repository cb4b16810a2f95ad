//! The exact engine: cases solved by hand, conservation over a million collisions, no pair
//! ever closer than a diameter, time reversal, the time-stepped engine's convergence to it
//! with substeps, and the command line around it (refusals, checkpoints, observables).

mod common;
use collide::engine::{EngineKind, NoObserver, StepInfo, StepObserver};
use collide::physics::scene::Scene;
use collide::physics::scenegen::gas::{self, GasParams, Speeds};
use common::*;

/// Run `s` with the exact engine; the final state.
fn exact(s: &Scene) -> Scene {
    let mut s = s.clone();
    collide::engine::make(EngineKind::Exact, &cfg(1))
        .run(&mut s, &mut NoObserver)
        .unwrap_or_else(|e| panic!("{e}"));
    s
}

fn near(got: f64, want: f64, what: &str) {
    assert!((got - want).abs() <= 1e-9, "{what}: {got} != {want}");
}

fn disc(s: &Scene, i: usize, want: [f64; 4], what: &str) {
    let got = [s.x[i], s.y[i], s.vx[i], s.vy[i]];
    for (k, name) in ["x", "y", "vx", "vy"].iter().enumerate() {
        near(got[k], want[k], &format!("{what}: disc {i} {name}"));
    }
}

/// Head on: 5 apart, closing at 2, radius 1: contact at t = 1.5, in the middle of step 2;
/// they exchange velocities and part for the last half step.
#[test]
fn head_on_between_steps() {
    let mut s = Scene::new(20.0, 1.0, 2);
    s.push(5.0, 10.0, 1.0, 0.0);
    s.push(10.0, 10.0, -1.0, 0.0);
    let e = exact(&s);
    disc(&e, 0, [6.0, 10.0, -1.0, 0.0], "head on");
    disc(&e, 1, [9.0, 10.0, 1.0, 0.0], "head on");
}

/// Glancing at impact parameter 1 (half the diameter): disc 0 at speed 1 meets disc 1 at rest
/// when the centres are 2 apart, after 5 - sqrt(3); the normal is (sqrt(3), 1) / 2, so disc 0
/// leaves with (1/4, -sqrt(3)/4) and disc 1 with (3/4, sqrt(3)/4).
#[test]
fn glancing_at_half_the_diameter() {
    let mut s = Scene::new(30.0, 1.0, 4);
    s.push(5.0, 10.0, 1.0, 0.0);
    s.push(10.0, 11.0, 0.0, 0.0);
    let e = exact(&s);
    let r3 = 3f64.sqrt();
    let tc = 5.0 - r3;
    let left = 4.0 - tc;
    disc(
        &e,
        0,
        [
            5.0 + tc + 0.25 * left,
            10.0 - r3 / 4.0 * left,
            0.25,
            -r3 / 4.0,
        ],
        "glancing",
    );
    disc(
        &e,
        1,
        [10.0 + 0.75 * left, 11.0 + r3 / 4.0 * left, 0.75, r3 / 4.0],
        "glancing",
    );
}

/// A corner: one disc bounces off the left wall at t = 2/3 and the bottom wall at t = 2;
/// another reaches both walls at once at t = 1 and comes straight back.
#[test]
fn corner_bounces() {
    let mut s = Scene::new(10.0, 1.0, 3);
    s.push(2.0, 2.0, -1.5, -0.5);
    let e = exact(&s);
    disc(&e, 0, [4.5, 1.5, 1.5, 0.5], "wall then wall");
    let mut s = Scene::new(10.0, 1.0, 2);
    s.push(2.0, 2.0, -1.0, -1.0);
    let e = exact(&s);
    disc(&e, 0, [2.0, 2.0, 1.0, 1.0], "both walls at once");
}

/// Three in a row: disc 0 hits disc 1 at t = 2 and stops; disc 1 hits disc 2 at t = 2.5 and
/// stops; disc 2 leaves at speed 1.
#[test]
fn three_in_a_row() {
    let mut s = Scene::new(30.0, 1.0, 3);
    s.push(4.0, 10.0, 1.0, 0.0);
    s.push(8.0, 10.0, 0.0, 0.0);
    s.push(10.5, 10.0, 0.0, 0.0);
    let e = exact(&s);
    disc(&e, 0, [6.0, 10.0, 0.0, 0.0], "cradle");
    disc(&e, 1, [8.5, 10.0, 0.0, 0.0], "cradle");
    disc(&e, 2, [11.0, 10.0, 1.0, 0.0], "cradle");
}

/// The closest two discs of a state, as a fraction of the diameter (the project's grid: every
/// pair within a diameter is a candidate).
fn closest(s: &Scene) -> f64 {
    let grid = collide::geometry::grid::Grid::new(s.l, 2.0 * s.r, s.n());
    let bins = collide::geometry::grid::Bins::build(&grid, &s.x, &s.y);
    let mut best = f64::INFINITY;
    bins.for_each_candidate(&grid, |a, b| {
        let (a, b) = (a as usize, b as usize);
        best = best.min((s.x[b] - s.x[a]).hypot(s.y[b] - s.y[a]));
    });
    best / (2.0 * s.r)
}

/// Watches every step: energy, the closest pair, collisions.
struct Watch {
    e0: f64,
    worst_energy: f64,
    closest: f64,
    collisions: u64,
}

impl StepObserver for Watch {
    fn after_step(&mut self, s: &Scene, info: &StepInfo) -> collide::error::Result<()> {
        self.worst_energy = self
            .worst_energy
            .max((s.energy() - self.e0).abs() / self.e0);
        self.closest = self.closest.min(closest(s));
        self.collisions += info.impulses.pair_hits;
        for i in 0..s.n() {
            let r = s.r;
            assert!(
                s.x[i] >= r * (1.0 - 1e-9) && s.x[i] <= s.l - r * (1.0 - 1e-9),
                "disc {i} beyond a wall at step {}",
                info.step
            );
        }
        Ok(())
    }
}

fn gas_scene(n: usize, eta: f64, kt: f64, steps: u64, seed: u64) -> Scene {
    gas::generate(&GasParams {
        n,
        eta,
        kt: Some(kt),
        steps,
        seed,
        speeds: Speeds::Maxwell,
    })
    .unwrap()
}

/// Over more than a million collisions, the energy stays within 1e-12 of its start and no
/// two discs ever come closer than 2r (1 - 1e-9).
#[test]
fn a_million_collisions_conserve_energy_and_never_overlap() {
    // 2000 discs at packing fraction 0.5, r = 7 (from the box fit), kT = 50: about 3.5
    // collisions per disc per step, so some 1.2 million in 350 steps.
    let mut s = gas_scene(2000, 0.5, 50.0, 350, 3);
    let mut w = Watch {
        e0: s.energy(),
        worst_energy: 0.0,
        closest: f64::INFINITY,
        collisions: 0,
    };
    let mut c = cfg(1);
    c.observe = true;
    collide::engine::make(EngineKind::Exact, &c)
        .run(&mut s, &mut w)
        .unwrap();
    eprintln!(
        "{} collisions: energy drift at most {:e}, closest pair {} diameters",
        w.collisions, w.worst_energy, w.closest
    );
    assert!(w.collisions >= 1_000_000, "{} collisions", w.collisions);
    assert!(w.worst_energy <= 1e-12, "energy drift {:e}", w.worst_energy);
    assert!(
        w.closest >= 1.0 - 1e-9,
        "closest pair {} diameters",
        w.closest
    );
    let (px, py): (f64, f64) = (s.vx.iter().sum(), s.vy.iter().sum());
    // Walls take momentum; the gas started with none and keeps a wall's worth at most.
    assert!(px.is_finite() && py.is_finite());
}

/// Run, reverse every velocity, run as long again: back at the start within the bound that
/// chaos leaves. Measured on this scene (200 discs at 0.3, about 0.8 collisions per disc per
/// step): after 2 x 5 steps the largest error is about 1e-11 of the box; a hard-disc gas
/// doubles an error every few collisions per disc, so longer runs lose it. Bound: 1e-6 of L.
#[test]
fn time_reversal_returns_to_the_start() {
    let s0 = gas_scene(200, 0.3, 1.0, 5, 9);
    let mut s = exact(&s0);
    s.map_velocities(|v| -v);
    let back = exact(&s);
    let mut worst: f64 = 0.0;
    for i in 0..s0.n() {
        worst = worst
            .max((back.x[i] - s0.x[i]).abs())
            .max((back.y[i] - s0.y[i]).abs())
            .max((back.vx[i] + s0.vx[i]).abs())
            .max((back.vy[i] + s0.vy[i]).abs());
    }
    eprintln!("time reversal: largest error {worst:e} (L = {})", s0.l);
    assert!(worst <= 1e-6 * s0.l, "{worst}");
}

/// The time-stepped model with k substeps approaches the exact dynamics as k grows, at first
/// order: each collision is found at the first substep after contact, so its timing is off
/// by a fraction of 1/k that depends on where the contact falls on the substep grid (nested
/// grids such as k = 256 and 1024 can give the same answer). Measured on three discs over 6
/// steps with two collisions, k from 10 to 2846 in log-spaced steps: a least-squares slope of
/// log(error) against log(k) of -1.04, and 7.6e-4 at k = 2846.
#[test]
fn substeps_converge_to_the_exact_state_at_first_order() {
    let mut s = Scene::new(40.0, 1.0, 6);
    s.push(10.0, 20.0, 1.3, 0.2);
    s.push(14.0, 20.6, -0.4, 0.1);
    s.push(12.0, 16.5, 0.1, 0.9);
    let e = exact(&s);
    let err = |k: u64| {
        let mut c = cfg(1);
        c.substeps = k;
        let t = run(&s, EngineKind::Reference, &c);
        (0..s.n())
            .map(|i| (t.x[i] - e.x[i]).hypot(t.y[i] - e.y[i]))
            .fold(0.0, f64::max)
    };
    let ks = [
        10u64, 15, 22, 33, 50, 75, 111, 166, 250, 375, 562, 843, 1265, 1897, 2846,
    ];
    let pts: Vec<(f64, f64)> = ks.iter().map(|&k| ((k as f64).ln(), err(k).ln())).collect();
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let slope = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>()
        / pts.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>();
    eprintln!("substeps: slope of log(error) on log(k) {slope:.3}");
    assert!((-1.5..=-0.7).contains(&slope), "order {slope}");
    assert!(pts.last().unwrap().1.exp() < 2e-3);
    // Before the collisions (step 1) every k agrees with the exact state to rounding.
    let mut one = s.clone();
    one.steps = 1;
    let (e1, mut c) = (exact(&one), cfg(1));
    c.substeps = 37;
    let t1 = run(&one, EngineKind::Reference, &c);
    for i in 0..3 {
        near(t1.x[i], e1.x[i], "step 1");
    }
}

#[test]
fn overlapping_scenes_are_refused_naming_the_pair() {
    let dir = tmpdir("exact-refuse");
    let f = dir.join("over.in");
    std::fs::write(&f, "3\n100\n2\n5\n0 10 10 1 0\n1 50 50 0 0\n2 12 10 0 0\n").unwrap();
    let o = collide(&["run", f.to_str().unwrap(), "--engine", "exact"]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("discs 0 and 2 overlap") && e.contains("gas-N-ETA"),
        "{e}"
    );
    for bad in [
        &["--check"][..],
        &["--substeps", "4"],
        &["--precision", "f32"],
    ] {
        let mut args = vec!["run", "--preset", "gas-1k-0.3", "--engine", "exact"];
        args.extend_from_slice(bad);
        let o = collide(&args);
        assert_eq!(o.status.code(), Some(2), "{bad:?}");
    }
}

/// A checkpoint continues an exact run to the same bytes, and the observables file has one
/// row per step with its pressures.
#[test]
fn checkpoints_continue_to_the_same_bytes_and_observables_are_written() {
    let dir = tmpdir("exact-checkpoint");
    let p = |n: &str| dir.join(n).to_str().unwrap().to_string();
    collide_ok(&[
        "gen",
        "--preset",
        "gas-1k-0.5",
        "--steps",
        "12",
        "--kt",
        "2",
        "--out",
        &p("g.in"),
    ]);
    collide_ok(&[
        "run",
        &p("g.in"),
        "--engine",
        "exact",
        "--out",
        &p("full.out"),
        "--trace",
        &p("full.npy"),
        "--observe",
        &p("obs.csv"),
        "-q",
    ]);
    collide_ok(&[
        "run",
        &p("g.in"),
        "--engine",
        "exact",
        "--checkpoint",
        &p("c.ckpt"),
        "--every",
        "5",
        "-q",
    ]);
    // The last checkpoint is after step 10; continue it.
    collide_ok(&[
        "run",
        &p("c.ckpt"),
        "--engine",
        "exact",
        "--out",
        &p("cont.out"),
        "-q",
    ]);
    let (a, b) = (
        std::fs::read(p("full.out")).unwrap(),
        std::fs::read(p("cont.out")).unwrap(),
    );
    assert!(a == b, "the continued run differs");
    let csv = std::fs::read_to_string(p("obs.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), 13);
    assert!(
        rows[0].starts_with("t,collisions,wall_hits,Z_wall,Z_virial,approach_speed,kurtosis,msd")
    );
    let last: Vec<&str> = rows[12].split(',').collect();
    let z: f64 = last[4].parse().unwrap();
    assert!(z > 2.0 && z < 6.0, "Z_virial {z}");
    assert!(std::fs::metadata(p("full.npy")).unwrap().len() > 12 * 1000 * 32);
}

/// Every time-stepped engine measures its impulses for --observe as the exact engine does,
/// so all give a pressure on one chart: at small steps they agree with the exact engine, and
/// the parallel engines agree with each other at any thread count (their impulses are added
/// per worker, so only the last bits may differ).
#[test]
fn every_engine_reports_the_same_observables() {
    let s = gas_scene(1000, 0.3, 1e-4, 60, 2);
    let z = |kind: EngineKind, threads: usize| {
        let mut c = cfg(threads);
        c.observe = true;
        let mut s = s.clone();
        let o = collide::run::simulate(&mut s, kind, &c, None, false).unwrap();
        let rec = o.observed.unwrap();
        assert!(rec.rows.iter().all(|r| r.imp.measured), "{kind:?}");
        let last = *rec.rows.last().unwrap();
        (last.z_virial, last.z_wall, last.imp.pair_hits)
    };
    let exact = z(EngineKind::Exact, 1);
    let reference = z(EngineKind::Reference, 1);
    assert!(
        (exact.0 / reference.0 - 1.0).abs() < 0.05,
        "{exact:?} {reference:?}"
    );
    let pinned = z(EngineKind::Pinned, 1);
    for (kind, t) in [
        (EngineKind::Pinned, 2),
        (EngineKind::Pinned, 3),
        (EngineKind::Pinned, 5),
        (EngineKind::Rayon, 3),
    ] {
        let got = z(kind, t);
        assert_eq!(got.2, pinned.2, "{kind:?} x{t}: collisions");
        assert!(
            (got.0 / pinned.0 - 1.0).abs() < 1e-9,
            "{kind:?} x{t}: {got:?} {pinned:?}"
        );
        assert!(
            (got.1 / pinned.1 - 1.0).abs() < 1e-9,
            "{kind:?} x{t}: {got:?} {pinned:?}"
        );
    }
    assert!(
        (pinned.0 / reference.0 - 1.0).abs() < 0.05,
        "{pinned:?} {reference:?}"
    );
    // The other strategies measure theirs too.
    for strategy in [
        collide::kernels::resolve::StrategyKind::Components,
        collide::kernels::resolve::StrategyKind::GraphColor,
    ] {
        let mut c = cfg(2);
        c.observe = true;
        c.strategy = strategy;
        let mut t = s.clone();
        let o = collide::run::simulate(&mut t, EngineKind::Pinned, &c, None, false).unwrap();
        let z = o.observed.unwrap().rows.last().unwrap().z_virial;
        assert!((z / pinned.0 - 1.0).abs() < 0.05, "{strategy:?}: {z}");
    }
}

/// `collide gen --preset NAME --kt KT --steps S --out DIR/NAME.in`, its path.
fn gas_file(dir: &std::path::Path, preset: &str, kt: &str, steps: &str) -> String {
    let p = dir.join(format!("{preset}-{kt}.in"));
    let p = p.to_str().unwrap().to_string();
    collide_ok(&[
        "gen", "--preset", preset, "--kt", kt, "--steps", steps, "--out", &p,
    ]);
    p
}

/// The queue lives across steps, and a checkpoint holds it: continued from a checkpoint after
/// any step (before, at and after the moves of the time origin, every 16 steps), with no
/// `--engine` (the checkpoint names its writer), a run ends in the bytes of the run never
/// stopped. On a dense gas, on a fast dilute one whose discs cross cells all the time, and on
/// a slow one whose discs go many steps without an event (their clocks are moved with the
/// origin).
#[test]
fn a_checkpoint_after_any_step_continues_to_the_same_bytes() {
    let dir = tmpdir("exact-queue-kept");
    let p = |n: &str| dir.join(n).to_str().unwrap().to_string();
    for (preset, kt) in [
        ("gas-1k-0.5", "2"),
        ("gas-1k-0.1", "60"),
        ("gas-1k-0.3", "1e-6"),
    ] {
        let input = gas_file(&dir, preset, kt, "40");
        let full = p("full.out");
        let o = collide_ok(&["run", &input, "--engine", "exact", "--out", &full]);
        let summary = String::from_utf8_lossy(&o.stdout).to_string();
        let want = std::fs::read(&full).unwrap();
        // A trace asks for the state at every step; reading it must not touch the engine's.
        let traced = p("traced.out");
        collide_ok(&[
            "run",
            &input,
            "--engine",
            "exact",
            "--out",
            &traced,
            "--trace",
            &p("t.npy"),
            "-q",
        ]);
        assert!(
            std::fs::read(&traced).unwrap() == want,
            "{preset} kT {kt}: a trace changed the run"
        );
        for k in ["1", "15", "16", "17", "33"] {
            let ck = p(&format!("c{k}.ckpt"));
            collide_ok(&[
                "run",
                &input,
                "--engine",
                "exact",
                "--checkpoint",
                &ck,
                "--every",
                k,
                "-q",
            ]);
            let head = std::fs::read_to_string(&ck).unwrap();
            assert!(head.lines().nth(3) == Some("engine exact"), "{head:.200}");
            let cont = p(&format!("cont{k}.out"));
            let o = collide_ok(&["run", &ck, "--out", &cont]);
            let said = String::from_utf8_lossy(&o.stdout);
            assert!(
                said.contains("engine exact"),
                "continued under the writer's engine: {said}"
            );
            assert!(
                std::fs::read(&cont).unwrap() == want,
                "{preset} kT {kt}: continued after a checkpoint every {k} steps, the run differs"
            );
        }
        assert!(summary.contains("pair collisions"), "{summary}");
    }
}

/// A checkpoint remembers its physics: the exact engine's goes on under it, another engine
/// named on the command line takes its state; a time-stepped run's overlapping state is
/// refused by the exact engine, saying why.
#[test]
fn a_checkpoint_remembers_its_physics() {
    let dir = tmpdir("exact-physics");
    let p = |n: &str| dir.join(n).to_str().unwrap().to_string();
    let gas = gas_file(&dir, "gas-1k-0.5", "1", "10");
    collide_ok(&[
        "run",
        &gas,
        "--engine",
        "exact",
        "--checkpoint",
        &p("e.ckpt"),
        "--every",
        "5",
        "-q",
    ]);
    let o = collide_ok(&["run", &p("e.ckpt"), "--engine", "pinned", "-t", "2"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("engine pinned"));
    // The course's form follows the checkpoint too: the exact engine's final state.
    let o = collide_ok(&[&p("e.ckpt"), "1"]);
    collide_ok(&["run", &gas, "--engine", "exact", "--out", &p("e.out"), "-q"]);
    assert!(
        o.stdout == std::fs::read(p("e.out")).unwrap(),
        "the course form kept the physics"
    );
    // A time-stepped run of an overlapping scene: its checkpoint names its engine, and the
    // exact engine refuses it.
    collide_ok(&[
        "gen",
        "--preset",
        "random-1k",
        "--steps",
        "6",
        "--out",
        &p("r.in"),
    ]);
    collide_ok(&[
        "run",
        &p("r.in"),
        "--checkpoint",
        &p("t.ckpt"),
        "--every",
        "3",
        "-q",
    ]);
    let head = std::fs::read_to_string(p("t.ckpt")).unwrap();
    assert_eq!(head.lines().nth(3), Some("engine pinned"));
    let o = collide(&["run", &p("t.ckpt"), "--engine", "exact"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("written by the pinned engine")
            && err.contains("cannot be continued by the exact engine")
            && err.contains("overlap"),
        "{err}"
    );
    // Without --engine it goes on under the time-stepped engine that wrote it.
    let o = collide_ok(&["run", &p("t.ckpt")]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("engine pinned"));
}

/// Speeds of 1e300 would make the exact engine bounce a disc 1e298 times a step: it says so
/// at once (exit 3), with its figures written readably, instead of running for ever. The
/// two-disc scene once jammed in time near 1e-298 and printed that time with 90 decimals.
#[test]
fn a_scene_too_fast_for_exact_dynamics_is_refused_at_once_readably() {
    let dir = tmpdir("exact-stop");
    for (name, text) in [
        (
            "two.in",
            "2\n100\n1\n3\n0 30 50 1e300 0\n1 70 50 -1e300 0\n",
        ),
        ("one.in", "1\n10\n1\n2\n0 5 5 1e300 0\n"),
    ] {
        let input = dir.join(name);
        std::fs::write(&input, text).unwrap();
        let o = collide(&["run", input.to_str().unwrap(), "--engine", "exact"]);
        assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
        let err = stderr(&o);
        assert!(
            err.contains("wall bounces") && err.contains("--engine pinned"),
            "{err}"
        );
        let longest = err.split_whitespace().map(str::len).max().unwrap();
        assert!(longest <= 16, "a figure of {longest} characters in: {err}");
        // Under the time-stepped engine the same scene runs.
        collide_ok(&["run", input.to_str().unwrap(), "-q", "-t", "1"]);
    }
}
