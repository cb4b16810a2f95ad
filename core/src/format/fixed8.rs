//! The course's fixed-point text (`../shared/MODEL.md`): each number to exactly 8 decimals, as the course's printer
//! writes it (`printf("%d %d %.8f %.8f %.8f %.8f\n")`, a zero of either sign written
//! `0.00000000`), without going through `format!`: integer arithmetic on the exact binary
//! value, eight digits a machine word.

use std::io::Write;

/// `v` to exactly 8 decimals, as `format!("{v:.8}")` (and glibc's printf) write it: the exact
/// binary value rounded half to even, with a zero of either sign written `0.00000000`.
pub fn push_fixed8(out: &mut Vec<u8>, v: f64) {
    if !fixed8_exact(out, v) {
        let start = out.len();
        write!(out, "{v:.8}").expect("writing to a Vec cannot fail");
        if &out[start..] == b"-0.00000000" {
            out.remove(start);
        }
    }
}

/// The fast path of [`push_fixed8`], in integers: `v = m 2^e` exactly, so `v 10^8 = m 10^8
/// 2^e` is a 128-bit product shifted right by `-e`, and the bits shifted out decide the
/// rounding (half to even). Covers finite `|v| < 2^36` (positions and velocities of every
/// scene the model allows in practice); returns false, writing nothing, otherwise.
pub(super) fn fixed8_exact(out: &mut Vec<u8>, v: f64) -> bool {
    let Some((neg, q)) = fixed8_units(v) else {
        return false;
    };
    // SAFETY: a value writes at most 30 bytes (`put_fixed8_at`), all of them reserved.
    unsafe { append_with(out, 30, |p| put_fixed8_at(p, neg, q)) };
    true
}

/// Append what `write(p)` puts at `p`, at most `most` bytes, to `out`; `write` returns how
/// many it wrote.
///
/// # Safety
/// `write` writes only inside `p..p + n` for the `n` it returns, and `n <= most`.
#[inline(always)]
unsafe fn append_with(out: &mut Vec<u8>, most: usize, write: impl FnOnce(*mut u8) -> usize) {
    out.reserve(most);
    let len = out.len();
    // SAFETY: `reserve` made `most` bytes after `len` writable; the contract keeps `write`
    // inside them, and the bytes are written before the length covers them.
    unsafe {
        let n = write(out.as_mut_ptr().add(len));
        out.set_len(len + n);
    }
}

/// `v` in units of 1e-8, rounded half to even, and its sign. Finite `|v| < 2^36` only (None
/// otherwise).
#[inline]
pub(super) fn fixed8_units(v: f64) -> Option<(bool, u64)> {
    let a = v.abs();
    if a < SMALL {
        Some((v.is_sign_negative(), small_units(a)))
    } else {
        wide_units(v)
    }
}

/// Below this, `v 10^8` is below 2^52 and [`small_units`] applies.
pub(super) const SMALL: f64 = 4.5e7;

/// [`fixed8_units`] of `0 <= a < SMALL`, in floating point, exactly: a third of the
/// instructions of the 128-bit path, which this machine's formatting of a state was spending
/// 650 instructions a line on.
///
/// `a 10^8` is the sum of two exact products: `a`'s top 26 significant bits times 10^8
/// (whose 19 significant bits make 45 at most) and the remaining 27 bits times 10^8. Their
/// rounded sum `p` and its error `e` (Fast2Sum: the first term is the larger) are then
/// exactly `a 10^8 = p + e` with `|e|` at most half an ulp of `p`. Adding and taking away 2^52
/// rounds `p` to the nearest integer `n`, half to even; `p - n` is exact. The exact value
/// rounds to `n` unless `p` sits on a half, where the sign of `e` (below the half's ulp)
/// decides, and a zero `e` is a true tie, which `n`, even, already settled.
#[inline(always)]
pub(super) fn small_units(a: f64) -> u64 {
    const SCALE: f64 = 1e8;
    const TWO52: f64 = 4_503_599_627_370_496.0;
    let hi = f64::from_bits(a.to_bits() & !((1u64 << 27) - 1));
    let (x, y) = (hi * SCALE, (a - hi) * SCALE);
    let p = x + y;
    let e = y - (p - x);
    let n = (p + TWO52) - TWO52;
    let t = p - n;
    // Through i64, one instruction: `n` is below 2^52.
    n as i64 as u64 + (t == 0.5 && e > 0.0) as u64 - (t == -0.5 && e < 0.0) as u64
}

