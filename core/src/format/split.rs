//! One reader's share of a scene file: the distributed engine's input, where rank `k` of `P`
//! parses the lines that start in the `k`-th of `P` equal byte ranges of the body and no
//! process reads the whole file.
//!
//! The checks that need the whole file are split in two: what a range can say alone (its
//! lines, in [`Share`] and [`Parsed`]) and what the ranges' reports say together, which the
//! engine combines over its messages. The plain case costs one pass ([`plain`]: the bulk
//! reader's, on the range); anything else ([`count`], then [`parse`]) reads the range line by
//! line with the serial reader's checks and messages, its line numbers counted from the ranges
//! before it, so a bad file fails with the message `collide run` gives in one process.

pub use super::bulk::Part;
use super::bulk::{self, Body};
use super::read::{Lines, body_line, header_and_body};
pub use super::read::{first_repeat, missing_lines, repeated_id};
use crate::error::{Error, Result};
use std::path::Path;

/// The header of a scene file and where its body is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Head {
    /// Discs declared.
    pub n: usize,
    /// Side of the box.
    pub l: f64,
    /// Radius.
    pub r: f64,
    /// Steps.
    pub steps: u64,
    /// Line number of the last header line (the body starts on the next).
    pub s_no: usize,
    /// Byte offset of the body.
    pub at: u64,
    /// Length of the body in bytes.
    pub len: u64,
}

/// The header of the scene file at `path`, or None if it is not a regular file (a pipe or a
/// device, which only a reader from the start can take). A bad header is `read_scene`'s error.
pub fn head(path: &Path) -> Result<Option<Head>> {
    Ok(header_and_body(path)?.map(|(h, at, size)| Head {
        n: h.n,
        l: h.l as f64,
        r: h.r as f64,
        steps: h.s as u64,
        s_no: h.s_no,
        at,
        len: size.saturating_sub(at),
    }))
}

/// The byte range of the body that reader `k` of `p` takes: the lines starting in it are its.
pub fn range(len: u64, k: usize, p: usize) -> (u64, u64) {
    let cut = |k: usize| (len as u128 * k as u128 / p.max(1) as u128) as u64;
    (cut(k), cut(k + 1))
}

pub use super::bulk::Disc;

/// The plain-case discs of the lines starting in `a..b` of the body, in file order, and what
/// the range held; None if a line is not the plain case (then every reader goes the line by
/// line way, which names what is wrong). Whether the whole body is plain is for the reports of
/// every range together ([`Part::join`], [`Part::plain`]), and that no id repeats.
pub fn plain(path: &Path, h: &Head, a: u64, b: u64) -> Option<(Vec<Disc>, Part)> {
    let file = std::fs::File::open(path).ok()?;
    let body = Body::File {
        file: &file,
        at: h.at,
        len: h.len as usize,
    };
    bulk::range_discs(body, h.n, a as usize, b as usize)
}

/// Where the first line starting at or after `a` begins (the body's end if none does).
pub fn line_start(path: &Path, h: &Head, a: u64) -> Result<u64> {
    use std::os::unix::fs::FileExt as _;
    if a == 0 || a >= h.len {
        return Ok(a.min(h.len));
    }
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut buf = vec![0u8; 1 << 16];
    let mut at = a - 1;
    while at < h.len {
        let want = buf.len().min((h.len - at) as usize);
        let got = file
            .read_at(&mut buf[..want], h.at + at)
            .map_err(|e| Error::io(path, e))?;
        if got == 0 {
            break;
        }
        if let Some(nl) = buf[..got].iter().position(|&c| c == b'\n') {
            return Ok(at + nl as u64 + 1);
        }
        at += got as u64;
    }
    Ok(h.len)
}

/// What a range of whole lines holds, counted as the serial reader counts it: its lines, its
/// disc lines (not blank) and the bytes its blank lines count against the cap. Counting stops
/// at a line the reader refuses (too long, not text): that range then has the first error of
/// the file or comes after it, so what it would have counted later matters to no one.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Share {
    /// Lines.
    pub lines: u64,
    /// Disc lines.
    pub discs: u64,
    /// Blank bytes.
    pub blank: u64,
}

/// The lines of the body from byte `a` to `b` (both line starts, [`line_start`]).
fn lines_of<'p>(
    path: &'p Path,
    h: &Head,
    a: u64,
    b: u64,
    first_no: usize,
) -> Result<Lines<'p, impl std::io::BufRead>> {
    use std::io::{Read as _, Seek as _};
    let mut f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    f.seek(std::io::SeekFrom::Start(h.at + a))
        .map_err(|e| Error::io(path, e))?;
    let input = std::io::BufReader::with_capacity(1 << 16, f.take(b.saturating_sub(a)));
    Ok(Lines::numbered_from(path, input, first_no))
}

