//! Horizontal bars: stacked segments (the phases of a step), or one value a bar with its label.

use super::axes::Keyed;
use super::{colour, font, plot_err, series_colours, tick};
use collide::error::Result;
use plotters::prelude::*;
use std::path::Path;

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
        .build_cartesian_2d(0.0..xmax, Keyed::linear(0.0..n as f64, centers))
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
        .light_line_style(TRANSPARENT)
        .disable_y_mesh()
        .draw()
        .map_err(plot_err)?;
    // One bar a segment: a bar takes its engine's colour (as the line charts do), and bars
    // of one configuration (the label after its "input: ") share a shade across inputs.
    // A comparison bar names its fastest thread count (`T=3`), which is no part of which
    // configuration it is.
    let labels: Vec<String> = bars
        .iter()
        .map(|b| {
            b.0.split(' ')
                .filter(|w| !w.starts_with("T="))
                .collect::<Vec<_>>()
                .join(" ")
        })
        .collect();
    let bar_colour = series_colours(&labels);
    for (k, name) in names.iter().enumerate() {
        let colour = |i: usize| if single { bar_colour[i] } else { colour(k) };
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
