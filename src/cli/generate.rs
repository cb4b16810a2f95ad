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
        for (name, about) in scenegen::FAMILIES {
            say(format!("{name:<16} {about}\n"))?;
        }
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
