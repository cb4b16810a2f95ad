//! Writers for the final state and the trace, byte for byte like the course's printer
//! (`printf("%d %d %.8f %.8f %.8f %.8f\n")` with a zero of either sign written `0.00000000`).
//!
//! Files are written under a temporary name beside the target and renamed only when complete,
//! so a failed or interrupted run never leaves a truncated file under the name asked for.

use crate::error::{Error, Result};
use crate::scene::Scene;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

fn push_fixed8(out: &mut Vec<u8>, v: f64) {
    let start = out.len();
    // `{:.8}` rounds the exact binary value half-to-even, as glibc's printf does.
    write!(out, "{v:.8}").expect("writing to a Vec cannot fail");
    if &out[start..] == b"-0.00000000" {
        out.remove(start);
    }
}

/// Append one output line `step i x y vx vy` to `out`.
pub fn format_disc_line(out: &mut Vec<u8>, step: u64, id: usize, x: f64, y: f64, vx: f64, vy: f64) {
    write!(out, "{step} {id} ").expect("writing to a Vec cannot fail");
    push_fixed8(out, x);
    out.push(b' ');
    push_fixed8(out, y);
    out.push(b' ');
    push_fixed8(out, vx);
    out.push(b' ');
    push_fixed8(out, vy);
    out.push(b'\n');
}

fn append_state(buf: &mut Vec<u8>, step: u64, s: &Scene) {
    for i in 0..s.n() {
        format_disc_line(buf, step, i, s.x[i], s.y[i], s.vx[i], s.vy[i]);
    }
}

/// Temporary files not yet committed, so an interrupt (Ctrl-C) can remove them. Touched only
/// when a file is created, committed or dropped: never on the simulation's hot path.
static PENDING: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

fn pending() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    // A panic while holding this lock leaves a list that is still usable.
    PENDING.lock().unwrap_or_else(|e| e.into_inner())
}

/// Remove every temporary file not yet committed (called on interrupt).
pub fn remove_pending() {
    for p in pending().drain(..) {
        let _ = std::fs::remove_file(p);
    }
}

/// A file written under a temporary name and renamed over the target by [`AtomicFile::commit`].
/// Dropped without commit, or interrupted (see [`remove_pending`]), it removes the temporary
/// file.
pub struct AtomicFile {
    target: PathBuf,
    tmp: PathBuf,
    out: Option<BufWriter<File>>,
}

impl AtomicFile {
    /// Create the temporary file beside `target`.
    pub fn create(target: &Path) -> Result<Self> {
        let name = target
            .file_name()
            .ok_or_else(|| Error::Usage(format!("{}: not a file name", target.display())))?;
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(name);
        tmp_name.push(format!(".tmp{}", std::process::id()));
        let tmp = target.with_file_name(tmp_name);
        let f = File::create(&tmp).map_err(|e| Error::io(target, e))?;
        pending().push(tmp.clone());
        Ok(AtomicFile {
            target: target.to_path_buf(),
            tmp,
            out: Some(BufWriter::with_capacity(1 << 20, f)),
        })
    }

    /// Append bytes.
    pub fn write_all(&mut self, bytes: &[u8]) -> Result<()> {
        let out = self.out.as_mut().expect("not yet committed");
        out.write_all(bytes).map_err(|e| Error::io(&self.target, e))
    }

    /// Flush, sync and rename over the target.
    pub fn commit(mut self) -> Result<()> {
        let out = self.out.take().expect("committed once");
        let f = out
            .into_inner()
            .map_err(|e| Error::io(&self.target, e.into_error()))?;
        f.sync_all().map_err(|e| Error::io(&self.target, e))?;
        drop(f);
        let done = std::fs::rename(&self.tmp, &self.target).map_err(|e| Error::io(&self.target, e));
        if done.is_err() {
            let _ = std::fs::remove_file(&self.tmp);
        }
        pending().retain(|p| p != &self.tmp);
        done
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.out.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
            pending().retain(|p| p != &self.tmp);
        }
    }
}

/// Write the final state (`step` = S) to `path`, atomically.
pub fn write_state(path: &Path, step: u64, s: &Scene) -> Result<()> {
    let mut f = AtomicFile::create(path)?;
    let mut buf = Vec::with_capacity(s.n() * 64);
    append_state(&mut buf, step, s);
    f.write_all(&buf)?;
    f.commit()
}

/// The layout of a trace file, chosen by its extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TraceFormat {
    /// The course's text (`step i x y vx vy`, 8 decimals): any extension but the two below.
    Text,
    /// A NumPy array (`.npy`, format 1.0) of shape (S, N, 4): float64 x, y, vx, vy for steps
    /// 1..S in id order, little-endian, C order, so `numpy.load(FILE, mmap_mode="r")` maps
    /// it without reading it.
    Npy,
    /// Extended XYZ (`.xyz`), one frame per step, as OVITO and ASE read it: the box as
    /// `Lattice`, the columns named in `Properties` (id, species, position, velocity, radius;
    /// z is 0). The species is `Ar`, since ASE accepts chemical symbols only.
    Xyz,
}

