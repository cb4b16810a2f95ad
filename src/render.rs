//! `collide render`: pictures of a run, so a user can see the corner pile the seed report (`../shared/seed/`)
//! describes. PNG snapshots every few steps and an animated GIF of the same frames; discs are
//! coloured by speed, or by nearly-touching component (the largest in red).

use crate::engine::{self, EngineKind, RunConfig, StepInfo, StepObserver};
use crate::error::{Error, Result};
use crate::format::read_scene;
use crate::scene::Scene;
use crate::validate::{group_of, touching_groups};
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

/// Draw one frame of `s` on `area`.
fn draw(
    area: &DrawingArea<BitMapBackend, Shift>,
    s: &Scene,
    step: u64,
    by: ColorBy,
    px: u32,
) -> Result<()> {
    area.fill(&WHITE).map_err(err)?;
    let scale = px as f64 / s.l;
    let to = |x: f64, y: f64| ((x * scale) as i32, px as i32 - (y * scale) as i32);
    let radius = ((s.r * scale).round() as i32).max(1);
    let colors: Vec<RGBColor> = match by {
        ColorBy::Speed => {
            let speed: Vec<f64> = (0..s.n()).map(|i| s.vx[i].hypot(s.vy[i])).collect();
            let top = speed.iter().copied().fold(1e-12, f64::max);
            speed
                .iter()
                .map(|v| {
                    let t = (v / top).clamp(0.0, 1.0);
                    RGBColor(
                        (40.0 + 215.0 * t) as u8,
                        (60.0 + 160.0 * t) as u8,
                        (200.0 * (1.0 - t)) as u8,
                    )
                })
                .collect()
        }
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
    area.draw(&Text::new(
        label,
        (8, 8),
        ("sans-serif", 18).into_font().color(&BLACK),
    ))
    .map_err(err)?;
    Ok(())
}

struct Frames<'a> {
    every: u64,
    last: u64,
    by: ColorBy,
    px: u32,
    dir: PathBuf,
    gif: DrawingArea<BitMapBackend<'a>, Shift>,
    written: u64,
}

impl StepObserver for Frames<'_> {
    fn after_step(&mut self, s: &Scene, info: &StepInfo) -> Result<()> {
        if !info.step.is_multiple_of(self.every) && info.step != 1 && info.step != self.last {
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
        (None, Some(name)) => crate::scenegen::recipe(name)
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
        every: (scene.steps / a.frames.max(1)).max(1),
        last: scene.steps,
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
