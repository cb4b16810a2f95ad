//! The error budget (`collide run --max-error E`): the cheapest setting whose pressure and
//! collision rate are predicted within `E` of hard-disc dynamics, and why.
//!
//! 1. A pilot measures the scene on this machine at the run's thread count: the exact engine
//!    for a few steps (its collisions per disc per step `c`, its cost a step), the pinned
//!    engine at one sub-step and at the sub-steps the budget is predicted to need (their
//!    costs a step). The second half of each pilot's steps is timed, by an observer, so that
//!    a run's start (team, grid, calendars) and its first, dearer steps are counted once,
//!    not per step.
//! 2. The error of k sub-steps comes from the model fitted on the trade studies
//!    (`core/data/error_model.json`, refitted by `experiments/budget_fit.py` from
//!    `make trade`): `|err| = exp(a + b ln(c / k) + sum_i d_i f_i(eta))` for the pressure and the
//!    collision rate, with its residual spread `sigma` (in ln) as the model's own
//!    uncertainty. A setting is within the budget when the larger predicted error times
//!    `exp(1.645 sigma)` (one-sided 95%) is at most `E`. The exact engine is hard-disc
//!    dynamics: its error is zero.
//! 3. The cost of k sub-steps a step is linear in k between the two pinned pilots (the
//!    moves and detections grow with k, the collisions do not); the exact engine's is its
//!    pilot's. The cheapest candidate within the budget runs, the whole scene from its start,
//!    so that `--max-error` gives the bytes of the setting it names (a run with
//!    `--substeps 8` is the run `--max-error` chose as 8). The pilot runs on a copy and is
//!    counted in the record's time.
use crate::engine::{EngineKind, StepInfo, StepObserver};
use crate::error::{Error, Result};
use crate::measure::budget::{
    Budget, Candidate, ErrorModel, Pilot, Z95, enskog_rate, fmt_fraction, pressure_cap,
};
use crate::options::RunArgs;
use crate::physics::scene::Scene;
use std::time::Instant;

/// The most sub-steps the budget picks (`--substeps`' own limit).
const MAX_SUBSTEPS: u64 = 4096;

/// Times the steps of a pilot run: the instant after each.
struct StepClock(Vec<Instant>);

impl StepObserver for StepClock {
    fn after_step(&mut self, _: &Scene, _: &StepInfo) -> Result<()> {
        self.0.push(Instant::now());
        Ok(())
    }

    fn needs_state(&self) -> bool {
        false
    }
}

/// A pilot run's figures: seconds of its start, seconds a step, collisions a step, and the
/// exact engine's events a step: `[collisions and stale predictions, crossings and walls]`.
struct Timed {
    start: f64,
    step: f64,
    collisions: f64,
    events: [f64; 2],
}

/// The exact engine's seconds a step at `c` collisions per disc per step, from its pilot at
/// `c_pilot` on `n` discs: the pilot's step plus the collisions it did not see (and the
/// stale predictions that come with them), each at the pilot's cost an event. That cost is
/// the pilot's step over its events, but at most its start over its discs (the start
/// predicts every disc's first events, about an event's work a disc): a step of few events
/// is mostly the team's fixed cost a step, and charged to its events it had made a slow
/// lattice start, whose first steps collide 300x less than Enskog's rate, cost 3x what its
/// run took.
fn exact_step(p: &Timed, n: f64, c_pilot: f64, c: f64) -> f64 {
    let [coll, other] = p.events;
    let all = coll + other;
    let per_step_event = if all > 0.0 {
        p.step / all
    } else {
        f64::INFINITY
    };
    let per_event = per_step_event.min(p.start / n.max(1.0));
    // Collisions (pairs and walls) a step at the rate `c`, with the pilot's share of stale
    // predictions a collision.
    let extra = if c_pilot > 0.0 && coll > 0.0 {
        coll * (c / c_pilot - 1.0)
    } else {
        c * n / 2.0
    };
    p.step + extra.max(0.0) * per_event
}

