//! Amdahl's law fitted to measured speed-ups, and the Karp-Flatt metric.
//!
//! Amdahl: `1/S(p) = f + (1 - f)/p` with serial fraction `f`. Writing `x = 1/p`, `y = 1/S`,
//! `y - x = f (1 - x)`, a line through the origin, so the least-squares `f` is
//! `sum((y - x)(1 - x)) / sum((1 - x)^2)`. Karp-Flatt's experimentally determined serial
//! fraction at `p` is `e(p) = (1/S - 1/p) / (1 - 1/p)`; if it grows with `p`, the loss is
//! overhead (barriers, imbalance), not a fixed serial part.

/// The fit of one series.
#[derive(Clone, Debug, PartialEq)]
pub struct Fit {
    /// Amdahl serial fraction, clamped to [0, 1].
    pub serial: f64,
    /// Karp-Flatt `e(p)` for each measured `p > 1`.
    pub karp_flatt: Vec<(usize, f64)>,
    /// The serial fraction's standard error from the residuals of the fit; None with fewer
    /// than two points above one thread, where a line through the origin meets its one point
    /// exactly and so says nothing of its own error.
    pub serial_err: Option<f64>,
}

impl Fit {
    /// Fit `(threads, speedup)` points; only `p > 1` carry information. None without any.
    pub fn new(points: &[(usize, f64)]) -> Option<Fit> {
        let pts: Vec<(f64, f64)> = points
            .iter()
            .filter(|(p, s)| *p > 1 && s.is_finite() && *s > 0.0)
            .map(|&(p, s)| (1.0 / p as f64, 1.0 / s))
            .collect();
        if pts.is_empty() {
            return None;
        }
        let num: f64 = pts.iter().map(|(x, y)| (y - x) * (1.0 - x)).sum();
        let den: f64 = pts.iter().map(|(x, _)| (1.0 - x) * (1.0 - x)).sum();
        let raw = num / den;
        let serial = raw.clamp(0.0, 1.0);
        let serial_err = (pts.len() >= 2).then(|| {
            let ss: f64 = pts
                .iter()
                .map(|(x, y)| (y - x - raw * (1.0 - x)).powi(2))
                .sum();
            (ss / (pts.len() - 1) as f64 / den).sqrt()
        });
        let karp_flatt = points
            .iter()
            .filter(|(p, s)| *p > 1 && s.is_finite() && *s > 0.0)
            .map(|&(p, s)| {
                let inv = 1.0 / p as f64;
                (p, (1.0 / s - inv) / (1.0 - inv))
            })
            .collect();
        Some(Fit {
            serial,
            karp_flatt,
            serial_err,
        })
    }

    /// Amdahl's predicted speed-up on `p` cores.
    pub fn predict(&self, p: usize) -> f64 {
        amdahl(self.serial, p)
    }
}

/// Amdahl's speed-up on `p` cores of a run whose serial fraction is `serial`.
pub fn amdahl(serial: f64, p: usize) -> f64 {
    1.0 / (serial + (1.0 - serial) / p as f64)
}

/// A prediction with its range: Amdahl's speed-up on `p` cores for every serial fraction in
/// `lo..=hi` (a larger fraction, a smaller speed-up).
pub fn predicted_range(lo: f64, hi: f64, p: usize) -> (f64, f64) {
    (amdahl(hi.clamp(0.0, 1.0), p), amdahl(lo.clamp(0.0, 1.0), p))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_known_serial_fraction() {
        let f = 0.1;
        let pts: Vec<(usize, f64)> = [1, 2, 4, 8]
            .iter()
            .map(|&p| (p, 1.0 / (f + (1.0 - f) / p as f64)))
            .collect();
        let fit = Fit::new(&pts).unwrap();
        assert!((fit.serial - f).abs() < 1e-12);
        assert!(fit.karp_flatt.iter().all(|&(_, e)| (e - f).abs() < 1e-12));
        assert!((fit.predict(16) - 1.0 / (0.1 + 0.9 / 16.0)).abs() < 1e-12);
        assert!(Fit::new(&[(1, 1.0)]).is_none());
        // Exact points leave no residual; one point above one thread leaves no error at all.
        assert!(fit.serial_err.unwrap() < 1e-12);
        assert!(
            Fit::new(&[(1, 1.0), (2, 1.6)])
                .unwrap()
                .serial_err
                .is_none()
        );
    }

    #[test]
    fn scattered_points_carry_an_error_that_widens_the_prediction() {
        let pts = [(1, 1.0), (2, 1.7), (3, 2.6), (4, 2.9)];
        let fit = Fit::new(&pts).unwrap();
        let err = fit.serial_err.unwrap();
        assert!(err > 1e-3 && err < 0.1, "{err}");
        let (lo, hi) = predicted_range(fit.serial - 2.0 * err, fit.serial + 2.0 * err, 16);
        assert!(lo < fit.predict(16) && fit.predict(16) < hi);
    }
}
