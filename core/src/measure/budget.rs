//! The error budget's model and record (`collide run --max-error E`; the pilot and the
//! choice are `crate::budget`): the error of k sub-steps fitted on the trade studies
//! (`core/data/error_model.json`, refitted by `experiments/budget_fit.py` from `make trade`),
//! `|err| = exp(a + b ln x + sum_i d_i f_i(eta)) + C (x / (eta g))^2` for the pressure and for
//! the collision rate (`x = c / k`, `c` collisions per disc per step, `eta` the packing
//! fraction, `g` Henderson's contact value, `f_i` the terms the fit chose among [`Term`]'s by
//! leaving each packing fraction out in turn, `C` the collisions missed by pairs that pass
//! through each other within a sub-step, or 0), with its residual spread `sigma` in ln as the
//! model's own uncertainty; the cap of a pressure's error; Enskog's collision rate; and what a
//! budget chose and why.

use crate::engine::EngineKind;
use crate::physics::scene::Scene;

/// The model's one-sided 95% factor on its ln spread.
pub const Z95: f64 = 1.645;

/// A function of the packing fraction the error model may weigh (`experiments/budget_fit.py`
/// chooses which).
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Term {
    /// `eta`.
    Eta,
    /// `eta^2`.
    Eta2,
    /// `ln eta`: at a given number of collisions a sub-step, a disc of a dilute gas moves
    /// farther in diameters (its mean free path is `~ 1 / (eta g)` diameters).
    LnEta,
    /// `ln g`, Henderson's contact value `(1 - 7 eta / 16) / (1 - eta)^2`: the other half of
    /// the mean free path.
    LnG,
    /// `ln((Z - 1) / Z)`, Henderson's `Z`: the collisional share of the pressure.
    LnZc,
}

impl Term {
    /// Its value at packing fraction `eta` (in `(0, 1)`).
    pub fn at(self, eta: f64) -> f64 {
        let eta = eta.clamp(1e-6, 0.95);
        match self {
            Term::Eta => eta,
            Term::Eta2 => eta * eta,
            Term::LnEta => eta.ln(),
            Term::LnG => contact_value(eta).ln(),
            Term::LnZc => pressure_cap(eta).ln(),
        }
    }
}

/// A term of the fit and its coefficient.
#[derive(Clone, Debug, serde::Deserialize, serde::Serialize)]
pub struct Weighed {
    /// The function of the packing fraction.
    pub term: Term,
    /// Its coefficient in `ln |err|`.
    pub coef: f64,
}

/// One quantity's fitted error model (see the module documentation).
#[derive(Clone, Debug, serde::Deserialize, serde::Serialize)]
pub struct Fit {
    /// Intercept of `ln |err|`.
    pub a: f64,
    /// Slope in `ln(c / k)`.
    pub b: f64,
    /// The packing fraction's terms.
    pub terms: Vec<Weighed>,
    /// `C` of the pass-through term `C (x / (eta g))^2` (0: the fit left it out).
    #[serde(default)]
    pub pass_through: f64,
    /// Standard deviation of the residuals, in ln.
    pub sigma: f64,
    /// The sign of the errors (the time-stepped pressure falls short: -1).
    pub sign: f64,
    /// Points of the fit.
    pub points: u64,
    /// Collisions per disc per sub-step the fit spans.
    pub x_range: [f64; 2],
    /// Packing fractions the fit spans.
    pub eta_range: [f64; 2],
}

impl Fit {
    /// The predicted relative error (signed) at `x` collisions per disc per sub-step, at
    /// most `cap` in size.
    pub fn error(&self, x: f64, eta: f64, cap: f64) -> f64 {
        if x <= 0.0 {
            return 0.0;
        }
        self.sign * self.size(x, eta).min(cap)
    }

    /// `|err|` at `x` and `eta`, uncapped.
    fn size(&self, x: f64, eta: f64) -> f64 {
        let eta = eta.clamp(1e-6, 0.95);
        let path = x / (eta * contact_value(eta));
        (self.a + self.b * x.ln() + self.density(eta)).exp() + self.pass_through * path * path
    }

