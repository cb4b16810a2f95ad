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

use super::course::Marks;
use super::decimal::{parse_f64, plain_prefix};
use super::limits::{MAX_BLANK, MAX_LINE};
use super::par;

/// The bulk path takes a body of at most this many bytes per declared disc (a disc line of the
/// course's files is 60-100 bytes), so memory stays proportional to N; a larger body goes to
/// the line-by-line reader, which streams it.
pub const BYTES_PER_DISC: u64 = 256;

/// Bodies are read and parsed in blocks of this many bytes, each a task of [`par::map_with`]
/// reading into its thread's buffer: a buffer that stays in the cache and is faulted in once
/// per thread, where reading the whole body first faulted in a fresh page every 4 KiB.
const BLOCK: usize = 1 << 18;

/// Bodies smaller than this are parsed on the calling thread alone, in one block.
const PARALLEL_FROM: usize = BLOCK;

/// Where a body's bytes are.
pub enum Body<'a> {
    /// `len` bytes of a file from byte `at`, read by positional reads.
    File {
        /// The open file.
        file: &'a std::fs::File,
        /// Where the body starts.
        at: u64,
        /// Its length when the reading began.
        len: usize,
    },
    /// Already in memory.
    Mem(&'a [u8]),
}

impl Body<'_> {
    fn len(&self) -> usize {
        match self {
            Body::File { len, .. } => *len,
            Body::Mem(b) => b.len(),
        }
    }
}

/// The discs of `body` (everything after the header) by id, as the columns `x y vx vy`, or
/// None if the body is not the plain case (see the module documentation), or if the file is
/// now shorter or longer than `len`.
pub fn discs(body: Body<'_>, n: usize) -> Option<[Vec<f64>; 4]> {
    let block = if body.len() >= PARALLEL_FROM {
        BLOCK
    } else {
        body.len()
    };
    discs_in_blocks(body, n, block)
}

/// What one block (or one rank's range) held: its disc lines and blank lines, and where the
/// first blank line and the last disc line start (offsets in the body).
#[derive(Clone, Copy, Debug, Default)]
pub struct Part {
    /// Disc lines.
    pub discs: usize,
    /// Bytes of blank lines (each with its newline).
    pub blank_bytes: usize,
    /// Where the first blank line starts.
    pub first_blank: Option<usize>,
    /// Where the last disc line starts.
    pub last_disc: Option<usize>,
}

impl Part {
    /// The parts of consecutive pieces of a body, as one.
    pub fn join(self, next: Part) -> Part {
        Part {
            discs: self.discs + next.discs,
            blank_bytes: self.blank_bytes + next.blank_bytes,
            first_blank: self.first_blank.or(next.first_blank),
            last_disc: next.last_disc.or(self.last_disc),
        }
    }

    /// Whether a body of these parts, declaring `n` discs, is the plain case as far as counts
    /// go: `n` disc lines, blank lines only after the last of them and within the readers' cap.
    /// (That every id came once is the caller's to check.)
    pub fn plain(&self, n: usize) -> bool {
        let blanks_last = match (self.first_blank, self.last_disc) {
            (Some(blank), Some(disc)) => blank > disc,
            _ => true,
        };
        self.discs == n && blanks_last && self.blank_bytes <= MAX_BLANK
    }
}

/// Where the lines of a block go: stored by id ([`Columns`]) or listed in file order
/// ([`range_discs`]). False refuses the line (out of range, or seen before).
trait Sink {
    fn put(&mut self, id: u32, v: [f64; 4]) -> bool;
}

impl Sink for &Columns {
    fn put(&mut self, id: u32, v: [f64; 4]) -> bool {
        Columns::put(self, id, v)
    }
}

/// A disc as a line gives it: its id and `[x, y, vx, vy]`.
pub type Disc = (u32, [f64; 4]);

/// Discs listed in file order, ids below `n`.
struct Listed {
    n: usize,
    discs: Vec<Disc>,
}

impl Sink for Listed {
    fn put(&mut self, id: u32, v: [f64; 4]) -> bool {
        let ok = (id as usize) < self.n;
        if ok {
            self.discs.push((id, v));
        }
        ok
    }
}

