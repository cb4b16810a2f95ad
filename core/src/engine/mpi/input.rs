//! The scene as the ranks start it: no rank reads or holds the whole of it. Rank 0 reads the
//! header; every rank parses the lines that start in its byte range of the body
//! ([`crate::format::split`]); the checks of the whole file (count, repeated ids) are made over
//! the ranks' reports, and a bad line anywhere ends every rank with the message and line
//! number one process gives. What a rank holds after reading is its share of the file; the
//! engine then routes every disc to its strip's owner ([`route`]).
//!
//! Inputs that are not a regular scene file (a preset, a checkpoint, a pipe) are read whole on
//! rank 0 and handed out by the same routing: rank 0 holds them for the read only.

use super::Comm;
use super::wire::{Pack, Unpack};
use crate::error::{Error, Result};
use crate::format::split::{self, Disc, Head, Part, Share};
use crate::physics::real::Precision;
use crate::physics::scene::Scene;
use crate::state::start::Resume;
use std::path::Path;

/// What a rank starts with: the box and its share of the discs.
pub struct Holding {
    /// Side of the box.
    pub l: f64,
    /// Radius.
    pub r: f64,
    /// Steps.
    pub steps: u64,
    /// Discs in the whole scene.
    pub n: usize,
    /// This rank's discs, in the order the run starts from as far as they go (every rank's,
    /// in rank order, is the whole start order).
    pub discs: Vec<Disc>,
    /// Largest |coordinate| (or side) and largest speed over every rank's discs.
    pub top: f64,
    /// See `top`.
    pub vmax: f64,
}

impl Holding {
    /// This rank's `discs` of a scene of `n` in a box `(l, r, steps)`, with the largest
    /// coordinate and speed found over every rank.
    pub fn new(
        comm: &mut Comm,
        (l, r, steps): (f64, f64, u64),
        n: usize,
        discs: Vec<Disc>,
    ) -> Self {
        let (mut top, mut vmax) = (l.abs(), 0.0f64);
        for (_, [x, y, vx, vy]) in &discs {
            top = top.max(x.abs()).max(y.abs());
            vmax = vmax.max(vx.hypot(*vy));
        }
        // Non-negative floats order as their bits.
        let all = comm.all_gather_u64(&[top.to_bits(), vmax.to_bits()]);
        let most = |k: usize| all.iter().map(|v| f64::from_bits(v[k])).fold(0.0, f64::max);
        Holding {
            l,
            r,
            steps,
            n,
            discs,
            top: most(0),
            vmax: most(1),
        }
    }
}

/// End every rank with the first of the errors the ranks found (by `key`, the line number),
/// or go on if none did: the rank whose error it is returns it as it is, the others the same
/// message and exit code.
pub fn first_error(comm: &mut Comm, mine: Option<(u64, Error)>) -> Result<()> {
    let mut buf = Vec::new();
    if let Some((key, e)) = &mine {
        buf.extend_from_slice(&key.to_le_bytes());
        buf.extend_from_slice(&e.exit_code().to_le_bytes());
        buf.extend_from_slice(e.to_string().as_bytes());
    }
    let all = comm.all_gather(&buf);
    let first = all
        .iter()
        .enumerate()
        .filter(|(_, b)| b.len() >= 12)
        .min_by_key(|(q, b)| (u64::from_le_bytes(b[..8].try_into().expect("8 bytes")), *q));
    let Some((q, b)) = first else {
        return Ok(());
    };
    if q == comm.rank
        && let Some((_, e)) = mine
    {
        return Err(e);
    }
    Err(Error::Rank {
        code: i32::from_le_bytes(b[8..12].try_into().expect("4 bytes")),
        msg: String::from_utf8_lossy(&b[12..]).into_owned(),
    })
}

/// `r` on every rank if no rank failed, else every rank's first error ([`first_error`], the
/// lowest rank's).
pub fn agreed<T>(comm: &mut Comm, r: Result<T>) -> Result<T> {
    let key = comm.rank as u64;
    match r {
        Ok(v) => first_error(comm, None).map(|()| v),
        Err(e) => match first_error(comm, Some((key, e))) {
            Err(e) => Err(e),
            Ok(()) => Err(Error::Usage("a rank's error was lost on its way".into())),
        },
    }
}

