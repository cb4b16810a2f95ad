//! The bulk path of the scene reader: the disc lines of a well-formed file, read in one piece
//! and parsed in parallel chunks.
//!
//! It accepts only the plain case: exactly N lines of five tokens, `id x y vx vy`, each id
//! all digits and each value a finite decimal, every id once, no blank line except at the end.
//! Anything else (a blank line in the middle, a repeated id, a long line, a token that is not a
//! number, bytes that are not text) makes it answer None, and the line-by-line reader in
//! [`super::read`] parses the file instead and names the line and what was wrong. The values
//! come from the same `str::parse` as there, so a file both accept gives the same scene
//! (`tests` below and `tests/bounded_input.rs` compare the two on arbitrary inputs).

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

/// The discs of `body` (everything after the header) by id, or None if the body is not the
/// plain case (see the module documentation).
pub fn discs(body: &[u8], n: usize) -> Option<Vec<[f64; 4]>> {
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
    let mut out = vec![[f64::NAN; 4]; n];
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
            out[id] = v;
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

/// A decimal token as `str::parse::<f64>` reads it (None where that fails): plain decimals
/// (`-?D+(.D+)?`, at most 19 significant digits and 19 decimals) by [`plain_f64`], anything
/// else by the standard library.
pub fn parse_f64(t: &[u8]) -> Option<f64> {
    match plain_f64(t) {
        Some(x) => Some(x),
        None => std::str::from_utf8(t).ok()?.parse().ok(),
    }
}

/// 10^k for k = 0..=19, exact in both u64 and f64.
const POW10: [u64; 20] = {
    let mut p = [1u64; 20];
    let mut k = 1;
    while k < 20 {
        p[k] = p[k - 1] * 10;
        k += 1;
    }
    p
};

/// The correctly rounded value of a plain decimal, or None when this path cannot prove it (the
/// caller then asks the standard library).
///
/// The digits make an integer m < 10^19 and a count k of decimals: the value is m / 10^k.
/// `m as f64 / 10^k` (10^k exact) is within about one unit in the last place of it, so the
/// correctly rounded result is that candidate or one of its two neighbours. A candidate
/// c = M 2^-s is the one when m / 10^k lies strictly inside its rounding interval, of half
/// width 2^-s / 2: |m 2^(s+1) - 2 M 10^k| < 10^k, checked exactly in 128-bit integers. A tie,
/// a candidate at a power of two (whose interval is lopsided), a value of 2^52 or more, or a
/// product too wide for 128 bits all go back to the standard library.
pub fn plain_f64(t: &[u8]) -> Option<f64> {
    plain_prefix(t)
        .filter(|&(_, used)| used == t.len())
        .map(|(v, _)| v)
}

/// [`plain_f64`] of the longest prefix of `t` made of a sign, digits and a point, with the
/// bytes it took; None if that prefix is not a plain decimal the fast way can prove.
#[inline]
fn plain_prefix(t: &[u8]) -> Option<(f64, usize)> {
    let (neg, digits) = match t.first()? {
        b'-' => (true, &t[1..]),
        _ => (false, t),
    };
    let mut used = neg as usize;
    let mut m: u64 = 0;
    let mut sig = 0u32;
    let mut k = 0u32;
    let mut point = false;
    let mut int_digits = 0u32;
    let mut at = 0;
    while at < digits.len() {
        // Past the first significant digit, eight digits at a time while they last.
        if m > 0
            && sig + 8 <= 19
            && let Some(block) = digits.get(at..at + 8)
            && let Some(v) = eight_digits(block)
        {
            m = m * 100_000_000 + v;
            sig += 8;
            if point {
                k += 8;
            } else {
                int_digits += 8;
            }
            at += 8;
            used += 8;
            continue;
        }
        let b = digits[at];
        at += 1;
        used += 1;
        match b {
            b'0'..=b'9' => {
                if m > 0 || b != b'0' {
                    sig += 1;
                    if sig > 19 {
                        return None;
                    }
                }
                m = m * 10 + (b - b'0') as u64;
                if point {
                    k += 1;
                } else {
                    int_digits += 1;
                }
            }
            b'.' if !point => point = true,
            b'.' => return None,
            _ => {
                used -= 1;
                break;
            }
        }
    }
    // `1.` and `.5` parse too, but leave them (and every other form) to the library.
    if int_digits == 0 || (point && k == 0) || k > 19 {
        return None;
    }
    let sign = if neg { -1.0 } else { 1.0 };
    if m == 0 {
        return Some((sign * 0.0, used));
    }
    let c = m as f64 / POW10[k as usize] as f64;
    [c, c.next_down(), c.next_up()]
        .into_iter()
        .find(|&c| rounds_to(m, k, c) == Some(true))
        .map(|c| (sign * c, used))
}

/// The value of eight ASCII digits (None if any byte is not a digit), with a few word
/// operations instead of a loop (the SWAR trick of fast_float).
#[inline]
fn eight_digits(b: &[u8]) -> Option<u64> {
    let v = u64::from_le_bytes(b.try_into().ok()?);
    // Each byte is a digit when its high nibble is 3 and adding 6 keeps it there.
    let digits = ((v & 0xF0F0_F0F0_F0F0_F0F0)
        | (((v.wrapping_add(0x0606_0606_0606_0606)) & 0xF0F0_F0F0_F0F0_F0F0) >> 4))
        == 0x3333_3333_3333_3333;
    if !digits {
        return None;
    }
    let v = v - 0x3030_3030_3030_3030;
    let v = (v * 10) + (v >> 8);
    let v = ((v & 0x0000_00FF_0000_00FF).wrapping_mul(100 + (1_000_000 << 32))
        + ((v >> 16) & 0x0000_00FF_0000_00FF).wrapping_mul(1 + (10_000 << 32)))
        >> 32;
    Some(v)
}

/// Whether m / 10^k rounds to `c` (None: cannot tell here).
fn rounds_to(m: u64, k: u32, c: f64) -> Option<bool> {
    let bits = c.to_bits();
    let exp = ((bits >> 52) & 0x7ff) as i32;
    let frac = bits & ((1 << 52) - 1);
    if exp == 0 || frac == 0 {
        // Subnormal or zero, or a power of two: leave it to the library.
        return None;
    }
    let big_m = (frac | (1 << 52)) as u128;
    // c = big_m * 2^e, e = exp - 1075; only c < 2^52 (e < 0) here.
    let s = 1075 - exp;
    if s <= 0 || s + 1 + (64 - m.leading_zeros() as i32) > 127 {
        return None;
    }
    let a = (m as u128) << (s + 1);
    let p = POW10[k as usize] as u128;
    let b = 2 * big_m * p;
    let d = a.abs_diff(b);
    if d == p {
        return None; // a tie: round half to even is the library's job
    }
    Some(d < p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_bodies_parse_and_odd_ones_are_refused() {
        let body = b"1 6 5 -1 0\n0 4 5 1 0\n";
        assert_eq!(
            discs(body, 2),
            Some(vec![[4.0, 5.0, 1.0, 0.0], [6.0, 5.0, -1.0, 0.0]])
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
    fn eight_digits_at_once() {
        assert_eq!(eight_digits(b"12345678"), Some(12_345_678));
        assert_eq!(eight_digits(b"00000000"), Some(0));
        assert_eq!(eight_digits(b"99999999"), Some(99_999_999));
        for bad in [
            b"1234567.",
            b"/2345678",
            b":2345678",
            b"1234 678",
            b"\xb3\x33\x33\x33\x33\x33\x33\x33",
        ] {
            assert_eq!(eight_digits(bad), None, "{bad:?}");
        }
        let mut x = 1u64;
        for _ in 0..10_000 {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let v = (x >> 20) % 100_000_000;
            assert_eq!(eight_digits(format!("{v:08}").as_bytes()), Some(v));
        }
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
        let d = discs(&body, n).expect("plain");
        for (id, v) in d.iter().enumerate() {
            let vx: f64 = format!("-{id}e-3").parse().unwrap();
            assert_eq!(*v, [id as f64 + 0.25, (id * 3) as f64, vx, 0.5]);
        }
        for part in split(&body) {
            assert_eq!(part.last(), Some(&b'\n'));
        }
    }
}
