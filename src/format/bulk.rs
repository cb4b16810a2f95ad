//! The bulk path of the scene reader: the disc lines of a well-formed file, read in one piece
//! and parsed in parallel chunks.
//!
//! It accepts only the plain case: exactly N lines of five tokens, `id x y vx vy`, each id
//! all digits and each value a finite decimal, every id once, no blank line except at the end.
//! Anything else (a blank line in the middle, a repeated id, a long line, a token that is not a
//! number, bytes that are not text) makes it answer None, and the line-by-line reader in
//! [`super::read`] parses the file instead and names the line and what was wrong. The values
//! are the correctly rounded ones `str::parse` gives there (by `fast_float2` where the token
//! has a plain form, see [`plain_f64`]), so a file both accept gives the same scene (`tests`
//! below and `tests/bounded_input.rs` compare the two on arbitrary inputs).

use super::read::{MAX_BLANK, MAX_LINE};
use rayon::prelude::*;

/// The bulk path takes a body of at most this many bytes per declared disc (a disc line of the
/// course's files is 60-100 bytes), so memory stays proportional to N; a larger body goes to
/// the line-by-line reader, which streams it.
pub const BYTES_PER_DISC: u64 = 256;

/// A disc line as parsed: its id and `x y vx vy`.
type Disc = (u32, [f64; 4]);

/// Bodies smaller than this are parsed on the calling thread alone.
const PARALLEL_FROM: usize = 1 << 18;

/// `len` bytes of `f` from byte `at`, read in parallel blocks (each worker faults in its own
/// part of the buffer), or None if the file is shorter or longer than that now.
pub fn read_at(f: &std::fs::File, at: u64, len: usize) -> Option<Vec<u8>> {
    use std::os::unix::fs::FileExt as _;
    // Zeroed by the allocator's fresh pages: nothing touches them before the reads do.
    let mut bytes = vec![0u8; len];
    let block = (len / (4 * rayon::current_num_threads())).max(1 << 20);
    let ok = if len >= PARALLEL_FROM {
        bytes
            .par_chunks_mut(block)
            .enumerate()
            .all(|(k, part)| f.read_exact_at(part, at + (k * block) as u64).is_ok())
    } else {
        f.read_exact_at(&mut bytes, at).is_ok()
    };
    // A file that grew since its length was taken is left to the streaming reader.
    let mut probe = [0u8; 1];
    (ok && f.read_at(&mut probe, at + len as u64).ok()? == 0).then_some(bytes)
}

/// The discs of `body` (everything after the header) by id, as the columns `x y vx vy`, or
/// None if the body is not the plain case (see the module documentation).
pub fn discs(body: &[u8], n: usize) -> Option<[Vec<f64>; 4]> {
    let chunks = split(body);
    let parsed: Vec<Option<Vec<Disc>>> = if body.len() >= PARALLEL_FROM {
        chunks.par_iter().map(|c| chunk(c)).collect()
    } else {
        chunks.iter().map(|c| chunk(c)).collect()
    };
    let parsed: Vec<Vec<Disc>> = parsed.into_iter().collect::<Option<_>>()?;
    // What the file holds, not what its header claims, sizes the arrays: a header declaring
    // two billion discs over one line must not allocate for them.
    let lines: usize = parsed
        .iter()
        .map(|p| p.iter().filter(|d| d.0 != u32::MAX).count())
        .sum();
    if lines != n {
        return None;
    }
    let mut out: [Vec<f64>; 4] = std::array::from_fn(|_| vec![f64::NAN; n]);
    let mut seen = vec![false; n];
    let mut count = 0usize;
    let mut tail_blank = false;
    for p in parsed {
        // Only the body's last chunk may end in blank lines (the chunk reports them by an
        // empty trailing entry: see `chunk`).
        if tail_blank {
            return None;
        }
        for (id, v) in p {
            if id == u32::MAX {
                tail_blank = true;
                continue;
            }
            if tail_blank {
                return None;
            }
            let id = id as usize;
            if id >= n || std::mem::replace(&mut seen[id], true) {
                return None;
            }
            for (col, v) in out.iter_mut().zip(v) {
                col[id] = v;
            }
            count += 1;
        }
    }
    (count == n).then_some(out)
}

/// `body` cut into chunks of whole lines, one per worker of the pool and then some.
fn split(body: &[u8]) -> Vec<&[u8]> {
    let parts = if body.len() >= PARALLEL_FROM {
        4 * rayon::current_num_threads()
    } else {
        1
    };
    let mut chunks = Vec::with_capacity(parts);
    let mut start = 0;
    for k in 1..=parts {
        let mut end = body.len() * k / parts;
        if k < parts {
            // Extend to the end of the line the cut falls in.
            while end < body.len() && body[end - 1] != b'\n' {
                end += 1;
            }
        } else {
            end = body.len();
        }
        if end > start {
            chunks.push(&body[start..end]);
            start = end;
        }
    }
    chunks
}

