//! Charts drawn from a sweep's `summary.csv` (and the per-configuration statistics beside it),
//! rendered to PNG by `plotters` with an embedded font, so they look the same everywhere.

use super::fit::Fit;
use crate::error::{Error, Result};
use plotters::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One row of `summary.csv`, by column name.
pub type Row = BTreeMap<String, String>;

/// Read a CSV written by the sweep (no quoting: the sweep writes no commas inside fields).
pub fn read_csv(path: &Path) -> Result<Vec<Row>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut lines = text.lines();
    let head: Vec<&str> = lines
        .next()
        .ok_or_else(|| Error::parse(path, 1, "empty CSV"))?
        .split(',')
        .collect();
    let mut rows = Vec::new();
    for (i, l) in lines.enumerate() {
        let f: Vec<&str> = l.split(',').collect();
        if f.len() != head.len() {
            return Err(Error::parse(
                path,
                i + 2,
                format!("{} fields, the header has {}", f.len(), head.len()),
            ));
        }
        rows.push(
            head.iter()
                .zip(f)
                .map(|(h, v)| (h.to_string(), v.to_string()))
                .collect(),
        );
    }
    Ok(rows)
}

fn f(r: &Row, k: &str) -> f64 {
    r.get(k).and_then(|v| v.parse().ok()).unwrap_or(f64::NAN)
}

fn plot_err(e: impl std::fmt::Display) -> Error {
    Error::Usage(format!("drawing a chart failed: {e}"))
}

/// Make the embedded font available to every chart and picture.
pub fn font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../../assets/DejaVuSans.ttf");
        // The font is part of the binary, so this cannot fail at run time in practice.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, bytes);
    });
}

/// A tick label with as many digits as its size needs, and no trailing zeros (5, 2.5, 250).
fn tick(v: f64) -> String {
    let a = v.abs();
    let trim = |t: String| {
        if t.contains('.') {
            t.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            t
        }
    };
    if a >= 1000.0 || a == 0.0 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        trim(format!("{v:.1}"))
    } else if a >= 0.1 {
        trim(format!("{v:.2}"))
    } else if a >= 1e-4 {
        // Plain decimals to two significant digits (0.09, 0.0035), not 9.00e-2.
        let d = (-a.log10()).ceil() as usize + 1;
        trim(format!("{v:.d$}"))
    } else {
        format!("{v:.1e}")
    }
}

/// Ten colours that stay apart on white and for most colour-blind readers (matplotlib's
/// "tab10"); a chart with more series cycles through them.
pub fn colour(i: usize) -> RGBAColor {
    const TAB10: [(u8, u8, u8); 10] = [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
    ];
    let (r, g, b) = TAB10[i % TAB10.len()];
    RGBColor(r, g, b).to_rgba()
}

/// A series: a label and its points.
pub type Series = (String, Vec<(f64, f64)>);

/// What a chart of measured trade-offs adds to plain lines.
#[derive(Clone, Debug, Default)]
pub struct Extras {
    /// A label beside each point, per series in the order of its points (a knob's value, so
    /// that points crowded into one corner can still be told apart).
    pub labels: Option<Vec<Vec<String>>>,
    /// Draw the Pareto front over all points: those no other point beats on both x and y
    /// (lower is better on both axes).
    pub front: bool,
    /// An error bar on each point's y (plus and minus this), per series in point order.
    pub yerr: Option<Vec<Vec<f64>>>,
    /// What the x axis counts, which decides its ticks.
    pub x_axis: XAxis,
    /// A horizontal line labelled "ideal" at this y (parallel efficiency 1).
    pub level: Option<f64>,
    /// Where the legend goes (None: upper left, or upper right for a trade-off chart).
    pub legend: Option<SeriesLabelPosition>,
}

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

/// A linear axis with ticks exactly at `keys` (plotters' own `with_key_points` keeps its
/// float axis's formatting rules, which accept no formatter of ours).
struct Keyed {
    range: std::ops::Range<f64>,
    keys: Vec<f64>,
}

impl plotters::coord::ranged1d::Ranged for Keyed {
    type ValueType = f64;
    type FormatOption = plotters::coord::ranged1d::DefaultFormatting;

