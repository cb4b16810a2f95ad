//! Output without a gather: the final state, the trace (text, NPY, extended XYZ) and the
//! checkpoints are written by every rank at once into one file. For a state, each disc goes to
//! the rank owning its block of ids ([`super::input::Blocks`]), which formats the block; the
//! blocks' byte offsets are an exclusive prefix sum of their lengths, and each rank writes its
//! block at its offset ([`SharedFile`]). A checkpoint keeps the engine's order, which is the
//! strips' order, so each rank formats its own discs where they are. Rank 0 renames a file
//! into place only when every rank has written it; a failed write on any rank is every rank's
//! error, and the temporary file goes.

use super::Comm;
use super::input::{Blocks, agreed, round_len};
use crate::error::Result;
use crate::format::{SharedFile, TraceFormat};
use crate::scene::Scene;
use std::path::{Path, PathBuf};

/// A file the ranks write together: rank 0 creates it (under a temporary name) and every
/// other rank opens it by that name. Fails on every rank if it fails on one.
pub fn open_shared(comm: &mut Comm, target: &Path) -> Result<SharedFile> {
    if comm.rank == 0 {
        let made = agreed(comm, SharedFile::create(target))?;
        let mut name = made.tmp().as_os_str().as_encoded_bytes().to_vec();
        comm.broadcast(&mut name);
        agreed(comm, Ok(made))
    } else {
        agreed(comm, Ok(()))?;
        let mut name = Vec::new();
        comm.broadcast(&mut name);
        // A Unix path is its bytes.
        let tmp =
            PathBuf::from(<std::ffi::OsString as std::os::unix::ffi::OsStringExt>::from_vec(name));
        agreed(comm, SharedFile::open(target, &tmp))
    }
}

/// Write `bytes` at this rank's place after `base` (the ranks' pieces follow one another in
/// rank order), then make sure every rank wrote: returns the length of all the pieces.
pub fn write_pieces(comm: &mut Comm, file: &SharedFile, base: u64, bytes: &[u8]) -> Result<u64> {
    let lens = comm.all_gather_u64(&[bytes.len() as u64]);
    let before: u64 = lens[..comm.rank].iter().map(|v| v[0]).sum();
    let total: u64 = lens.iter().map(|v| v[0]).sum();
    let wrote = file.write_at(bytes, base + before);
    agreed(comm, wrote)?;
    Ok(total)
}

/// Flush every rank's writes and rename the file into place on rank 0; every rank learns
/// whether that worked.
pub fn commit_shared(comm: &mut Comm, file: SharedFile) -> Result<()> {
    agreed(comm, file.flush())?;
    let done = file.commit();
    // Only rank 0 renames; its verdict is everyone's.
    let mine = if comm.rank == 0 { done } else { Ok(()) };
    agreed(comm, mine)
}

/// The buffers of a state's writing, kept from step to step (a trace writes every step, and
/// fresh pages cost more than the copies into them).
#[derive(Default)]
pub struct Scratch {
    dest: Vec<u32>,
    send: Vec<u8>,
    recv: Vec<u8>,
    block: Option<Scene>,
}

/// Bytes of a disc on its way to its block: id, then x, y, vx, vy.
const RECORD: usize = 36;

