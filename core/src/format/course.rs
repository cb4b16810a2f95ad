//! Disc lines of the course's exact form (`../shared/MODEL.md`), `id x y vx vy` with single spaces and values
//! `-?D+.D+`, read at a fraction of the cost of [`super::bulk`]'s general line parser.
//!
//! The general parser walks a line byte by byte: the whitespace before each token, the id's
//! digits, each value's length found from its words. cachegrind counted about 1 400
//! instructions a line of `rush-100k-0.7`, and this Xeon runs them at about 1.7 a cycle,
//! 37-40 ms for 100 000 lines on one thread. Here a block is classified 64 bytes at a time
//! first ([`Marks::mark`]: where the separators, the points and anything unexpected are),
//! so every token's ends are known before its digits are read eight at a time, and a line is
//! checked with a few comparisons of those positions. A line that is not of this form (tabs,
//! CRLF, several spaces, an exponent, an integer value, a long id) is left to the general
//! parser, line by line, so the two agree on every input
//! (`bulk::tests::marked_lines_are_read_as_the_general_parser_reads_them`).

use super::decimal::{POW10, decimals_in_words, exact_quotient, parse_f64, word, word_value};

/// The positions of a window's separators, points and unexpected bytes, from some line start
/// on, and how far [`Marks::line`] has used them.
#[derive(Default)]
pub struct Marks {
    /// Every space and newline.
    seps: Vec<u32>,
    /// Every point.
    dots: Vec<u32>,
    /// Every byte that is none of a digit, a space, a newline, a point, and a minus right
    /// after a space or a newline.
    odd: Vec<u32>,
    /// The next unused entry of each list.
    at: [usize; 3],
}

/// One 64-byte chunk's classes, one bit a byte: separators, points, minus signs, and the
/// bytes that are digits or one of those.
#[derive(Default)]
struct Chunk {
    sep: u64,
    dot: u64,
    minus: u64,
    known: u64,
}

/// [`Chunk`] of `p[..64]`, sixteen bytes at a time in SSE2, which every x86-64 CPU has.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn classify(p: &[u8; 64]) -> Chunk {
    use std::arch::x86_64::*;
    let mut c = Chunk::default();
    // SAFETY: SSE2 is part of x86-64; each unaligned load reads 16 of the 64 bytes of `p`.
    unsafe {
        let (nl, sp, dot, minus) = (
            _mm_set1_epi8(b'\n' as i8),
            _mm_set1_epi8(b' ' as i8),
            _mm_set1_epi8(b'.' as i8),
            _mm_set1_epi8(b'-' as i8),
        );
        let (zero, nine) = (_mm_set1_epi8(b'0' as i8), _mm_set1_epi8(9));
        for j in 0..4 {
            let x = _mm_loadu_si128(p.as_ptr().add(16 * j).cast());
            let bits = |m: __m128i| (_mm_movemask_epi8(m) as u16 as u64) << (16 * j);
            let sep = _mm_or_si128(_mm_cmpeq_epi8(x, nl), _mm_cmpeq_epi8(x, sp));
            let (d, m) = (_mm_cmpeq_epi8(x, dot), _mm_cmpeq_epi8(x, minus));
            // A digit is a byte whose distance from '0' is at most 9, unsigned.
            let y = _mm_sub_epi8(x, zero);
            let digit = _mm_cmpeq_epi8(_mm_min_epu8(y, nine), y);
            c.sep |= bits(sep);
            c.dot |= bits(d);
            c.minus |= bits(m);
            c.known |= bits(_mm_or_si128(_mm_or_si128(sep, digit), _mm_or_si128(d, m)));
        }
    }
    c
}

/// [`Chunk`] byte by byte, where SSE2 is not to be had.
#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
fn classify(p: &[u8; 64]) -> Chunk {
    let mut c = Chunk::default();
    for (j, &b) in p.iter().enumerate() {
        let bit = 1u64 << j;
        match b {
            b'\n' | b' ' => c.sep |= bit,
            b'.' => c.dot |= bit,
            b'-' => c.minus |= bit,
            b'0'..=b'9' => {}
            _ => continue,
        }
        c.known |= bit;
    }
    c
}

/// Append `base + j` for every bit `j` of `m`, lowest first, to `v`, which must have room
/// for 64 more (checked).
#[inline(always)]
fn push_bits(v: &mut Vec<u32>, base: u32, mut m: u64) {
    assert!(v.capacity() - v.len() >= 64, "room for a chunk's marks");
    let mut n = v.len();
    let out = v.as_mut_ptr();
    while m != 0 {
        // SAFETY: at most 64 bits, and room for 64 more entries was checked above.
        unsafe { out.add(n).write(base + m.trailing_zeros()) };
        n += 1;
        m &= m - 1;
    }
    // SAFETY: entries `..n` are written (those before by earlier calls).
    unsafe { v.set_len(n) };
}

