//! Line charts: one line a series, with the options of a trade-off chart (labels, error bars,
//! the Pareto front), an ideal, and plain, count, percentile or log axes.

use super::axes::{Keyed, XAxis, x_keys, x_tick};
use super::{Series, font, pareto_front, plot_err, series_colours, tick};
use collide::error::Result;
use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::path::Path;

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
    /// Points alone, no line joining a series' points (a scatter of cases, not a curve).
    pub points: bool,
}

/// The extent of the data (error bars included, so that every bar lies inside the axes) and
/// the ranges of the axes around it.
struct Frame {
    x0: f64,
    x1: f64,
    logx: bool,
    logy: bool,
    xa: f64,
    xb: f64,
    ya: f64,
    yb: f64,
}

/// The frame of a chart of `series`, or None when no point is finite.
fn frame(series: &[Series], ideal: bool, logx: bool, logy: bool, extras: &Extras) -> Option<Frame> {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (i, s) in series.iter().enumerate() {
        let errs = extras.yerr.as_ref().and_then(|e| e.get(i));
        for (k, &(x, y)) in s.1.iter().enumerate() {
            if !(x.is_finite() && y.is_finite()) {
                continue;
            }
            let e = errs
                .and_then(|e| e.get(k))
                .copied()
                .filter(|e| e.is_finite() && *e > 0.0)
                .unwrap_or(0.0);
            x0 = x0.min(x);
            x1 = x1.max(x);
            // A bar reaching below zero on a log axis is clipped at the axis' floor instead.
            y0 = y0.min(if y - e > 0.0 || !logy { y - e } else { y });
            y1 = y1.max(y + e);
        }
    }
    if !x0.is_finite() {
        return None;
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
    Some(Frame {
        x0,
        x1,
        logx,
        logy,
        xa,
        xb,
        ya,
        yb,
    })
}

/// What [`draw_on`] draws.
struct Spec<'a> {
    xdesc: &'a str,
    ydesc: &'a str,
    series: &'a [Series],
    ideal: bool,
    extras: &'a Extras,
    frame: &'a Frame,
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
    let Some(fr) = frame(series, ideal, logx, logy, extras) else {
        return Ok(());
    };
    let root = BitMapBackend::new(path, (960, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let mut b = ChartBuilder::on(&root);
    b.caption(title, ("sans-serif", 22))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(72);
    let spec = Spec {
        xdesc,
        ydesc,
        series,
        ideal,
        extras,
        frame: &fr,
    };
    let xs: Vec<f64> = series
        .iter()
        .flat_map(|s| s.1.iter().map(|p| p.0))
        .filter(|x| x.is_finite())
        .collect();
    let keys = x_keys(extras.x_axis, fr.x0, fr.x1, &xs).filter(|_| !fr.logx);
    let (x, y) = (fr.xa..fr.xb, fr.ya..fr.yb);
    let keyed = |keys| Keyed::linear(x.clone(), keys);
    let err = plot_err;
    match (keys, fr.logx, fr.logy) {
        (Some(k), _, false) => draw_on(b.build_cartesian_2d(keyed(k), y).map_err(err)?, &spec),
        (Some(k), _, true) => {
            let ly = Keyed::log(y.start, y.end);
            draw_on(b.build_cartesian_2d(keyed(k), ly).map_err(err)?, &spec)
        }
        (None, false, false) => draw_on(b.build_cartesian_2d(x, y).map_err(err)?, &spec),
        (None, true, false) => {
            let lx = Keyed::log(x.start, x.end);
            draw_on(b.build_cartesian_2d(lx, y).map_err(err)?, &spec)
        }
        (None, false, true) => {
            let ly = Keyed::log(y.start, y.end);
            draw_on(b.build_cartesian_2d(x, ly).map_err(err)?, &spec)
        }
        (None, true, true) => {
            let (lx, ly) = (Keyed::log(x.start, x.end), Keyed::log(y.start, y.end));
            draw_on(b.build_cartesian_2d(lx, ly).map_err(err)?, &spec)
        }
    }?;
    root.present().map_err(plot_err)
}

/// The chart's axes: plotters' own (`RangedCoordf64`), keyed counts, or 1-2-5 logs.
trait Axis: Ranged<ValueType = f64> + ValueFormatter<f64> {}
impl Axis for RangedCoordf64 {}
impl Axis for Keyed {}

type Chart<'a, X, Y> = ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>;

/// Whether `v` is one of `keys` (a tick to label).
fn among(keys: &[f64], v: f64) -> bool {
    keys.iter().any(|k| (k - v).abs() <= 1e-9 * k.abs())
}

/// Draw the mesh, the lines, points, error bars, labels, front and legend of `s` on `chart`.
fn draw_on<X: Axis, Y: Axis>(mut chart: Chart<'_, X, Y>, s: &Spec<'_>) -> Result<()> {
    let fr = s.frame;
    let (w, h) = chart.plotting_area().dim_in_pixel();
    // The ticks of a log axis that get a label: decades first, then 2s and 5s with room.
    let xl = Keyed::log(fr.xa, fr.xb).labelled(w as f64, 56.0);
    let yl = Keyed::log(fr.ya, fr.yb).labelled(h as f64, 22.0);
    let x_label = |v: &f64| {
        if fr.logx && !among(&xl, *v) {
            String::new()
        } else {
            x_tick(s.extras.x_axis, *v)
        }
    };
    let y_label = |v: &f64| {
        if fr.logy && !among(&yl, *v) {
            String::new()
        } else {
            tick(*v)
        }
    };
    chart
        .configure_mesh()
        .x_desc(s.xdesc)
        .y_desc(s.ydesc)
        .x_label_formatter(&x_label)
        .y_label_formatter(&y_label)
        .x_labels(if fr.logx { 5 } else { 12 })
        .y_labels(10)
        // Grid lines at the labelled ticks only: the light ones between made dense bands.
        .light_line_style(TRANSPARENT)
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(plot_err)?;
    // The ideal: y = x on a speed-up chart, a level on an efficiency chart.
    let (x0, x1) = (fr.x0, fr.x1);
    let diagonal = s.ideal.then_some([(x0, x0), (x1, x1)]);
    let level = s.extras.level.map(|l| [(x0, l), (x1, l)]);
    for line in diagonal.into_iter().chain(level) {
        chart
            .draw_series(LineSeries::new(line, BLACK.mix(0.5).stroke_width(1)))
            .map_err(plot_err)?
            .label("ideal")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.mix(0.5)));
    }
    let mut labels = Labels::new(&chart, s.series);
    let names: Vec<String> = s.series.iter().map(|x| x.0.clone()).collect();
    let colours = series_colours(&names);
    for (i, (name, p)) in s.series.iter().enumerate() {
        let c = colours[i];
        if s.extras.points {
            chart
                .draw_series(p.iter().map(|&q| Circle::new(q, 4, c.filled())))
                .map_err(plot_err)?
                .label(name.as_str())
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()));
        } else {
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
        }
        if let Some(errs) = s.extras.yerr.as_ref().and_then(|e| e.get(i)) {
            // Clipped at the axis' floor, so a bar longer than its value still shows on a
            // log axis.
            let floor = fr.ya;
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
        if let Some(texts) = s.extras.labels.as_ref().and_then(|l| l.get(i)) {
            let placed = labels.place(&chart, p, texts);
            chart
                .draw_series(placed.into_iter().map(|(q, t, off)| {
                    EmptyElement::at(q)
                        + Text::new(t, off, ("sans-serif", 11).into_font().color(&c))
                }))
                .map_err(plot_err)?;
        }
    }
    if labels.dropped > 0 {
        // In the lower right corner of the plot, where trade-off charts have no points.
        let note = match labels.dropped {
            1 => "1 point label left out where it would overlap".to_string(),
            k => format!("{k} point labels left out where they would overlap"),
        };
        let font = ("sans-serif", 12).into_font().color(&BLACK.mix(0.6));
        chart
            .draw_series(std::iter::once(
                EmptyElement::at((fr.xb, fr.ya)) + Text::new(note, (-330, -18), font),
            ))
            .map_err(plot_err)?;
    }
    if s.extras.front {
        let all: Vec<(f64, f64)> = s.series.iter().flat_map(|s| s.1.iter().copied()).collect();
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
        // A trade-off chart's good corner is the lower left and its points run from the upper
        // left to the lower right: the upper right is empty.
        .position(s.extras.legend.clone().unwrap_or(if s.extras.front {
            SeriesLabelPosition::UpperRight
        } else {
            SeriesLabelPosition::UpperLeft
        }))
        .draw()
        .map_err(plot_err)
}