impl TraceFormat {
    /// The format for a file name.
    pub fn of(path: &Path) -> Self {
        match path.extension().and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case("npy") => TraceFormat::Npy,
            Some(e) if e.eq_ignore_ascii_case("xyz") => TraceFormat::Xyz,
            _ => TraceFormat::Text,
        }
    }
}

/// The NPY 1.0 header of a float64 array of `shape`: the magic string, the version, the
/// header's length and a Python dict literal padded with spaces so the data starts at a
/// multiple of 64 bytes (what NumPy itself writes, and what memory-mapping wants).
pub fn npy_header(shape: &[u64]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let tuple = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let mut dict = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {tuple}, }}");
    // 6 magic + 2 version + 2 length bytes, then the dict and a newline.
    while (10 + dict.len() + 1) % 64 != 0 {
        dict.push(' ');
    }
    dict.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out
}

/// A trace being written, one step at a time, in the format its extension names; renamed
/// into place by [`TraceWriter::finish`]. Memory stays O(N) whatever the number of steps.
pub struct TraceWriter {
    file: AtomicFile,
    format: TraceFormat,
    buf: Vec<u8>,
}

impl TraceWriter {
    /// Start a trace of `scene` (its N, L, r and S) at `path`.
    pub fn create(path: &Path, scene: &Scene) -> Result<Self> {
        let format = TraceFormat::of(path);
        let mut file = AtomicFile::create(path)?;
        if format == TraceFormat::Npy {
            file.write_all(&npy_header(&[scene.steps, scene.n() as u64, 4]))?;
        }
        Ok(TraceWriter {
            file,
            format,
            buf: Vec::new(),
        })
    }

    /// Append the state after `step`.
    pub fn step(&mut self, step: u64, s: &Scene) -> Result<()> {
        self.buf.clear();
        match self.format {
            TraceFormat::Text => append_state(&mut self.buf, step, s),
            TraceFormat::Npy => {
                self.buf.reserve(32 * s.n());
                for i in 0..s.n() {
                    for v in [s.x[i], s.y[i], s.vx[i], s.vy[i]] {
                        self.buf.extend_from_slice(&v.to_le_bytes());
                    }
                }
            }
            TraceFormat::Xyz => {
                let b = &mut self.buf;
                // The third dimension is flat: OVITO and ASE want 3-vectors.
                write!(
                    b,
                    "{}\nLattice=\"{l} 0 0 0 {l} 0 0 0 1\" Properties=id:I:1:species:S:1:pos:R:3:velo:R:3:radius:R:1 \
                     Time={step} pbc=\"F F F\"\n",
                    s.n(),
                    l = s.l
                )
                .expect("writing to a Vec cannot fail");
                for i in 0..s.n() {
                    write!(b, "{i} Ar ").expect("writing to a Vec cannot fail");
                    push_fixed8(b, s.x[i]);
                    b.push(b' ');
                    push_fixed8(b, s.y[i]);
                    b.extend_from_slice(b" 0 ");
                    push_fixed8(b, s.vx[i]);
                    b.push(b' ');
                    push_fixed8(b, s.vy[i]);
                    writeln!(b, " 0 {}", s.r).expect("writing to a Vec cannot fail");
                }
            }
        }
        self.file.write_all(&self.buf)
    }

    /// Complete the trace.
    pub fn finish(self) -> Result<()> {
        self.file.commit()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_header_is_numpys() {
        // What numpy.save writes for np.zeros((3, 2, 4)): the same 128 bytes.
        let h = npy_header(&[3, 2, 4]);
        assert_eq!(h.len() % 64, 0);
        assert_eq!(&h[..8], b"\x93NUMPY\x01\x00");
        let text = std::str::from_utf8(&h[10..]).unwrap();
        assert!(text.starts_with("{'descr': '<f8', 'fortran_order': False, 'shape': (3, 2, 4), }"));
        assert!(text.ends_with(" \n"));
        assert_eq!(u16::from_le_bytes([h[8], h[9]]) as usize, h.len() - 10);
    }

    #[test]
    fn matches_printf() {
        let mut b = Vec::new();
        format_disc_line(&mut b, 100, 7, 12.5, 3.0, -0.25, -0.0);
        assert_eq!(
            String::from_utf8(b).unwrap(),
            "100 7 12.50000000 3.00000000 -0.25000000 0.00000000\n"
        );
        let mut b = Vec::new();
        format_disc_line(&mut b, 1, 0, -1e-12, 0.123456785, 1e15, 2.5e-9);
        // 0.123456785 is stored below the half, so it rounds down like printf does.
        assert_eq!(
            String::from_utf8(b).unwrap(),
            "1 0 0.00000000 0.12345678 1000000000000000.00000000 0.00000000\n"
        );
    }
}