    fn range(&self) -> std::ops::Range<f64> {
        self.range.clone()
    }

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let span = self.range.end - self.range.start;
        let t = if span > 0.0 {
            (v - self.range.start) / span
        } else {
            0.5
        };
        limit.0 + (t * (limit.1 - limit.0) as f64).round() as i32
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
fn x_keys(kind: XAxis, x0: f64, x1: f64, xs: &[f64]) -> Option<Vec<f64>> {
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
fn x_tick(kind: XAxis, v: f64) -> String {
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

/// Times in seconds shown in the unit that gives plain numbers for the largest, `max_s`:
/// the factor to multiply by and the unit's name.
pub fn time_unit(max_s: f64) -> (f64, &'static str) {
    if max_s >= 1.0 || max_s.is_nan() {
        (1.0, "s")
    } else if max_s >= 1e-3 {
        (1e3, "ms")
    } else {
        (1e6, "µs")
    }
}

/// `series` with every y (in seconds) in the unit [`time_unit`] picks for the largest; the
/// unit's name.
pub fn in_time_unit(series: &mut [Series]) -> &'static str {
    let max = series
        .iter()
        .flat_map(|s| s.1.iter().map(|p| p.1))
        .filter(|y| y.is_finite())
        .fold(0.0, f64::max);
    let (k, unit) = time_unit(max);
    for p in series.iter_mut().flat_map(|s| s.1.iter_mut()) {
        p.1 *= k;
    }
    unit
}

/// `bars` (values in seconds) in the unit [`time_unit`] picks for the longest bar; the unit's
/// name.
fn bars_in_time_unit(bars: &mut [(String, Vec<(String, f64)>)]) -> &'static str {
    let longest = bars
        .iter()
        .map(|b| b.1.iter().map(|s| s.1.max(0.0)).sum::<f64>())
        .fold(0.0, f64::max);
    let (k, unit) = time_unit(longest);
    for v in bars.iter_mut().flat_map(|b| b.1.iter_mut()) {
        v.1 *= k;
    }
    unit
}

/// The points of `pts` on the Pareto front (lower x and lower y are better), by x.
pub fn pareto_front(pts: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut v: Vec<(f64, f64)> = pts
        .iter()
        .copied()
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut front: Vec<(f64, f64)> = Vec::new();
    for p in v {
        if front.last().is_none_or(|q| p.1 < q.1) {
            front.push(p);
        }
    }
    front
}

/// A line chart of `series`, optionally with the line `y = x` (ideal speed-up), log axes, and
/// the [`Extras`] of a trade-off chart.
#[allow(clippy::too_many_arguments)]
pub fn line_chart(
    path: &Path,
    title: &str,
    xdesc: &str,
    ydesc: &str,
    series: &[Series],
    ideal: bool,
    logx: bool,
    logy: bool,
    extras: &Extras,
) -> Result<()> {
    font();
    let pts = series
        .iter()
        .flat_map(|s| s.1.iter())
        .filter(|p| p.0.is_finite() && p.1.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !x0.is_finite() {
        return Ok(());
    }
    if ideal {
        y0 = y0.min(1.0);
        y1 = y1.max(x1);
    }
    if let Some(l) = extras.level {
        y1 = y1.max(l);
    }
    // A log axis over less than a decade has no labelled ticks; such data reads better linear.
    let logx = logx && x0 > 0.0 && x1 / x0 >= 10.0;
    let logy = logy && y0 > 0.0 && y1 / y0 >= 10.0;
    if !logy {
        y0 = y0.min(0.0);
    }
    let pad = |a: f64, b: f64| {
        if b > a {
            (b - a) * 0.05
        } else {
            a.abs().max(1.0) * 0.1
        }
    };
    let (px, py) = (pad(x0, x1), pad(y0, y1));
    let root = BitMapBackend::new(path, (960, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let mut b = ChartBuilder::on(&root);
    b.caption(title, ("sans-serif", 22))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(72);
    let (xa, xb) = if logx {
        (x0 / 1.2, x1 * 1.2)
    } else {
        (x0 - px, x1 + px)
    };
    let (ya, yb) = if logy {
        (y0 / 1.3, y1 * 1.3)
    } else {
        (y0, y1 + py)
    };
    macro_rules! draw {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc(xdesc)
                .y_desc(ydesc)
                .x_label_formatter(&|v| x_tick(extras.x_axis, *v))
                .y_label_formatter(&|v| tick(*v))
                // A log axis labels every mantissa when allowed many labels: they overlap.
                .x_labels(if logx { 5 } else { 12 })
                .y_labels(10)
                .label_style(("sans-serif", 14))
                .draw()
                .map_err(plot_err)?;
            // The ideal: y = x on a speed-up chart, a level on an efficiency chart.
            let diagonal = ideal.then_some([(x0, x0), (x1, x1)]);
            let level = extras.level.map(|l| [(x0, l), (x1, l)]);
            for line in diagonal.into_iter().chain(level) {
                chart
                    .draw_series(LineSeries::new(line, BLACK.mix(0.5).stroke_width(1)))
                    .map_err(plot_err)?
                    .label("ideal")
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.mix(0.5)));
            }
            for (i, (name, p)) in series.iter().enumerate() {
                let c = colour(i);
                chart
                    .draw_series(LineSeries::new(p.iter().copied(), c.stroke_width(2)))
                    .map_err(plot_err)?
                    .label(name.as_str())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                    });
                chart
                    .draw_series(p.iter().map(|&q| Circle::new(q, 3, c.filled())))
                    .map_err(plot_err)?;
                if let Some(errs) = extras.yerr.as_ref().and_then(|e| e.get(i)) {
                    // Clipped at the axis' floor, so a bar longer than its value still shows
                    // on a log axis.
                    let floor = ya;
                    chart
                        .draw_series(
                            p.iter()
                                .zip(errs)
                                .filter(|(_, e)| e.is_finite() && **e > 0.0)
                                .map(|(&(x, y), &e)| {
                                    PathElement::new(
                                        vec![(x, (y - e).max(floor)), (x, y + e)],
                                        c.stroke_width(1),
                                    )
                                }),
                        )
                        .map_err(plot_err)?;
                }
                if let Some(labels) = extras.labels.as_ref().and_then(|l| l.get(i)) {
                    chart
                        .draw_series(p.iter().zip(labels).map(|(&q, t)| {
                            EmptyElement::at(q)
                                + Text::new(
                                    t.clone(),
                                    (5, -14),
                                    ("sans-serif", 11).into_font().color(&c),
                                )
                        }))
                        .map_err(plot_err)?;
                }
            }
            if extras.front {
                let all: Vec<(f64, f64)> =
                    series.iter().flat_map(|s| s.1.iter().copied()).collect();
                chart
                    .draw_series(LineSeries::new(pareto_front(&all), BLACK.stroke_width(1)))
                    .map_err(plot_err)?
                    .label("Pareto front")
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                // A trade-off chart's good corner is the lower left and its points run from
                // the upper left to the lower right: the upper right is empty.
                .position(extras.legend.clone().unwrap_or(if extras.front {
                    SeriesLabelPosition::UpperRight
                } else {
                    SeriesLabelPosition::UpperLeft
                }))
                .draw()
                .map_err(plot_err)?;
        }};
    }
    let xs: Vec<f64> = series
        .iter()
        .flat_map(|s| s.1.iter().map(|p| p.0))
        .filter(|x| x.is_finite())
        .collect();
    let keys = x_keys(extras.x_axis, x0, x1, &xs).filter(|_| !logx);
    match (keys, logx, logy) {
        (Some(k), _, false) => draw!(
            b.build_cartesian_2d(
                Keyed {
                    range: xa..xb,
                    keys: k
                },
                ya..yb
            )
            .map_err(plot_err)?
        ),
        (Some(k), _, true) => draw!(
            b.build_cartesian_2d(
                Keyed {
                    range: xa..xb,
                    keys: k
                },
                (ya..yb).log_scale()
            )
            .map_err(plot_err)?
        ),
        (None, false, false) => draw!(b.build_cartesian_2d(xa..xb, ya..yb).map_err(plot_err)?),
        (None, true, false) => draw!(
            b.build_cartesian_2d((xa..xb).log_scale(), ya..yb)
                .map_err(plot_err)?
        ),
        (None, false, true) => draw!(
            b.build_cartesian_2d(xa..xb, (ya..yb).log_scale())
                .map_err(plot_err)?
        ),
        (None, true, true) => draw!(
            b.build_cartesian_2d((xa..xb).log_scale(), (ya..yb).log_scale())
                .map_err(plot_err)?
        ),
    }
    root.present().map_err(plot_err)
}

