//! Decimal arithmetic for the readers: tokens to correctly rounded f64s, eight digits a word
//! (`bulk.rs`, the block reader, and `course.rs`, the course form's lines, both use it). Its
//! own module, beneath both readers, so neither imports the other for arithmetic.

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
pub(super) fn plain_prefix(t: &[u8]) -> Option<(f64, usize)> {
    let first = *t.first()?;
    if first != b'-' && !first.is_ascii_digit() {
        return None;
    }
    // The form of the course's files, `-?D+.D+`, in words of eight bytes where the input
    // has room for them; the prefix is the longest only if the token ends after it.
    if t.len() >= WORDS_NEED
        && let Some((v, used)) = decimal_in_words(t)
        && !matches!(t[used], b'0'..=b'9' | b'.' | b'e' | b'E')
    {
        return Some((v, used));
    }
    let (v, used) = fast_float2::parse_partial::<f64, _>(t).ok()?;
    (used > 0 && t[used - 1].is_ascii_digit()).then_some((v, used))
}

/// Bytes [`decimal_in_words`] reads: a sign, 8 bytes of integer digits, the point and three
/// words of decimals, with room to spare.
const WORDS_NEED: usize = 40;

/// `10^k` for `k` in `0..20` (exact as floats too: below 2^53 times a power of two).
pub(super) const POW10: [u64; 20] = {
    let mut t = [1u64; 20];
    let mut k = 1;
    while k < 20 {
        t[k] = t[k - 1] * 10;
        k += 1;
    }
    t
};

/// [`POW10`] as floats, each exact.
const POW10_F64: [f64; 20] = {
    let mut t = [1.0; 20];
    let mut k = 0;
    while k < 20 {
        t[k] = POW10[k] as f64;
        k += 1;
    }
    t
};

/// `b'0'` in every byte.
const ZEROS: u64 = 0x3030_3030_3030_3030;

/// Bit 7 of each byte of `d` (a word of text xor ZEROS) set from its first byte that is not
/// a digit on; only the lowest mark is read, so carries into later bytes do not matter.
#[inline(always)]
fn not_digits(d: u64) -> u64 {
    (d | d.wrapping_add(0x7676_7676_7676_7676)) & 0x8080_8080_8080_8080
}

/// The eight bytes of `t` at `at` as a little-endian word xor ZEROS, unchecked: the course
/// reader reads 13 a line, and the bounds checks cost more than the one check its caller
/// makes for all of them.
///
/// # Safety
/// `at + 8 <= t.len()`.
#[inline(always)]
pub(super) unsafe fn word(t: &[u8], at: usize) -> u64 {
    debug_assert!(at + 8 <= t.len());
    // SAFETY: the caller's contract; an unaligned read of initialised bytes is any u64.
    u64::from_le(unsafe { t.as_ptr().add(at).cast::<u64>().read_unaligned() }) ^ ZEROS
}

/// The number the first `j` (0 to 8) digits of `d` write (first digit in the lowest byte).
#[inline(always)]
pub(super) fn word_value(d: u64, j: usize) -> u64 {
    // Shifted so the digits are the word's last; the bytes shifted in are zeros, leading.
    let d = d.checked_shl(8 * (8 - j) as u32).unwrap_or(0);
    let v = (d.wrapping_mul(10) + (d >> 8)) & 0x00ff_00ff_00ff_00ff;
    let v = (v.wrapping_mul(100) + (v >> 16)) & 0x0000_ffff_0000_ffff;
    (v.wrapping_mul(10_000) + (v >> 32)) & 0xffff_ffff
}

/// The number the first `k` (at most 19) digits of the words `f` write, eight a word (each
/// word's first digit in its lowest byte), without a branch on `k`.
#[inline(always)]
pub(super) fn decimals_in_words(f: [u64; 3], k: usize) -> u64 {
    let (j1, j2, j3) = (k.min(8), k.saturating_sub(8).min(8), k.saturating_sub(16));
    (word_value(f[0], j1) * POW10[j2] + word_value(f[1], j2)) * POW10[j3] + word_value(f[2], j3)
}