/// [`fixed8_units`] in integers, for any finite `|v| < 2^36`: `v = m 2^e` exactly, so
/// `v 10^8 = m 10^8 2^e` is a 128-bit product shifted right by `-e`, and the bits shifted out
/// decide the rounding.
pub(super) fn wide_units(v: f64) -> Option<(bool, u64)> {
    const SCALE: u128 = 100_000_000;
    let bits = v.to_bits();
    let neg = bits >> 63 == 1;
    let exp = ((bits >> 52) & 0x7ff) as i32;
    let frac = bits & ((1u64 << 52) - 1);
    if exp == 0x7ff {
        return None; // inf, NaN
    }
    // v = m 2^e with an integer m of at most 53 bits.
    let (m, e) = if exp == 0 {
        (frac, -1074)
    } else {
        (frac | (1u64 << 52), exp - 1075)
    };
    if e > -17 {
        return None; // |v| >= 2^36: leave it to the formatter
    }
    let p = m as u128 * SCALE; // below 2^53 * 2^27
    let shift = (-e) as u32;
    let q = if shift >= 128 {
        0 // far below half a unit of the 8th decimal
    } else {
        // Half to even without branches: adding half - 1, plus one more when the quotient
        // is odd, carries into the quotient exactly when the rest is above half, or half
        // with an odd quotient (p < 2^80 and half <= 2^126: no overflow).
        let half = 1u128 << (shift - 1);
        (p + (half - 1) + ((p >> shift) & 1)) >> shift
    } as u64;
    Some((neg, q))
}

/// The two-digit strings "00" to "99", for writing digits two at a time.
pub(super) const PAIRS: &[u8; 200] = b"\
0001020304050607080910111213141516171819\
2021222324252627282930313233343536373839\
4041424344454647484950515253545556575859\
6061626364656667686970717273747576777879\
8081828384858687888990919293949596979899";

/// Append the decimal digits of `v`.
pub(super) fn push_u64(out: &mut Vec<u8>, v: u64) {
    // SAFETY: an integer writes at most 20 bytes (`put_u64_at`), all of them reserved.
    unsafe { append_with(out, 20, |p| put_u64_at(p, v)) };
}

/// Most bytes of a line on the fast path: two integers of 20 digits, four values of a sign,
/// 11 integer digits (below 2^36), a point and 8 decimals, five spaces and the newline.
pub(super) const FAST_LINE: usize = 2 * 20 + 4 * 21 + 6;

/// Bytes a fast writer may store past the digits it counts (see [`put_int_at`]).
pub(super) const SPARE: usize = 9;

/// Write the two digits of `d` (below 100) at `p`.
///
/// # Safety
/// `p..p + 2` must be writable.
#[inline(always)]
unsafe fn put_pair_at(p: *mut u8, d: u64) {
    // SAFETY: `2 d + 2 <= 200` bytes of PAIRS, two writable bytes at `p` (the contract).
    unsafe { std::ptr::copy_nonoverlapping(PAIRS.as_ptr().add(2 * d as usize), p, 2) };
}

/// Write the decimal digits of `v` at `p`; how many.
///
/// # Safety
/// The bytes it writes, `p..p + n` for the `n` it returns (at most 20), must be writable.
#[inline(always)]
unsafe fn put_u64_at(p: *mut u8, mut v: u64) -> usize {
    let n = v.checked_ilog10().map_or(1, |l| l as usize + 1);
    // SAFETY: every write below is inside `p..p + n` (the contract).
    unsafe {
        let mut end = p.add(n);
        while v >= 100 {
            end = end.sub(2);
            put_pair_at(end, v % 100);
            v /= 100;
        }
        if v >= 10 {
            put_pair_at(end.sub(2), v);
        } else {
            *end.sub(1) = b'0' + v as u8;
        }
    }
    n
}