/// The output's blocks of ids: block `q` of `p` is the ids `q n / p .. (q + 1) n / p`, owned
/// by rank `q`, which formats them.
pub struct Blocks {
    starts: Vec<u64>,
    n: u64,
}

impl Blocks {
    /// The `p` blocks of `n` ids.
    pub fn new(n: usize, p: usize) -> Self {
        let p = p.max(1);
        Blocks {
            starts: (0..=p)
                .map(|q| (q as u128 * n as u128 / p as u128) as u64)
                .collect(),
            n: n as u64,
        }
    }

    /// The ids of block `q`.
    pub fn ids(&self, q: usize) -> std::ops::Range<usize> {
        self.starts[q] as usize..self.starts[q + 1] as usize
    }

    /// The block holding `id` (below `n`). One division and a step or two at most: a state's
    /// routing asks it of every disc.
    #[inline]
    pub fn owner(&self, id: u32) -> usize {
        let p = self.starts.len() - 1;
        let id = u64::from(id);
        // Ids are below 2^31 and ranks below 2^32, so the product fits.
        let mut q = ((id * p as u64) / self.n.max(1)).min(p as u64 - 1) as usize;
        while q > 0 && self.starts[q] > id {
            q -= 1;
        }
        while q + 1 < p && self.starts[q + 1] <= id {
            q += 1;
        }
        q
    }
}

/// Records a rank sends in one round of an all-to-all of `size`-byte records among `p` ranks:
/// at most 2^18 (a few megabytes), and few enough that what one rank receives in a round,
/// from all `p`, stays within MPI's `int` counts (2^31 - 1 bytes).
pub fn round_len(size: usize, p: usize) -> usize {
    (i32::MAX as usize / (size.max(1) * p.max(1))).clamp(1, 1 << 18)
}

/// The buffers of an all-to-all of fixed-size records in rounds of [`round_len`] records a
/// rank, so the messages stay a few megabytes and within MPI's counts whatever the scene. Kept
/// from one routing to the next (a trace routes every step).
#[derive(Default)]
pub struct Rounds {
    dest: Vec<u32>,
    send: Vec<u8>,
    recv: Vec<u8>,
}

impl Rounds {
    /// Send `count` records of `size` bytes, record `i` (written by `put(i, slot)`) to rank
    /// `to(i)`, and pass each round's receipt (what every rank sent here, in rank order) to
    /// `take`. With `keep`, a record for this rank itself skips the messages: `keep(i)` gets
    /// it. Every rank takes part in as many rounds as the rank with the most records.
    #[allow(clippy::too_many_arguments)]
    pub fn run(
        &mut self,
        comm: &mut Comm,
        count: usize,
        size: usize,
        to: impl Fn(usize) -> usize,
        put: impl Fn(usize, &mut [u8]),
        mut keep: Option<&mut dyn FnMut(usize)>,
        mut take: impl FnMut(&[u8]),
    ) {
        let (p, me) = (comm.size, comm.rank);
        let round = round_len(size, p);
        let rounds = comm
            .all_gather_u64(&[count.div_ceil(round) as u64])
            .iter()
            .map(|v| v[0])
            .max()
            .unwrap_or(0);
        for k in 0..rounds as usize {
            let part = (k * round).min(count)..((k + 1) * round).min(count);
            self.dest.clear();
            self.dest.extend(part.clone().map(|i| to(i) as u32));
            let kept = |q: usize| q == me && keep.is_some();
            let mut at = vec![0usize; p + 1];
            for &q in &self.dest {
                if !kept(q as usize) {
                    at[q as usize + 1] += size;
                }
            }
            for q in 0..p {
                at[q + 1] += at[q];
            }
            self.send.clear();
            self.send.resize(at[p], 0);
            let mut fill = at.clone();
            for (i, &q) in part.zip(&self.dest) {
                let q = q as usize;
                match keep.as_deref_mut() {
                    Some(keep) if q == me => keep(i),
                    _ => {
                        put(i, &mut self.send[fill[q]..fill[q] + size]);
                        fill[q] += size;
                    }
                }
            }
            comm.all_to_all_into(&mut self.send, &at, &mut self.recv);
            take(&self.recv);
        }
    }
}

