//! Writers for the final state and the trace, byte for byte like the course's printer (the
//! lines from `fixed8.rs`), each written through an `AtomicFile` (`atomic.rs`): the final
//! state streamed as its parallel pieces are formatted, and the text, NPY and extended-XYZ
//! traces step by step.

use super::atomic::AtomicFile;
use super::fixed8::*;
use crate::error::Result;
use crate::physics::scene::Scene;
use std::io::Write;
use std::path::Path;

/// Discs formatted per task when a state is formatted in parallel.
const CHUNK: usize = 8192;

/// Append the lines of chunk `c` (discs `c CHUNK` on) of `s` after `step` to `out`; the
/// disc at index `i` of `s` has id `first_id + i`.
fn format_chunk(out: &mut Vec<u8>, c: usize, step: u64, s: &Scene, first_id: usize) {
    let step = StepText::new(step);
    for i in c * CHUNK..((c + 1) * CHUNK).min(s.n()) {
        format_line_after(out, &step, first_id + i, [s.x[i], s.y[i], s.vx[i], s.vy[i]]);
    }
}

/// The bytes of a step of a trace of `format`, or of the final state (`Text`), for the discs
/// of `s`, the disc at index `i` having id `first_id + i`: what a whole scene's trace holds
/// for those ids, without a frame's header ([`frame_header`]). The distributed engine's rank
/// formats its block of ids with it, to write at the block's offset.
pub fn block_bytes(format: TraceFormat, step: u64, first_id: usize, s: &Scene) -> Vec<u8> {
    let mut out = Vec::new();
    match format {
        TraceFormat::Text => stream_block_text(step, first_id, s, |part| {
            out.extend_from_slice(part);
            Ok::<(), std::convert::Infallible>(())
        })
        .unwrap_or_else(|e| match e {}),
        TraceFormat::Npy => npy_records(&mut out, s),
        TraceFormat::Xyz => xyz_lines(&mut out, first_id, s),
    }
    out
}

/// The length in bytes of the text [`block_bytes`] gives for `s` after `step` (`Text`),
/// found without keeping the text: the distributed engine's rank learns its block's offset
/// from it before formatting, and then streams the block ([`stream_block_text`]).
pub fn block_text_len(step: u64, first_id: usize, s: &Scene) -> u64 {
    let step = StepText::new(step);
    super::par::map_with(s.n().div_ceil(CHUNK), Vec::new, |scratch, c| {
        (c * CHUNK..((c + 1) * CHUNK).min(s.n()))
            .map(|i| {
                let v = [s.x[i], s.y[i], s.vx[i], s.vy[i]];
                line_len(&step, first_id + i, v, scratch) as u64
            })
            .sum::<u64>()
    })
    .into_iter()
    .sum()
}

/// The text of [`block_bytes`] (`Text`) passed to `sink` piece by piece, in order, as
/// [`stream_state`] passes a whole state's.
pub fn stream_block_text<E>(
    step: u64,
    first_id: usize,
    s: &Scene,
    sink: impl FnMut(&[u8]) -> std::result::Result<(), E>,
) -> std::result::Result<(), E> {
    stream_state_in(&Pieces::new(), step, s, first_id, sink)
}

/// What a trace of `format` writes before a step's discs: an extended-XYZ frame's two lines
/// (`n` discs in a box of side `l`), else nothing.
pub fn frame_header(format: TraceFormat, step: u64, n: usize, l: f64) -> Vec<u8> {
    let mut b = Vec::new();
    if format == TraceFormat::Xyz {
        // The third dimension is flat: OVITO and ASE want 3-vectors.
        write!(
            b,
            "{n}\nLattice=\"{l} 0 0 0 {l} 0 0 0 1\" Properties=id:I:1:species:S:1:pos:R:3:velo:R:3:radius:R:1 \
             Time={step} pbc=\"F F F\"\n"
        )
        .expect("writing to a Vec cannot fail");
    }
    b
}