/// The 8 decimal digits of `v` (below 10^8, with leading zeros) as the ASCII bytes of a
/// little-endian word, the first digit in the lowest byte: eight digits in a few multiplies,
/// without a loop or a table.
#[inline(always)]
pub(super) fn ascii8(v: u64) -> u64 {
    // Each step splits every lane in two, the high part first: lanes of 32 bits hold 4
    // digits, then 16 bits hold 2, then 8 bits hold 1. The quotients come from multiplying
    // by a rounded reciprocal, exact over each lane's range (n < 10^4: n * 5243 >> 19 is
    // n / 100; m < 100: m * 103 >> 10 is m / 10), and no lane's product reaches the next lane.
    let x = (v / 10_000) | ((v % 10_000) << 32);
    let q = ((x * 5243) >> 19) & 0x0000_007f_0000_007f;
    let y = q | ((x - 100 * q) << 16);
    let t = ((y * 103) >> 10) & 0x000f_000f_000f_000f;
    let z = t | ((y - 10 * t) << 8);
    z + 0x3030_3030_3030_3030
}

/// Write the decimal digits of `v` at `p`, writing 8 bytes whatever the length when `v` is
/// below 10^8; how many digits.
///
/// # Safety
/// `p..p + 20` must be writable.
#[inline(always)]
unsafe fn put_int_at(p: *mut u8, v: u64) -> usize {
    if v >= 100_000_000 {
        // SAFETY: at most 20 digits, inside the contract.
        return unsafe { put_u64_at(p, v) };
    }
    let a = ascii8(v);
    // The leading zeros are the low bytes equal to b'0'; one digit stays for a zero.
    let lead = (((a ^ 0x3030_3030_3030_3030).trailing_zeros() / 8) as usize).min(7);
    // SAFETY: 8 bytes at `p`, inside the contract; unaligned store.
    unsafe { (p as *mut u64).write_unaligned((a >> (8 * lead)).to_le()) };
    8 - lead
}

/// Write `q` units of 1e-8 (negative if `neg` and not zero) at `p`; how many bytes.
///
/// # Safety
/// `p..p + 30` must be writable (a sign, up to 20 integer digits, the point and 8 decimals;
/// [`put_int_at`] may write 8 bytes for fewer digits, which the point and decimals then
/// overwrite).
#[inline(always)]
unsafe fn put_fixed8_at(p: *mut u8, neg: bool, q: u64) -> usize {
    let sign = (neg && q != 0) as usize;
    // SAFETY: the sign's byte is rewritten by the first digit when there is no sign; every
    // write is inside `p..p + 30` (the contract).
    unsafe {
        *p = b'-';
        let at = sign + put_int_at(p.add(sign), q / 100_000_000);
        *p.add(at) = b'.';
        (p.add(at + 1) as *mut u64).write_unaligned(ascii8(q % 100_000_000).to_le());
        at + 9
    }
}

/// Append one output line `step i x y vx vy` to `out`. Written straight into the vector's
/// spare room: the numbers of a scene's discs all take the integer path, and a trace formats
/// a hundred million of them.
pub fn format_disc_line(out: &mut Vec<u8>, step: u64, id: usize, x: f64, y: f64, vx: f64, vy: f64) {
    format_line_after(out, &StepText::new(step), id, [x, y, vx, vy]);
}

/// A step number and its space, formatted once for all the lines that start with it: every
/// line of a state or a trace step has the same, and formatting it took about 30 of a line's
/// 600 instructions.
pub(super) struct StepText {
    step: u64,
    /// The digits and the space, then spare bytes (copied with them, overwritten after).
    bytes: [u8; 24],
    len: usize,
}

impl StepText {
    pub(super) fn new(step: u64) -> StepText {
        let digits = step.to_string();
        let mut bytes = [0u8; 24];
        bytes[..digits.len()].copy_from_slice(digits.as_bytes());
        bytes[digits.len()] = b' ';
        StepText {
            step,
            bytes,
            len: digits.len() + 1,
        }
    }
}

/// The length of the line [`format_line_after`] writes, without writing it where every
/// value takes the integer path (a sign, the integer digits, the point and 8 decimals);
/// otherwise the line is formatted into `scratch` and measured.
#[inline]
pub(super) fn line_len(step: &StepText, id: usize, v: [f64; 4], scratch: &mut Vec<u8>) -> usize {
    let digits = |x: u64| x.checked_ilog10().map_or(1, |l| l as usize + 1);
    let mut len = step.len + digits(id as u64) + 1;
    for x in v {
        let Some((neg, q)) = fixed8_units(x) else {
            scratch.clear();
            format_line_after(scratch, step, id, v);
            return scratch.len();
        };
        len += 1 + usize::from(neg && q != 0) + digits(q / 100_000_000) + 9;
    }
    len
}