/// Run `a`'s settings on a copy of `scene` for `steps` steps.
fn pilot_run(scene: &Scene, a: &RunArgs, steps: u64) -> Result<Timed> {
    let cfg = a.config()?;
    let mut s = scene.clone();
    s.steps = steps;
    let mut clock = StepClock(Vec::with_capacity(steps as usize));
    let t0 = Instant::now();
    let start = crate::engine::Start::default();
    let out = crate::run::simulate_from(&mut s, a.engine(), &cfg, &start, None, false, {
        Some(&mut clock)
    })?;
    let wall = t0.elapsed().as_secs_f64();
    let t = &clock.0;
    // The second half of the steps alone: a run's first steps cost more than its later ones
    // (the exact engine's first 20 steps of a slow lattice start took 125 us a step where
    // its steps after them took 60), and the run pays that once, as the pilot's start does.
    let step = if t.len() >= 2 {
        let m = (t.len() - 1) / 2;
        (t[t.len() - 1] - t[m]).as_secs_f64() / (t.len() - 1 - m) as f64
    } else {
        wall / steps.max(1) as f64
    };
    Ok(Timed {
        start: (wall - step * steps as f64).max(0.0),
        step,
        collisions: out.totals.collisions as f64 / steps.max(1) as f64,
        events: out.stats.events.map_or([0.0; 2], |e| {
            let per = |v: u64| v as f64 / steps.max(1) as f64;
            [per(e.collisions + e.stale), per(e.cells + e.walls)]
        }),
    })
}