/// The value of `-?D+(.D+)?` at the start of `t` (at least WORDS_NEED bytes) and the bytes it
/// took, reading digits eight at a time without a loop; None for another form, an integer
/// part of eight digits or more, more than 19 digits, or a value [`exact_quotient`] cannot
/// settle (the caller then asks `fast_float2`).
#[inline(always)]
pub(super) fn decimal_in_words(t: &[u8]) -> Option<(f64, usize)> {
    debug_assert!(t.len() >= WORDS_NEED);
    let word_at = |at: usize| {
        debug_assert!(at + 8 <= WORDS_NEED);
        // SAFETY: `at + 8 <= 34 < WORDS_NEED <= t.len()` for every word read below (the
        // integer word at 0 or 1, the decimals' at most at 9 + 16).
        unsafe { word(t, at) }
    };
    let neg = (t[0] == b'-') as usize;
    let int = word_at(neg);
    let ni = (not_digits(int).trailing_zeros() / 8) as usize;
    if ni == 0 || ni == 8 {
        return None;
    }
    let whole = word_value(int, ni);
    let (w, k, end) = if t[neg + ni] == b'.' {
        let q = neg + ni + 1;
        let (f1, f2, f3) = (word_at(q), word_at(q + 8), word_at(q + 16));
        // Without branches: a word of digits only counts 8 and lets the next one count.
        let count = |d: u64| (not_digits(d).trailing_zeros() / 8) as usize;
        let (k1, k2, k3) = (count(f1), count(f2), count(f3));
        let k = k1 + (k1 == 8) as usize * (k2 + (k2 == 8) as usize * k3);
        if k == 0 || ni + k > 19 {
            return None;
        }
        (
            whole * POW10[k] + decimals_in_words([f1, f2, f3], k),
            k,
            q + k,
        )
    } else {
        (whole, 0, neg + ni)
    };
    let v = exact_quotient(w, k)?;
    Some((if neg == 1 { -v } else { v }, end))
}

/// `w / 10^k` correctly rounded (half to even), or None where this cannot tell.
///
/// Below 2^53, `w` is exact as a float, and so is `10^k` (`k < 20`, and `5^19 < 2^53`), so
/// their IEEE quotient is rounded once, correctly: Clinger's fast path. It takes every token
/// of up to 15 digits (our output's, with 8 decimals) and those of 16 whose digits, read as
/// an integer, are below 2^53 (about 9.007e15); the course's files print 16 or 17.
///
/// From 2^53 on, the float quotient (two roundings) is within an ulp or so of the answer;
/// the candidate `m 2^e` is then checked in 128-bit integers against the exact value: it is
/// the answer when `w 10^-k` lies strictly between the midpoints `(m -+ 1/2) 2^e`, that is
/// when `(2m - 1) 10^k < w 2^(1-e) < (2m + 1) 10^k`. Otherwise the neighbour is tried once.
/// There, results at or above 2^53, subnormal ones, powers of two (whose lower midpoint is
/// nearer) and products past 128 bits are left to the caller.
#[inline(always)]
pub(super) fn exact_quotient(w: u64, k: usize) -> Option<f64> {
    // As an i64 the conversion is one instruction (as a u64, six); 19-digit tokens from
    // 2^63 on are left to the caller.
    let wf = i64::try_from(w).ok()? as f64;
    if w < 1 << 53 {
        return Some(wf / POW10_F64[k]);
    }
    let mut bits = (wf / POW10_F64[k]).to_bits();
    let p = POW10[k] as u128;
    for _ in 0..2 {
        let biased = (bits >> 52) as i32;
        let m = (bits & ((1u64 << 52) - 1)) | (1u64 << 52);
        let e = biased - 1075;
        if biased == 0 || e >= 0 || m == 1u64 << 52 {
            return None;
        }
        let s = (1 - e) as u32;
        if s >= w.leading_zeros() + 64 {
            return None; // w 2^s would not fit in 128 bits
        }
        let a = (w as u128) << s;
        let (lo, hi) = ((2 * m as u128 - 1) * p, (2 * m as u128 + 1) * p);
        if a > hi {
            bits += 1;
        } else if a < lo {
            bits -= 1;
        } else if a == hi || a == lo {
            // A midpoint takes 30 decimals or more below 10^7, so no token read here has
            // one; left to the caller all the same.
            return None;
        } else {
            return Some(f64::from_bits(bits));
        }
    }
    None
}

/// `v` as a person reads it in a message: four significant digits, plain between 0.001 and a
/// million (`0.222`, `5.027`, `2000`), else in exponent form (`2.22e-16`); never the 17 digits
/// that round-trip, which belong in files.
pub fn human(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    if !(1e-3..1e6).contains(&a) {
        let s = format!("{v:.3e}");
        // 2.000e-16 -> 2e-16, 2.220e-16 -> 2.22e-16.
        let (m, e) = s.split_once('e').expect("an exponent");
        let m = if m.contains('.') {
            m.trim_end_matches('0').trim_end_matches('.')
        } else {
            m
        };
        return format!("{m}e{e}");
    }
    let decimals = (3 - a.log10().floor() as i32).max(0) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

#[cfg(test)]
mod human_tests {
    use super::human;

    #[test]
    fn messages_read_short() {
        assert_eq!(human(2.220446049250313e-1), "0.222");
        assert_eq!(human(2.220446049250313e-16), "2.22e-16");
        assert_eq!(human(5.026548245743669), "5.027");
        assert_eq!(human(2000.0), "2000");
        assert_eq!(human(0.9069), "0.9069");
        assert_eq!(human(-1.0), "-1");
        assert_eq!(human(3.4e38), "3.4e38");
        assert_eq!(human(0.0), "0");
    }
}
