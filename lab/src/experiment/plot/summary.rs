//! Every chart a sweep's summary supports: time, speed-up and efficiency against threads, the
//! resolve phase's latency percentiles, the phases of a step, the comparison of
//! configurations, time against N; and the Amdahl / Karp-Flatt fits.

use super::axes::XAxis;
use super::{
    Extras, Row, Series, bars_in_time_unit, f, in_time_unit, line_chart, read_csv, stacked_bars,
    time_chart,
};
use crate::experiment::fit::{Fit, predicted_range};
use crate::experiment::{engine_label, is_pinned, one_thread, runs_ranks};
use collide::error::{Error, Result};
use plotters::prelude::SeriesLabelPosition;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Which settings vary across a summary, so labels name only those.
struct Varies {
    pin: bool,
    cell: bool,
    supercell: bool,
}

impl Varies {
    fn of(rows: &[Row]) -> Self {
        let many = |k: &str| {
            let mut v: Vec<&str> = rows
                .iter()
                .filter(|r| !one_thread(&r["engine"]))
                .map(|r| r[k].as_str())
                .collect();
            v.sort();
            v.dedup();
            v.len() > 1
        };
        Varies {
            pin: many("pin"),
            cell: many("cell_radii"),
            supercell: many("supercell"),
        }
    }

    fn key(&self, r: &Row) -> String {
        let mut k = engine_label(&r["engine"], &r["strategy"]);
        if r.get("ranks").is_some_and(|p| p != "1") || runs_ranks(&r["engine"]) {
            k.push_str(&format!(
                " P={}",
                r.get("ranks").map_or("1", |p| p.as_str())
            ));
        }
        if !one_thread(&r["engine"]) {
            if self.pin {
                k.push_str(&format!(" pin {}", r["pin"]));
            }
            if self.cell {
                k.push_str(&format!(" cell {}r", r["cell_radii"]));
            }
            if self.supercell {
                k.push_str(&format!(" K {}", r["supercell"]));
            }
        }
        k
    }
}

/// What the charts of one sweep share: its rows, their series keys, where the charts go.
struct Sweep<'a> {
    rows: &'a [Row],
    varies: Varies,
    /// The sweep's folder (its `runs/*.json`).
    dir: &'a Path,
    out: &'a Path,
    /// Hardware threads of the machine that ran it (fits use T up to this).
    hw: usize,
    written: Vec<PathBuf>,
    fits: String,
}

/// Draw every chart a sweep's summary supports into `out`; returns the files written and the
/// text of the Amdahl / Karp-Flatt fits.
pub fn plot_summary(summary: &Path, out: &Path) -> Result<(Vec<PathBuf>, String)> {
    let rows = read_csv(summary)?;
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let mut sw = Sweep {
        rows: &rows,
        varies: Varies::of(&rows),
        dir: summary.parent().unwrap_or(Path::new(".")),
        out,
        hw: rows
            .first()
            .and_then(|r| r["hw_threads"].parse().ok())
            .unwrap_or(1),
        written: Vec::new(),
        fits: String::new(),
    };
    let mut inputs: Vec<String> = rows.iter().map(|r| r["input"].clone()).collect();
    inputs.sort();
    inputs.dedup();
    for input in &inputs {
        let mine: Vec<&Row> = rows
            .iter()
            .filter(|r| &r["input"] == input && !one_thread(&r["engine"]))
            .collect();
        let mut by: BTreeMap<String, Vec<&Row>> = BTreeMap::new();
        for r in &mine {
            by.entry(sw.varies.key(r)).or_default().push(r);
        }
        if by.values().any(|v| v.len() > 1) {
            sw.thread_charts(input, &by)?;
            sw.fit(input, &by);
            sw.latency(input, &mine)?;
        }
        sw.phases(input, &mine)?;
    }
    sw.comparison()?;
    sw.time_vs_n()?;
    if !sw.fits.is_empty() {
        let p = out.join("fit.txt");
        std::fs::write(&p, &sw.fits).map_err(|e| Error::io(&p, e))?;
        sw.written.push(p);
    }
    Ok((sw.written, sw.fits))
}