/// Send every record of `items` (of `size` bytes each, written by `put`) to the rank `to`
/// names, and return what every rank sent here ([`Rounds`]; every caller sorts what it gets,
/// so its order is the rounds', in rank order within each).
pub fn route<T>(
    comm: &mut Comm,
    items: Vec<T>,
    size: usize,
    to: impl Fn(&T) -> usize,
    put: impl Fn(&T, &mut [u8]),
) -> Vec<u8> {
    let p = comm.size;
    // What each rank will receive in all, so that it is received into room made once.
    let mut counts = vec![0u64; p];
    for t in &items {
        counts[to(t)] += 1;
    }
    let mut counts: Vec<u8> = counts.iter().flat_map(|c| c.to_le_bytes()).collect();
    let eights: Vec<usize> = (0..=p).map(|q| 8 * q).collect();
    let mut incoming = Vec::new();
    comm.all_to_all_into(&mut counts, &eights, &mut incoming);
    let total: u64 = incoming
        .chunks_exact(8)
        .map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes")))
        .sum();
    let mut got = Vec::with_capacity(total as usize * size);
    Rounds::default().run(
        comm,
        items.len(),
        size,
        |i| to(&items[i]),
        |i, slot| put(&items[i], slot),
        None,
        |bytes| got.extend_from_slice(bytes),
    );
    got
}

/// Bytes of a disc in the routing messages: id, then x, y, vx, vy.
pub const DISC: usize = 36;

/// Write a disc's routing record into its slot of [`DISC`] bytes.
pub fn put_disc((id, v): &Disc, slot: &mut [u8]) {
    slot[..4].copy_from_slice(&id.to_le_bytes());
    for (k, x) in v.iter().enumerate() {
        slot[4 + 8 * k..12 + 8 * k].copy_from_slice(&x.to_le_bytes());
    }
}

/// The disc of a routing record.
pub fn disc_of(c: &[u8]) -> Disc {
    let f = |k: usize| f64::from_le_bytes(c[4 + 8 * k..12 + 8 * k].try_into().expect("8 bytes"));
    (
        u32::from_le_bytes(c[..4].try_into().expect("4 bytes")),
        [f(0), f(1), f(2), f(3)],
    )
}