/// [`Share`] of the lines from byte `a` to `b` of the body.
pub fn count(path: &Path, h: &Head, a: u64, b: u64) -> Result<Share> {
    let mut lines = lines_of(path, h, a, b, 1)?;
    let mut share = Share::default();
    while let Ok(Some((_, line))) = lines.next_line() {
        share.lines += 1;
        if line.trim().is_empty() {
            share.blank += line.len() as u64 + 1;
        } else {
            share.discs += 1;
        }
    }
    Ok(share)
}

/// What a range parsed line by line gave.
pub struct Parsed {
    /// Its discs with their line numbers, in file order, up to the first error.
    pub discs: Vec<(u32, usize, [f64; 4])>,
    /// The first line it refused, with the reader's error.
    pub error: Option<(usize, Error)>,
    /// The number of its last line (0: it has none).
    pub last_no: usize,
}

/// Parse the lines from byte `a` to `b` of the body, the first of them numbered `first_no`,
/// after `before` [`Share`]s of the ranges in front of it: line by line, with the serial
/// reader's checks (`read::body_line`), stopping at the first line it refuses.
pub fn parse(path: &Path, h: &Head, a: u64, b: u64, first_no: usize, before: Share) -> Parsed {
    let mut out = Parsed {
        discs: Vec::new(),
        error: None,
        last_no: 0,
    };
    let mut lines = match lines_of(path, h, a, b, first_no) {
        Ok(lines) => lines,
        Err(e) => {
            out.error = Some((first_no, e));
            return out;
        }
    };
    let mut blank = before.blank as usize;
    let mut discs = before.discs as usize;
    loop {
        let line = match lines.next_line() {
            Ok(Some(line)) => line,
            Ok(None) => break,
            Err(e) => {
                let no = match &e {
                    Error::Parse { line, .. } => *line,
                    _ => out.last_no.max(first_no),
                };
                out.error = Some((no, e));
                break;
            }
        };
        let (no, text) = line;
        out.last_no = no;
        match body_line(path, no, text, h.n, discs, &mut blank) {
            Ok(Some(d)) => {
                out.discs.push((d.id, d.no, d.v));
                discs += 1;
            }
            Ok(None) => {}
            Err(e) => {
                out.error = Some((no, e));
                break;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A scene file split into `p` ranges gives, range by range, the serial reader's discs in
    /// file order, and its error with the right line number.
    fn split_read(text: &str, p: usize) -> Result<Vec<Disc>> {
        let path = std::env::temp_dir().join(format!(
            "collide-split-{}-{}.in",
            std::process::id(),
            text.len() * 31 + p
        ));
        std::fs::write(&path, text).unwrap();
        let h = head(&path)?.unwrap();
        let starts: Vec<u64> = (0..=p)
            .map(|k| line_start(&path, &h, range(h.len, k, p).0).unwrap())
            .collect();
        let plains: Vec<_> = (0..p)
            .map(|k| {
                let (a, b) = range(h.len, k, p);
                plain(&path, &h, a, b)
            })
            .collect();
        let mut ids: Vec<(u32, usize)> = Vec::new();
        if plains.iter().all(Option::is_some) {
            let part = plains
                .iter()
                .flatten()
                .fold(Part::default(), |t, (_, part)| t.join(*part));
            let discs: Vec<Disc> = plains.into_iter().flatten().flat_map(|(d, _)| d).collect();
            let mut seen = vec![false; h.n];
            let once = discs
                .iter()
                .all(|d| !std::mem::replace(&mut seen[d.0 as usize], true));
            if part.plain(h.n) && once {
                std::fs::remove_file(&path).unwrap();
                return Ok(discs);
            }
        }
        let shares: Vec<Share> = (0..p)
            .map(|k| count(&path, &h, starts[k], starts[k + 1]).unwrap())
            .collect();
        let mut before = Share::default();
        let mut first = Vec::new();
        let mut discs = Vec::new();
        let mut last_no = h.s_no;
        for k in 0..p {
            let no = h.s_no + 1 + before.lines as usize;
            let got = parse(&path, &h, starts[k], starts[k + 1], no, before);
            first.extend(got.error);
            last_no = last_no.max(got.last_no);
            for &(id, no, v) in &got.discs {
                ids.push((id, no));
                discs.push((id, v));
            }
            before.lines += shares[k].lines;
            before.discs += shares[k].discs;
            before.blank += shares[k].blank;
        }
        std::fs::remove_file(&path).unwrap();
        if let Some((_, e)) = first.into_iter().min_by_key(|(no, _)| *no) {
            return Err(e);
        }
        if discs.len() < h.n {
            return Err(missing_lines(&path, h.n, discs.len(), last_no));
        }
        ids.sort_unstable();
        if let Some(dup) = first_repeat(ids.into_iter()) {
            return Err(repeated_id(&path, dup));
        }
        Ok(discs)
    }

    fn serial(text: &str) -> Result<Vec<Disc>> {
        let s = super::super::parse_scene_by_lines(Path::new("x"), text)?;
        Ok((0..s.n())
            .map(|i| (i as u32, [s.x[i], s.y[i], s.vx[i], s.vy[i]]))
            .collect())
    }

    fn same(text: &str) {
        let want = serial(text);
        for p in [1, 2, 3, 5, 8] {
            let got = split_read(text, p);
            match (&want, got) {
                (Ok(w), Ok(mut g)) => {
                    g.sort_by_key(|d| d.0);
                    assert_eq!(w, &g, "p = {p}: {text:?}");
                }
                (Err(w), Err(g)) => {
                    // The file names differ; the line and the message must not.
                    let (w, g) = (w.to_string(), g.to_string());
                    assert_eq!(
                        w.split_once(':').unwrap().1,
                        g.split_once(':').unwrap().1,
                        "p = {p}"
                    );
                }
                (w, g) => panic!("p = {p}: serial {w:?}, split {g:?} for {text:?}"),
            }
        }
    }

    #[test]
    #[cfg_attr(miri, ignore = "files and threads; the parsing is the serial reader's")]
    fn every_split_reads_as_the_serial_reader() {
        let good = "4\n100\n1\n3\n0 1 2 3 4\n1 5 6 7 8\n2 9.5 10 -1 0\n3 11 12 0.25 -0.5\n";
        same(good);
        same("4\n100\n1\n3\n3 1 2 3 4\n1 5 6 7 8\n0 9.5 10 -1 0\n2 11 12 0.25 -0.5\n");
        same("4\n100\n1\n3\n0 1 2 3 4\n\n1 5 6 7 8\n2 9.5 10 -1 0\n3 11 12 0.25 -0.5\n\n\n");
        same("4\n100\n1\n3\n0 1 2 3 4\r\n1 5 6 7 8\r\n2 1e1 10 -1 0\n3 11 12 0.25 -0.5");
        // Errors: a bad value late, a repeat, an id out of range, a missing and an extra line.
        same("4\n100\n1\n3\n0 1 2 3 4\n1 5 6 7 8\n2 9.5 10 -1 0\n3 11 12 x -0.5\n");
        same("4\n100\n1\n3\n0 1 2 3 4\n1 5 6 7 8\n1 9.5 10 -1 0\n3 11 12 0 -0.5\n");
        same("4\n100\n1\n3\n0 1 2 3 4\n1 5 6 7 8\n2 9.5 10 -1 0\n3 11 12 0 -0.5\n0 1 1 1 1\n");
        same("4\n100\n1\n3\n0 1 2 3 4\n1 5 6 7 8\n2 9.5 10 -1 0\n");
        same("4\n100\n1\n3\n0 1 2 3 4\n1 5 6 7 8\n2 9.5 10 -1 0\n9 1 1 1 1\n");
        same("4\n100\n1\n3\n0 1 2 3 4\n1 5 6 7\n2 9.5 10 -1 0\n3 1 1 1 1\n");
        same("4\n100\n1\n3\n0 1 2 3 4\n1 5 6 \u{ff} 7\n2 9.5 10 -1 0\n3 1 1 1 1\n");
        same("0\n100\n1\n3\n");
        same("0\n100\n1\n3\n\n\n");
        // A longer file, so that ranges hold many lines.
        let mut text = String::from("300\n1000\n1\n3\n");
        for i in (0..300).rev() {
            text += &format!("{i} {}.5 {} -0.{i} {}\n", i % 997, 999 - i % 991, i % 7);
        }
        same(&text);
        same(&text.replace("\n17 ", "\n18 "));
        same(&text.replace("\n200 ", "\n\n200 "));
        // Arbitrary damage: a byte changed, dropped or doubled anywhere in the body, into
        // something a scene may hold or not (digits, signs, spaces, newlines, a NUL, non-ASCII).
        let bytes = text.as_bytes();
        let body = text.find("\n299 ").unwrap();
        let mut k = 7u64;
        for _ in 0..150 {
            k = k
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let at = body + (k >> 33) as usize % (bytes.len() - body);
            let pool = b"0123456789 -.\n\r\te+x\0\xc3";
            let with = pool[(k >> 20) as usize % pool.len()];
            let mut t = bytes.to_vec();
            match (k >> 8) % 3 {
                0 => t[at] = with,
                1 => drop(t.remove(at)),
                _ => t.insert(at, with),
            }
            // The serial reader takes bytes, not text: compare on what both can be given.
            if let Ok(t) = String::from_utf8(t) {
                same(&t);
            }
        }
    }
}