/// The disc lines of one chunk, in order. A run of blank lines is allowed only at the chunk's
/// end and reported as one entry of id `u32::MAX`; None if the chunk is not the plain case.
///
/// One pass over the bytes: each line is tokenised and its numbers parsed as the cursor goes,
/// with the line-by-line reader's rules (tokens end at ASCII whitespace; a `\r` before the
/// `\n` is dropped; a line of more than MAX_LINE bytes, or a blank run of more than
/// MAX_BLANK bytes, is refused).
fn chunk(c: &[u8]) -> Option<Vec<Disc>> {
    let mut out = Vec::with_capacity(c.len() / 64 + 1);
    let mut blank = false;
    let mut blank_bytes = 0;
    let mut i = 0;
    while i < c.len() {
        let start = i;
        let mut vals = [0.0f64; 4];
        let mut id = 0u32;
        let mut toks = 0usize;
        loop {
            // Skip the whitespace before a token (or before the line's end).
            while i < c.len() && c[i] != b'\n' && c[i].is_ascii_whitespace() {
                i += 1;
            }
            if i == c.len() || c[i] == b'\n' {
                break;
            }
            let t0 = i;
            match toks {
                0 => {
                    while i < c.len() && c[i].is_ascii_digit() {
                        id = id.wrapping_mul(10).wrapping_add((c[i] - b'0') as u32);
                        i += 1;
                    }
                    if i == t0 || i - t0 > 9 {
                        return None;
                    }
                }
                1..=4 => {
                    // The plain prefix is the value only if the token ends with it.
                    let ends = |used: usize| c.get(t0 + used).is_none_or(u8::is_ascii_whitespace);
                    let (v, used) = match plain_prefix(&c[i..]) {
                        Some((v, used)) if ends(used) => (v, used),
                        _ => {
                            let len = c[t0..]
                                .iter()
                                .position(u8::is_ascii_whitespace)
                                .unwrap_or(c.len() - t0);
                            (parse_f64(&c[t0..t0 + len])?, len)
                        }
                    };
                    if !v.is_finite() {
                        return None;
                    }
                    vals[toks - 1] = v;
                    i += used;
                }
                _ => return None,
            }
            // A token ends at whitespace or at the end of the input, nowhere else.
            if i < c.len() && !c[i].is_ascii_whitespace() {
                return None;
            }
            toks += 1;
        }
        let terminated = i < c.len();
        let mut len = i - start;
        // The line-by-line reader refuses a line over MAX_LINE bytes, `\r` included, and drops
        // a `\r` only before a `\n`.
        if len > MAX_LINE {
            return None;
        }
        if terminated && len > 0 && c[i - 1] == b'\r' {
            len -= 1;
        }
        i += terminated as usize;
        if toks == 0 {
            // Counted as the line-by-line reader counts them, against the same cap.
            blank_bytes += len + 1;
            if blank_bytes > MAX_BLANK {
                return None;
            }
            blank = true;
            continue;
        }
        if blank || toks != 5 {
            return None;
        }
        out.push((id, vals));
    }
    if blank {
        out.push((u32::MAX, [0.0; 4]));
    }
    Some(out)
}

/// A decimal token as `str::parse::<f64>` reads it (None where that fails): by
/// [`plain_f64`] where it can, else by the standard library.
pub fn parse_f64(t: &[u8]) -> Option<f64> {
    match plain_f64(t) {
        Some(x) => Some(x),
        None => std::str::from_utf8(t).ok()?.parse().ok(),
    }
}

/// The correctly rounded value of a decimal token that starts with a digit or `-` and ends
/// with a digit, or None (the caller then asks the standard library).
///
/// `fast_float2` (Eisel-Lemire, the algorithm the standard library's own parser is a port of)
/// reads it in 17-20 ns here against 22-36 ns for `str::parse` and 33-35 ns for the
/// hand-written path it replaced (digits into an integer, the candidate and its neighbours
/// checked in 128-bit arithmetic). Both are correctly rounded, so where both read a token they
/// agree; the forms one reads and the other might not (`inf`, `nan`, `1.`, `+1`, `1e`) start
/// or end with something else and go to the library.
pub fn plain_f64(t: &[u8]) -> Option<f64> {
    plain_prefix(t)
        .filter(|&(_, used)| used == t.len())
        .map(|(v, _)| v)
}