impl Marks {
    /// Mark `win[from..]`, where a line starts at `from`, and reset the cursors to the start.
    pub fn mark(&mut self, win: &[u8], from: usize) {
        for v in [&mut self.seps, &mut self.dots, &mut self.odd] {
            v.clear();
        }
        self.at = [0; 3];
        // Positions are u32: a window past 4 GiB (never a block of the bulk reader's) is left
        // unmarked, so every line of it goes to the general parser.
        if win.len() >= u32::MAX as usize - 64 {
            return;
        }
        // Room for a mark on every byte, and a chunk's worth past the end, reserved once: a
        // list's pages are touched only as far as it grows.
        for v in [&mut self.seps, &mut self.dots, &mut self.odd] {
            v.reserve(win.len().saturating_sub(from) + 64);
        }
        // Whether the byte before the chunk's first is a separator: a line starts at `from`.
        let mut after_sep = 1u64;
        let mut base = from;
        while base < win.len() {
            let c = match win.get(base..base + 64) {
                Some(p) => classify(p.try_into().expect("64 bytes")),
                None => {
                    // The window's tail, padded with digits: they mark nothing.
                    let mut p = [b'0'; 64];
                    p[..win.len() - base].copy_from_slice(&win[base..]);
                    classify(&p)
                }
            };
            let odd = !c.known | (c.minus & !(c.sep << 1 | after_sep));
            after_sep = c.sep >> 63;
            let b = base as u32;
            push_bits(&mut self.seps, b, c.sep);
            push_bits(&mut self.dots, b, c.dot);
            push_bits(&mut self.odd, b, odd);
            base += 64;
        }
    }

    /// Move the cursors to the first marks at or after `i`, where the general parser left
    /// off.
    pub fn skip_to(&mut self, i: usize) {
        let lists = [&self.seps, &self.dots, &self.odd];
        for (at, v) in self.at.iter_mut().zip(lists) {
            *at = v.partition_point(|&p| (p as usize) < i);
        }
    }

    /// The line at `win[i]`, the first not yet read, if it has the course's form: its id,
    /// values and where the next line starts; the cursors move past it. None leaves it to
    /// the general parser (then [`Marks::skip_to`] its end).
    ///
    /// The form: an id of 1-8 digits, four values `-?D+.D+`, single spaces, a newline, and
    /// 32 bytes of the window after it (the words read past a value's last digit).
    #[inline(always)]
    pub fn line(&mut self, win: &[u8], i: usize) -> Option<(u32, [f64; 4], usize)> {
        let [js, jd, jo] = self.at;
        let s: &[u32; 5] = self.seps.get(js..js + 5)?.try_into().ok()?;
        let d: &[u32; 4] = self.dots.get(jd..jd + 4)?.try_into().ok()?;
        let e = s[4] as usize;
        let (s0, s1, s2, s3) = (s[0] as usize, s[1] as usize, s[2] as usize, s[3] as usize);
        let (d0, d1, d2, d3) = (d[0] as usize, d[1] as usize, d[2] as usize, d[3] as usize);
        // One point inside each value and none in the id (empty tokens fail this too), no
        // fifth point and no unexpected byte before the newline, room for the words read,
        // and four spaces then the newline.
        if !(i < s0 && s0 < d0 && d0 < s1 && s1 < d1 && d1 < s2 && s2 < d2 && d2 < s3)
            || !(s3 < d3 && d3 < e)
            || self.dots.get(jd + 4).is_some_and(|&q| q as usize <= e)
            || self.odd.get(jo).is_some_and(|&o| o as usize <= e)
            || e + 32 > win.len()
            || s0 - i > 8
            || win[e] != b'\n'
            || (win[s0] & win[s1] & win[s2] & win[s3]) != b' '
            || win[i] == b'-'
        {
            return None;
        }
        // SAFETY: every word read lies before `e + 32 <= win.len()` (see `word`): the id's
        // at `i < e`, and each value's between its start and 17 bytes past its point, which
        // is before `e`.
        let (id, v) = unsafe {
            let id = word_value(word(win, i), s0 - i) as u32;
            let v = [
                value(win, s0 + 1, d0, s1)?,
                value(win, s1 + 1, d1, s2)?,
                value(win, s2 + 1, d2, s3)?,
                value(win, s3 + 1, d3, e)?,
            ];
            (id, v)
        };
        self.at = [js + 5, jd + 4, jo];
        Some((id, v, e + 1))
    }
}

