//! The scene `collide gen`'s options make: a preset, a uniform rush or random scene, or a
//! hard-disc gas.

use super::GenArgs;
use crate::error::{Error, Result};
use crate::physics::scene::Scene;
use crate::physics::scenegen::{self, GenParams};

/// The parameters of uniform preset `name`; an error for a gas preset or an unknown name.
pub fn preset_params(name: &str) -> Result<GenParams> {
    match preset_recipe(name)? {
        scenegen::Recipe::Uniform(p) => Ok(p),
        scenegen::Recipe::Gas(_) => Err(Error::Usage(format!(
            "'{name}' is a gas scene; it takes --n, --kt, --speeds, --steps and --seed"
        ))),
    }
}

/// The scene of a recipe named `name`; an error if it cannot be made.
pub fn recipe_scene(r: &scenegen::Recipe, name: &str) -> Result<Scene> {
    r.scene().map_err(|e| Error::Usage(format!("{name}: {e}")))
}

/// The recipe of preset `name`; an error naming every preset if there is none, or the rule a
/// family's name broke.
pub fn preset_recipe(name: &str) -> Result<scenegen::Recipe> {
    scenegen::recipe(name).ok_or_else(|| {
        if let Some(rule) = family_rule(name) {
            return Error::Usage(format!("preset '{name}': {rule} (`collide gen --list`)"));
        }
        let names: Vec<&str> = scenegen::PRESETS.iter().map(|p| p.name).collect();
        Error::Usage(format!(
            "unknown preset '{name}'; the presets are: {}, and the families rush-N-D, \
             random-N-D and gas-N-ETA (e.g. rush-10k-0.9, gas-10k-0.5; `collide gen --list`)",
            names.join(", ")
        ))
    })
}

/// What a name of one of the families (`gas-N-ETA`, `rush-N-D`, `random-N-D`) that names no
/// scene got wrong; None for a name of no family.
fn family_rule(name: &str) -> Option<String> {
    let (family, rest) = name.split_once('-')?;
    let (size, last) = rest.split_once('-').unwrap_or((rest, ""));
    let number = last.parse::<f64>().ok();
    match family {
        "gas" => Some(match number {
            Some(eta) if !(eta > 0.0 && eta <= scenegen::gas::ETA_MAX) => format!(
                "gas-N-ETA takes ETA above 0 and up to {} (asked {last})",
                scenegen::gas::ETA_MAX
            ),
            Some(_) => format!(
                "gas-N-ETA takes N as a whole count from 1 to 10^9, such as 1000, 2.5k or 1m \
                 (asked '{size}')"
            ),
            None => format!("gas-N-ETA takes ETA as a number, such as 0.5 (asked '{last}')"),
        }),
        "rush" | "random" => Some(match number {
            _ if !["10k", "100k", "1m", "10m"].contains(&size) => {
                format!("{family}-N-D takes N 10k, 100k, 1m or 10m (asked '{size}')")
            }
            Some(d) if !(d > 0.0 && d < 1.0) => {
                format!("{family}-N-D takes D above 0 and below 1 (asked {last})")
            }
            _ => format!("{family}-N-D takes D as a number, such as 0.7 (asked '{last}')"),
        }),
        _ => None,
    }
}

/// Hexagonal close packing, `pi / (2 sqrt 3)`: past it the discs cannot all be apart.
pub const CLOSE_PACKING: f64 = 0.906_899_682_117_108_9;