/// Read the scene file at `path` on every rank at once (see the module documentation), or
/// None if it is not a regular file (then rank 0 must read it whole).
pub fn read_file(comm: &mut Comm, path: &Path) -> Result<Option<Holding>> {
    let (me, p) = (comm.rank, comm.size);
    let mut head = None;
    let read = if me == 0 {
        split::head(path).map(|h| head = h)
    } else {
        Ok(())
    };
    first_error(comm, read.err().map(|e| (0, e)))?;
    let mut buf = Vec::new();
    if let Some(h) = &head {
        for v in [
            h.n as u64,
            h.l.to_bits(),
            h.r.to_bits(),
            h.steps,
            h.s_no as u64,
            h.at,
            h.len,
        ] {
            buf.extend_from_slice(&v.to_le_bytes());
        }
    }
    comm.broadcast(&mut buf);
    if buf.is_empty() {
        return Ok(None);
    }
    let w: Vec<u64> = buf
        .chunks_exact(8)
        .map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes")))
        .collect();
    let h = Head {
        n: w[0] as usize,
        l: f64::from_bits(w[1]),
        r: f64::from_bits(w[2]),
        steps: w[3],
        s_no: w[4] as usize,
        at: w[5],
        len: w[6],
    };
    let (a, b) = split::range(h.len, me, p);
    let plain = split::plain(path, &h, a, b);
    // Offsets shifted by one, so that 0 says "none".
    let part = plain.as_ref().map(|(_, part)| *part).unwrap_or_default();
    let some = |o: Option<usize>| o.map_or(0, |v| v as u64 + 1);
    let mine = [
        u64::from(plain.is_some()),
        part.discs as u64,
        part.blank_bytes as u64,
        some(part.first_blank),
        some(part.last_disc),
    ];
    let parts = comm.all_gather_u64(&mine);
    let all_plain = parts.iter().all(|v| v[0] == 1);
    let joined = parts.iter().fold(Part::default(), |t, v| {
        let back = |o: u64| (o > 0).then(|| o as usize - 1);
        t.join(Part {
            discs: v[1] as usize,
            blank_bytes: v[2] as usize,
            first_blank: back(v[3]),
            last_disc: back(v[4]),
        })
    });
    let box_ = (h.l, h.r, h.steps);
    if all_plain && joined.plain(h.n) {
        let (discs, _) = plain.expect("every range is plain");
        if !repeats(comm, &discs, h.n) {
            return Ok(Some(Holding::new(comm, box_, h.n, discs)));
        }
    } else {
        drop(plain);
    }
    // Not the plain case somewhere: every range line by line, numbered from the ranges before.
    let span = split::line_start(path, &h, a).and_then(|a1| {
        let b1 = split::line_start(path, &h, b)?;
        Ok((a1, b1, split::count(path, &h, a1, b1)?))
    });
    let (a1, b1, share) = agreed(comm, span)?;
    let shares = comm.all_gather_u64(&[share.lines, share.discs, share.blank]);
    let before = shares[..me].iter().fold(Share::default(), |t, v| Share {
        lines: t.lines + v[0],
        discs: t.discs + v[1],
        blank: t.blank + v[2],
    });
    let got = split::parse(path, &h, a1, b1, h.s_no + 1 + before.lines as usize, before);
    first_error(comm, got.error.map(|(no, e)| (no as u64, e)))?;
    let counts = comm.all_gather_u64(&[got.discs.len() as u64, got.last_no as u64]);
    let found: u64 = counts.iter().map(|v| v[0]).sum();
    if (found as usize) < h.n {
        let last_no = counts
            .iter()
            .map(|v| v[1] as usize)
            .fold(h.s_no, usize::max);
        return Err(split::missing_lines(path, h.n, found as usize, last_no));
    }
    // Repeats, with the lines the message names: each id and its line go to the rank owning
    // the id's block, which finds the first repeat among them.
    let lines: Vec<(u32, u64)> = got
        .discs
        .iter()
        .map(|&(id, no, _)| (id, no as u64))
        .collect();
    let blocks = Blocks::new(h.n, p);
    let bytes = route(
        comm,
        lines,
        12,
        |&(id, _)| blocks.owner(id),
        |&(id, no), slot| {
            slot[..4].copy_from_slice(&id.to_le_bytes());
            slot[4..].copy_from_slice(&no.to_le_bytes());
        },
    );
    let mut mine: Vec<(u32, usize)> = bytes
        .chunks_exact(12)
        .map(|c| {
            (
                u32::from_le_bytes(c[..4].try_into().expect("4 bytes")),
                u64::from_le_bytes(c[4..].try_into().expect("8 bytes")) as usize,
            )
        })
        .collect();
    mine.sort_unstable();
    let repeat = split::first_repeat(mine.into_iter());
    first_error(
        comm,
        repeat.map(|r| (r.0 as u64, split::repeated_id(path, r))),
    )?;
    let discs = got.discs.into_iter().map(|(id, _, v)| (id, v)).collect();
    Ok(Some(Holding::new(comm, box_, h.n, discs)))
}

