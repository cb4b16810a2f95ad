//! Charts drawn from a sweep's `summary.csv` (and the per-configuration statistics beside it),
//! rendered to PNG by `plotters` with an embedded font, so they look the same everywhere.
//! By kind of chart: `line.rs` (lines, trade-offs, percentiles), `bars.rs` (stacked and single
//! bars), `summary.rs` (every chart a sweep supports); `axes.rs` places the ticks.

mod axes;
mod bars;
mod line;
mod summary;

pub use axes::XAxis;
pub use bars::stacked_bars;
pub use line::{Extras, line_chart};
pub use summary::plot_summary;

use collide::error::{Error, Result};
use plotters::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;

/// One row of `summary.csv`, by column name.
pub type Row = BTreeMap<String, String>;

/// Read a CSV with a header row (the sweep's, or any other: fields may be quoted, as the
/// `csv` crate reads them). A row with more or fewer fields than the header is an error that
/// names its line.
pub fn read_csv(path: &Path) -> Result<Vec<Row>> {
    let mut reader = csv::ReaderBuilder::new()
        .from_path(path)
        .map_err(|e| csv_error(path, e))?;
    let head: Vec<String> = reader
        .headers()
        .map_err(|e| csv_error(path, e))?
        .iter()
        .map(str::to_string)
        .collect();
    if head.is_empty() {
        return Err(Error::parse(path, 1, "empty CSV"));
    }
    let mut rows = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| csv_error(path, e))?;
        rows.push(
            head.iter()
                .zip(record.iter())
                .map(|(h, v)| (h.clone(), v.to_string()))
                .collect(),
        );
    }
    Ok(rows)
}

/// A `csv` error as ours: the file and line, and what was wrong there.
fn csv_error(path: &Path, e: csv::Error) -> Error {
    let line = e.position().map_or(1, |p| p.line() as usize);
    match e.into_kind() {
        csv::ErrorKind::Io(e) => Error::io(path, e),
        csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => Error::parse(
            path,
            line,
            format!("{len} fields, the header has {expected_len}"),
        ),
        csv::ErrorKind::Utf8 { err, .. } => Error::parse(path, line, format!("not UTF-8: {err}")),
        other => Error::parse(path, line, format!("{other:?}")),
    }
}

pub(super) fn f(r: &Row, k: &str) -> f64 {
    r.get(k).and_then(|v| v.parse().ok()).unwrap_or(f64::NAN)
}

pub(super) fn plot_err(e: impl std::fmt::Display) -> Error {
    Error::Usage(format!("drawing a chart failed: {e}"))
}

/// Make the embedded font available to every chart and picture.
pub fn font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../../../assets/DejaVuSans.ttf");
        // The font is part of the binary, so this cannot fail at run time in practice.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, bytes);
    });
}

/// A tick label with as many digits as its size needs, and no trailing zeros (5, 2.5, 250).
pub(super) fn tick(v: f64) -> String {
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

/// The colours of series named `labels` (each "input: configuration" or a configuration):
/// a configuration that names an engine takes that engine's colour in every chart, so a
/// reader follows one engine from chart to chart; several of one engine in a chart take
/// shades of it, darkest first. Labels that name no engine keep their place's colour.
pub fn series_colours(labels: &[String]) -> Vec<RGBAColor> {
    let engines = collide::engine::EngineKind::all();
    // Each label's configuration (the part after "input: ") and the engine it names.
    let of: Vec<(&str, Option<usize>)> = labels
        .iter()
        .map(|l| {
            let config = l.split_once(": ").map_or(l.as_str(), |x| x.1);
            let first = config.split_whitespace().next().unwrap_or("");
            (config, engines.iter().position(|e| e.name() == first))
        })
        .collect();
    // Each engine's configurations in the chart, in label order, for the shades.
    let mut configs: Vec<Vec<&str>> = vec![Vec::new(); engines.len()];
    for &(c, e) in &of {
        if let Some(e) = e
            && !configs[e].contains(&c)
        {
            configs[e].push(c);
        }
    }
    of.iter()
        .enumerate()
        .map(|(i, &(c, e))| match e {
            None => colour(i),
            Some(e) => {
                let j = configs[e].iter().position(|x| *x == c).unwrap_or(0);
                shade(colour(e), j, configs[e].len())
            }
        })
        .collect()
}

/// Shade `j` of `m` of a colour: the colour itself for one, else from a darker to a lighter
/// version of it.
fn shade(c: RGBAColor, j: usize, m: usize) -> RGBAColor {
    if m <= 1 {
        return c;
    }
    // From 0.4 of the colour (darker) to 0.65 of the way to white (lighter).
    let t = j as f64 / (m - 1) as f64;
    let mix = |v: u8| {
        let v = v as f64;
        let dark = v * 0.4;
        let light = v + (255.0 - v) * 0.65;
        (dark + (light - dark) * t).round() as u8
    };
    RGBColor(mix(c.0), mix(c.1), mix(c.2)).to_rgba()
}

/// A series: a label and its points.
pub type Series = (String, Vec<(f64, f64)>);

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

/// Median wall time against threads, one line a series, in the unit that suits the times.
pub(super) fn time_chart(
    path: &Path,
    title: &str,
    mut times: Vec<Series>,
    extras: &Extras,
) -> Result<()> {
    let unit = in_time_unit(&mut times);
    line_chart(
        path,
        title,
        "threads",
        &format!("wall time, {unit} (median)"),
        &times,
        false,
        false,
        false,
        extras,
    )
}

/// Speed-up against threads, one line a series, with the ideal line; `over` says what the
/// speed-up is over (the y axis's label).
pub(super) fn speedup_chart(
    path: &Path,
    title: &str,
    over: &str,
    speedups: &[Series],
    extras: &Extras,
) -> Result<()> {
    line_chart(
        path, title, "threads", over, speedups, true, false, false, extras,
    )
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
pub(super) fn bars_in_time_unit(bars: &mut [(String, Vec<(String, f64)>)]) -> &'static str {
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

#[cfg(test)]
mod tests {
    use super::*;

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
