//! Every chart a sweep's summary supports: time, speed-up and efficiency against threads, the
//! resolve phase's latency percentiles, the phases of a step, the comparison of
//! configurations, time against N; and the Amdahl / Karp-Flatt fits.

use super::axes::XAxis;
use super::{
    Extras, Row, Series, bars_in_time_unit, f, in_time_unit, line_chart, read_csv, stacked_bars,
    time_chart,
};
use crate::experiment::fit::Fit;
use crate::experiment::{is_pinned, one_thread, runs_ranks};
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
        let mut k = format!("{} {}", r["engine"], r["strategy"]);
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
        for (k, v) in by {
            let pts: Vec<(usize, f64)> = v
                .iter()
                .filter(|r| f(r, "threads") as usize <= hw)
                .map(|r| (f(r, "threads") as usize, f(r, "speedup")))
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
                     measured here); Karp-Flatt e(p): {}; PREDICTED (Amdahl, not measured) \
                     speed-up on 8 / 16 / 20 cores: {:.2} / {:.2} / {:.2}\n",
                    fit.serial,
                    kf.join(", "),
                    fit.predict(8),
                    fit.predict(16),
                    fit.predict(20)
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
            let Some(curve) = doc["phases"]["resolve"]["busy"]["curve"].as_array() else {
                continue;
            };
            // x: "nines" of the percentile, so the tail is readable.
            let pts = curve
                .iter()
                .filter_map(|q| Some((q[0].as_f64()?, q[1].as_f64()?)))
                .filter(|(p, us)| *p < 100.0 && *us > 0.0)
                .map(|(p, us)| (-(1.0 - p / 100.0).log10(), us / 1e6))
                .collect();
            curves.push((format!("{} T={}", self.varies.key(r), r["threads"]), pts));
        }
        if curves.is_empty() {
            return Ok(());
        }
        let p = self.out.join(format!("latency_{input}.png"));
        let unit = in_time_unit(&mut curves);
        line_chart(
            &p,
            &format!("{input}: resolve time per step and worker, by percentile"),
            "percentile (the tail to the right)",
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
