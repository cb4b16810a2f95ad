//! Reading a trace in any format `collide run --trace` writes ([`read_trace`]): the course's
//! text (`read.rs`), the NumPy array (`.npy`) and extended XYZ (`.xyz`), step by step, so that
//! `collide check` validates every trace `run` writes. Both are bounded by the input scene:
//! a step holds its N discs, the header's shape must be the scene's, and the file's length
//! must be the shape's, so a lying header never makes a large allocation.

use super::read::{TextTrace, TraceStep, open_text};
use crate::error::{Error, Result};
use crate::physics::scene::Scene;
use std::io::Read as _;
use std::path::Path;

/// Bytes of one disc in the array: x, y, vx, vy as float64.
const RECORD: u64 = 32;

/// The longest NPY header read (NumPy's own are a few hundred bytes).
const MAX_HEADER: usize = 1 << 16;

/// Reads a trace one step at a time, so a long trace of many discs never sits in memory whole,
/// in any format `collide run --trace` writes (by the extension, [`super::TraceFormat`]).
/// Missing or repeated ids are not parse errors: they are reported in [`TraceStep::counts`] for
/// the validator to judge.
pub struct TraceReader<'a>(Trace<'a>);

enum Trace<'a> {
    Text(TextTrace<'a>),
    Npy(NpyTrace<'a>),
    Xyz(XyzTrace<'a>),
}

impl TraceReader<'_> {
    /// The next step of the trace, or None after its last.
    pub fn next_step(&mut self) -> Result<Option<TraceStep>> {
        match &mut self.0 {
            Trace::Text(t) => t.next_step(),
            Trace::Npy(t) => t.next_step(),
            Trace::Xyz(t) => t.next_step(),
        }
    }
}

/// Open a trace written for `input` (which gives N, L, r and S), in the format its extension
/// names.
pub fn read_trace<'a>(path: &'a Path, input: &'a Scene) -> Result<TraceReader<'a>> {
    Ok(TraceReader(match super::TraceFormat::of(path) {
        super::TraceFormat::Npy => Trace::Npy(open_npy(path, input)?),
        super::TraceFormat::Xyz => Trace::Xyz(open_xyz(path, input)?),
        super::TraceFormat::Text => Trace::Text(open_text(path, input)?),
    }))
}

/// A `.npy` trace: shape (S, N, 4), float64, C order, little-endian.
struct NpyTrace<'a> {
    path: &'a Path,
    input: &'a Scene,
    file: std::io::BufReader<std::fs::File>,
    steps: u64,
    next: u64,
    /// Where the current step's records start, for messages.
    at: u64,
    buf: Vec<u8>,
}

fn bad(path: &Path, msg: impl Into<String>) -> Error {
    Error::parse(path, 0, msg)
}

/// The value after `key` in an NPY header's dict (spaces removed), up to the next `,` or `}`
/// (a tuple up to its `)`).
fn dict_value<'h>(dict: &'h str, key: &str) -> Option<&'h str> {
    let from = dict.find(&format!("'{key}':"))? + key.len() + 3;
    let rest = &dict[from..];
    let end = if rest.starts_with('(') {
        rest.find(')')? + 1
    } else {
        rest.find([',', '}'])?
    };
    Some(&rest[..end])
}

