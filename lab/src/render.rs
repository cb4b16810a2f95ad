//! `collide render`: pictures of a run, so a user can see the corner pile the seed report (`../shared/seed/`)
//! describes. PNG snapshots every few steps and an animated GIF of the same frames; discs are
//! coloured by speed, or by nearly-touching component (the largest in red).

use collide::engine::{self, EngineKind, RunConfig, StepInfo, StepObserver};
use collide::error::{Error, Result};
use collide::format::read_scene;
use collide::measure::validate::{group_of, touching_groups};
use collide::physics::scene::Scene;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::PathBuf;

/// What `collide render` draws (its command-line options, `cli::RenderArgs`).
#[derive(Debug, Clone)]
pub struct RenderJob {
    /// Input scene (or `preset`).
    pub input: Option<PathBuf>,
    /// A generator preset instead of a file.
    pub preset: Option<String>,
    /// Output folder for the frames and `run.gif`.
    pub out: PathBuf,
    /// Frames in all (spread evenly over the run).
    pub frames: u64,
    /// What a disc's colour shows.
    pub color: ColorBy,
    /// Image side in pixels.
    pub size: u32,
    /// Steps to run instead of the scene's.
    pub steps: Option<u64>,
    /// Worker threads.
    pub threads: usize,
}

/// What a disc's colour shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ColorBy {
    /// Blue (slow) to yellow (fast).
    Speed,
    /// The largest touching component red, other groups of two or more in other colours,
    /// lone discs grey.
    Component,
}

fn err(e: impl std::fmt::Display) -> Error {
    Error::Usage(format!("rendering failed: {e}"))
}

/// Height in pixels of the band above the box that holds the caption and the colour scale,
/// so that neither is drawn over the discs.
const BAND: u32 = 30;

/// The colour of speed fraction `t` in [0, 1]: blue (slow) to yellow (fast).
fn speed_color(t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    RGBColor(
        (40.0 + 215.0 * t) as u8,
        (60.0 + 160.0 * t) as u8,
        (200.0 * (1.0 - t)) as u8,
    )
}

/// Draw one frame of `s` on `area`: a band with the caption (and, by speed, the colour scale
/// from 0 to the frame's top speed), and the box below it.
fn draw(
    area: &DrawingArea<BitMapBackend, Shift>,
    s: &Scene,
    step: u64,
    by: ColorBy,
    px: u32,
) -> Result<()> {
    area.fill(&WHITE).map_err(err)?;
    let side = px.saturating_sub(BAND).max(1);
    let scale = side as f64 / s.l;
    // The box fills the square below the band, centred across.
    let left = ((px - side) / 2) as i32;
    let to = |x: f64, y: f64| (left + (x * scale) as i32, px as i32 - (y * scale) as i32);
    area.draw(&Rectangle::new(
        [(left, BAND as i32), (left + side as i32, px as i32 - 1)],
        RGBColor(200, 200, 200),
    ))
    .map_err(err)?;
    let radius = ((s.r * scale).round() as i32).max(1);
    let speed: Vec<f64> = (0..s.n()).map(|i| s.vx[i].hypot(s.vy[i])).collect();
    let top = speed.iter().copied().fold(1e-12, f64::max);
    let colors: Vec<RGBColor> = match by {
        ColorBy::Speed => speed.iter().map(|v| speed_color(v / top)).collect(),
        ColorBy::Component => {
            let mut g = touching_groups(s);
            let roots: Vec<u32> = (0..s.n()).map(|i| group_of(&mut g, i)).collect();
            let mut size = vec![0u32; s.n()];
            for &r in &roots {
                size[r as usize] += 1;
            }
            let largest = (0..s.n()).max_by_key(|&i| size[i]).unwrap_or(0) as u32;
            roots
                .iter()
                .map(|&r| {
                    if size[r as usize] < 2 {
                        RGBColor(190, 190, 190)
                    } else if r == largest {
                        RGBColor(220, 30, 30)
                    } else {
                        let c =
                            Palette99::pick((r as usize).wrapping_mul(2654435761) % 97).to_rgba();
                        RGBColor(c.0, c.1, c.2)
                    }
                })
                .collect()
        }
    };
    for (i, c) in colors.iter().enumerate() {
        area.draw(&Circle::new(to(s.x[i], s.y[i]), radius, c.filled()))
            .map_err(err)?;
    }
    let label = format!("step {step}, {} discs, density {:.2}", s.n(), s.density());
    let font = ("sans-serif", 16).into_font().color(&BLACK);
    area.draw(&Text::new(label, (8, 7), font.clone()))
        .map_err(err)?;
    match by {
        ColorBy::Speed => {
            // The scale: a bar of the colours from 0 to the top speed, labelled at both ends.
            let (w, x0) = (120i32, px as i32 - 200);
            for k in 0..w {
                let c = speed_color(k as f64 / (w - 1) as f64);
                area.draw(&Rectangle::new([(x0 + k, 8), (x0 + k + 1, 22)], c.filled()))
                    .map_err(err)?;
            }
            area.draw(&Text::new("speed 0", (x0 - 62, 7), font.clone()))
                .map_err(err)?;
            area.draw(&Text::new(format!("{top:.3}"), (x0 + w + 6, 7), font))
                .map_err(err)?;
        }
        ColorBy::Component => {
            let key = "red: largest touching group; grey: alone";
            area.draw(&Text::new(key, (px as i32 - 310, 7), font))
                .map_err(err)?;
        }
    }
    Ok(())
}

