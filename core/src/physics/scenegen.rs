//! Scene generator: the course's recipes (`../shared/MODEL.md`, "The inputs in data/") as presets, plus free parameters. The same parameters
//! and seed give the same scene on every machine (a fixed SplitMix64 stream, no platform RNG).

use crate::physics::scene::Scene;

pub mod gas;
pub use gas::{GasParams, Speeds};

/// What a scene name stands for: the course's uniform recipe, or a hard-disc gas.
#[derive(Clone, Debug, PartialEq)]
pub enum Recipe {
    /// Positions and velocity components uniform ([`generate`]).
    Uniform(GenParams),
    /// A hard-disc state at a packing fraction ([`gas::generate`]).
    Gas(GasParams),
}

impl Recipe {
    /// The scene of this recipe; an error (a gas that cannot be made) says why.
    pub fn scene(&self) -> Result<Scene, String> {
        match self {
            Recipe::Uniform(p) => Ok(generate(p)),
            Recipe::Gas(p) => gas::generate(p),
        }
    }
}

/// A named preset, a member of a `rush`/`random` family, or a `gas-N-ETA` scene.
pub fn recipe(name: &str) -> Option<Recipe> {
    lookup(name)
        .map(Recipe::Uniform)
        .or_else(|| gas::family(name).map(Recipe::Gas))
}

/// Parameters of a generated scene.
#[derive(Clone, Debug, PartialEq)]
pub struct GenParams {
    /// Number of discs.
    pub n: usize,
    /// Side of the square.
    pub l: u64,
    /// Radius.
    pub r: u64,
    /// Steps.
    pub steps: u64,
    /// Each velocity component is uniform in `[vmin, vmax]`.
    pub vmin: f64,
    /// See `vmin`.
    pub vmax: f64,
    /// Seed of the random stream.
    pub seed: u64,
}

/// A named recipe.
pub struct Preset {
    /// Name used on the command line.
    pub name: &'static str,
    /// What it is.
    pub about: &'static str,
    /// Its parameters (seed 1).
    pub params: GenParams,
}

const fn p(n: usize, l: u64, r: u64, steps: u64, vmin: f64, vmax: f64) -> GenParams {
    GenParams {
        n,
        l,
        r,
        steps,
        vmin,
        vmax,
        seed: 1,
    }
}

/// The families of presets, named by a pattern: (pattern, what it makes). `collide gen
/// --list` and the Python module's `presets()` show them after [`PRESETS`].
pub const FAMILIES: &[(&str, &str)] = &[
    (
        "rush-N-D",
        "family: corner rush (velocities in [2, 5]), N 10k, 100k, 1m or 10m, density D below 1 \
         (e.g. rush-10m-0.9)",
    ),
    (
        "random-N-D",
        "family: velocities in [-5, 5], N 10k, 100k, 1m or 10m, density D below 1 (e.g. \
         random-100k-0.7)",
    ),
    (
        "gas-N-ETA",
        "family: a hard-disc gas (no overlaps, Maxwell-Boltzmann at --kt), any N (1k, 2500, \
         1m), packing fraction ETA up to 0.85 (e.g. gas-10k-0.5)",
    ),
];

/// The course's recipes (MODEL.md, "The inputs in data/") and the study families.
pub const PRESETS: &[Preset] = &[
    Preset {
        name: "rush-10k-0.7",
        about: "10 000 discs rushing to the upper-right corner, density 0.70",
        params: p(10_000, 10_000, 47, 100, 2.0, 5.0),
    },
    Preset {
        name: "rush-10k-0.8",
        about: "10 000 discs, corner rush, density 0.80",
        params: p(10_000, 10_000, 50, 100, 2.0, 5.0),
    },
    Preset {
        name: "rush-10k-0.9",
        about: "10 000 discs, corner rush, density 0.88 (the standard/ recipe)",
        params: p(10_000, 10_000, 53, 100, 2.0, 5.0),
    },
    Preset {
        name: "rush-100k-0.7",
        about: "100 000 discs, corner rush, L 20000, r 30, density 0.71",
        params: p(100_000, 20_000, 30, 100, 2.0, 5.0),
    },
    Preset {
        name: "rush-100k-0.8",
        about: "100 000 discs, corner rush, L 20000, r 32, density 0.80",
        params: p(100_000, 20_000, 32, 100, 2.0, 5.0),
    },
    Preset {
        name: "rush-100k-0.9",
        about: "100 000 discs, corner rush, L 20000, r 34, density 0.91",
        params: p(100_000, 20_000, 34, 100, 2.0, 5.0),
    },
    Preset {
        name: "rush-1m-0.9",
        about: "1 000 000 discs, corner rush, L 63246, r 34, density 0.91",
        params: p(1_000_000, 63_246, 34, 100, 2.0, 5.0),
    },
    Preset {
        name: "random-1k",
        about: "1000 discs of radius 1 with velocities in [-0.5, 0.5] (the small/ recipe)",
        params: p(1000, 186, 1, 100, -0.5, 0.5),
    },
    Preset {
        name: "random-10k-0.5",
        about: "10 000 discs, velocities in [-5, 5], density 0.5",
        params: p(10_000, 10_000, 40, 100, -5.0, 5.0),
    },
];

/// Look up a preset by name.
pub fn preset(name: &str) -> Option<&'static Preset> {
    PRESETS.iter().find(|p| p.name == name)
}