/// The disc lines that start in `a..b` of `body` (offsets in the body), in file order, as
/// `(id, [x, y, vx, vy])`, and what the range held; None if one of its lines is not the plain
/// case or has an id of `n` or more. One rank's share of a scene file in the distributed
/// engine: the ranges of consecutive ranks are consecutive, so what every range held, joined,
/// says whether the whole body is plain ([`Part::plain`]; every id once is checked apart).
pub fn range_discs(body: Body<'_>, n: usize, a: usize, b: usize) -> Option<(Vec<Disc>, Part)> {
    let len = body.len();
    let b = b.min(len);
    let blocks = b.saturating_sub(a).div_ceil(BLOCK).max(1);
    let parts = par::map_with(
        blocks,
        || (Vec::new(), Marks::default()),
        |(buf, marks): &mut (Vec<u8>, Marks), k| {
            let (a, b) = ((a + k * BLOCK).min(b), (a + (k + 1) * BLOCK).min(b));
            let (w0, win) = window(&body, buf, a, b)?;
            // About 80 bytes a line in the course's files.
            let mut sink = Listed {
                n,
                discs: Vec::with_capacity((b - a) / 64 + 1),
            };
            let part = block_lines(win, w0, a, b, len, &mut sink, marks)?;
            Some((sink.discs, part))
        },
    );
    let parts: Vec<(Vec<Disc>, Part)> = parts.into_iter().collect::<Option<_>>()?;
    // Sized once, and each block's list freed as it is copied: the pages written hold about
    // one copy of the range's discs at any time.
    let mut all = Vec::with_capacity(parts.iter().map(|(d, _)| d.len()).sum());
    let mut total = Part::default();
    for (discs, part) in parts {
        all.extend_from_slice(&discs);
        total = total.join(part);
    }
    Some((all, total))
}

/// The columns being filled, shared by the blocks' threads.
struct Columns {
    cols: [*mut f64; 4],
    seen: Vec<std::sync::atomic::AtomicBool>,
}

// SAFETY: `put` writes the columns only below `n`, their length, and only with atomic
// stores, so two threads that store the same id (a repeated id, which then fails the whole
// body) do not race; the columns outlive the scoped threads, whose join orders every store
// before the columns are read.
unsafe impl Sync for Columns {}

impl Columns {
    /// Store disc `id`; false if it is out of range or this thread's load saw it stored
    /// already.
    ///
    /// The flag is loaded and then set, not swapped: a locked `xchg` a line, a full barrier
    /// behind four column stores, took about a tenth of the course-form reader's time. Two
    /// threads may then both store one id; `discs_in_blocks` catches that afterwards, as
    /// `n` lines whose ids leave a flag unset.
    fn put(&self, id: u32, v: [f64; 4]) -> bool {
        use std::sync::atomic::{AtomicU64, Ordering};
        let id = id as usize;
        if id >= self.seen.len() || self.seen[id].load(Ordering::Relaxed) {
            return false;
        }
        self.seen[id].store(true, Ordering::Relaxed);
        for (c, v) in self.cols.iter().zip(v) {
            // SAFETY: `id < n`, the columns' length, and an f64 slot is aligned as a u64; the
            // store is atomic, so a second thread storing the same id does not race with it.
            unsafe { AtomicU64::from_ptr(c.add(id).cast()) }.store(v.to_bits(), Ordering::Relaxed);
        }
        true
    }
}

/// The window of a block whose lines are those starting in `a..b` of `body`: from the byte
/// before (to tell whether a line starts at `a`) to room for the last line to end, with where
/// it starts; read into `buf` from a file (None if the file is now shorter).
fn window<'w>(
    body: &'w Body<'_>,
    buf: &'w mut Vec<u8>,
    a: usize,
    b: usize,
) -> Option<(usize, &'w [u8])> {
    let w0 = a.saturating_sub(1);
    let w1 = (b + MAX_LINE + 2).min(body.len());
    match body {
        Body::Mem(all) => Some((w0, &all[w0..w1])),
        Body::File { file, at, .. } => {
            use std::os::unix::fs::FileExt as _;
            buf.resize(w1 - w0, 0);
            file.read_exact_at(buf, at + w0 as u64).ok()?;
            Some((w0, &buf[..]))
        }
    }
}