/// [`format_disc_line`] of `v = [x, y, vx, vy]` after a step already formatted.
#[inline]
pub(super) fn format_line_after(out: &mut Vec<u8>, step: &StepText, id: usize, v: [f64; 4]) {
    let [x, y, vx, vy] = v;
    let (Some(a), Some(b), Some(c), Some(d)) = (
        fixed8_units(x),
        fixed8_units(y),
        fixed8_units(vx),
        fixed8_units(vy),
    ) else {
        return format_disc_line_slow(out, step.step, id, x, y, vx, vy);
    };
    // SAFETY: a line of two integers (20 bytes each at most, the step copied as 24 bytes of
    // which the first 21 at most count) and four values below 2^36 (a sign, 11 digits, the
    // point and 8 decimals: 21 bytes each) with six separators fits in FAST_LINE, and the
    // last writer may write up to 9 bytes past its own digits (an integer below 10^8 as 8
    // bytes, `put_fixed8_at`'s spare room), which SPARE covers.
    unsafe {
        append_with(out, FAST_LINE + SPARE, |p| {
            (p as *mut [u8; 24]).write_unaligned(step.bytes);
            let mut at = step.len;
            at += put_int_at(p.add(at), id as u64);
            for (neg, q) in [a, b, c, d] {
                *p.add(at) = b' ';
                at += 1 + put_fixed8_at(p.add(at + 1), neg, q);
            }
            *p.add(at) = b'\n';
            at + 1
        })
    }
}

