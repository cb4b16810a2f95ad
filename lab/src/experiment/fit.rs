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
        let serial = (num / den).clamp(0.0, 1.0);
        let karp_flatt = points
            .iter()
            .filter(|(p, s)| *p > 1 && s.is_finite() && *s > 0.0)
            .map(|&(p, s)| {
                let inv = 1.0 / p as f64;
                (p, (1.0 / s - inv) / (1.0 - inv))
            })
            .collect();
        Some(Fit { serial, karp_flatt })
    }

    /// Amdahl's predicted speed-up on `p` cores.
    pub fn predict(&self, p: usize) -> f64 {
        1.0 / (self.serial + (1.0 - self.serial) / p as f64)
    }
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
    }
}
