//! Checkpoints: the state of a run after some step, at full precision and in the engine's own
//! disc order, so that `collide run CHECKPOINT` continues it to exactly the bytes of the run
//! that was never stopped (the order of resolution follows the order of the discs, so the
//! order is part of the state).
//!
//! Text, one disc per line, every number as the 16 hex digits of its f64 bits:
//! ```text
//! collide-checkpoint 2
//! N L r S         the scene (S: the run's total steps)
//! step K          steps done
//! tolerance T     the approach tolerance the engine resolved with (hex bits)
//! precision P     f64 or f32: the engine's type (the continued run uses it)
//! skin s          the Verlet skin (hex bits; 0: none)
//! id x y vx vy    N lines, in the engine's order after step K; with a skin, each line also
//!   [hx hy]       gives where the disc was binned (the list and the cells follow from those)
//! ```
//! Version 1 (no skin line, no skin) is still read.

use super::read::Lines;
use crate::error::{Error, Result};
use crate::scene::Scene;
use std::path::Path;

/// The first line of a checkpoint.
pub const MAGIC: &str = "collide-checkpoint 2";

/// The first line of a checkpoint written before the skin (read as one without a skin).
const MAGIC_V1: &str = "collide-checkpoint 1";

/// What `is_checkpoint` looks for: the start both versions share.
const MAGIC_STEM: &str = "collide-checkpoint ";

/// Where a run resumes; defined with the run's settings, which carry it.
pub use crate::config::Resume;

/// What a checkpoint keeps of an engine's binning: its skin and, with one, where each disc
/// (in the engine's order) was binned.
#[derive(Clone, Copy, Debug, Default)]
pub struct Binned<'a> {
    /// The Verlet skin (0: none, and `home` is empty).
    pub skin: f64,
    /// Where each disc of the order was binned.
    pub home: &'a [[f64; 2]],
}

/// Write a checkpoint of `scene` (by id) after `step`, with the engine's `order`, atomically.
pub fn write_checkpoint(
    path: &Path,
    scene: &Scene,
    step: u64,
    order: &[u32],
    tolerance: f64,
    precision: crate::real::Precision,
    binned: Binned,
) -> Result<()> {
    let mut text = String::with_capacity(80 * scene.n() + 128);
    text += &checkpoint_head(
        (scene.n(), scene.l, scene.r, scene.steps),
        step,
        tolerance,
        precision,
        binned.skin,
    );
    let with_home = binned.skin > 0.0;
    debug_assert!(!with_home || binned.home.len() == order.len());
    for (k, &id) in order.iter().enumerate() {
        let i = id as usize;
        let v = [scene.x[i], scene.y[i], scene.vx[i], scene.vy[i]];
        checkpoint_line(&mut text, id, v, with_home.then(|| binned.home[k]));
    }
    let mut f = super::AtomicFile::create(path)?;
    f.write_all(text.as_bytes())?;
    f.commit()
}

/// The lines of a checkpoint before its discs: the scene `(N, L, r, S)`, the step, the
/// tolerance, the precision and the skin.
pub fn checkpoint_head(
    (n, l, r, steps): (usize, f64, f64, u64),
    step: u64,
    tolerance: f64,
    precision: crate::real::Precision,
    skin: f64,
) -> String {
    format!(
        "{MAGIC}\n{n} {l} {r} {steps}\nstep {step}\ntolerance {:016x}\nprecision {}\nskin {:016x}\n",
        tolerance.to_bits(),
        precision.name(),
        skin.to_bits()
    )
}

/// Append a checkpoint's line of disc `id` with `[x, y, vx, vy]` (and where it was binned,
/// under a skin).
pub fn checkpoint_line(text: &mut String, id: u32, v: [f64; 4], home: Option<[f64; 2]>) {
    use std::fmt::Write as _;
    let _ = write!(
        text,
        "{id} {:016x} {:016x} {:016x} {:016x}",
        v[0].to_bits(),
        v[1].to_bits(),
        v[2].to_bits(),
        v[3].to_bits()
    );
    if let Some([hx, hy]) = home {
        let _ = write!(text, " {:016x} {:016x}", hx.to_bits(), hy.to_bits());
    }
    text.push('\n');
}

/// Whether the file at `path` starts like a checkpoint.
pub fn is_checkpoint(path: &Path) -> bool {
    use std::io::Read;
    let mut head = [0u8; MAGIC_STEM.len()];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut head))
        .is_ok_and(|()| head == *MAGIC_STEM.as_bytes())
}

