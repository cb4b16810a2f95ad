//! Output without a gather: the final state, the trace (text, NPY, extended XYZ) and the
//! checkpoints are written by every rank at once into one file. For a state, each disc goes to
//! the rank owning its block of ids ([`super::input::Blocks`]), which formats the block; the
//! blocks' byte offsets are an exclusive prefix sum of their lengths, and each rank writes its
//! block at its offset ([`SharedFile`]). A checkpoint keeps the engine's order, which is the
//! strips' order, so each rank formats its own discs where they are. Rank 0 renames a file
//! into place only when every rank has written it; a failed write on any rank is every rank's
//! error, and the temporary file goes.

use super::Comm;
use super::input::{Blocks, DISC, Rounds, agreed, disc_of, put_disc};
use crate::error::Result;
use crate::format::split::Disc;
use crate::format::{SharedFile, TraceFormat};
use crate::physics::scene::Scene;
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
    let (before, total) = place_pieces(comm, bytes.len() as u64);
    let wrote = file.write_at(bytes, base + before);
    agreed(comm, wrote)?;
    Ok(total)
}

/// Where this rank's piece of `len` bytes goes among every rank's pieces, in rank order: the
/// bytes of the pieces before it (an exclusive prefix sum), and of all of them.
fn place_pieces(comm: &mut Comm, len: u64) -> (u64, u64) {
    let lens = comm.all_gather_u64(&[len]);
    let before = lens[..comm.rank].iter().map(|v| v[0]).sum();
    (before, lens.iter().map(|v| v[0]).sum())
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
    rounds: Rounds,
    block: Option<Scene>,
}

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
    let blocks = Blocks::new(n, comm.size);
    let ids = blocks.ids(comm.rank);
    let s = scratch.block.get_or_insert_with(|| Scene::new(l, r, 0));
    for col in [&mut s.x, &mut s.y, &mut s.vx, &mut s.vy] {
        col.resize(ids.len(), 0.0);
    }
    let s = std::cell::RefCell::new(s);
    // Every id of the block arrives once: each disc is on one rank, which sends it once to the
    // owner of its block; this rank's own block goes straight into its columns.
    let place = |(id, [x, y, vx, vy]): Disc| {
        let (s, k) = (&mut *s.borrow_mut(), id as usize - ids.start);
        (s.x[k], s.y[k], s.vx[k], s.vy[k]) = (x, y, vx, vy);
    };
    scratch.rounds.run(
        comm,
        own,
        DISC,
        |i| blocks.owner(disc(i).0),
        |i, slot| put_disc(&disc(i), slot),
        Some(&mut |i| place(disc(i))),
        |bytes| bytes.chunks_exact(DISC).map(disc_of).for_each(place),
    );
    let s = s.into_inner();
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
    let (before, total) = place_pieces(comm, len);
    let mut offset = base + before;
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
            // A bug, not a user's mistake: reported as an I/O failure of the file (exit 1).
            Err(crate::error::Error::io(
                file.target(),
                std::io::Error::other(format!(
                    "internal error: a block of the state took {} bytes where {len} were \
                     measured",
                    offset + len - end
                )),
            ))
        }
    });
    agreed(comm, wrote)?;
    Ok(total)
}