/// The value `-?D+.D+` in `win[a..b]`, its point at `q` and every other byte a digit but a
/// leading minus (as [`Marks::line`] checked), correctly rounded; at least 32 bytes of `win`
/// follow `b`. None for a form the words do not take: no digit before or after the point,
/// 8 or more before it, more than 19 in all.
///
/// # Safety
/// `b + 24 <= win.len()` (the words [`word`] reads start at most 17 bytes past `q < b`).
#[inline(always)]
unsafe fn value(win: &[u8], a: usize, q: usize, b: usize) -> Option<f64> {
    // SAFETY: `a < q < b`, inside the contract.
    let first = unsafe { word(win, a) };
    // A minus xor '0' is 0x1d; a digit is below 10.
    let neg = ((first & 0xff) == (b'-' ^ b'0') as u64) as usize;
    let (ni, k) = (q - a - neg, b - q - 1);
    if ni == 0 || k == 0 || ni >= 8 || ni + k > 19 {
        return None;
    }
    let frac = match decimals16(win, b, k) {
        Some(frac) => frac,
        // SAFETY: the words end at `q + 25 <= b + 24`, inside the contract.
        None => unsafe {
            decimals_in_words([word(win, q + 1), word(win, q + 9), word(win, q + 17)], k)
        },
    };
    match exact_quotient(word_value(first >> (8 * neg), ni) * POW10[k] + frac, k) {
        // The quotient is not negative, so a minus is its sign bit set (without a branch:
        // the signs of the course's velocities are a coin toss).
        Some(v) => Some(f64::from_bits(v.to_bits() | (neg as u64) << 63)),
        // A quotient the check cannot settle (a power of two, a midpoint): the library's.
        None => parse_f64(&win[a..b]),
    }
}

/// The number the `k` digits before `win[b]` write, converted 16 bytes at once in SSE2: the
/// bytes before the digits masked to zeros, then pairs, fours and eights of digits summed by
/// `pmaddwd` with weights 10, 100 and 10 000. None where `k > 16` or `b < 16` (the caller
/// then reads words).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn decimals16(win: &[u8], b: usize, k: usize) -> Option<u64> {
    use std::arch::x86_64::*;
    /// Sixteen zeros then sixteen ones: the 16 bytes from `k` keep the last `k` lanes.
    static LAST: [u8; 32] = {
        let mut t = [0u8; 32];
        let mut j = 16;
        while j < 32 {
            t[j] = 0xff;
            j += 1;
        }
        t
    };
    if k > 16 || b < 16 {
        return None;
    }
    assert!(b <= win.len());
    // SAFETY: SSE2 is part of x86-64; the loads read `win[b - 16..b]` (`16 <= b <=
    // win.len()`, checked above) and `LAST[k..k + 16]` (`k <= 16`).
    unsafe {
        let x = _mm_loadu_si128(win.as_ptr().add(b - 16).cast());
        let keep = _mm_loadu_si128(LAST.as_ptr().add(k).cast());
        let d = _mm_and_si128(_mm_subs_epu8(x, _mm_set1_epi8(b'0' as i8)), keep);
        let zero = _mm_setzero_si128();
        // Lane j of each pair's weights: the first digit (lower lane) is the tens.
        let tens = _mm_set_epi16(1, 10, 1, 10, 1, 10, 1, 10);
        let pairs = _mm_packs_epi32(
            _mm_madd_epi16(_mm_unpacklo_epi8(d, zero), tens),
            _mm_madd_epi16(_mm_unpackhi_epi8(d, zero), tens),
        );
        let fours = _mm_madd_epi16(pairs, _mm_set_epi16(1, 100, 1, 100, 1, 100, 1, 100));
        let fours = _mm_packs_epi32(fours, fours);
        let eights = _mm_madd_epi16(
            fours,
            _mm_set_epi16(1, 10_000, 1, 10_000, 1, 10_000, 1, 10_000),
        );
        let v = _mm_cvtsi128_si64(eights) as u64;
        Some((v & 0xffff_ffff) * 100_000_000 + (v >> 32))
    }
}

/// Where SSE2 is not to be had, every value's decimals are read in words by the caller.
#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
fn decimals16(_win: &[u8], _b: usize, _k: usize) -> Option<u64> {
    None
}
