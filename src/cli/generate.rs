//! `collide gen`: a scene file from a preset or from options (uniform random rushes, or
//! hard-disc gases at a packing fraction).

use super::simulate::say;
use collide::error::Result;
use collide::format::AtomicFile;
use collide::options::{GenArgs, gen_scene};
use collide::physics::scene::Scene;
use collide::physics::scenegen::{self};

pub(super) fn cmd_gen(a: &GenArgs) -> Result<()> {
    if a.list {
        for p in scenegen::PRESETS {
            say(format!("{:<16} {}\n", p.name, p.about))?;
        }
        say(
            "rush-N-D         family: corner rush (velocities in [2, 5]), N 10k, 100k, 1m or 10m, density D (e.g. rush-10m-0.9)\n\
             random-N-D       family: velocities in [-5, 5], N 10k, 100k, 1m or 10m, density D (e.g. random-100k-0.7)\n\
             gas-N-ETA        family: a hard-disc gas (no overlaps, Maxwell-Boltzmann at --kt), any N (1k, 2500, 1m), packing fraction ETA up to 0.85 (e.g. gas-10k-0.5)\n",
        )?;
        return Ok(());
    }
    if let Some(out) = &a.out {
        collide::format::destination::check_file("--out", out)?;
    }
    let scene = gen_scene(a, true)?;
    write_scene_text(a, &scene)
}

fn write_scene_text(a: &GenArgs, scene: &Scene) -> Result<()> {
    let text = scenegen::scene_text(scene);
    match &a.out {
        Some(path) => {
            let mut f = AtomicFile::create(path)?;
            f.write_all(text.as_bytes())?;
            f.commit()
        }
        None => say(&text),
    }
}