impl Sweep<'_> {
    /// Time, speed-up and efficiency against threads, one line a configuration.
    fn thread_charts(&mut self, input: &str, by: &BTreeMap<String, Vec<&Row>>) -> Result<()> {
        let count = Extras {
            x_axis: XAxis::Count,
            ..Extras::default()
        };
        let series = |y: &dyn Fn(&Row) -> f64| -> Vec<Series> {
            by.iter()
                .map(|(k, v)| {
                    (
                        k.clone(),
                        v.iter().map(|r| (f(r, "threads"), y(r))).collect(),
                    )
                })
                .collect()
        };
        let p = self.out.join(format!("time_vs_threads_{input}.png"));
        time_chart(
            &p,
            &format!("{input}: time against threads"),
            series(&|r| f(r, "wall_median_s")),
            &count,
        )?;
        self.written.push(p);
        let p = self.out.join(format!("speedup_{input}.png"));
        super::speedup_chart(
            &p,
            &format!("{input}: speed-up against threads"),
            "speed-up over 1 thread",
            &series(&|r| f(r, "speedup")),
            &count,
        )?;
        self.written.push(p);
        let p = self.out.join(format!("efficiency_{input}.png"));
        line_chart(
            &p,
            &format!("{input}: parallel efficiency"),
            "threads",
            "speed-up / threads",
            &series(&|r| f(r, "efficiency")),
            false,
            false,
            false,
            &Extras {
                level: Some(1.0),
                // Efficiency falls from 1 as threads grow: the lower left is empty.
                legend: Some(SeriesLabelPosition::LowerLeft),
                ..count.clone()
            },
        )?;
        self.written.push(p);
        Ok(())
    }

    /// The Amdahl / Karp-Flatt fit of each configuration, on the thread counts the machine
    /// has cores for.
    fn fit(&mut self, input: &str, by: &BTreeMap<String, Vec<&Row>>) {
        let hw = self.hw;
        let threads = |r: &Row| f(r, "threads") as usize;
        for (k, v) in by {
            let within: Vec<&Row> = v.iter().copied().filter(|r| threads(r) <= hw).collect();
            let pts: Vec<(usize, f64)> = within
                .iter()
                .map(|r| (threads(r), f(r, "speedup")))
                .collect();
            let best = pts.iter().map(|p| p.1).fold(0.0, f64::max);
            if pts.len() > 1 && best <= 1.0 {
                // No thread count beat one thread: Amdahl's serial fraction is 1 and its
                // "predictions" would be 1.00 everywhere, which reads as a finding.
                self.fits.push_str(&format!(
                    "{input} / {k}: no speed-up on 1..{hw} threads (the best is {best:.2}x \
                     its one-thread time), so no Amdahl fit or prediction\n"
                ));
            } else if let Some(fit) = Fit::new(&pts) {
                let kf: Vec<String> = fit
                    .karp_flatt
                    .iter()
                    .map(|(p, e)| format!("e({p}) = {e:.3}"))
                    .collect();
                self.fits.push_str(&format!(
                    "{input} / {k}: Amdahl serial fraction {:.3} (fitted on 1..{hw} threads \
                     measured here); Karp-Flatt e(p): {}; {}\n",
                    fit.serial,
                    kf.join(", "),
                    prediction(&fit, &within)
                ));
            }
        }
    }

    /// Latency percentile curves of the resolve phase, one per pinned configuration and
    /// thread count, from the median runs' statistics.
    fn latency(&mut self, input: &str, mine: &[&Row]) -> Result<()> {
        let mut curves: Vec<Series> = Vec::new();
        for r in mine.iter().filter(|r| is_pinned(&r["engine"])) {
            let Ok(text) = std::fs::read_to_string(self.dir.join("runs").join(&r["json"])) else {
                continue;
            };
            let Ok(doc) = serde_json::from_str::<serde_json::Value>(&text) else {
                continue;
            };
            let busy = &doc["phases"]["resolve"]["busy"];
            let Some(curve) = busy["curve"].as_array() else {
                continue;
            };
            let count = busy["count"].as_f64().unwrap_or(0.0);
            // x: "nines" of the percentile, so the tail is readable. A percentile p stands on
            // the sample only while one value at least lies past it, (1 - p/100) count >= 1:
            // 30 steps reach p96.7, not p99.99, and a curve drawn further would be flat.
            let pts = curve
                .iter()
                .filter_map(|q| Some((q[0].as_f64()?, q[1].as_f64()?)))
                .filter(|(p, us)| *p < 100.0 && *us > 0.0)
                .filter(|(p, _)| (1.0 - p / 100.0) * count >= 1.0 - 1e-9)
                .map(|(p, us)| (-(1.0 - p / 100.0).log10(), us / 1e6))
                .collect();
            curves.push((
                format!(
                    "{} T={} ({count} samples)",
                    self.varies.key(r),
                    r["threads"]
                ),
                pts,
            ));
        }
        if curves.is_empty() {
            return Ok(());
        }
        let p = self.out.join(format!("latency_{input}.png"));
        let unit = in_time_unit(&mut curves);
        line_chart(
            &p,
            &format!("{input}: resolve time per step and worker, by percentile"),
            "percentile (the tail to the right; a curve ends where its samples do)",
            &format!("resolve time per step, {unit}"),
            &curves,
            false,
            false,
            true,
            &Extras {
                x_axis: XAxis::Nines,
                // The curves rise from the left and level off: the lower right is empty.
                legend: Some(SeriesLabelPosition::LowerRight),
                ..Extras::default()
            },
        )?;
        self.written.push(p);
        Ok(())
    }

    /// The phases of a step, stacked, every pinned configuration of this input.
    fn phases(&mut self, input: &str, mine: &[&Row]) -> Result<()> {
        // Every phase but the observer's bookkeeping.
        let phases: Vec<&str> = collide::engine::stats::PHASE_NAMES
            .iter()
            .copied()
            .filter(|p| *p != "observe")
            .collect();
        let mut bars: Vec<(String, Vec<(String, f64)>)> = mine
            .iter()
            .filter(|r| is_pinned(&r["engine"]))
            .map(|r| {
                (
                    format!("{} T={}", self.varies.key(r), r["threads"]),
                    phases
                        .iter()
                        .map(|p| (p.to_string(), f(r, &format!("{p}_p50_us")) / 1e6))
                        .collect(),
                )
            })
            .collect();
        if bars.is_empty() {
            return Ok(());
        }
        let p = self.out.join(format!("phases_{input}.png"));
        let unit = bars_in_time_unit(&mut bars);
        stacked_bars(
            &p,
            &format!("{input}: per-phase time per step (p50 of one worker)"),
            &format!("{unit} per step"),
            unit,
            &bars,
        )?;
        self.written.push(p);
        Ok(())
    }

    /// Every configuration at its fastest thread count (named on its bar), by input: the
    /// comparison of engines and strategies each at its best.
    fn comparison(&mut self) -> Result<()> {
        let mut best: BTreeMap<(String, String), &Row> = BTreeMap::new();
        for r in self.rows {
            let k = (r["input"].clone(), self.varies.key(r));
            let better = best
                .get(&k)
                .is_none_or(|b| f(r, "wall_median_s") < f(b, "wall_median_s"));
            if better {
                best.insert(k, r);
            }
        }
        let mut cmp: Vec<(String, Vec<(String, f64)>)> = best
            .iter()
            .map(|((input, key), r)| {
                (
                    format!("{input}: {key} T={}", r["threads"]),
                    vec![("wall time".to_string(), f(r, "wall_median_s"))],
                )
            })
            .collect();
        if cmp.len() < 2 {
            return Ok(());
        }
        let unit = bars_in_time_unit(&mut cmp);
        let p = self.out.join("comparison.png");
        stacked_bars(
            &p,
            "median wall time by input and configuration, each at its fastest thread count",
            &format!("wall time, {unit}"),
            unit,
            &cmp,
        )?;
        self.written.push(p);
        Ok(())
    }

    /// Time against N, one line a configuration and density, at the largest thread count.
    fn time_vs_n(&mut self) -> Result<()> {
        let tmax = self
            .rows
            .iter()
            .map(|r| f(r, "threads") as usize)
            .max()
            .unwrap_or(1);
        let mut size: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
        for r in self
            .rows
            .iter()
            .filter(|r| f(r, "threads") as usize == tmax && is_pinned(&r["engine"]))
        {
            size.entry(format!(
                "{} density {:.1}",
                self.varies.key(r),
                f(r, "density")
            ))
            .or_default()
            .push((f(r, "n"), f(r, "wall_median_s")));
        }
        let mut size: Vec<Series> = size
            .into_iter()
            .map(|(k, mut v)| {
                v.sort_by(|a, b| a.0.total_cmp(&b.0));
                (k, v)
            })
            .filter(|s| s.1.len() > 1)
            .collect();
        if size.is_empty() {
            return Ok(());
        }
        let p = self.out.join("time_vs_n.png");
        let unit = in_time_unit(&mut size);
        line_chart(
            &p,
            &format!("time against N, by density ({tmax} threads)"),
            "discs",
            &format!("wall time, {unit}"),
            &size,
            false,
            true,
            true,
            &Extras::default(),
        )?;
        self.written.push(p);
        Ok(())
    }
}