/// An input that only a reader from the start can take (a preset, a checkpoint, a pipe):
/// rank 0 `load`s it whole and holds every disc, in the order the run starts from, for the
/// engine's routing to hand out; every rank learns the box and the checkpoint's state (its
/// order of ids too, which the first step's order needs: 4 bytes a disc). A failure there is
/// every rank's, with the same message and exit code.
pub fn read_whole(
    comm: &mut Comm,
    load: impl FnOnce() -> Result<(Scene, Option<Resume>)>,
) -> Result<(Holding, Option<Resume>)> {
    let mut loaded = None;
    let read = if comm.rank == 0 {
        load()
            .and_then(|(s, resume)| match resume {
                Some(r) if r.skin > 0.0 => Err(Error::Usage(
                    "--engine mpi: this checkpoint was written by a run with a Verlet skin, \
                     which the MPI engine does not keep; continue it with --engine pinned or \
                     rayon"
                        .into(),
                )),
                resume => Ok((s, resume)),
            })
            .map(|s| loaded = Some(s))
    } else {
        Ok(())
    };
    agreed(comm, read)?;
    let mut p = Pack::default();
    if let Some((s, resume)) = &loaded {
        p.u64(s.n() as u64);
        p.f64(s.l);
        p.f64(s.r);
        p.u64(s.steps);
        if let Some(r) = resume {
            p.u64(r.step);
            p.f64(r.tolerance);
            p.u32(u32::from(r.precision == Precision::F32));
            for &id in &r.order {
                p.u32(id);
            }
        }
    }
    let mut buf = p.0;
    comm.broadcast(&mut buf);
    let mut u = Unpack::new(&buf);
    let n = u.u64() as usize;
    let (l, r, steps) = (u.f64(), u.f64(), u.u64());
    let resume = (!u.done()).then(|| Resume {
        step: u.u64(),
        tolerance: u.f64(),
        precision: if u.u32() == 1 {
            Precision::F32
        } else {
            Precision::F64
        },
        order: (0..n).map(|_| u.u32()).collect(),
        // Rank 0 refused a checkpoint with a skin.
        skin: 0.0,
        home: Vec::new(),
        // The command line chose the engine from the checkpoint; the time-stepped MPI engine
        // continues any checkpoint's state, the exact engine's included, from its discs.
        engine: None,
        exact: None,
    });
    drop(buf);
    let discs = match loaded {
        Some((s, _)) => {
            let at = |i: usize| (i as u32, [s.x[i], s.y[i], s.vx[i], s.vy[i]]);
            match &resume {
                Some(r) => r.order.iter().map(|&i| at(i as usize)).collect(),
                None => (0..s.n()).map(at).collect(),
            }
        }
        None => Vec::new(),
    };
    Ok((Holding::new(comm, (l, r, steps), n, discs), resume))
}

/// Every rank's discs of `h`, by id, in the columns of `scene` on rank 0 (which must have
/// none yet): for the observers that need the whole state there.
pub fn gather_scene(comm: &mut Comm, h: &Holding, scene: &mut Scene) {
    let mut mine = vec![0u8; DISC * h.discs.len()];
    for (d, slot) in h.discs.iter().zip(mine.chunks_exact_mut(DISC)) {
        put_disc(d, slot);
    }
    if let Some(all) = comm.gather(&mine) {
        let n = h.n;
        (scene.x, scene.y, scene.vx, scene.vy) =
            (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        for (id, [x, y, vx, vy]) in all.iter().flat_map(|b| b.chunks_exact(DISC)).map(disc_of) {
            let i = id as usize;
            (scene.x[i], scene.y[i], scene.vx[i], scene.vy[i]) = (x, y, vx, vy);
        }
    }
}

/// Whether some id of the plain ranges' `discs` came twice anywhere: each id goes to the
/// rank owning its block, which marks it.
fn repeats(comm: &mut Comm, discs: &[Disc], n: usize) -> bool {
    let (me, p) = (comm.rank, comm.size);
    let ids: Vec<u32> = discs.iter().map(|d| d.0).collect();
    let blocks = Blocks::new(n, p);
    let bytes = route(
        comm,
        ids,
        4,
        |&id| blocks.owner(id),
        |id, slot| slot.copy_from_slice(&id.to_le_bytes()),
    );
    let mine = blocks.ids(me);
    let mut seen = vec![false; mine.len()];
    let mut twice = false;
    for c in bytes.chunks_exact(4) {
        let id = u32::from_le_bytes(c.try_into().expect("4 bytes")) as usize;
        match id.checked_sub(mine.start).and_then(|k| seen.get_mut(k)) {
            Some(s) => twice |= std::mem::replace(s, true),
            None => twice = true,
        }
    }
    let mut v = vec![u8::from(twice)];
    comm.max_u8(&mut v);
    v[0] != 0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_cover_the_ids_once_and_owners_agree() {
        for n in [0usize, 1, 2, 3, 7, 10, 1000, 12345] {
            for p in 1..9 {
                let b = Blocks::new(n, p);
                let mut next = 0;
                for q in 0..p {
                    let ids = b.ids(q);
                    assert_eq!(ids.start, next);
                    next = ids.end;
                    for id in ids {
                        assert_eq!(b.owner(id as u32), q, "n {n} p {p} id {id}");
                    }
                }
                assert_eq!(next, n);
            }
        }
    }
}