/// Read a checkpoint: the scene (by id) and where to resume.
pub fn read_checkpoint(path: &Path) -> Result<(Scene, Resume)> {
    let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut lines = Lines::new(path, std::io::BufReader::with_capacity(1 << 16, f));
    let mut next = |what: &str| -> Result<(usize, String)> {
        lines
            .next_line()?
            .map(|(no, l)| (no, l.to_string()))
            .ok_or_else(|| Error::parse(path, 0, format!("the checkpoint ends before {what}")))
    };
    let bad = |no: usize, msg: String| Error::parse(path, no, msg);
    let (no, magic) = next("its first line")?;
    let v1 = magic == MAGIC_V1;
    if magic != MAGIC && !v1 {
        return Err(bad(
            no,
            format!("not a checkpoint this version reads (expected '{MAGIC}')"),
        ));
    }
    let (no, head) = next("the scene line")?;
    let f: Vec<&str> = head.split_ascii_whitespace().collect();
    let num = |t: Option<&&str>| t.and_then(|t| t.parse::<f64>().ok());
    let (Some(n), Some(l), Some(r), Some(s)) = (
        f.first().and_then(|t| t.parse::<usize>().ok()),
        num(f.get(1)),
        num(f.get(2)),
        f.get(3).and_then(|t| t.parse::<u64>().ok()),
    ) else {
        return Err(bad(no, "expected 'N L r S'".into()));
    };
    if n > (u32::MAX / 2) as usize || !(l > 0.0 && r > 0.0 && l.is_finite() && r.is_finite()) {
        return Err(bad(no, "N, L or r out of range".into()));
    }
    let (no, step) = next("the step line")?;
    let step = step
        .strip_prefix("step ")
        .and_then(|v| v.trim().parse::<u64>().ok())
        .filter(|&k| k <= s)
        .ok_or_else(|| bad(no, format!("expected 'step K' with K at most S = {s}")))?;
    let (no, tol) = next("the tolerance line")?;
    let hex = |t: &str| u64::from_str_radix(t, 16).ok().map(f64::from_bits);
    let tolerance = tol
        .strip_prefix("tolerance ")
        .and_then(|t| hex(t.trim()))
        .filter(|t| t.is_finite() && *t >= 0.0)
        .ok_or_else(|| bad(no, "expected 'tolerance HEXBITS'".into()))?;
    let (no, prec) = next("the precision line")?;
    let precision = match prec.strip_prefix("precision ").map(str::trim) {
        Some("f64") => crate::real::Precision::F64,
        Some("f32") => crate::real::Precision::F32,
        _ => {
            return Err(bad(
                no,
                "expected 'precision f64' or 'precision f32'".into(),
            ));
        }
    };
    let skin = if v1 {
        0.0
    } else {
        let (no, line) = next("the skin line")?;
        line.strip_prefix("skin ")
            .and_then(|t| hex(t.trim()))
            .filter(|s| s.is_finite() && *s >= 0.0)
            .ok_or_else(|| bad(no, "expected 'skin HEXBITS'".into()))?
    };
    let fields = if skin > 0.0 { 7 } else { 5 };
    // Memory follows the disc lines actually read, not the N the header declares: a file that
    // declares a billion discs and holds a thousand ends with an error after a thousand lines.
    // (Preallocating N, as this reader once did, grew to 24 GB on such a file.)
    let mut home = Vec::new();
    let mut discs: Vec<[f64; 4]> = Vec::new();
    let mut seen = std::collections::HashSet::new();
    let mut order = Vec::new();
    for k in 0..n {
        let Some((no, line)) = lines.next_line()?.map(|(no, l)| (no, l.to_string())) else {
            return Err(bad(
                0,
                format!("the checkpoint declares {n} discs but ends after {k} of them"),
            ));
        };
        let t: Vec<&str> = line.split_ascii_whitespace().collect();
        let id = t
            .first()
            .and_then(|v| v.parse::<usize>().ok())
            .filter(|&i| i < n);
        let v: Vec<f64> = t.iter().skip(1).filter_map(|v| hex(v)).collect();
        match id {
            Some(i)
                if t.len() == fields
                    && v.len() == fields - 1
                    && v.iter().all(|v| v.is_finite())
                    && seen.insert(i as u32) =>
            {
                discs.push([v[0], v[1], v[2], v[3]]);
                if fields == 7 {
                    home.push([v[4], v[5]]);
                }
                order.push(i as u32);
            }
            _ if fields == 7 => {
                return Err(bad(
                    no,
                    "expected 'id x y vx vy hx hy' with a new id below N and six hex f64s".into(),
                ));
            }
            _ => {
                return Err(bad(
                    no,
                    "expected 'id x y vx vy' with a new id below N and four hex f64s".into(),
                ));
            }
        }
    }
    // All n lines are here, each with a new id below n: every id once.
    let mut scene = Scene::new(l, r, s);
    scene.x = vec![0.0; n];
    scene.y = vec![0.0; n];
    scene.vx = vec![0.0; n];
    scene.vy = vec![0.0; n];
    for (&i, d) in order.iter().zip(&discs) {
        let i = i as usize;
        (scene.x[i], scene.y[i], scene.vx[i], scene.vy[i]) = (d[0], d[1], d[2], d[3]);
    }
    if let Some((no, _)) = lines.next_line()? {
        return Err(bad(no, "extra line after the last disc".into()));
    }
    Ok((
        scene,
        Resume {
            step,
            order,
            tolerance,
            precision,
            skin,
            home,
        },
    ))
}