/// A horizontal bar chart, one bar per entry of `bars` (a label and its segments, name and
/// value), the segments stacked in order. With one segment a bar, each bar is labelled with
/// its value and `unit` and no legend is drawn; with several, a legend names the segments.
pub fn stacked_bars(
    path: &Path,
    title: &str,
    xdesc: &str,
    unit: &str,
    bars: &[(String, Vec<(String, f64)>)],
) -> Result<()> {
    font();
    if bars.is_empty() {
        return Ok(());
    }
    let total = bars
        .iter()
        .map(|b| b.1.iter().map(|s| s.1.max(0.0)).sum::<f64>())
        .fold(0.0, f64::max)
        .max(1e-9);
    let names: Vec<String> = bars[0].1.iter().map(|s| s.0.clone()).collect();
    let single = names.len() == 1;
    let n = bars.len();
    // Room for the legend's rows beside few bars.
    let legend_h = if single { 0 } else { 24 * names.len() as u32 };
    let h = (120 + 34 * n as u32).max(legend_h + 120).max(260);
    let root = BitMapBackend::new(path, (960, h)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    // The bars' end stays clear of the legend (several segments) or of the value labels.
    let xmax = total * if single { 1.18 } else { 1.35 };
    let centers: Vec<f64> = (0..n).map(|i| i as f64 + 0.5).collect();
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(16)
        .x_label_area_size(44)
        .y_label_area_size(300)
        .build_cartesian_2d(
            0.0..xmax,
            Keyed {
                range: 0.0..n as f64,
                keys: centers,
            },
        )
        .map_err(plot_err)?;
    let labels: Vec<String> = bars.iter().map(|b| b.0.clone()).collect();
    chart
        .configure_mesh()
        .x_desc(xdesc)
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| {
            labels
                .get((*v - 0.5).round().max(0.0) as usize)
                .cloned()
                .unwrap_or_default()
        })
        .label_style(("sans-serif", 13))
        .disable_y_mesh()
        .draw()
        .map_err(plot_err)?;
    // One bar a segment: bars of one configuration (the label after its "input: ") share a
    // colour across inputs.
    let key = |l: &str| l.split_once(": ").map_or(l, |x| x.1).to_string();
    let mut keys: Vec<String> = bars.iter().map(|b| key(&b.0)).collect();
    keys.sort();
    keys.dedup();
    let bar_colour: Vec<usize> = bars
        .iter()
        .map(|b| keys.binary_search(&key(&b.0)).unwrap_or(0))
        .collect();
    for (k, name) in names.iter().enumerate() {
        let colour = |i: usize| colour(if single { bar_colour[i] } else { k });
        let rects: Vec<Rectangle<(f64, f64)>> = bars
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let start: f64 = b.1[..k].iter().map(|s| s.1.max(0.0)).sum();
                let end = start + b.1.get(k).map_or(0.0, |s| s.1.max(0.0));
                // A gap between bars, so each reads as its own.
                let (y0, y1) = (i as f64 + 0.15, i as f64 + 0.85);
                Rectangle::new([(start, y0), (end, y1)], colour(i).filled())
            })
            .collect();
        let drawn = chart.draw_series(rects).map_err(plot_err)?;
        if !single {
            let c = colour(0);
            drawn
                .label(name.as_str())
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], c.filled()));
        }
    }
    if single {
        chart
            .draw_series(bars.iter().enumerate().map(|(i, b)| {
                let v = b.1[0].1;
                EmptyElement::at((v.max(0.0), i as f64 + 0.5))
                    + Text::new(
                        format!("{} {unit}", tick(v)),
                        (6, -7),
                        ("sans-serif", 13).into_font(),
                    )
            }))
            .map_err(plot_err)?;
    } else {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(plot_err)?;
    }
    root.present().map_err(plot_err)
}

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
                .filter(|r| r["engine"] != "reference")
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
        if r.get("ranks").is_some_and(|p| p != "1") || r["engine"] == "mpi" {
            k.push_str(&format!(
                " P={}",
                r.get("ranks").map_or("1", |p| p.as_str())
            ));
        }
        if r["engine"] != "reference" {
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

/// Draw every chart a sweep's summary supports into `out`; returns the files written and the
/// text of the Amdahl / Karp-Flatt fits.
pub fn plot_summary(summary: &Path, out: &Path) -> Result<(Vec<PathBuf>, String)> {
    let rows = read_csv(summary)?;
    let varies = Varies::of(&rows);
    let series_key = |r: &Row| varies.key(r);
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let dir = summary.parent().unwrap_or(Path::new("."));
    let mut written = Vec::new();
    let mut fits = String::new();
    let mut inputs: Vec<String> = rows.iter().map(|r| r["input"].clone()).collect();
    inputs.dedup();
    inputs.sort();
    inputs.dedup();
    let hw: usize = rows
        .first()
        .and_then(|r| r["hw_threads"].parse().ok())
        .unwrap_or(1);
    for input in &inputs {
        let mine: Vec<&Row> = rows
            .iter()
            .filter(|r| &r["input"] == input && r["engine"] != "reference")
            .collect();
        let mut by: BTreeMap<String, Vec<&Row>> = BTreeMap::new();
        for r in &mine {
            by.entry(series_key(r)).or_default().push(r);
        }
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
        let many_threads = by.values().any(|v| v.len() > 1);
        if many_threads {
            let p = out.join(format!("time_vs_threads_{input}.png"));
            let mut times = series(&|r| f(r, "wall_median_s"));
            let unit = in_time_unit(&mut times);
            line_chart(
                &p,
                &format!("{input}: time against threads"),
                "threads",
                &format!("wall time, {unit} (median)"),
                &times,
                false,
                false,
                false,
                &count,
            )?;
            written.push(p);
            let p = out.join(format!("speedup_{input}.png"));
            line_chart(
                &p,
                &format!("{input}: speed-up against threads"),
                "threads",
                "speed-up over 1 thread",
                &series(&|r| f(r, "speedup")),
                true,
                false,
                false,
                &count,
            )?;
            written.push(p);
            let p = out.join(format!("efficiency_{input}.png"));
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
            written.push(p);
            for (k, v) in &by {
                let pts: Vec<(usize, f64)> = v
                    .iter()
                    .filter(|r| f(r, "threads") as usize <= hw)
                    .map(|r| (f(r, "threads") as usize, f(r, "speedup")))
                    .collect();
                let best = pts.iter().map(|p| p.1).fold(0.0, f64::max);
                if pts.len() > 1 && best <= 1.0 {
                    // No thread count beat one thread: Amdahl's serial fraction is 1 and its
                    // "predictions" would be 1.00 everywhere, which reads as a finding.
                    fits.push_str(&format!(
                        "{input} / {k}: no speed-up on 1..{hw} threads (the best is {best:.2}x \
                         its one-thread time), so no Amdahl fit or prediction\n"
                    ));
                } else if let Some(fit) = Fit::new(&pts) {
                    fits.push_str(&format!(
                        "{input} / {k}: Amdahl serial fraction {:.3} (fitted on 1..{hw} threads measured here); Karp-Flatt e(p): {}; \
                         PREDICTED (Amdahl, not measured) speed-up on 8 / 16 / 20 cores: {:.2} / {:.2} / {:.2}\n",
                        fit.serial,
                        fit.karp_flatt.iter().map(|(p, e)| format!("e({p}) = {e:.3}")).collect::<Vec<_>>().join(", "),
                        fit.predict(8),
                        fit.predict(16),
                        fit.predict(20)
                    ));
                }
            }
            // Latency percentile curves of the resolve phase, one per thread count.
            let mut curves: Vec<Series> = Vec::new();
            for r in mine.iter().filter(|r| r["engine"] == "pinned") {
                let Ok(text) = std::fs::read_to_string(dir.join("runs").join(&r["json"])) else {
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
                curves.push((format!("{} T={}", series_key(r), r["threads"]), pts));
            }
            if !curves.is_empty() {
                let p = out.join(format!("latency_{input}.png"));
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
                        ..Extras::default()
                    },
                )?;
                written.push(p);
            }
        }
        // Per-phase breakdown, every configuration of this input.
        // Every phase but the observer's bookkeeping.
        let phases: Vec<&str> = crate::stats::PHASE_NAMES
            .iter()
            .copied()
            .filter(|p| *p != "observe")
            .collect();
        let bars: Vec<(String, Vec<(String, f64)>)> = mine
            .iter()
            .filter(|r| r["engine"] == "pinned")
            .map(|r| {
                (
                    format!("{} T={}", series_key(r), r["threads"]),
                    phases
                        .iter()
                        .map(|p| (p.to_string(), f(r, &format!("{p}_p50_us")) / 1e6))
                        .collect(),
                )
            })
            .collect();
        if !bars.is_empty() {
            let p = out.join(format!("phases_{input}.png"));
            let mut bars = bars;
            let unit = bars_in_time_unit(&mut bars);
            stacked_bars(
                &p,
                &format!("{input}: per-phase time per step (p50 of one worker)"),
                &format!("{unit} per step"),
                unit,
                &bars,
            )?;
            written.push(p);
        }
    }
    // Strategy and engine comparison: median time at the largest thread count measured.
    let tmax = rows
        .iter()
        .map(|r| f(r, "threads") as usize)
        .max()
        .unwrap_or(1);
    let cmp: Vec<(String, Vec<(String, f64)>)> = rows
        .iter()
        .filter(|r| f(r, "threads") as usize == tmax || r["engine"] == "reference")
        .map(|r| {
            (
                format!("{}: {} T={}", r["input"], series_key(r), r["threads"]),
                vec![("wall time".to_string(), f(r, "wall_median_s"))],
            )
        })
        .collect();
    if cmp.len() > 1 {
        let mut cmp = cmp;
        let unit = bars_in_time_unit(&mut cmp);
        let p = out.join("comparison.png");
        stacked_bars(
            &p,
            "median wall time by input and configuration",
            &format!("wall time, {unit}"),
            unit,
            &cmp,
        )?;
        written.push(p);
    }
    // Time against N and density, at the largest thread count.
    let mut size: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
    for r in rows
        .iter()
        .filter(|r| f(r, "threads") as usize == tmax && r["engine"] == "pinned")
    {
        size.entry(format!("{} density {:.1}", series_key(r), f(r, "density")))
            .or_default()
            .push((f(r, "n"), f(r, "wall_median_s")));
    }
    let size: Vec<Series> = size
        .into_iter()
        .map(|(k, mut v)| {
            v.sort_by(|a, b| a.0.total_cmp(&b.0));
            (k, v)
        })
        .filter(|s| s.1.len() > 1)
        .collect();
    if !size.is_empty() {
        let p = out.join("time_vs_n.png");
        let mut size = size;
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
        written.push(p);
    }
    if !fits.is_empty() {
        let p = out.join("fit.txt");
        std::fs::write(&p, &fits).map_err(|e| Error::io(&p, e))?;
        written.push(p);
    }
    Ok((written, fits))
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
    fn times_are_shown_in_the_unit_of_their_size_with_plain_numbers() {
        assert_eq!(time_unit(2.5), (1.0, "s"));
        assert_eq!(time_unit(0.02), (1e3, "ms"));
        assert_eq!(time_unit(4e-4), (1e6, "µs"));
        let mut s: Vec<Series> = vec![("a".into(), vec![(1.0, 0.005), (2.0, 0.02)])];
        assert_eq!(in_time_unit(&mut s), "ms");
        assert_eq!(s[0].1, vec![(1.0, 5.0), (2.0, 20.0)]);
        assert_eq!(tick(5.0), "5");
        assert_eq!(tick(2.5), "2.5");
        assert_eq!(tick(250.0), "250");
        assert_eq!(tick(0.005), "0.005");
    }
}