/// A state of every rank's `own` discs (`disc(i)` is the i-th: its id and `[x, y, vx, vy]`
/// in f64) after `step`, of a scene of `n` discs in a box `(l, r)`, written in `format` at
/// offset `base` of `file`: returns its length in bytes.
///
/// Each disc is packed straight into the message to its block's owner, which places it in its
/// block's columns; the block's text is formatted and written in pieces at its offset, found
/// from the lengths of every rank's block before any is formatted, so no rank holds a text.
#[allow(clippy::too_many_arguments)]
pub fn write_state(
    comm: &mut Comm,
    scratch: &mut Scratch,
    file: &SharedFile,
    format: TraceFormat,
    step: u64,
    n: usize,
    (l, r): (f64, f64),
    base: u64,
    own: usize,
    disc: impl Fn(usize) -> (u32, [f64; 4]),
) -> Result<u64> {
    let (p, me) = (comm.size, comm.rank);
    let blocks = Blocks::new(n, p);
    let ids = blocks.ids(me);
    let s = scratch.block.get_or_insert_with(|| Scene::new(l, r, 0));
    for col in [&mut s.x, &mut s.y, &mut s.vx, &mut s.vy] {
        col.resize(ids.len(), 0.0);
    }
    // In rounds (`round_len`), so the messages stay a few megabytes whatever the scene: every
    // rank takes part in as many rounds as the rank with the most discs.
    let round = round_len(RECORD, p);
    let rounds = comm
        .all_gather_u64(&[own.div_ceil(round) as u64])
        .iter()
        .map(|v| v[0])
        .max()
        .unwrap_or(0);
    let dest = &mut scratch.dest;
    for k in 0..rounds as usize {
        let mine = (k * round).min(own)..((k + 1) * round).min(own);
        dest.clear();
        dest.extend(mine.clone().map(|i| blocks.owner(disc(i).0) as u32));
        let mut at = vec![0usize; p + 1];
        for &q in dest.iter() {
            if q as usize != me {
                at[q as usize + 1] += RECORD;
            }
        }
        for q in 0..p {
            at[q + 1] += at[q];
        }
        let send = &mut scratch.send;
        send.clear();
        send.resize(at[p], 0);
        let mut fill = at.clone();
        for (i, &q) in mine.zip(dest.iter()) {
            let (id, v) = disc(i);
            let q = q as usize;
            if q == me {
                // This rank's own block: straight into its columns.
                let k = id as usize - ids.start;
                (s.x[k], s.y[k], s.vx[k], s.vy[k]) = (v[0], v[1], v[2], v[3]);
                continue;
            }
            let rec = &mut send[fill[q]..fill[q] + RECORD];
            rec[..4].copy_from_slice(&id.to_le_bytes());
            for (k, x) in v.iter().enumerate() {
                rec[4 + 8 * k..12 + 8 * k].copy_from_slice(&x.to_le_bytes());
            }
            fill[q] += RECORD;
        }
        comm.all_to_all_into(send, &at, &mut scratch.recv);
        for c in scratch.recv.chunks_exact(RECORD) {
            // Every id of the block arrives once: each disc is on one rank, which sends it
            // once to the owner of its block.
            let k = u32::from_le_bytes(c[..4].try_into().expect("4 bytes")) as usize - ids.start;
            let f = |j: usize| f64::from_le_bytes(c[4 + 8 * j..12 + 8 * j].try_into().expect("8"));
            (s.x[k], s.y[k], s.vx[k], s.vy[k]) = (f(0), f(1), f(2), f(3));
        }
    }
    if format != TraceFormat::Text {
        let mut bytes = if comm.rank == 0 {
            crate::format::frame_header(format, step, n, l)
        } else {
            Vec::new()
        };
        bytes.extend_from_slice(&crate::format::block_bytes(format, step, ids.start, s));
        return write_pieces(comm, file, base, &bytes);
    }
    let len = crate::format::block_text_len(step, ids.start, s);
    let lens = comm.all_gather_u64(&[len]);
    let mut offset = base + lens[..comm.rank].iter().map(|v| v[0]).sum::<u64>();
    let end = offset + len;
    let wrote = crate::format::stream_block_text(step, ids.start, s, |piece| {
        file.write_at(piece, offset)?;
        offset += piece.len() as u64;
        Ok(())
    })
    .and_then(|()| {
        if offset == end {
            Ok(())
        } else {
            Err(crate::error::Error::Usage(format!(
                "internal error: a block of the state took {} bytes where {len} were measured",
                offset + len - end
            )))
        }
    });
    agreed(comm, wrote)?;
    Ok(lens.iter().map(|v| v[0]).sum())
}