/// The bytes a trace of `format` starts with, for a scene of `n` discs and `steps` steps.
pub fn trace_preamble(format: TraceFormat, steps: u64, n: usize) -> Vec<u8> {
    match format {
        TraceFormat::Npy => npy_header(&[steps, n as u64, 4]),
        _ => Vec::new(),
    }
}

/// The NPY records of the discs of `s`: x, y, vx, vy as little-endian float64.
fn npy_records(b: &mut Vec<u8>, s: &Scene) {
    b.reserve(32 * s.n());
    for i in 0..s.n() {
        for v in [s.x[i], s.y[i], s.vx[i], s.vy[i]] {
            b.extend_from_slice(&v.to_le_bytes());
        }
    }
}

/// The extended-XYZ lines of the discs of `s`, ids from `first_id`.
fn xyz_lines(b: &mut Vec<u8>, first_id: usize, s: &Scene) {
    for i in 0..s.n() {
        write!(b, "{} Ar ", first_id + i).expect("writing to a Vec cannot fail");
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

/// The output text of `s` after `step` (`step i x y vx vy`, one line per disc, in id order).
pub fn state_text(step: u64, s: &Scene) -> Vec<u8> {
    let mut buf = Vec::with_capacity(s.n() * 64);
    stream_state(step, s, |p| {
        buf.extend_from_slice(p);
        Ok::<(), std::convert::Infallible>(())
    })
    .unwrap_or_else(|e| match e {});
    buf
}

/// Write the final state (`step` = S) to `path`, atomically.
pub fn write_state(path: &Path, step: u64, s: &Scene) -> Result<()> {
    let mut f = AtomicFile::create(path)?;
    // Handed to the disk as it goes (`AtomicFile::write_all`), so the formatting, the copy
    // into the page cache and the disk's writing overlap instead of following one another.
    stream_state(step, s, |part| f.write_all(part))?;
    f.commit()
}

/// The text of `s` after `step` (as [`state_text`]) passed to `sink` piece by piece, in
/// order: the pieces are formatted in parallel and each is passed on as soon as it and those
/// before it are done, so the writing overlaps the formatting. Stops at `sink`'s first error.
pub fn stream_state<E>(
    step: u64,
    s: &Scene,
    sink: impl FnMut(&[u8]) -> std::result::Result<(), E>,
) -> std::result::Result<(), E> {
    stream_state_in(&Pieces::new(), step, s, 0, sink)
}

/// Spare buffers for the pieces of a state: a few of them, warm in the cache, instead of 6 MB
/// of fresh pages for 100 000 discs (a trace keeps them from step to step).
type Pieces = crossbeam::queue::SegQueue<Vec<u8>>;

/// [`stream_state`] with its pieces' buffers taken from and given back to `free`, the disc at
/// index `i` of `s` having id `first_id + i`.
fn stream_state_in<E>(
    free: &Pieces,
    step: u64,
    s: &Scene,
    first_id: usize,
    mut sink: impl FnMut(&[u8]) -> std::result::Result<(), E>,
) -> std::result::Result<(), E> {
    super::par::for_each_in_order(
        s.n().div_ceil(CHUNK),
        |c| {
            let mut out = free.pop().unwrap_or_else(|| Vec::with_capacity(64 * CHUNK));
            out.clear();
            format_chunk(&mut out, c, step, s, first_id);
            out
        },
        |part| {
            let done = sink(&part);
            free.push(part);
            done
        },
    )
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
    /// The text of a step, chunk by chunk (text traces), kept from step to step.
    /// The text trace's piece buffers, kept from step to step.
    pieces: Pieces,
}

impl TraceWriter {
    /// Start a trace at `path` of `frames` steps of `scene` (all its S, or those a resumed
    /// run has left: the NPY header counts the frames the file will hold).
    pub fn create(path: &Path, scene: &Scene, frames: u64) -> Result<Self> {
        let format = TraceFormat::of(path);
        let mut file = AtomicFile::create(path)?;
        file.write_all(&trace_preamble(format, frames, scene.n()))?;
        Ok(TraceWriter {
            file,
            format,
            buf: Vec::new(),
            pieces: Pieces::new(),
        })
    }

    /// Append the state after `step`.
    pub fn step(&mut self, step: u64, s: &Scene) -> Result<()> {
        self.buf.clear();
        match self.format {
            TraceFormat::Text => {
                // Passed on piece by piece as formatted: joining 6 MB a step first cost a copy
                // of each, and writing after the formatting left the helpers' cores idle.
                let file = &mut self.file;
                return stream_state_in(&self.pieces, step, s, 0, |p| file.write_all(p));
            }
            TraceFormat::Npy => npy_records(&mut self.buf, s),
            TraceFormat::Xyz => {
                self.buf
                    .extend_from_slice(&frame_header(self.format, step, s.n(), s.l));
                xyz_lines(&mut self.buf, 0, s);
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

    /// A block's length is found without its text, exactly, for values of every kind: near
    /// powers of ten (where rounding adds a digit), negatives that round to zero, huge and
    /// non-finite ones (the slow path); and its streamed text is its bytes.
    #[test]
    #[cfg_attr(
        miri,
        ignore = "thousands of lines on helper threads; the arithmetic is tested apart"
    )]
    fn a_blocks_length_is_its_texts() {
        let mut s = Scene::new(1e6, 1.0, 3);
        let edge = [
            0.0,
            -0.0,
            9.999999995,
            9.999999994999,
            99.999999996,
            -0.000000004,
            -0.000000005,
            -0.000000006,
            1e-300,
            4.5e7,
            4.5e7 - 1e-8,
            1e11,
            68719476735.99999,
            68719476736.0,
            1e20,
            -1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            123.456,
            -999999.999999999,
        ];
        let mut k = 0u64;
        for &a in &edge {
            for &b in &edge {
                k = k
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let c = (k >> 11) as f64 / (1u64 << 53) as f64 * 2e4 - 1e4;
                s.push(a, b, c, -a);
            }
        }
        for (step, first) in [(3u64, 0usize), (1_000_000, 987_654_321)] {
            let want = block_bytes(TraceFormat::Text, step, first, &s);
            assert_eq!(block_text_len(step, first, &s), want.len() as u64);
            let mut got = Vec::new();
            stream_block_text(step, first, &s, |p| {
                got.extend_from_slice(p);
                Ok::<(), ()>(())
            })
            .unwrap();
            assert!(got == want);
        }
    }

    /// A state of many chunks, streamed and written to a file, is its lines in id order.
    #[test]
    #[cfg_attr(
        miri,
        ignore = "41 000 lines on the rayon pool; the writes are the other tests'"
    )]
    fn a_state_of_many_chunks_streams_and_writes_in_order() {
        let n = 5 * CHUNK + 17;
        let mut s = Scene::new(1e6, 1.0, 9);
        for i in 0..n {
            let f = i as f64;
            s.x.push(f * 1.5 + 0.123456785);
            s.y.push(1e6 - f);
            s.vx.push(-f / 7.0);
            s.vy.push(f.sin());
        }
        let mut want = Vec::new();
        for i in 0..n {
            format_disc_line(&mut want, 9, i, s.x[i], s.y[i], s.vx[i], s.vy[i]);
        }
        let mut got = Vec::new();
        let mut pieces = 0;
        stream_state(9, &s, |p| {
            pieces += 1;
            got.extend_from_slice(p);
            Ok::<(), ()>(())
        })
        .unwrap();
        assert_eq!(pieces, n.div_ceil(CHUNK));
        assert!(got == want, "streamed text differs");
        assert!(state_text(9, &s) == want, "state_text differs");
        let path = std::env::temp_dir().join(format!("collide-state-{}.txt", std::process::id()));
        write_state(&path, 9, &s).unwrap();
        assert!(
            std::fs::read(&path).unwrap() == want,
            "written file differs"
        );
        let _ = std::fs::remove_file(&path);
    }
}