/// The budget for running `scene` under `a` (whose `--max-error` is `e`): the pilot, the
/// candidates and the choice. Refuses (a usage error, before any output exists) a scene whose
/// discs overlap, a budget the named engine cannot meet, and `--check` with sub-steps.
pub fn choose(scene: &Scene, a: &RunArgs, e: f64) -> Result<Budget> {
    if a.engine.is_some_and(|k| k.caps().ranks) {
        return Err(Error::Usage(
            "--max-error runs its pilot in one process; not with the mpi engine".into(),
        ));
    }
    if let Some(why) = crate::engine::exact::refusal(scene) {
        return Err(Error::Usage(format!(
            "--max-error measures the error against hard-disc dynamics, which is undefined \
             for this scene: {why}. Run it without --max-error (the time-stepped model of the \
             course takes it as it is)"
        )));
    }
    if a.substeps != 1 {
        return Err(Error::Usage(
            "--max-error chooses the sub-steps itself; not with --substeps".into(),
        ));
    }
    let model = ErrorModel::shipped();
    let named = a.engine;
    let with = |engine: EngineKind, k: u64| {
        let mut b = a.clone();
        b.engine = Some(engine);
        b.substeps = k;
        b.max_error = None;
        b.check = false;
        b
    };
    // The exact engine where the run's other options let it run (a strategy or f32 are the
    // time-stepped engines' alone).
    let exact_runs = with(EngineKind::Exact, 1).config().is_ok();
    if named == Some(EngineKind::Exact) && !exact_runs {
        with(EngineKind::Exact, 1).config()?;
    }
    let exact_allowed = named.is_none_or(|k| k == EngineKind::Exact) && !a.check && exact_runs;
    let stepped = match named {
        None => Some(EngineKind::Pinned),
        Some(k) if k.caps().time_stepped => Some(k),
        Some(_) => None,
    };
    let note = if a.check && stepped.is_some() {
        Some(
            "--check validates the course model, so only 1 substep and not the exact engine \
             were weighed"
                .to_string(),
        )
    } else {
        named.map(|k| format!("only the {} engine was weighed (--engine)", k.name()))
    };
    let n = scene.n().max(1) as f64;
    let eta = scene.density();
    let (mut v2, mut v1) = (0.0, 0.0);
    for i in 0..scene.n() {
        let s2 = scene.vx[i] * scene.vx[i] + scene.vy[i] * scene.vy[i];
        v2 += s2;
        v1 += s2.sqrt();
    }
    let v_rms = (v2 / n).sqrt();
    let spread = if v1 > 0.0 { v_rms / (v1 / n) } else { 1.0 };
    // Pilot runs of a few steps: enough to time steps after the start. A small scene's step
    // takes tens of microseconds, where one host hiccup would decide the choice, so it runs
    // more of them (about as many disc moves as 4 steps of 50 000 discs), never more than the
    // scene has.
    let n_discs = scene.n().max(1) as u64;
    let steps_for = |discs: u64, lo: u64, hi: u64| {
        discs
            .div_ceil(n_discs)
            .clamp(lo, hi)
            .min(scene.steps.max(1))
    };
    let steps = steps_for(200_000, 4, 64);
    let t0 = Instant::now();
    // The exact engine measures c (and its own cost); where the options keep it from the
    // run, it runs the pilot with its own defaults at the run's threads.
    let exact_pilot = if exact_runs {
        with(EngineKind::Exact, 1)
    } else {
        exact_defaults(a)?
    };
    // Enskog's rate, known before any pilot: it sizes the exact engine's pilot too.
    let c_enskog = enskog_rate(scene, v2 / (2.0 * n), model.contact_ratio(eta));
    // About as many collisions as 3 steps of 40 000 discs at one per disc a step (3 to 64
    // steps, a slow gas counted at 0.1): its start (the calendars) is the pilot's largest
    // part on a big scene, a small slow one's steps cost microseconds, and a fast one's
    // pilot, sized by discs alone, was longer than the run (33 steps of 12 000 discs at 3.3
    // collisions per disc a step took twice the run it chose).
    let events = (n_discs as f64 * c_enskog.max(0.1)).ceil() as u64;
    let exact_steps = 120_000u64
        .div_ceil(events.max(1))
        .clamp(3, 64)
        .min(scene.steps.max(1));
    let exact = pilot_run(scene, &exact_pilot, exact_steps)?;
    // The collision rate of the gas once it has relaxed: a start far from it (a lattice,
    // equal speeds) collides less in its first steps than later, and a pilot that believed
    // them would under-sub-step the run. Enskog's rate bounds it from below.
    let c_pilot = 2.0 * exact.collisions / n;
    let c = c_pilot.max(c_enskog);
    let s_total = scene.steps as f64;
    let mut candidates = Vec::new();
    if exact_allowed {
        candidates.push(Candidate {
            kind: EngineKind::Exact,
            engine: EngineKind::Exact.name(),
            substeps: 1,
            pressure_error: 0.0,
            rate_error: 0.0,
            predicted_error: 0.0,
            uncertainty: 0.0,
            // Its events a step as the pilot's, the collisions (and the stale predictions
            // that come with them) at the rate the run will see.
            predicted_seconds: exact.start + exact_step(&exact, n, c_pilot, c) * s_total,
            within: true,
        });
    }
    if let Some(kind) = stepped {
        // A dilute gas's pressure may be within the budget at any step (`pressure_cap`).
        let p_cap = pressure_cap(eta) * (Z95 * model.pressure.sigma).exp();
        let x_p = if p_cap <= e {
            f64::INFINITY
        } else {
            model.pressure.x_within(e, eta)
        };
        let x_max = x_p.min(model.rate.x_within(e, eta));
        let need = if c > 0.0 {
            ((c / x_max).ceil() as u64).max(1)
        } else {
            1
        };
        let k_hi = if a.check { 1 } else { need.min(MAX_SUBSTEPS) };
        let one = pilot_run(scene, &with(kind, 1), steps)?;
        // The pilot at k_hi costs k_hi model steps a step: two steps are enough to time one
        // (from the first's end), and none where even a quarter of k_hi times one sub-step's
        // cost is past the exact engine's (the stepped engine cannot win there: it is
        // costed at k_hi times one sub-step).
        let hopeless =
            exact_allowed && 0.25 * one.step * k_hi as f64 > exact_step(&exact, n, c_pilot, c);
        let at = if k_hi > 1 && !hopeless {
            Some(pilot_run(
                scene,
                &with(kind, k_hi),
                steps_for(100_000 / k_hi.max(1), 2, 16),
            )?)
        } else {
            None
        };
        // Seconds a step at k sub-steps: linear between the two pilots.
        let per_step = |k: u64| match &at {
            Some(h) => {
                let slope = (h.step - one.step) / (k_hi - 1) as f64;
                (one.step + slope * (k - 1) as f64).max(one.step.min(h.step))
            }
            None => one.step * k as f64,
        };
        let start = |k: u64| at.as_ref().filter(|_| k > 1).map_or(one.start, |h| h.start);
        let mut ks = vec![1, k_hi];
        if k_hi > 2 {
            ks.insert(1, k_hi - 1);
        }
        ks.dedup();
        for k in ks {
            let x = c / k as f64;
            let pe = model.pressure.error(x, eta, pressure_cap(eta));
            let re = model.rate.error(x, eta, 1.0);
            let (big, sigma) = if pe.abs() >= re.abs() {
                (pe.abs(), model.pressure.sigma)
            } else {
                (re.abs(), model.rate.sigma)
            };
            candidates.push(Candidate {
                kind,
                engine: kind.name(),
                substeps: k,
                pressure_error: pe,
                rate_error: re,
                predicted_error: big,
                uncertainty: big * (sigma.exp() - 1.0),
                predicted_seconds: start(k) + per_step(k) * s_total,
                within: big * (Z95 * sigma).exp() <= e,
            });
        }
    }
    let pilot_seconds = t0.elapsed().as_secs_f64();
    let mut ok: Vec<&Candidate> = candidates.iter().filter(|c| c.within).collect();
    ok.sort_by(|x, y| x.predicted_seconds.total_cmp(&y.predicted_seconds));
    let Some(&chosen) = ok.first() else {
        let best = candidates
            .iter()
            .min_by(|x, y| x.predicted_error.total_cmp(&y.predicted_error));
        let why = match best {
            Some(b) => format!(
                "the best predicted is {:.1}% +- {:.1}% ({} substeps{})",
                100.0 * b.predicted_error,
                100.0 * b.uncertainty,
                b.substeps,
                note.as_deref().map_or(String::new(), |n| format!("; {n}"))
            ),
            None => "no setting was weighed".into(),
        };
        return Err(Error::Usage(format!(
            "no setting meets --max-error {} on this scene ({c:.3} collisions per disc per step \
             at packing fraction {eta:.3}): {why}",
            fmt_fraction(e)
        )));
    };
    let runner_up = ok.get(1).map(|c| (*c).clone());
    let chosen = chosen.clone();
    // A prediction outside what the model was fitted on is said, not hidden.
    let [lo, hi] = model.pressure.eta_range;
    let x = c / chosen.substeps as f64;
    let [xlo, xhi] = model.pressure.x_range;
    let outside = chosen.engine != "exact"
        && (eta < lo - 0.05 || eta > hi + 0.05 || x < xlo / 2.0 || x > xhi * 2.0);
    let note = match (note, outside) {
        (n, false) => n,
        (n, true) => Some(
            n.map_or(String::new(), |n| format!("{n}; "))
                + &format!(
                    "extrapolated: the model was fitted on packing fractions {lo}-{hi} and \
                     {xlo:.2e}-{xhi:.2e} collisions per disc per sub-step"
                ),
        ),
    };
    Ok(Budget {
        max_error: e,
        predicted_error: chosen.predicted_error,
        predicted_seconds: chosen.predicted_seconds + pilot_seconds,
        chosen,
        runner_up,
        candidates,
        pilot: Pilot {
            eta,
            collisions_per_disc_step: c,
            measured_collisions_per_disc_step: c_pilot,
            enskog_collisions_per_disc_step: c_enskog,
            v_rms,
            v_rms_over_mean: spread,
            steps,
            seconds: pilot_seconds,
        },
        note,
        model: format!("{} ({}; {})", model.source, model.fitted, model.command),
    })
}

