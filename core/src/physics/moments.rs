//! The per-disc terms of a step's observables (`--observe`): the kinetic energy, `<v^4>`,
//! the mean square displacement, and the discs' `(r - c) . v` whose change over a step is the
//! collisional virial ([`crate::physics::model::Impulses::virial`]). Every engine computes
//! them with these functions alone. The time-stepped engines add them per supercell row in
//! the row's sorted order, which is the same at every split, team and rank count, and the
//! rows exactly (`kernels::sums::observe_rows`).

/// A disc's term of the discs' `(r - c) . v` (`c` the box's centre, both coordinates).
#[inline(always)]
pub fn rv_term(x: f64, y: f64, vx: f64, vy: f64, c: f64) -> f64 {
    (x - c) * vx + (y - c) * vy
}

/// A disc's `v^2`.
#[inline(always)]
pub fn speed2(vx: f64, vy: f64) -> f64 {
    vx * vx + vy * vy
}

/// A disc's squared displacement.
#[inline(always)]
pub fn displacement2(dx: f64, dy: f64) -> f64 {
    dx * dx + dy * dy
}

/// The kinetic sums over the discs after a step, as an engine's workers add them.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Kinetic {
    /// `sum(v^2)`.
    pub v2: f64,
    /// `sum(v^4)`.
    pub v4: f64,
    /// `sum(|r - r_0|^2)`, `r_0` where the run started.
    pub msd: f64,
}