/// A label placed: its point, its text and its offset in pixels from the point.
type Placed = ((f64, f64), String, (i32, i32));

/// Point labels placed so that none overlaps another or a point: each tries a few spots
/// around its point and is left out (and counted) where none is free.
struct Labels {
    /// Pixel boxes taken: every point, and the labels placed so far.
    taken: Vec<[i32; 4]>,
    /// The plotting area's pixel box.
    area: [i32; 4],
    /// Labels left out.
    dropped: usize,
}

impl Labels {
    fn new<X: Axis, Y: Axis>(chart: &Chart<'_, X, Y>, series: &[Series]) -> Self {
        let (xr, yr) = chart.plotting_area().get_pixel_range();
        let taken = series
            .iter()
            .flat_map(|s| s.1.iter())
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .map(|q| {
                let (x, y) = chart.backend_coord(q);
                [x - 4, y - 4, x + 4, y + 4]
            })
            .collect();
        Labels {
            taken,
            area: [xr.start, yr.start, xr.end, yr.end],
            dropped: 0,
        }
    }

    /// Where each of `texts` goes beside its point of `pts`: (point, text, pixel offset).
    fn place<X: Axis, Y: Axis>(
        &mut self,
        chart: &Chart<'_, X, Y>,
        pts: &[(f64, f64)],
        texts: &[String],
    ) -> Vec<Placed> {
        let mut out = Vec::new();
        for (&q, t) in pts.iter().zip(texts) {
            if !(q.0.is_finite() && q.1.is_finite()) {
                continue;
            }
            let (x, y) = chart.backend_coord(&q);
            // About 6.2 pixels a character at 11 pixels of DejaVu Sans.
            let (w, h) = ((t.chars().count() as f64 * 6.2).ceil() as i32 + 2, 13);
            let spots = [
                (5, -14),
                (5, 2),
                (-w - 5, -14),
                (-w - 5, 2),
                (-w / 2, -19),
                (-w / 2, 6),
                (8, -27),
                (-w - 8, -27),
                (8, 15),
                (-w - 8, 15),
            ];
            let free = |r: &[i32; 4]| {
                r[0] >= self.area[0]
                    && r[1] >= self.area[1]
                    && r[2] <= self.area[2]
                    && r[3] <= self.area[3]
                    && self
                        .taken
                        .iter()
                        .all(|o| r[2] <= o[0] || o[2] <= r[0] || r[3] <= o[1] || o[3] <= r[1])
            };
            let spot = spots
                .iter()
                .map(|&(dx, dy)| ((dx, dy), [x + dx, y + dy, x + dx + w, y + dy + h]))
                .find(|(_, r)| free(r));
            match spot {
                Some((off, r)) => {
                    self.taken.push(r);
                    out.push((q, t.clone(), off));
                }
                None => self.dropped += 1,
            }
        }
        out
    }
}