    /// The largest `x` whose predicted error with its margin is within `e`.
    pub fn x_within(&self, e: f64, eta: f64) -> f64 {
        // The power law's own inverse; the pass-through term only lowers it, and the size
        // grows with x, so a bisection in ln x below it finds the rest.
        let target = e * (-Z95 * self.sigma).exp();
        let hi = ((target.ln() - self.a - self.density(eta)) / self.b).exp();
        if self.pass_through <= 0.0 || !hi.is_finite() {
            return hi;
        }
        let (mut lo, mut hi) = ((hi * 1e-9).ln(), hi.ln());
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if self.size(mid.exp(), eta) <= target {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo.exp()
    }

    /// The packing fraction's part of `ln |err|`.
    fn density(&self, eta: f64) -> f64 {
        self.terms.iter().map(|w| w.coef * w.term.at(eta)).sum()
    }
}

/// Henderson's contact value of the pair distribution, `(1 - 7 eta / 16) / (1 - eta)^2`.
pub fn contact_value(eta: f64) -> f64 {
    (1.0 - 7.0 * eta / 16.0) / ((1.0 - eta) * (1.0 - eta))
}

/// The largest relative error of a pressure that lost its whole collisional part: a step so
/// long that no collision is resolved in time leaves `Z = 1`, off by `(Z - 1) / Z` of the
/// hard-disc `Z` (Henderson's equation of state, `(1 + eta^2 / 8) / (1 - eta)^2`). The trade
/// study's coarsest steps saturate there: 18.7% measured at packing fraction 0.1 against
/// 19.1%, 47% at 0.3 against 51%. A dilute gas's pressure is thus never far off, whatever
/// the step.
pub fn pressure_cap(eta: f64) -> f64 {
    let z = (1.0 + eta * eta / 8.0) / ((1.0 - eta) * (1.0 - eta));
    ((z - 1.0) / z).clamp(0.0, 1.0)
}

/// The fitted model, as shipped.
#[derive(Clone, Debug, serde::Deserialize, serde::Serialize)]
pub struct ErrorModel {
    /// Z_virial's relative error.
    pub pressure: Fit,
    /// The collision rate's relative error.
    pub rate: Fit,
    /// The trade study it was fitted on.
    pub source: String,
    /// The contact value of the pair distribution the trade study's exact runs measured
    /// (from their `Z = 1 + 2 eta g`), over Henderson's: `[eta, ratio]`, by packing fraction.
    #[serde(default)]
    pub contact: Vec<[f64; 2]>,
    /// The command that refits it.
    pub command: String,
    /// When and at which commit.
    pub fitted: String,
}

impl ErrorModel {
    /// The measured contact value over Henderson's at `eta`: linear between the trade
    /// study's packing fractions, 1 below them, and back to 1 over the 0.05 above them
    /// (past 0.72 the discs of a hard-disc solid collide more often than a fluid's, not
    /// less, so Henderson's is the safer bound there).
    pub fn contact_ratio(&self, eta: f64) -> f64 {
        let t = &self.contact;
        let (Some(first), Some(last)) = (t.first(), t.last()) else {
            return 1.0;
        };
        if eta <= first[0] {
            return 1.0;
        }
        if eta >= last[0] {
            let f = ((eta - last[0]) / 0.05).min(1.0);
            return last[1] + (1.0 - last[1]) * f;
        }
        let i = t
            .iter()
            .position(|p| p[0] >= eta)
            .unwrap_or(t.len() - 1)
            .max(1);
        let ([e0, r0], [e1, r1]) = (t[i - 1], t[i]);
        r0 + (r1 - r0) * (eta - e0) / (e1 - e0)
    }