/// Open a `.npy` trace of `input` and check its header against the scene and the file's length.
fn open_npy<'a>(path: &'a Path, input: &'a Scene) -> Result<NpyTrace<'a>> {
    let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let len = f.metadata().map_err(|e| Error::io(path, e))?.len();
    let mut file = std::io::BufReader::with_capacity(1 << 20, f);
    let mut head = [0u8; 8];
    file.read_exact(&mut head)
        .map_err(|_| bad(path, "not a NumPy file: shorter than its magic string"))?;
    if &head[..6] != b"\x93NUMPY" {
        return Err(bad(
            path,
            "not a NumPy file (no \\x93NUMPY magic): a .npy trace is what `collide run --trace \
             FILE.npy` writes; a text trace needs another extension",
        ));
    }
    let header_len = match head[6] {
        1 => {
            let mut b = [0u8; 2];
            file.read_exact(&mut b)
                .map_err(|_| bad(path, "the NumPy header is cut off"))?;
            u16::from_le_bytes(b) as usize
        }
        2 | 3 => {
            let mut b = [0u8; 4];
            file.read_exact(&mut b)
                .map_err(|_| bad(path, "the NumPy header is cut off"))?;
            u32::from_le_bytes(b) as usize
        }
        v => {
            return Err(bad(
                path,
                format!("NumPy format version {v} is not one collide reads (1-3)"),
            ));
        }
    };
    if header_len > MAX_HEADER {
        return Err(bad(
            path,
            format!("a NumPy header of {header_len} bytes (at most {MAX_HEADER})"),
        ));
    }
    let mut dict = vec![0u8; header_len];
    file.read_exact(&mut dict)
        .map_err(|_| bad(path, "the NumPy header is cut off"))?;
    let dict: String = std::str::from_utf8(&dict)
        .map_err(|_| bad(path, "the NumPy header is not text"))?
        .chars()
        .filter(|c| !c.is_whitespace())
        .collect();
    let descr = dict_value(&dict, "descr").unwrap_or("missing");
    if descr != "'<f8'" {
        return Err(bad(
            path,
            format!("the array holds {descr}, not little-endian float64 ('<f8')"),
        ));
    }
    if dict_value(&dict, "fortran_order") != Some("False") {
        return Err(bad(
            path,
            "the array is not in C order (fortran_order must be False)",
        ));
    }
    let shape: Vec<u64> = dict_value(&dict, "shape")
        .and_then(|t| t.strip_prefix('(')?.strip_suffix(')').map(str::to_string))
        .map(|t| {
            t.split(',')
                .filter(|d| !d.is_empty())
                .map(|d| d.parse::<u64>())
                .collect()
        })
        .transpose()
        .ok()
        .flatten()
        .ok_or_else(|| bad(path, "the NumPy header has no shape of whole numbers"))?;
    let n = input.n() as u64;
    let [steps, discs, 4] = shape[..] else {
        return Err(bad(
            path,
            format!("the array's shape is {shape:?}, not (S, N, 4)"),
        ));
    };
    if discs != n {
        return Err(bad(
            path,
            format!("the array holds {discs} discs a step; the scene has {n}"),
        ));
    }
    let data = len.saturating_sub(10 + if head[6] == 1 { 0 } else { 2 } + header_len as u64);
    let want = steps.checked_mul(n * RECORD);
    if want != Some(data) {
        let held = if n == 0 { 0 } else { data / (n * RECORD) };
        return Err(bad(
            path,
            format!(
                "the header says {steps} steps of {n} discs, the file holds {data} bytes of \
                 records ({held} whole steps): cut off or not this scene's"
            ),
        ));
    }
    Ok(NpyTrace {
        path,
        input,
        file,
        steps,
        next: 1,
        at: len - data,
        buf: vec![0; (n * RECORD) as usize],
    })
}

impl NpyTrace<'_> {
    /// The next step, or None after the last.
    fn next_step(&mut self) -> Result<Option<TraceStep>> {
        if self.next > self.steps {
            if self.next <= self.input.steps && self.input.n() > 0 {
                return Err(bad(
                    self.path,
                    format!(
                        "the trace ends before step {} of {}",
                        self.next, self.input.steps
                    ),
                ));
            }
            return Ok(None);
        }
        let step = self.next;
        if step > self.input.steps {
            return Err(bad(
                self.path,
                format!("the trace goes on past the last step {}", self.input.steps),
            ));
        }
        self.file
            .read_exact(&mut self.buf)
            .map_err(|e| Error::io(self.path, e))?;
        let n = self.input.n();
        let mut scene = self.input.clone();
        for (i, rec) in self.buf.chunks_exact(RECORD as usize).enumerate() {
            let v: [f64; 4] = std::array::from_fn(|k| {
                f64::from_le_bytes(rec[8 * k..8 * k + 8].try_into().expect("8 bytes"))
            });
            if let Some(k) = v.iter().position(|x| !x.is_finite()) {
                return Err(bad(
                    self.path,
                    format!(
                        "step {step}, disc {i} (byte {}): its {} is {}, not a finite number",
                        self.at + i as u64 * RECORD + 8 * k as u64,
                        ["x", "y", "vx", "vy"][k],
                        v[k]
                    ),
                ));
            }
            (scene.x[i], scene.y[i], scene.vx[i], scene.vy[i]) = (v[0], v[1], v[2], v[3]);
        }
        self.at += n as u64 * RECORD;
        self.next += 1;
        Ok(Some(TraceStep {
            step,
            scene,
            counts: vec![1; n],
        }))
    }
}

/// An extended-XYZ trace, as `collide run --trace FILE.xyz` writes it: per step a count
/// line, a comment line with the box, the columns and the step (`Time=`), and one line a disc
/// (`id Ar x y 0 vx vy 0 r`).
struct XyzTrace<'a> {
    path: &'a Path,
    input: &'a Scene,
    lines: super::read::Lines<'a, std::io::BufReader<std::fs::File>>,
    next: u64,
}

