//! Where a chart's ticks go: counts at the values measured, percentiles at their nines, and
//! the custom axis (linear or 1-2-5 logarithmic) that carries them.

use super::tick;

/// What a chart's x axis shows, and so where its ticks go.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum XAxis {
    /// Any number: ticks where plotters puts them.
    #[default]
    Plain,
    /// A count such as threads: a tick at every x the data has (whole numbers only).
    Count,
    /// The "nines" of a percentile, -log10(1 - p): ticks labelled 0%, 50%, 90%, 99%, 99.9%...
    /// (HdrHistogram's percentile plot).
    Nines,
}

/// An axis with ticks exactly at `keys`, linear or (`log`) logarithmic (plotters' own
/// `with_key_points` keeps its float axis's formatting rules, which accept no formatter of
/// ours, and its log axis labels every mantissa).
pub(super) struct Keyed {
    pub(super) range: std::ops::Range<f64>,
    pub(super) keys: Vec<f64>,
    pub(super) log: bool,
}

impl Keyed {
    /// A linear axis over `range` with ticks at `keys`.
    pub(super) fn linear(range: std::ops::Range<f64>, keys: Vec<f64>) -> Self {
        Keyed {
            range,
            keys,
            log: false,
        }
    }

    /// A log axis over `a..b` (both positive) with ticks at 1, 2 and 5 of every decade (the
    /// decades alone past six of them), labelled where [`Keyed::labelled`] has room.
    pub(super) fn log(a: f64, b: f64) -> Self {
        Keyed {
            range: a..b,
            keys: log_keys(a, b),
            log: true,
        }
    }

    /// Where `v` falls along the axis, from 0 (start) to 1 (end).
    fn at(&self, v: f64) -> f64 {
        let (a, b, v) = if self.log {
            if v <= 0.0 {
                return -1.0;
            }
            (self.range.start.log10(), self.range.end.log10(), v.log10())
        } else {
            (self.range.start, self.range.end, v)
        };
        if b > a { (v - a) / (b - a) } else { 0.5 }
    }

    /// The ticks of a log axis to label on `pixels` whose labels need `gap` pixels each: the
    /// decades first, then the 2s and 5s wherever they keep `gap` from every labelled tick.
    pub(super) fn labelled(&self, pixels: f64, gap: f64) -> Vec<f64> {
        let pos = |v: f64| self.at(v) * pixels;
        let decade = |v: f64| (v.log10().round() - v.log10()).abs() < 1e-9;
        let mut chosen: Vec<f64> = Vec::new();
        for pass in [true, false] {
            for &k in self.keys.iter().filter(|k| decade(**k) == pass) {
                if chosen.iter().all(|c| (pos(*c) - pos(k)).abs() >= gap) {
                    chosen.push(k);
                }
            }
        }
        chosen.sort_by(f64::total_cmp);
        chosen
    }
}

impl plotters::coord::ranged1d::Ranged for Keyed {
    type ValueType = f64;
    type FormatOption = plotters::coord::ranged1d::DefaultFormatting;

    fn range(&self) -> std::ops::Range<f64> {
        self.range.clone()
    }

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        limit.0 + (self.at(*v) * (limit.1 - limit.0) as f64).round() as i32
    }

    fn key_points<H: plotters::coord::ranged1d::KeyPointHint>(&self, hint: H) -> Vec<f64> {
        // Bold grid lines and labels at the keys; no light lines between them.
        if hint.weight().allow_light_points() {
            Vec::new()
        } else {
            self.keys.clone()
        }
    }
}

/// The tick positions of an x axis of `kind` over `x0..=x1` with the data's x values `xs`
/// (None: plotters' own).
pub(super) fn x_keys(kind: XAxis, x0: f64, x1: f64, xs: &[f64]) -> Option<Vec<f64>> {
    match kind {
        XAxis::Plain => None,
        XAxis::Count => {
            let mut v: Vec<f64> = xs.iter().map(|x| x.round()).collect();
            v.sort_by(f64::total_cmp);
            v.dedup();
            if v.len() > 16 {
                // Too many to label each: whole steps that give at most 16 ticks.
                let step = ((x1 - x0) / 15.0).ceil().max(1.0);
                v = (0..)
                    .map(|k| x0.ceil() + k as f64 * step)
                    .take_while(|x| *x <= x1)
                    .collect();
            }
            Some(v)
        }
        XAxis::Nines => {
            let mut v = vec![0.0, 2f64.log10()];
            v.extend(
                (1..)
                    .map(f64::from)
                    .take_while(|n| *n <= x1.ceil().max(1.0)),
            );
            Some(v)
        }
    }
}