/// [`format_disc_line`] one value at a time, through [`push_fixed8`] (which falls back to
/// `format!` for huge and non-finite values).
pub(super) fn format_disc_line_slow(
    out: &mut Vec<u8>,
    step: u64,
    id: usize,
    x: f64,
    y: f64,
    vx: f64,
    vy: f64,
) {
    push_u64(out, step);
    out.push(b' ');
    push_u64(out, id as u64);
    out.push(b' ');
    push_fixed8(out, x);
    out.push(b' ');
    push_fixed8(out, y);
    out.push(b' ');
    push_fixed8(out, vx);
    out.push(b' ');
    push_fixed8(out, vy);
    out.push(b'\n');
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fast formatter against `format!` on the edges: exact halves (k / 512 has a 5 in the
    /// 9th decimal and nothing after), values just either side of them, zeros of both signs,
    /// subnormals, powers of two and ten, the fast path's bound, and every magnitude between.
    #[test]
    fn the_fast_formatter_is_format_on_edge_cases() {
        let slow = |v: f64| {
            let s = format!("{v:.8}");
            if s == "-0.00000000" {
                "0.00000000".to_string()
            } else {
                s
            }
        };
        let fast = |v: f64| {
            let mut b = Vec::new();
            push_fixed8(&mut b, v);
            String::from_utf8(b).unwrap()
        };
        let mut cases = vec![
            0.0,
            -0.0,
            5e-324,
            -5e-324,
            f64::MIN_POSITIVE,
            1e-9,
            5e-9,
            -5e-9,
            4.999999999e-9,
        ];
        // Under Miri (some 10^4 times slower) a sample of each family below: the unsafe
        // appends are the same for every value.
        let every = if cfg!(miri) { 37 } else { 1 };
        // Halves of 1e-8 (k / 512 for odd k are ties), near zero and near the bound of the
        // floating-point path.
        for k in (0..8192u32).step_by(every) {
            let x = k as f64 / 512.0 + if k < 4096 { 0.0 } else { SMALL - 8.0 };
            cases.extend([
                x,
                -x,
                f64::from_bits(x.to_bits() + 1),
                f64::from_bits(x.to_bits().saturating_sub(1)),
            ]);
        }
        for e in (-1074..=40i32).step_by(every) {
            // Built from its bits: `powi`'s precision is unspecified (Miri varies it, and a
            // 2^-1074 that came out 0 made the neighbour below underflow).
            let x = if e >= -1022 {
                f64::from_bits(((e + 1023) as u64) << 52)
            } else {
                f64::from_bits(1u64 << (e + 1074))
            };
            cases.extend([x, -x, x * 3.0, f64::from_bits(x.to_bits() - 1)]);
        }
        for e in -12..=12 {
            cases.extend([10f64.powi(e), -10f64.powi(e), 0.123456785 * 10f64.powi(e)]);
        }
        cases.extend([
            SMALL,
            f64::from_bits(SMALL.to_bits() - 1),
            -f64::from_bits(SMALL.to_bits() - 1),
            68719476735.99999,
            68719476736.0,
            -68719476736.0,
            1e15,
            f64::MAX,
            f64::INFINITY,
            f64::NAN,
        ]);
        for v in cases {
            assert_eq!(fast(v), slow(v), "{v:e} ({:#x})", v.to_bits());
        }
    }

    /// ... and on two million random values: uniform bit patterns (every exponent) and values
    /// of the sizes scenes hold (positions to 1e5, velocities to 10, with a random sign).
    #[test]
    fn the_fast_formatter_is_format_on_millions_of_random_values() {
        let mut next = crate::testing::xorshift(0x9e37_79b9_7f4a_7c15);
        let (mut fast, mut slow) = (Vec::new(), Vec::new());
        // Under Miri (some 10^4 times slower) a sample checks the unsafe writes, not the digits.
        let count = if cfg!(miri) { 300 } else { 2_000_000u32 };
        for k in 0..count {
            let r = next();
            let v = match k % 3 {
                0 => f64::from_bits(r),
                1 => (r >> 11) as f64 / (1u64 << 53) as f64 * 1e5,
                _ => ((r >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 20.0,
            };
            fast.clear();
            slow.clear();
            push_fixed8(&mut fast, v);
            write!(slow, "{v:.8}").unwrap();
            if slow == b"-0.00000000" {
                slow.remove(0);
            }
            assert_eq!(fast, slow, "{v:e}");
        }
    }

    #[test]
    fn the_line_formatter_is_format_on_random_lines() {
        let f8 = |v: f64| {
            let s = format!("{v:.8}");
            if s == "-0.00000000" {
                "0.00000000".to_string()
            } else {
                s
            }
        };
        let mut next = crate::testing::xorshift(0x2545_f491_4f6c_dd1d);
        let mut b = Vec::new();
        for k in 0..300_000u64 {
            let mut v = [0.0f64; 4];
            for x in &mut v {
                let r = next();
                *x = match r % 6 {
                    0 => f64::from_bits(next()),
                    1 => (r >> 11) as f64 / (1u64 << 53) as f64 * 1e5,
                    2 => ((r >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 20.0,
                    3 => (r % 2000) as f64 / 512.0 - 2.0,
                    // Either side of the fast path's bound, 2^36, with the widest lines.
                    4 => {
                        let m = (1u64 << 36) as f64 - (r >> 40) as f64 / 64.0 + 0.5;
                        if r & 8 == 0 { m } else { -m }
                    }
                    _ => -((r >> 11) as f64) / 1e12,
                };
            }
            let (step, id) = match k % 4 {
                0 => (next() % 1000, (next() % 10_000_000) as usize),
                1 => (u64::MAX - next() % 7, usize::MAX),
                // Either side of 10^8, where integers leave the eight-digit word.
                2 => {
                    let edge = [0, 9, 10, 99_999_999, 100_000_000, 100_000_001];
                    (
                        edge[k as usize / 4 % 6],
                        edge[(k as usize / 24) % 6] as usize,
                    )
                }
                _ => (k, k as usize),
            };
            b.clear();
            format_disc_line(&mut b, step, id, v[0], v[1], v[2], v[3]);
            let want = format!(
                "{step} {id} {} {} {} {}\n",
                f8(v[0]),
                f8(v[1]),
                f8(v[2]),
                f8(v[3])
            );
            assert_eq!(String::from_utf8_lossy(&b), want);
        }
    }

    /// Every word of eight digits against the digits taken one by one.
    #[test]
    #[cfg_attr(miri, ignore = "10^8 values of plain arithmetic, no unsafe code")]
    fn eight_digits_in_a_word_for_every_value() {
        for v in 0..100_000_000u64 {
            let mut want = 0u64;
            let mut r = v;
            for k in (0..8).rev() {
                want |= (b'0' as u64 + r % 10) << (8 * k);
                r /= 10;
            }
            if ascii8(v) != want {
                panic!("{v}: {:x} against {want:x}", ascii8(v));
            }
        }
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