/// The columns collide writes and reads back.
const PROPERTIES: &str = "Properties=id:I:1:species:S:1:pos:R:3:velo:R:3:radius:R:1";

/// Open an `.xyz` trace of `input`.
fn open_xyz<'a>(path: &'a Path, input: &'a Scene) -> Result<XyzTrace<'a>> {
    let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    Ok(XyzTrace {
        path,
        input,
        lines: super::read::Lines::new(path, std::io::BufReader::with_capacity(1 << 20, f)),
        next: 1,
    })
}

impl XyzTrace<'_> {
    /// The next frame, or None at the end of the file.
    fn next_step(&mut self) -> Result<Option<TraceStep>> {
        let (path, input, step) = (self.path, self.input, self.next);
        let n = input.n();
        // The count line (blank lines between frames are allowed).
        let (no, count) = loop {
            match self.lines.next_line()? {
                None if step <= input.steps && n > 0 => {
                    return Err(Error::parse(
                        path,
                        0,
                        format!("the trace ends before step {step} of {}", input.steps),
                    ));
                }
                None => return Ok(None),
                Some((_, l)) if l.trim().is_empty() => continue,
                Some((no, l)) => break (no, l.trim().to_string()),
            }
        };
        if count.parse::<usize>().ok() != Some(n) {
            return Err(Error::parse(
                path,
                no,
                format!("expected the frame's disc count {n} here, found '{count}'"),
            ));
        }
        if step > input.steps {
            return Err(Error::parse(
                path,
                no,
                format!("the trace goes on past the last step {}", input.steps),
            ));
        }
        let lattice = format!("Lattice=\"{l} 0 0 0 {l} 0 0 0 1\"", l = input.l);
        let time = format!("Time={step}");
        match self.lines.next_line()? {
            Some((no, c)) => {
                let fields: Vec<&str> = c.split_ascii_whitespace().collect();
                if !c.contains(&lattice)
                    || !fields.contains(&PROPERTIES)
                    || !fields.contains(&time.as_str())
                {
                    return Err(Error::parse(
                        path,
                        no,
                        format!(
                            "the comment line of step {step} must hold {lattice}, {PROPERTIES} \
                             and {time} (the box, the columns and the step collide writes)"
                        ),
                    ));
                }
            }
            None => {
                return Err(Error::parse(
                    path,
                    no,
                    format!("the trace ends inside step {step}"),
                ));
            }
        }
        // NaN where an id is missing, as the text reader leaves it (the validator reports it).
        let mut scene = input.clone();
        for c in [&mut scene.x, &mut scene.y, &mut scene.vx, &mut scene.vy] {
            c.fill(f64::NAN);
        }
        let mut counts = vec![0u32; n];
        for k in 0..n {
            let Some((no, line)) = self.lines.next_line()? else {
                return Err(Error::parse(
                    path,
                    0,
                    format!("the trace ends inside step {step}: {k} of its {n} lines"),
                ));
            };
            let f: Vec<&str> = line.split_ascii_whitespace().collect();
            if f.len() != 9 {
                return Err(Error::parse(
                    path,
                    no,
                    format!(
                        "expected 9 values 'id species x y z vx vy vz radius', found {}",
                        f.len()
                    ),
                ));
            }
            let id = f[0]
                .parse::<usize>()
                .ok()
                .filter(|&i| i < n)
                .ok_or_else(|| {
                    Error::parse(
                        path,
                        no,
                        format!("id: '{}' is not an id of 0..{}", f[0], n - 1),
                    )
                })?;
            let num = |k: usize, what: &str| -> Result<f64> {
                f[k].parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| {
                        Error::parse(
                            path,
                            no,
                            format!("{what}: '{}' is not a finite number", f[k]),
                        )
                    })
            };
            let v = [num(2, "x")?, num(3, "y")?, num(5, "vx")?, num(6, "vy")?];
            if num(4, "z")? != 0.0 || num(7, "vz")? != 0.0 || num(8, "radius")? != input.r {
                return Err(Error::parse(
                    path,
                    no,
                    format!(
                        "z and vz must be 0 and the radius {} (a disc of this scene)",
                        input.r
                    ),
                ));
            }
            counts[id] += 1;
            (scene.x[id], scene.y[id], scene.vx[id], scene.vy[id]) = (v[0], v[1], v[2], v[3]);
        }
        self.next += 1;
        Ok(Some(TraceStep {
            step,
            scene,
            counts,
        }))
    }
}