/// [`discs`] in blocks of `block` bytes (small ones in tests, to put block edges everywhere).
fn discs_in_blocks(body: Body<'_>, n: usize, block: usize) -> Option<[Vec<f64>; 4]> {
    let len = body.len();
    // What the body holds, not what its header claims, bounds the arrays: a disc line takes
    // at least 9 bytes, so a header declaring two billion discs over one line allocates
    // nothing (the line-by-line reader then says what is wrong).
    if n > len / 9 + 1 {
        return None;
    }
    // Zeroed by the allocator's fresh pages, faulted in by the threads that fill them.
    let mut out: [Vec<f64>; 4] = std::array::from_fn(|_| vec![0.0; n]);
    let cols = Columns {
        cols: out.each_mut().map(|c| c.as_mut_ptr()),
        seen: (0..n).map(|_| Default::default()).collect(),
    };
    let block = block.max(1);
    let parts = par::map_with(
        len.div_ceil(block).max(1),
        || (Vec::new(), Marks::default()),
        |(buf, marks): &mut (Vec<u8>, Marks), k| {
            let (a, b) = (k * block, ((k + 1) * block).min(len));
            let (w0, win) = window(&body, buf, a, b)?;
            block_lines(win, w0, a, b, len, &mut &cols, marks)
        },
    );
    if let Body::File { file, at, len } = body {
        // A file that grew since its length was taken is left to the streaming reader.
        use std::os::unix::fs::FileExt as _;
        if file.read_at(&mut [0u8; 1], at + len as u64).ok()? != 0 {
            return None;
        }
    }
    let mut total = Part::default();
    for p in parts {
        total = total.join(p?);
    }
    // n lines whose ids below n set all n flags: every id once (two threads that both
    // stored one id leave another's flag unset).
    let every_id = || {
        cols.seen
            .iter()
            .all(|s| s.load(std::sync::atomic::Ordering::Relaxed))
    };
    (total.plain(n) && every_id()).then_some(out)
}

/// The lines starting in `a..b` of a body of `len` bytes, from `win`, the bytes from offset
/// `w0` on (from `a - 1`, or 0, to at least the end of the last line or of the body), stored
/// into `cols`; None if one is not the plain case.
///
/// Each line is first offered to the course-form reader ([`Marks::line`], on marks made
/// once for the window), and only the lines it leaves go to [`line`], the general parser.
fn block_lines(
    win: &[u8],
    w0: usize,
    a: usize,
    b: usize,
    len: usize,
    cols: &mut impl Sink,
    marks: &mut Marks,
) -> Option<Part> {
    let mut part = Part::default();
    let mut i = if a == 0 {
        0
    } else {
        // The first line starting at or after a: after the first newline from a - 1 on.
        match win.iter().position(|&c| c == b'\n') {
            Some(nl) => nl + 1,
            None => return Some(part),
        }
    };
    marks.mark(win, i);
    while w0 + i < b {
        let start = w0 + i;
        let (line, next, terminated) = match marks.line(win, i) {
            Some((id, v, next)) => (Line::Disc(id, v), next, true),
            None => {
                let read = line(win, i)?;
                marks.skip_to(read.1);
                read
            }
        };
        // A line cut by the window's end is longer than the window allows for.
        if !terminated && w0 + win.len() < len {
            return None;
        }
        match line {
            Line::Blank(bytes) => {
                part.blank_bytes += bytes;
                part.first_blank.get_or_insert(start);
            }
            Line::Disc(id, v) => {
                if part.first_blank.is_some() || !cols.put(id, v) {
                    return None;
                }
                part.discs += 1;
                part.last_disc = Some(start);
            }
        }
        i = next;
    }
    Some(part)
}

/// One line as parsed.
enum Line {
    /// No tokens: the bytes it counts against MAX_BLANK.
    Blank(usize),
    /// A disc line: its id and `x y vx vy`.
    Disc(u32, [f64; 4]),
}

