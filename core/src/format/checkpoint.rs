//! Checkpoints: the state of a run after some step, at full precision and in the engine's own
//! disc order, so that `collide run CHECKPOINT` continues it to exactly the bytes of the run
//! that was never stopped (the order of resolution follows the order of the discs, so the
//! order is part of the state). A checkpoint names the engine that wrote it, so a continued
//! run keeps its physics unless told otherwise.
//!
//! Text, one disc per line, every real number as the 16 hex digits of its f64 bits:
//! ```text
//! collide-checkpoint 3
//! N L r S         the scene (S: the run's total steps)
//! step K          steps done
//! engine E        the engine that wrote it (pinned, rayon, reference, mpi or exact)
//! tolerance T     the approach tolerance the engine resolved with (hex bits)
//! precision P     f64 or f32: the engine's type (the continued run uses it)
//! skin s          the Verlet skin (hex bits; 0: none)
//! id x y vx vy    N lines, in the engine's order after step K; with a skin, each line also
//!   [hx hy]       gives where the disc was binned (the list and the cells follow from those)
//! ```
//! The exact engine's checkpoint holds its own state instead of the disc lines above: after
//! the skin line, `epoch E` (the step its times count from), `counts C W X S P` (its events
//! so far) and `rate R` (hex; its queue's insertions per step), then N lines in id order,
//! `id x y vx vy t time count kind partner pcount cx cy`: the position at the disc's own
//! clock `t`, its pending event's time (hex, `inf` bits for none), its count of velocity
//! changes, the event's kind code and partner id (`-` for none), the partner's count when it
//! was predicted, and the disc's cell.
//!
//! Versions 1 (no skin line) and 2 (no engine line: a time-stepped engine's) are still read.

use super::read::Lines;
use crate::error::{Error, Result};
use crate::physics::scene::Scene;
use crate::state::config::EngineKind;
use crate::state::start::{ExactDisc, ExactState};
use std::path::Path;

/// The first line of a checkpoint.
pub const MAGIC: &str = "collide-checkpoint 3";

/// The first line of a checkpoint written before the engine line (a time-stepped engine's).
const MAGIC_V2: &str = "collide-checkpoint 2";

/// The first line of a checkpoint written before the skin (read as one without a skin).
const MAGIC_V1: &str = "collide-checkpoint 1";

/// What `is_checkpoint` looks for: the start both versions share.
const MAGIC_STEM: &str = "collide-checkpoint ";