/// Amdahl's prediction past the thread counts measured, with its range, or why there is none.
/// The range takes in two standard errors of the fit and the spread of the repetitions (the
/// fits of the slowest and the fastest speed-ups the runs allow); it reaches at most four
/// times the most threads measured.
fn prediction(fit: &Fit, rows: &[&Row]) -> String {
    let threads = |r: &Row| f(r, "threads") as usize;
    let above = rows.iter().filter(|r| threads(r) > 1).count();
    let Some(err) = fit.serial_err.filter(|_| above >= 2) else {
        let counts = match above {
            0 => "no thread count".to_string(),
            1 => "one thread count".to_string(),
            n => format!("{n} thread counts"),
        };
        return format!(
            "no prediction: {counts} above one measured here, and a fit needs two to carry \
             an error"
        );
    };
    let Some(one) = rows.iter().find(|r| threads(r) == 1) else {
        return "no prediction: no one-thread run of this configuration to bound it".into();
    };
    let bound = |t1: &str, tp: &str| {
        let pts: Vec<(usize, f64)> = rows
            .iter()
            .map(|r| (threads(r), f(one, t1) / f(r, tp)))
            .collect();
        Fit::new(&pts).map(|x| x.serial)
    };
    let (Some(slow), Some(fast)) = (
        bound("wall_min_s", "wall_max_s"),
        bound("wall_max_s", "wall_min_s"),
    ) else {
        return "no prediction: the repetitions' times do not bound a fit".into();
    };
    let lo = (fit.serial - 2.0 * err).min(fast).max(0.0);
    let hi = (fit.serial + 2.0 * err).max(slow).min(1.0);
    let most = rows.iter().map(|r| threads(r)).max().unwrap_or(1);
    let at: Vec<String> = [2, 4]
        .map(|m| m * most)
        .iter()
        .map(|&p| {
            let (a, b) = predicted_range(lo, hi, p);
            format!("{a:.2}-{b:.2}x on {p} cores")
        })
        .collect();
    format!(
        "PREDICTED (Amdahl, not measured; the range is two standard errors of the fit and the \
         repetitions' spread, serial fraction {lo:.3}-{hi:.3}): {}",
        at.join(", ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A row of a series at `t` threads: its median, fastest and slowest times.
    fn row(t: usize, med: f64, lo: f64, hi: f64) -> Row {
        [
            ("threads", t.to_string()),
            ("wall_median_s", med.to_string()),
            ("wall_min_s", lo.to_string()),
            ("wall_max_s", hi.to_string()),
            ("speedup", (1.0 / med).to_string()),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
    }

    fn fitted(rows: &[Row]) -> (Fit, String) {
        let refs: Vec<&Row> = rows.iter().collect();
        let pts: Vec<(usize, f64)> = rows
            .iter()
            .map(|r| (f(r, "threads") as usize, f(r, "speedup")))
            .collect();
        let fit = Fit::new(&pts).unwrap();
        let said = prediction(&fit, &refs);
        (fit, said)
    }

    #[test]
    fn a_prediction_needs_two_thread_counts_and_carries_a_range() {
        // One count above one thread: a line through the origin meets it exactly.
        let (_, said) = fitted(&[row(1, 1.0, 0.98, 1.02), row(2, 0.55, 0.54, 0.57)]);
        assert!(
            said.starts_with("no prediction: one thread count"),
            "{said}"
        );
        // Four counts: a range at 8 and 16 cores that holds the median fit's prediction and
        // widens with the repetitions' spread.
        let tight = [
            row(1, 1.0, 0.99, 1.01),
            row(2, 0.55, 0.545, 0.555),
            row(3, 0.40, 0.395, 0.405),
            row(4, 0.33, 0.325, 0.335),
        ];
        let (fit, said) = fitted(&tight);
        assert!(
            said.contains("x on 8 cores") && said.contains("x on 16 cores"),
            "{said}"
        );
        let range = |said: &str| -> (f64, f64) {
            let at = said.find("x on 16 cores").unwrap();
            let head = &said[..at];
            let span = head
                .rsplit(": ")
                .next()
                .unwrap()
                .rsplit(", ")
                .next()
                .unwrap();
            let (a, b) = span.split_once('-').unwrap();
            (a.parse().unwrap(), b.parse().unwrap())
        };
        let (a, b) = range(&said);
        assert!(a <= fit.predict(16) && fit.predict(16) <= b, "{said}");
        let loose: Vec<Row> = tight
            .iter()
            .map(|r| {
                let m = f(r, "wall_median_s");
                row(f(r, "threads") as usize, m, m * 0.8, m * 1.2)
            })
            .collect();
        let (_, wide) = fitted(&loose);
        let (c, d) = range(&wide);
        assert!(d - c > b - a, "{said} / {wide}");
        // No one-thread run to bound it.
        let (_, said) = fitted(&tight[1..]);
        assert!(said.contains("no one-thread run"), "{said}");
    }
}