/// The line starting at `c[i]`, where the next one starts, and whether it ended in a newline;
/// None if it is not the plain case.
///
/// The line is tokenised and its numbers parsed as the cursor goes, with the line-by-line
/// reader's rules (tokens end at ASCII whitespace; a `\r` before the `\n` is dropped; a line
/// of more than MAX_LINE bytes, or a blank run of more than MAX_BLANK bytes, is refused).
#[inline]
fn line(c: &[u8], mut i: usize) -> Option<(Line, usize, bool)> {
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
    let next = i + terminated as usize;
    match toks {
        // Counted as the line-by-line reader counts them, against the same cap.
        0 => Some((Line::Blank(len + 1), next, terminated)),
        5 => Some((Line::Disc(id, vals), next, terminated)),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    // The block reader's tests also pin the arithmetic it reads with.
    use crate::format::decimal::*;
    use crate::testing::xorshift;

    /// [`discs`] of a body in memory, after checking that every block size gives the same.
    fn discs(body: &[u8], n: usize) -> Option<[Vec<f64>; 4]> {
        let whole = super::discs(Body::Mem(body), n);
        for block in 1..=body.len() + 1 {
            assert_eq!(
                discs_in_blocks(Body::Mem(body), n, block),
                whole,
                "{:?} in blocks of {block}",
                String::from_utf8_lossy(body)
            );
        }
        whole
    }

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
            b"\n0 1 2 3 4\n1 1 2 3 4\n",          // blank line first
            b"0 1 2 3 4\n \n\n1 1 2 3 4",         // blank lines in the middle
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
            // Inside a body, with room for the word-wise reader: the token as a prefix.
            let padded = format!("{t} 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19");
            if let Some((v, used)) = plain_prefix(padded.as_bytes())
                && used == t.len()
            {
                assert_eq!(Some(v.to_bits()), want.map(f64::to_bits), "{t} in a body");
            }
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
        let mut words = 0;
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
            "4503599627370495.5",
            "900719925474099.1",
            "900719925474099.3",
            "0.9007199254740991",
            "0.9007199254740993",
            "1000.00000000",
            "-0.00000001",
            "0.0000000000000000001",
            "1234567890123456789",
            "9223372036854775807",
            "9223372036854775808",
            "9999999999999999999",
            "922337203.6854775808",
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
        let mut next = xorshift(0x9e3779b97f4a7c15);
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
            let long = format!("{x} and more than forty bytes after it, for the words");
            words += (i % 4 != 0 && decimal_in_words(long.as_bytes()).is_some()) as u32;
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
        // And most of them the word-wise one, which the checks above then covered.
        assert!(
            words > 1_000_000,
            "only {words} of 1500000 took the word-wise path"
        );
    }

    /// The course-form reader (`course::Marks`) takes exactly the lines of the course's form
    /// and reads them as the general line parser does, bit for bit: on random lines of that
    /// form and on every way a line can stray from it.
    #[test]
    fn marked_lines_are_read_as_the_general_parser_reads_them() {
        let mut next = xorshift(0x2545_f491_4f6c_dd1d);
        let odd_values = [
            "5",
            "-5",
            "1.",
            ".5",
            "-.5",
            "--1.0",
            "1-.0",
            "1.2.3",
            "-0.0",
            "00.50",
            "0.00000000000000000001",
            "0.1234567890123456789",
            "1234567.5",
            "12345678.5",
            "1e5",
            "1.5e-3",
            "+1.5",
            "inf",
            "nan",
            "x",
            "1.5x",
            "-",
            ".",
            "0x1.8",
            "9007199254740993.0",
            "4503599627370497.5",
            "0.5",
            "1024.00000000000000",
        ];
        let odd_ids = [
            "00",
            "12345678",
            "123456789",
            "1234567890",
            "-1",
            "+1",
            "1.0",
            "x",
        ];
        let mut win = Vec::new();
        let (mut course_form, mut lines) = (0usize, 0usize);
        while lines < 300_000 {
            let r = next();
            let plain = !r.is_multiple_of(4);
            let mut line = String::new();
            if !plain && r % 23 == 1 {
                line.push(' ');
            }
            if !plain && r % 7 == 1 {
                line.push_str(odd_ids[(r >> 8) as usize % odd_ids.len()]);
            } else {
                line.push_str(&(next() % 10u64.pow(1 + (r >> 20) as u32 % 8)).to_string());
            }
            let tokens = if !plain && r % 11 == 3 {
                3 + (r >> 30) % 4
            } else {
                4
            };
            for t in 0..tokens {
                let sep = match (!plain, (r >> (10 + 3 * t)) % 16) {
                    (true, 0) => "  ",
                    (true, 1) => "\t",
                    _ => " ",
                };
                line.push_str(sep);
                let v = next();
                let x = match v % 4 {
                    0 => (v >> 11) as f64 / (1u64 << 53) as f64 * 20000.0,
                    1 => ((v >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 20.0,
                    2 => (v >> 11) as f64 / (1u64 << 53) as f64,
                    _ => (v % 1_000_000_000) as f64 / 1e8 - 5.0,
                };
                let text = match (!plain, (v >> 40) % 8) {
                    (true, 0) | (true, 1) => {
                        odd_values[(v >> 44) as usize % odd_values.len()].into()
                    }
                    (true, 2) => format!("{x:e}"),
                    (_, 3) => format!("{x:.8}"),
                    // Every number of decimals, each word and lane of the conversion.
                    (_, 4) => format!("{x:.*}", 1 + (v >> 50) as usize % 16),
                    _ => format!("{x}"),
                };
                // `{x}` of a whole number has no point; the course's form needs one.
                line.push_str(&text);
            }
            if !plain && r % 13 == 5 {
                line.push(' ');
            }
            line.push_str(if !plain && r % 17 == 2 { "\r\n" } else { "\n" });
            win.extend_from_slice(line.as_bytes());
            lines += 1;
        }
        let mut marks = Marks::default();
        marks.mark(&win, 0);
        let mut i = 0;
        while i < win.len() {
            let fast = marks.line(&win, i);
            let slow = line(&win, i);
            match (fast, &slow) {
                (Some((id, v, next)), Some((Line::Disc(id2, v2), next2, true))) => {
                    assert_eq!(
                        (id, v.map(f64::to_bits), next),
                        (*id2, v2.map(f64::to_bits), *next2),
                        "{:?}",
                        String::from_utf8_lossy(&win[i..next])
                    );
                    course_form += 1;
                    i = next;
                }
                (Some((_, _, next)), _) => panic!(
                    "{:?}: taken, where the general parser says {}",
                    String::from_utf8_lossy(&win[i..next]),
                    if slow.is_some() {
                        "something else"
                    } else {
                        "no"
                    }
                ),
                (None, _) => {
                    i += win[i..]
                        .iter()
                        .position(|&c| c == b'\n')
                        .expect("a newline")
                        + 1;
                    marks.skip_to(i);
                }
            }
        }
        // Every plain line but those a value's form sends away (a whole number printed
        // without a point, about one in a thousand) took the fast path, or the test above
        // would prove little.
        assert!(course_form > 220_000, "only {course_form} of {lines} lines");
    }

    #[test]
    fn blocks_cut_anywhere_in_memory_and_in_a_file() {
        let mut body = Vec::new();
        let n = 40_000;
        for id in (0..n).rev() {
            body.extend_from_slice(
                format!("{id} {}.25 {} -{}e-3 0.5\n", id, id * 3, id).as_bytes(),
            );
        }
        body.extend_from_slice(b"\n \r\n");
        assert!(body.len() >= 2 * PARALLEL_FROM);
        let path = std::env::temp_dir().join(format!("collide-bulk-{}.in", std::process::id()));
        std::fs::write(&path, [&b"head\n"[..], &body].concat()).unwrap();
        let file = std::fs::File::open(&path).unwrap();
        let at = 5;
        for block in [1000, 4099, 65_536, BLOCK, body.len()] {
            for got in [
                discs_in_blocks(Body::Mem(&body), n, block),
                discs_in_blocks(
                    Body::File {
                        file: &file,
                        at,
                        len: body.len(),
                    },
                    n,
                    block,
                ),
            ] {
                let [x, y, vx, vy] = got.expect("plain");
                for id in 0..n {
                    let want: f64 = format!("-{id}e-3").parse().unwrap();
                    assert_eq!(
                        [x[id], y[id], vx[id], vy[id]],
                        [id as f64 + 0.25, (id * 3) as f64, want, 0.5]
                    );
                }
            }
            // A file shorter or longer than its length as taken goes to the line reader.
            for len in [body.len() - 1, body.len() + 1] {
                assert_eq!(
                    discs_in_blocks(
                        Body::File {
                            file: &file,
                            at,
                            len
                        },
                        n,
                        block
                    ),
                    None
                );
            }
        }
        let _ = std::fs::remove_file(&path);
    }
}