    /// The model the binary ships with.
    pub fn shipped() -> ErrorModel {
        serde_json::from_str(include_str!("../../data/error_model.json"))
            .expect("core/data/error_model.json is the budget_fit.py output the build embeds")
    }
}

/// A setting the budget weighed.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Candidate {
    /// The engine.
    #[serde(skip)]
    pub kind: EngineKind,
    /// Its name.
    pub engine: &'static str,
    /// Sub-steps (1 for the exact engine).
    pub substeps: u64,
    /// Predicted relative error of Z_virial (signed).
    pub pressure_error: f64,
    /// Predicted relative error of the collision rate (signed).
    pub rate_error: f64,
    /// The larger of the two, in size.
    pub predicted_error: f64,
    /// The uncertainty of `predicted_error` (one standard deviation of the model).
    pub uncertainty: f64,
    /// Predicted seconds of the whole run (its start and every step).
    pub predicted_seconds: f64,
    /// Whether it is within the budget, margin included.
    pub within: bool,
}

/// What the pilot measured.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Pilot {
    /// Packing fraction `N pi r^2 / L^2`.
    pub eta: f64,
    /// Collisions per disc per step the prediction used: the larger of the two below.
    pub collisions_per_disc_step: f64,
    /// The exact engine's over the pilot's steps.
    pub measured_collisions_per_disc_step: f64,
    /// Enskog's for the scene's density and temperature, with the measured contact value
    /// ([`enskog_rate`], [`ErrorModel::contact_ratio`]).
    pub enskog_collisions_per_disc_step: f64,
    /// Root mean square speed and its ratio to the mean speed (the spread of speeds; a
    /// Maxwell-Boltzmann gas in 2-D has 1.128).
    pub v_rms: f64,
    /// See `v_rms`.
    pub v_rms_over_mean: f64,
    /// Steps of the pinned pilot at 1 sub-step: 4 on a scene of 50 000 discs or more, up to
    /// 64 on a small one (the exact engine's takes 3 to 64 by Enskog's collisions, the one at
    /// `k_hi` sub-steps 2 to 16), never more than the scene's.
    pub steps: u64,
    /// Wall time of the pilot, every run of it.
    pub seconds: f64,
}

/// The budget's choice and its reasons (`--stats-json`'s `summary.budget`).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Budget {
    /// `E`.
    pub max_error: f64,
    /// The setting that runs.
    pub chosen: Candidate,
    /// Its predicted error (the larger of pressure and rate).
    pub predicted_error: f64,
    /// Its predicted time, the pilot's included.
    pub predicted_seconds: f64,
    /// The cheapest other candidate within the budget, if any.
    pub runner_up: Option<Candidate>,
    /// Every candidate weighed.
    pub candidates: Vec<Candidate>,
    /// What the pilot measured.
    pub pilot: Pilot,
    /// Why the choice was restricted (`--check`, a named engine), if it was.
    pub note: Option<String>,
    /// The model's provenance.
    pub model: String,
}

impl Budget {
    /// The engine that runs.
    pub fn engine(&self) -> EngineKind {
        self.chosen.kind
    }

    /// The summary's line.
    pub fn line(&self) -> String {
        let c = &self.chosen;
        let pct = |v: f64| format!("{:+.1}%", 100.0 * v);
        let what = if c.engine == "exact" {
            "exact engine (hard-disc dynamics: no model error)".to_string()
        } else {
            format!(
                "{}, {} substep{} (pressure predicted {} +- {:.1}%, collision rate {})",
                c.engine,
                c.substeps,
                if c.substeps == 1 { "" } else { "s" },
                pct(c.pressure_error),
                100.0 * c.uncertainty,
                pct(c.rate_error)
            )
        };
        let mut s = format!(
            "budget {}: {what}, {:.2} s predicted with the pilot's {:.2} s",
            fmt_fraction(self.max_error),
            self.predicted_seconds,
            self.pilot.seconds
        );
        if let Some(r) = &self.runner_up {
            s += &format!(
                "; {} predicted {:.2} s",
                if r.engine == "exact" {
                    "exact engine".to_string()
                } else {
                    format!("{} substeps", r.substeps)
                },
                r.predicted_seconds
            );
        }
        s += &format!(
            " (eta {:.3}, {:.3} collisions per disc per step",
            self.pilot.eta, self.pilot.collisions_per_disc_step
        );
        if let Some(n) = &self.note {
            s += &format!("; {n}");
        }
        s + ")\n"
    }
}