/// Where a run resumes; defined with the run's settings, which carry it.
pub use crate::state::start::Resume;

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
#[allow(clippy::too_many_arguments)]
pub fn write_checkpoint(
    path: &Path,
    engine: EngineKind,
    scene: &Scene,
    step: u64,
    order: &[u32],
    tolerance: f64,
    precision: crate::physics::real::Precision,
    binned: Binned,
) -> Result<()> {
    let mut text = String::with_capacity(80 * scene.n() + 128);
    text += &checkpoint_head(
        (scene.n(), scene.l, scene.r, scene.steps),
        step,
        engine,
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
/// engine, the tolerance, the precision and the skin.
pub fn checkpoint_head(
    (n, l, r, steps): (usize, f64, f64, u64),
    step: u64,
    engine: EngineKind,
    tolerance: f64,
    precision: crate::physics::real::Precision,
    skin: f64,
) -> String {
    format!(
        "{MAGIC}\n{n} {l} {r} {steps}\nstep {step}\nengine {}\ntolerance {:016x}\nprecision {}\nskin {:016x}\n",
        engine.name(),
        tolerance.to_bits(),
        precision.name(),
        skin.to_bits()
    )
}

/// Write the exact engine's checkpoint after `step`: the scene's frame, and the engine's own
/// `state` (the disc lines in id order), atomically.
pub fn write_exact_checkpoint(
    path: &Path,
    scene: &Scene,
    step: u64,
    tolerance: f64,
    state: &ExactState,
) -> Result<()> {
    use std::fmt::Write as _;
    let mut text = String::with_capacity(200 * scene.n() + 256);
    text += &checkpoint_head(
        (scene.n(), scene.l, scene.r, scene.steps),
        step,
        EngineKind::Exact,
        tolerance,
        crate::physics::real::Precision::F64,
        0.0,
    );
    let c = state.counts;
    let _ = write!(
        text,
        "epoch {}\ncounts {} {} {} {} {}\nrate {:016x}\n",
        state.epoch,
        c[0],
        c[1],
        c[2],
        c[3],
        c[4],
        state.rate.to_bits()
    );
    for (i, d) in state.discs.iter().enumerate() {
        let _ = write!(
            text,
            "{i} {:016x} {:016x} {:016x} {:016x} {:016x} {:016x} {} {} ",
            d.x.to_bits(),
            d.y.to_bits(),
            d.vx.to_bits(),
            d.vy.to_bits(),
            d.t.to_bits(),
            d.time.to_bits(),
            d.count,
            d.kind
        );
        if d.partner == u32::MAX {
            text.push('-');
        } else {
            let _ = write!(text, "{}", d.partner);
        }
        let _ = writeln!(text, " {} {} {}", d.pcount, d.cx, d.cy);
    }
    let mut f = super::AtomicFile::create(path)?;
    f.write_all(text.as_bytes())?;
    f.commit()
}

/// The engine named by the checkpoint at `path` (None: one of a version before the engine
/// line, written by a time-stepped engine), from its first lines alone.
pub fn writer_of(path: &Path) -> Result<Option<EngineKind>> {
    let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut lines = Lines::new(path, std::io::BufReader::new(f));
    let mut seen = Vec::new();
    for _ in 0..4 {
        match lines.next_line()? {
            Some((no, l)) => seen.push((no, l.to_string())),
            None => break,
        }
    }
    if seen.first().is_none_or(|(_, m)| m != MAGIC) {
        return Ok(None);
    }
    match seen.get(3) {
        Some((no, l)) => engine_line(path, *no, l).map(Some),
        None => Err(Error::parse(
            path,
            0,
            "the checkpoint ends before its engine line",
        )),
    }
}

/// The engine of an `engine NAME` line.
fn engine_line(path: &Path, no: usize, line: &str) -> Result<EngineKind> {
    line.strip_prefix("engine ")
        .and_then(|n| EngineKind::from_name(n.trim()))
        .ok_or_else(|| {
            Error::parse(
                path,
                no,
                "expected 'engine NAME' (reference, pinned, rayon, mpi or exact)",
            )
        })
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
    if magic != MAGIC && magic != MAGIC_V2 && !v1 {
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
    let engine = if magic == MAGIC {
        let (no, line) = next("the engine line")?;
        Some(engine_line(path, no, &line)?)
    } else {
        None
    };
    let (no, tol) = next("the tolerance line")?;
    let hex = |t: &str| u64::from_str_radix(t, 16).ok().map(f64::from_bits);
    let tolerance = tol
        .strip_prefix("tolerance ")
        .and_then(|t| hex(t.trim()))
        .filter(|t| t.is_finite() && *t >= 0.0)
        .ok_or_else(|| bad(no, "expected 'tolerance HEXBITS'".into()))?;
    let (no, prec) = next("the precision line")?;
    let precision = match prec.strip_prefix("precision ").map(str::trim) {
        Some("f64") => crate::physics::real::Precision::F64,
        Some("f32") => crate::physics::real::Precision::F32,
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
    if engine == Some(EngineKind::Exact) {
        let (scene, exact) = read_exact(path, &mut lines, (n, l, r, s), step)?;
        return Ok((
            scene,
            Resume {
                step,
                order: (0..n as u32).collect(),
                tolerance,
                precision,
                skin: 0.0,
                home: Vec::new(),
                engine,
                exact: Some(exact),
            },
        ));
    }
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
            engine,
            exact: None,
        },
    ))
}

/// The rest of an exact engine's checkpoint after its skin line (the module documentation
/// gives the form): the scene at step `step`, read from the engine's state as the engine
/// reads it for its observers, and the state.
fn read_exact(
    path: &Path,
    lines: &mut Lines<std::io::BufReader<std::fs::File>>,
    (n, l, r, s): (usize, f64, f64, u64),
    step: u64,
) -> Result<(Scene, ExactState)> {
    let bad = |no: usize, msg: &str| Error::parse(path, no, msg.to_string());
    let mut next = |what: &str| -> Result<(usize, String)> {
        lines
            .next_line()?
            .map(|(no, l)| (no, l.to_string()))
            .ok_or_else(|| Error::parse(path, 0, format!("the checkpoint ends before {what}")))
    };
    let hex = |t: &str| u64::from_str_radix(t, 16).ok().map(f64::from_bits);
    let (no, line) = next("the epoch line")?;
    let epoch = line
        .strip_prefix("epoch ")
        .and_then(|t| t.trim().parse::<u64>().ok())
        .filter(|&e| e <= step)
        .ok_or_else(|| bad(no, "expected 'epoch E' with E at most the step"))?;
    let (no, line) = next("the counts line")?;
    let counts: Vec<u64> = line
        .strip_prefix("counts ")
        .map(|t| {
            t.split_ascii_whitespace()
                .filter_map(|c| c.parse().ok())
                .collect()
        })
        .unwrap_or_default();
    let counts: [u64; 5] = counts
        .try_into()
        .map_err(|_| bad(no, "expected 'counts C W X S P': five event counts"))?;
    let (no, line) = next("the rate line")?;
    let rate = line
        .strip_prefix("rate ")
        .and_then(|t| hex(t.trim()))
        .filter(|r| r.is_finite() && *r >= 0.0)
        .ok_or_else(|| bad(no, "expected 'rate HEXBITS'"))?;
    let now = (step - epoch) as f64;
    let mut scene = Scene::new(l, r, s);
    let mut discs = Vec::new();
    for i in 0..n {
        let Some((no, line)) = next("its last disc").ok() else {
            return Err(bad(
                0,
                &format!("the checkpoint declares {n} discs but ends after {i} of them"),
            ));
        };
        let t: Vec<&str> = line.split_ascii_whitespace().collect();
        let want = "expected 'id x y vx vy t time count kind partner pcount cx cy': the ids in \
                    order, six hex f64s (the first five finite), then integers ('-' for no partner)";
        if t.len() != 13 || t[0].parse::<usize>().ok() != Some(i) {
            return Err(bad(no, want));
        }
        let f: Vec<f64> = t[1..7].iter().filter_map(|v| hex(v)).collect();
        let int = |k: usize| t[k].parse::<u32>().ok();
        let partner = if t[9] == "-" { Some(u32::MAX) } else { int(9) };
        let (Some(count), Some(kind), Some(partner), Some(pcount), Some(cx), Some(cy)) = (
            int(7),
            t[8].parse::<u8>().ok(),
            partner,
            int(10),
            t[11].parse::<u16>().ok(),
            t[12].parse::<u16>().ok(),
        ) else {
            return Err(bad(no, want));
        };
        if f.len() != 6 || !f[..5].iter().all(|v| v.is_finite()) || f[5].is_nan() {
            return Err(bad(no, want));
        }
        let d = ExactDisc {
            x: f[0],
            y: f[1],
            vx: f[2],
            vy: f[3],
            t: f[4],
            time: f[5],
            count,
            kind,
            partner,
            pcount,
            cx,
            cy,
        };
        // The state at the step, as the engine reads it for its observers.
        let dt = now - d.t;
        scene.x.push(d.x + d.vx * dt);
        scene.y.push(d.y + d.vy * dt);
        scene.vx.push(d.vx);
        scene.vy.push(d.vy);
        discs.push(d);
    }
    if let Some((no, _)) = lines.next_line()? {
        return Err(bad(no, "extra line after the last disc"));
    }
    Ok((
        scene,
        ExactState {
            epoch,
            counts,
            rate,
            discs,
        },
    ))
}