/// The label of x tick `v` on an axis of `kind`.
pub(super) fn x_tick(kind: XAxis, v: f64) -> String {
    match kind {
        XAxis::Plain => tick(v),
        XAxis::Count => format!("{v:.0}"),
        XAxis::Nines => {
            let p = 100.0 * (1.0 - 10f64.powf(-v));
            let d = (v.round() as usize).saturating_sub(2);
            format!("{p:.d$}%")
        }
    }
}

/// The 1-2-5 ticks of every decade inside `a..=b` (positive), or the decades alone where
/// there are more than six of them.
pub(super) fn log_keys(a: f64, b: f64) -> Vec<f64> {
    if !(a > 0.0 && b > a) {
        return Vec::new();
    }
    let (lo, hi) = (a.log10().floor() as i32, b.log10().ceil() as i32);
    let mantissas: &[f64] = if hi - lo > 6 {
        &[1.0]
    } else {
        &[1.0, 2.0, 5.0]
    };
    let mut v = Vec::new();
    for e in lo..=hi {
        for m in mantissas {
            // Written from its decimal form, so 0.2 is 0.2 and not 2 * 0.1.
            let k: f64 = format!("{m}e{e}").parse().unwrap_or(f64::NAN);
            if k >= a * (1.0 - 1e-12) && k <= b * (1.0 + 1e-12) {
                v.push(k);
            }
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thread_axes_tick_at_the_counts_measured_and_percentile_axes_at_the_nines() {
        let keys = x_keys(XAxis::Count, 1.0, 8.0, &[1.0, 2.0, 4.0, 8.0, 2.0]).unwrap();
        assert_eq!(keys, vec![1.0, 2.0, 4.0, 8.0]);
        assert_eq!(x_tick(XAxis::Count, 4.0), "4");
        // Many counts: whole steps, at most 16 ticks.
        let many: Vec<f64> = (1..=64).map(f64::from).collect();
        let keys = x_keys(XAxis::Count, 1.0, 64.0, &many).unwrap();
        assert!(keys.len() <= 16 && keys.iter().all(|k| k.fract() == 0.0));
        let nines = x_keys(XAxis::Nines, 0.0, 3.2, &[]).unwrap();
        let labels: Vec<String> = nines.iter().map(|&v| x_tick(XAxis::Nines, v)).collect();
        assert_eq!(labels, ["0%", "50%", "90%", "99%", "99.9%", "99.99%"]);
        assert_eq!(x_keys(XAxis::Plain, 0.0, 1.0, &[0.5]), None);
    }

    #[test]
    fn log_axes_tick_at_1_2_5_and_label_where_there_is_room() {
        assert_eq!(log_keys(0.03, 0.3), vec![0.05, 0.1, 0.2]);
        assert_eq!(log_keys(1.0, 10.0), vec![1.0, 2.0, 5.0, 10.0]);
        assert_eq!(log_keys(1e-8, 1.0).len(), 9, "decades alone past six");
        let ax = Keyed::log(0.01, 1.0);
        // Room for all: every tick labelled.
        assert_eq!(ax.labelled(800.0, 30.0), ax.keys);
        // Little room: the decades first.
        assert_eq!(ax.labelled(100.0, 30.0), vec![0.01, 0.1, 1.0]);
        // Below 0.1 s on a time axis gets labels too (0.02, 0.05 between the decades).
        let t = Keyed::log(0.015, 0.4);
        let l = t.labelled(700.0, 40.0);
        assert!(
            l.contains(&0.02) && l.contains(&0.05) && l.contains(&0.1),
            "{l:?}"
        );
    }
}