/// The scene `collide gen` would write for these options; with `tell`, a gas scene's packing
/// fraction and temperature on stderr.
pub fn gen_scene(a: &GenArgs, tell: bool) -> Result<Scene> {
    if let Some(scenegen::Recipe::Gas(g)) = a.preset.as_deref().map(preset_recipe).transpose()? {
        return gen_gas(a, g, tell);
    }
    if a.kt.is_some() || a.speeds.is_some() {
        return Err(Error::Usage(
            "--kt and --speeds are for gas scenes (--preset gas-N-ETA)".into(),
        ));
    }
    let mut p = match &a.preset {
        Some(name) => preset_params(name)?,
        None => scenegen::preset("random-1k")
            .expect("built-in preset")
            .params
            .clone(),
    };
    if let Some(v) = a.n {
        p.n = v;
    }
    if let Some(v) = a.r {
        p.r = v;
    }
    if let Some(v) = a.l {
        p.l = v;
    }
    if let Some(d) = a.density {
        if !(d > 0.0 && d.is_finite()) {
            return Err(Error::Usage(format!("--density must be positive, not {d}")));
        }
        p.l = scenegen::side_for_density(p.n, p.r, d);
    }
    if let Some(v) = a.steps {
        p.steps = v;
    }
    if let Some(v) = a.vmin {
        p.vmin = v;
    }
    if let Some(v) = a.vmax {
        p.vmax = v;
    }
    if let Some(v) = a.seed {
        p.seed = v;
    }
    if p.l == 0 || p.r == 0 {
        return Err(Error::Usage("L and r must be positive".into()));
    }
    if 2 * p.r as u128 >= p.l as u128 {
        return Err(Error::Usage(format!(
            "a disc of radius {} does not fit a box of side {}: it would touch both walls of \
             an axis for ever (need 2r < L; --r, --l or --density)",
            p.r, p.l
        )));
    }
    let density = p.n as f64 * std::f64::consts::PI * (p.r as f64).powi(2) / (p.l as f64).powi(2);
    if density > 1.0 {
        return Err(Error::Usage(format!(
            "{} discs of radius {} in a box of side {} have density {} (N pi r^2 / L^2): more \
             disc than box; at most 1 (and past close packing, {CLOSE_PACKING:.4}, they \
             overlap from the start)",
            p.n,
            p.r,
            p.l,
            crate::format::decimal::human(density)
        )));
    }
    let asked = a.n.is_some() || a.r.is_some() || a.l.is_some() || a.density.is_some();
    if tell && asked && density > CLOSE_PACKING {
        eprintln!(
            "collide: warning: density {} is past close packing ({CLOSE_PACKING:.4}): the discs \
             overlap from the start, and resolution may not converge (measured: 2000 discs at \
             1.2 jam at step 46; the course's rush scenes at 0.91 run)",
            crate::format::decimal::human(density)
        );
    }
    // The reader's limit, so that a generated scene can always be read back.
    if p.n > (u32::MAX / 2) as usize {
        return Err(Error::Usage(format!(
            "--n {} is more discs than collide supports ({})",
            p.n,
            u32::MAX / 2
        )));
    }
    if !(p.vmin.is_finite() && p.vmax.is_finite() && p.vmin <= p.vmax) {
        return Err(Error::Usage(format!(
            "need finite --vmin <= --vmax, not {} and {}",
            p.vmin, p.vmax
        )));
    }
    Ok(scenegen::generate(&p))
}

/// `collide gen --preset gas-N-ETA`: the gas, and on stderr the packing fraction it hit.
fn gen_gas(a: &GenArgs, mut g: scenegen::GasParams, tell: bool) -> Result<Scene> {
    if a.l.is_some() || a.r.is_some() || a.density.is_some() || a.vmin.is_some() || a.vmax.is_some()
    {
        return Err(Error::Usage(
            "a gas scene sets L and r from N and its packing fraction, and its velocities from \
             --kt: --l, --r, --density, --vmin and --vmax do not apply"
                .into(),
        ));
    }
    if let Some(v) = a.n {
        g.n = v;
    }
    if let Some(v) = a.steps {
        g.steps = v;
    }
    if let Some(v) = a.seed {
        g.seed = v;
    }
    if let Some(v) = a.speeds {
        g.speeds = v;
    }
    g.kt = a.kt.or(g.kt);
    if g.n > (u32::MAX / 2) as usize {
        return Err(Error::Usage(format!("--n {} is too many discs", g.n)));
    }
    let scene = scenegen::gas::generate(&g).map_err(Error::Usage)?;
    if !tell {
        return Ok(scene);
    }
    eprintln!(
        "collide: gas of {} discs, L {}, r {}: packing fraction {:.5} (asked {}), kT {:.6e}",
        scene.n(),
        scene.l,
        scene.r,
        scene.density(),
        g.eta,
        scene.energy() / (2.0 * scene.n() as f64)
    );
    Ok(scene)
}