/// The exact engine's options at `a`'s threads and nothing else.
fn exact_defaults(a: &RunArgs) -> Result<RunArgs> {
    use clap::Parser;
    #[derive(Parser)]
    struct Only {
        #[command(flatten)]
        a: RunArgs,
    }
    let t = a.threads.unwrap_or(1).to_string();
    Only::try_parse_from(["run", "--engine", "exact", "-t", &t])
        .map(|o| o.a)
        .map_err(|e| Error::Usage(e.to_string()))
}

/// An embedded run's request as run on `scene`: under `--max-error`, the budget's choice of
/// engine and sub-steps (its pilot included) and its record; else itself.
pub fn planned(
    req: crate::options::embed::RunRequest,
    scene: &Scene,
) -> Result<(crate::options::embed::RunRequest, Option<Budget>)> {
    let Some(e) = req.args.max_error else {
        return Ok((req, None));
    };
    let b = choose(scene, &req.args, e)?;
    Ok((
        crate::options::embed::request_of(&apply(&req.args, &b))?,
        Some(b),
    ))
}

/// `a` with the budget's choice: its engine and sub-steps.
pub fn apply(a: &RunArgs, b: &Budget) -> RunArgs {
    let mut out = a.clone();
    out.engine = Some(b.engine());
    out.substeps = b.chosen.substeps;
    out
}