/// The study families of MODEL.md and of the scaling studies: `rush-N-D` (the corner rush, velocities in
/// [2, 5]) and `random-N-D` (velocities in [-5, 5]) for N in 10k, 100k, 1m, 10m and a density D
/// (e.g. 0.7). The side follows the course's scenes (10 000 for 10k, 20 000 for 100k, and the
/// same area per disc for 1m and 10m); the integer radius comes from the density.
pub fn family(name: &str) -> Option<GenParams> {
    let mut parts = name.splitn(3, '-');
    let (recipe, size, density) = (parts.next()?, parts.next()?, parts.next()?);
    let (vmin, vmax) = match recipe {
        "rush" => (2.0, 5.0),
        "random" => (-5.0, 5.0),
        _ => return None,
    };
    let (n, l) = match size {
        "10k" => (10_000, 10_000),
        "100k" => (100_000, 20_000),
        "1m" => (1_000_000, 63_246),
        // The distributed engine's scale: the same area per disc again.
        "10m" => (10_000_000, 200_000),
        _ => return None,
    };
    let d: f64 = density
        .parse()
        .ok()
        .filter(|d: &f64| *d > 0.0 && *d < 1.0)?;
    let r = ((d * (l * l) as f64 / (n as f64 * std::f64::consts::PI))
        .sqrt()
        .round() as u64)
        .max(1);
    Some(GenParams {
        n,
        l,
        r,
        steps: 100,
        vmin,
        vmax,
        seed: 1,
    })
}

/// A named preset or a member of a family.
pub fn lookup(name: &str) -> Option<GenParams> {
    preset(name)
        .map(|p| p.params.clone())
        .or_else(|| family(name))
}

/// The side `L` that gives `n` discs of radius `r` the area fraction `density`.
pub fn side_for_density(n: usize, r: u64, density: f64) -> u64 {
    ((n as f64 * std::f64::consts::PI * (r * r) as f64 / density)
        .sqrt()
        .round() as u64)
        .max(1)
}

/// SplitMix64: tiny, fast, and fixed forever, so generated scenes never change.
pub(crate) struct SplitMix(pub(crate) u64);

impl SplitMix {
    pub(crate) fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)` with 53 random bits.
    pub(crate) fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
}

/// Generate a scene: positions uniform in `[r, L - r]` (the whole square when it is narrower
/// than a disc), velocity components uniform in `[vmin, vmax]`.
pub fn generate(p: &GenParams) -> Scene {
    let mut rng = SplitMix(p.seed ^ 0x0063_6f6c_6c69_6465);
    let l = p.l as f64;
    let r = p.r as f64;
    let (lo, hi) = if 2.0 * r < l { (r, l - r) } else { (0.0, l) };
    let mut s = Scene::new(l, r, p.steps);
    for _ in 0..p.n {
        let x = rng.range(lo, hi);
        let y = rng.range(lo, hi);
        let vx = rng.range(p.vmin, p.vmax);
        let vy = rng.range(p.vmin, p.vmax);
        s.push(x, y, vx, vy);
    }
    s
}

/// The input file text of a scene (decimals printed to round-trip exactly).
pub fn scene_text(s: &Scene) -> String {
    use std::fmt::Write;
    let mut out = String::with_capacity(s.n() * 80 + 64);
    writeln!(out, "{}\n{}\n{}\n{}", s.n(), s.l, s.r, s.steps).unwrap();
    for i in 0..s.n() {
        writeln!(
            out,
            "{} {:?} {:?} {:?} {:?}",
            i, s.x[i], s.y[i], s.vx[i], s.vy[i]
        )
        .unwrap();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_scene() {
        let a = generate(&preset("random-1k").unwrap().params);
        let b = generate(&preset("random-1k").unwrap().params);
        assert_eq!(a, b);
        let mut q = preset("random-1k").unwrap().params.clone();
        q.seed = 2;
        assert_ne!(a, generate(&q));
    }

    #[test]
    fn families_hit_their_density() {
        for size in ["10k", "100k", "1m", "10m"] {
            for d in [0.7, 0.8, 0.9] {
                for recipe in ["rush", "random"] {
                    let p = family(&format!("{recipe}-{size}-{d}")).unwrap();
                    let got =
                        p.n as f64 * std::f64::consts::PI * (p.r * p.r) as f64 / (p.l * p.l) as f64;
                    assert!((got - d).abs() < 0.04, "{recipe}-{size}-{d}: {got}");
                }
            }
        }
        // The named 100k presets are the course's (r 30 and 34).
        assert_eq!(lookup("rush-100k-0.9").unwrap().r, 34);
        // The distributed scale keeps the 100k scenes' area per disc.
        let big = family("rush-10m-0.9").unwrap();
        assert_eq!((big.n, big.l, big.r), (10_000_000, 200_000, 34));
        assert!(family("rush-5k-0.9").is_none() && family("rush-10k-1.5").is_none());
    }

    #[test]
    fn presets_have_the_stated_density() {
        for pr in PRESETS {
            let s = Scene::new(pr.params.l as f64, pr.params.r as f64, 0);
            let d = pr.params.n as f64 * std::f64::consts::PI * s.r * s.r / (s.l * s.l);
            assert!(d > 0.0 && d < 0.95, "{} has density {d}", pr.name);
        }
    }
}