/// The steps of `frames` frames spread evenly over steps 1..=`steps`: the first and the last
/// always, every step when there are no more steps than frames.
fn frame_steps(steps: u64, frames: u64) -> Vec<u64> {
    if steps == 0 || frames == 0 {
        return Vec::new();
    }
    if frames >= steps {
        return (1..=steps).collect();
    }
    if frames == 1 {
        return vec![steps];
    }
    (0..frames)
        .map(|k| 1 + (k * (steps - 1) + (frames - 1) / 2) / (frames - 1))
        .collect()
}

struct Frames<'a> {
    /// The steps to draw, in order ([`frame_steps`]).
    at: Vec<u64>,
    by: ColorBy,
    px: u32,
    dir: PathBuf,
    gif: DrawingArea<BitMapBackend<'a>, Shift>,
    written: u64,
}

impl StepObserver for Frames<'_> {
    fn after_step(&mut self, s: &Scene, info: &StepInfo) -> Result<()> {
        if self.at.binary_search(&info.step).is_err() {
            return Ok(());
        }
        let path = self.dir.join(format!("step{:06}.png", info.step));
        {
            let png = BitMapBackend::new(&path, (self.px, self.px)).into_drawing_area();
            draw(&png, s, info.step, self.by, self.px)?;
            png.present().map_err(err)?;
        }
        draw(&self.gif, s, info.step, self.by, self.px)?;
        self.gif.present().map_err(err)?;
        self.written += 1;
        Ok(())
    }
}

/// Run `collide render`.
pub fn render(a: &RenderJob) -> Result<Rendered> {
    crate::experiment::plot::font();
    let mut scene = match (&a.input, &a.preset) {
        (Some(p), _) => read_scene(p)?,
        (None, Some(name)) => collide::physics::scenegen::recipe(name)
            .ok_or_else(|| Error::Usage(format!("unknown preset '{name}'")))?
            .scene()
            .map_err(|e| Error::Usage(format!("{name}: {e}")))?,
        _ => {
            return Err(Error::Usage(
                "collide render needs an INPUT file or --preset NAME".into(),
            ));
        }
    };
    if let Some(s) = a.steps {
        scene.steps = s;
    }
    if a.size < 64 || a.size > 8192 {
        return Err(Error::Usage(format!(
            "--size must be between 64 and 8192 pixels, not {}",
            a.size
        )));
    }
    std::fs::create_dir_all(&a.out).map_err(|e| Error::io(&a.out, e))?;
    let gif_path = a.out.join("run.gif");
    let gif = BitMapBackend::gif(&gif_path, (a.size, a.size), 200)
        .map_err(err)?
        .into_drawing_area();
    let mut frames = Frames {
        at: frame_steps(scene.steps, a.frames),
        by: a.color,
        px: a.size,
        dir: a.out.clone(),
        gif,
        written: 0,
    };
    let cfg = RunConfig {
        threads: a.threads.max(1),
        ..RunConfig::default()
    };
    engine::make(EngineKind::Pinned, &cfg).run(&mut scene, &mut frames)?;
    Ok(Rendered {
        frames: frames.written,
        gif: gif_path,
        dir: a.out.clone(),
    })
}

/// What [`render`] wrote: the command line reports it (this module prints nothing).
#[derive(Clone, Debug)]
pub struct Rendered {
    /// PNG frames written.
    pub frames: u64,
    /// The animated GIF.
    pub gif: std::path::PathBuf,
    /// The folder of the frames.
    pub dir: std::path::PathBuf,
}

#[cfg(test)]
mod tests {
    use super::frame_steps;

    #[test]
    fn as_many_frames_as_asked_first_and_last_included() {
        assert_eq!(frame_steps(100, 6), vec![1, 21, 41, 60, 80, 100]);
        assert_eq!(frame_steps(100, 4), vec![1, 34, 67, 100]);
        assert_eq!(frame_steps(3, 10), vec![1, 2, 3]);
        assert_eq!(frame_steps(10, 1), vec![10]);
        assert!(frame_steps(0, 5).is_empty() && frame_steps(5, 0).is_empty());
        for (s, f) in [(7, 3), (100, 20), (101, 100), (1000, 999)] {
            let at = frame_steps(s, f);
            assert_eq!(at.len() as u64, f);
            assert!(at.windows(2).all(|w| w[0] < w[1]) && at[0] == 1 && at[at.len() - 1] == s);
        }
    }
}