/// `0.03` as `3%`.
pub fn fmt_fraction(e: f64) -> String {
    let p = 100.0 * e;
    if (p - p.round()).abs() < 1e-9 {
        format!("{}%", p.round())
    } else {
        format!("{p}%")
    }
}

/// Enskog's collision rate of a 2-D hard-disc gas, per disc per step: `2 n sigma g(sigma)
/// sqrt(pi kT)` (unit mass, `sigma = 2r`, `n = N / L^2`, `kT` the scene's `sum(v^2) / 2N`), with
/// Henderson's contact value `g = (1 - 7 eta / 16) / (1 - eta)^2` times `g_scale` (the
/// measured one's ratio to it, [`ErrorModel::contact_ratio`]). On the trade study's gases it
/// is then within 2-5% of the exact engine's count (below it: the walls' bounces are not
/// in it); a lattice start collides far less in its first steps.
pub fn enskog_rate(scene: &Scene, kt: f64, g_scale: f64) -> f64 {
    let (n, eta) = (scene.n() as f64, scene.density());
    if n == 0.0 || scene.l <= 0.0 || eta >= 1.0 {
        return 0.0;
    }
    let g = contact_value(eta) * g_scale;
    2.0 * (n / (scene.l * scene.l)) * 2.0 * scene.r * g * (std::f64::consts::PI * kt).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_model_predicts_smaller_errors_with_more_substeps() {
        let m = ErrorModel::shipped();
        for fit in [&m.pressure, &m.rate] {
            assert!(fit.b > 0.0 && fit.sigma > 0.0 && fit.points >= 6, "{fit:?}");
            let (coarse, fine) = (
                fit.error(0.2, 0.5, 1.0).abs(),
                fit.error(0.02, 0.5, 1.0).abs(),
            );
            assert!(fine < coarse, "{fit:?}");
            // The margin's x gives the budget back with its margin.
            let x = fit.x_within(0.03, 0.5);
            let e = fit.error(x, 0.5, 1.0).abs() * (Z95 * fit.sigma).exp();
            assert!((e - 0.03).abs() < 1e-9, "{e}");
        }
        // A dilute gas's collision rate: pairs pass through each other between sampling
        // instants, so its error grows faster than x (the trade study: x^1.5 at 0.05).
        let r = &m.rate;
        let steep = (r.error(0.08, 0.05, 1.0) / r.error(0.04, 0.05, 1.0)).log2();
        let dense = (r.error(0.08, 0.5, 1.0) / r.error(0.04, 0.5, 1.0)).log2();
        assert!(
            steep > dense + 0.2 && steep > 1.1,
            "slope {steep} at 0.05, {dense} at 0.5"
        );
        // The measured contact value: Henderson's up to 0.6, below it at 0.7 (coexistence),
        // and Henderson's again past the trade study's densities.
        let near = |a: f64, b: f64| (a - b).abs() < 0.03;
        assert!(near(m.contact_ratio(0.3), 1.0) && near(m.contact_ratio(0.02), 1.0));
        assert!(m.contact_ratio(0.7) < 0.85 && m.contact_ratio(0.65) > m.contact_ratio(0.7));
        assert!(m.contact_ratio(0.9) == 1.0 && m.contact_ratio(0.72) < 1.0);
        assert!(
            m.pressure.sign < 0.0,
            "the time-stepped pressure falls short"
        );
        // Henderson's Z at 0.1 is 1.2361: a pressure with no collisional part is 19.1% off.
        assert!(
            (pressure_cap(0.1) - 0.1910).abs() < 1e-3,
            "{}",
            pressure_cap(0.1)
        );
        assert!(pressure_cap(0.0) == 0.0 && pressure_cap(0.5) < 1.0);
    }
}