/// [`plain_f64`] of the longest prefix of `t` that reads as a number, with the bytes it took.
#[inline]
fn plain_prefix(t: &[u8]) -> Option<(f64, usize)> {
    let first = *t.first()?;
    if first != b'-' && !first.is_ascii_digit() {
        return None;
    }
    let (v, used) = fast_float2::parse_partial::<f64, _>(t).ok()?;
    (used > 0 && t[used - 1].is_ascii_digit()).then_some((v, used))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_bodies_parse_and_odd_ones_are_refused() {
        let body = b"1 6 5 -1 0\n0 4 5 1 0\n";
        assert_eq!(
            discs(body, 2),
            Some([
                vec![4.0, 6.0],
                vec![5.0, 5.0],
                vec![1.0, -1.0],
                vec![0.0, 0.0]
            ])
        );
        // CRLF, tabs, several spaces, trailing blank lines: still plain.
        assert!(discs(b"0\t1  2 3 4\r\n1 1 2 3 4\r\n\n\n", 2).is_some());
        for odd in [
            &b"0 1 2 3 4\n\n1 1 2 3 4\n"[..],     // blank line in the middle
            b"0 1 2 3 4\n0 1 2 3 4\n",            // repeated id
            b"0 1 2 3 4\n",                       // missing line
            b"0 1 2 3 4\n1 1 2 3 4\n2 1 2 3 4\n", // extra line
            b"+0 1 2 3 4\n1 1 2 3 4\n",           // sign on the id
            b"0 1 2 3\n1 1 2 3 4\n",              // four values
            b"0 1 2 3 4 5\n1 1 2 3 4\n",          // six values
            b"0 1 2 x 4\n1 1 2 3 4\n",            // not a number
            b"0 1 2 inf 4\n1 1 2 3 4\n",          // not finite
            b"0 1 2 3 4\n1 1 2 3 \xff\n",         // not text
            b"5 1 2 3 4\n1 1 2 3 4\n",            // id out of range
        ] {
            assert_eq!(discs(odd, 2), None, "{:?}", String::from_utf8_lossy(odd));
        }
    }

    /// The plain path gives the standard library's value, bit for bit, or leaves it to it.
    #[test]
    fn the_plain_parser_is_the_library_on_edge_cases_and_millions_of_values() {
        let same = |t: &str| {
            let want: Option<f64> = t.parse().ok();
            let got = parse_f64(t.as_bytes());
            assert_eq!(
                got.map(f64::to_bits),
                want.map(f64::to_bits),
                "{t}: {got:?} against {want:?}"
            );
        };
        // The course's numbers take the plain path (else it would be no faster).
        for t in [
            "2536.9743806902616",
            "4.797110331408074",
            "-3.1881277088459883",
            "0.3",
            "30",
        ] {
            assert_eq!(plain_f64(t.as_bytes()), Some(t.parse().unwrap()), "{t}");
        }
        let mut plain = 0;
        for t in [
            "0",
            "-0",
            "0.0",
            "-0.0",
            "00.000",
            "1",
            "-1",
            "10",
            "0.5",
            "0.1",
            "0.3",
            "2536.9743806902616",
            "4.797110331408074",
            "9007199254740993",
            "9007199254740992.5",
            "4503599627370496.5",
            "4503599627370497.5",
            "0.0000000000000000001",
            "1234567890123456789",
            "12345678901234567890",
            "0.1234567890123456789",
            "1.5",
            "2.5",
            "1e5",
            "1.",
            ".5",
            "-.5",
            "+1",
            "inf",
            "-nan",
            "",
            "-",
            ".",
            "1.2.3",
            "0x10",
            "1_0",
            "99999999999999999999",
            "0.30000000000000004",
            "5e-324",
            "1.7976931348623157e308",
            "4.9406564584124654e-324",
            "2.2250738585072014e-308",
        ] {
            same(t);
        }
        // Random values printed the ways the course's files and our writer print them.
        let mut state = 0x9e3779b97f4a7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for i in 0..2_000_000u64 {
            let r = next();
            let x = match i % 4 {
                0 => f64::from_bits(r),
                1 => (r >> 11) as f64 / (1u64 << 53) as f64 * 20000.0,
                2 => ((r >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 20.0,
                _ => (r % 1_000_000_000) as f64 / 1e8,
            };
            if !x.is_finite() {
                continue;
            }
            same(&format!("{x}"));
            plain += (i % 4 != 0 && plain_f64(format!("{x}").as_bytes()).is_some()) as u32;
            if i % 8 < 2 {
                same(&format!("{x:.8}"));
                same(&format!("{x:.3}"));
            }
        }
        // Positions and velocities (three quarters of the values) nearly all go the plain way.
        assert!(
            plain > 1_400_000,
            "only {plain} of 1500000 took the plain path"
        );
    }

    #[test]
    fn chunks_cut_at_line_ends_whatever_the_size() {
        let mut body = Vec::new();
        let n = 40_000;
        for id in (0..n).rev() {
            body.extend_from_slice(
                format!("{id} {}.25 {} -{}e-3 0.5\n", id, id * 3, id).as_bytes(),
            );
        }
        assert!(body.len() >= PARALLEL_FROM);
        let [x, y, vx, vy] = discs(&body, n).expect("plain");
        for id in 0..n {
            let want: f64 = format!("-{id}e-3").parse().unwrap();
            assert_eq!(
                [x[id], y[id], vx[id], vy[id]],
                [id as f64 + 0.25, (id * 3) as f64, want, 0.5]
            );
        }
        for part in split(&body) {
            assert_eq!(part.last(), Some(&b'\n'));
        }
    }
}
