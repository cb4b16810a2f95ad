//! Readers for the course's input format (`../shared/MODEL.md`) and for traces. Every malformed file is an error that
//! names the file, the line and what was wrong; nothing here panics on bad input.

use crate::error::{Error, Result};
use crate::physics::scene::Scene;
use std::path::Path;

use super::limits::MAX_BLANK;
pub use super::limits::MAX_LINE;

/// Lines of a file read with a bound on each line, so that any input, endless or huge, costs
/// memory in what it declares and not in its size. Yields 1-based line numbers.
pub struct Lines<'p, B> {
    path: &'p Path,
    input: B,
    buf: Vec<u8>,
    no: usize,
}

impl<'p, B: std::io::BufRead> Lines<'p, B> {
    /// Lines of `input`, named `path` in messages.
    pub fn new(path: &'p Path, input: B) -> Self {
        Lines {
            path,
            input,
            buf: Vec::with_capacity(256),
            no: 0,
        }
    }

    /// Lines of `input` numbered from `first` (the line number of its first line), named
    /// `path` in messages: a piece of a file that starts at line `first`.
    pub fn numbered_from(path: &'p Path, input: B, first: usize) -> Self {
        let mut lines = Self::new(path, input);
        lines.no = first.saturating_sub(1);
        lines
    }

    /// The next line without its end (`\n` or `\r\n`) and its number, or None at the end of
    /// the input.
    pub fn next_line(&mut self) -> Result<Option<(usize, &str)>> {
        use std::io::{BufRead as _, Read as _};
        self.buf.clear();
        let n = (&mut self.input)
            .take(MAX_LINE as u64 + 1)
            .read_until(b'\n', &mut self.buf)
            .map_err(|e| Error::io(self.path, e))?;
        if n == 0 {
            return Ok(None);
        }
        self.no += 1;
        if self.buf.last() == Some(&b'\n') {
            self.buf.pop();
            if self.buf.last() == Some(&b'\r') {
                self.buf.pop();
            }
        } else if self.buf.len() > MAX_LINE {
            return Err(Error::parse(
                self.path,
                self.no,
                format!("line longer than {MAX_LINE} bytes: this is not a scene or trace file"),
            ));
        }
        match std::str::from_utf8(&self.buf) {
            Ok(line) => Ok(Some((self.no, line))),
            Err(_) => Err(Error::parse(
                self.path,
                self.no,
                "the file is not text (invalid UTF-8)",
            )),
        }
    }
}

/// Read and parse an input scene, streaming: memory follows the discs the header declares and
/// the file actually holds, whatever the file's size (`collide run /dev/zero` is an error at
/// line 1, not a machine out of memory).
pub fn read_scene(path: &Path) -> Result<Scene> {
    let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    // A regular file of a well-formed scene goes the bulk path (`format::bulk`); anything else,
    // or anything it refuses, is read line by line from the start, which names the problem.
    if let Ok(meta) = f.metadata()
        && meta.is_file()
    {
        let mut lines = Lines::new(path, std::io::BufReader::with_capacity(1 << 12, &f));
        if let Ok(h) = parse_header(&mut lines) {
            use std::io::Seek as _;
            // Where the body starts: the file's position less what the buffer holds unread.
            let held = lines.input.buffer().len() as u64;
            if let Ok(pos) = (&f).stream_position()
                && let Some(scene) = bulk_body(&f, &h, pos - held, meta.len())
            {
                return Ok(scene);
            }
        }
        use std::io::Seek as _;
        (&f).rewind().map_err(|e| Error::io(path, e))?;
    }
    parse_lines(&mut Lines::new(
        path,
        std::io::BufReader::with_capacity(1 << 16, f),
    ))
}

/// The header of the regular file `path` and where its body starts, or None if `path` is not
/// a regular file (a pipe or a device, which only a reader from the start can take). A bad
/// header is the error [`read_scene`] gives.
pub(super) fn header_and_body(path: &Path) -> Result<Option<(Header, u64, u64)>> {
    use std::io::Seek as _;
    let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let meta = f.metadata().map_err(|e| Error::io(path, e))?;
    if !meta.is_file() {
        return Ok(None);
    }
    let mut lines = Lines::new(path, std::io::BufReader::with_capacity(1 << 12, &f));
    let h = parse_header(&mut lines)?;
    let held = lines.input.buffer().len() as u64;
    let pos = (&f).stream_position().map_err(|e| Error::io(path, e))?;
    Ok(Some((h, pos - held, meta.len())))
}

/// Header line `at` (1-based), which must hold `what`.
fn header<B: std::io::BufRead>(
    lines: &mut Lines<B>,
    at: usize,
    what: &str,
) -> Result<(usize, i64)> {
    let path = lines.path;
    let Some((_, line)) = lines.next_line()? else {
        return Err(Error::parse(
            path,
            at,
            format!("the file ends before the header line for {what}"),
        ));
    };
    // Editors on Windows may start a text file with a byte-order mark.
    let line = if at == 1 {
        line.strip_prefix('\u{feff}').unwrap_or(line)
    } else {
        line
    };
    let no = at;
    let mut toks = line.split_ascii_whitespace();
    let Some(tok) = toks.next() else {
        return Err(Error::parse(
            path,
            no,
            format!("expected {what} (an integer), found an empty line"),
        ));
    };
    if toks.next().is_some() {
        return Err(Error::parse(
            path,
            no,
            format!(
                "expected only {what} (one integer) on this line, found {} values",
                line.split_ascii_whitespace().count()
            ),
        ));
    }
    let v: i64 = tok.parse().map_err(|_| {
        Error::parse(
            path,
            no,
            // Escaped: a control character would otherwise print as nothing ("found ''").
            format!(
                "expected {what} (an integer), found '{}'",
                tok.escape_debug()
            ),
        )
    })?;
    Ok((no, v))
}

fn decimal(path: &Path, no: usize, tok: &str, what: &str) -> Result<f64> {
    let v: f64 = tok
        .parse()
        .map_err(|_| Error::parse(path, no, format!("{what}: '{tok}' is not a number")))?;
    if !v.is_finite() {
        return Err(Error::parse(
            path,
            no,
            format!("{what}: '{tok}' is not a finite number"),
        ));
    }
    Ok(v)
}

/// Parse an input scene from text; `path` is used in messages only.
///
/// ```
/// use std::path::Path;
/// let s = collide::format::parse_scene(Path::new("two.in"), "2\n10\n1\n5\n1 6 5 -1 0\n0 4 5 1 0\n").unwrap();
/// assert_eq!((s.n(), s.l, s.r, s.steps), (2, 10.0, 1.0, 5));
/// assert_eq!(s.x, vec![4.0, 6.0]); // arrays are by id, whatever the line order
/// let e = collide::format::parse_scene(Path::new("bad.in"), "1\n10\n1\n5\n0 1 2 x 4\n").unwrap_err();
/// assert_eq!(e.to_string(), "bad.in:5: vx: 'x' is not a number");
/// ```
pub fn parse_scene(path: &Path, text: &str) -> Result<Scene> {
    let mut lines = Lines::new(path, text.as_bytes());
    if let Ok(h) = parse_header(&mut lines)
        && let Some(scene) = bulk_slice(lines.input, &h)
    {
        return Ok(scene);
    }
    parse_scene_by_lines(path, text)
}

/// [`parse_scene`] without the bulk path: every line through the line-by-line reader (the
/// yardstick the bulk path is tested against).
pub fn parse_scene_by_lines(path: &Path, text: &str) -> Result<Scene> {
    parse_lines(&mut Lines::new(path, text.as_bytes()))
}

/// One disc line as read: where, and its values.
pub(super) struct DiscLine {
    pub(super) id: u32,
    pub(super) no: usize,
    pub(super) v: [f64; 4],
}

/// The four header lines, checked.
pub(super) struct Header {
    pub(super) n: usize,
    pub(super) l: i64,
    pub(super) r: i64,
    pub(super) s: i64,
    /// The line number of the last header line.
    pub(super) s_no: usize,
}

fn parse_lines<B: std::io::BufRead>(lines: &mut Lines<B>) -> Result<Scene> {
    let h = parse_header(lines)?;
    parse_body(lines, &h)
}

/// The disc lines of `f` from byte `at` to its end (`size`), read in one piece by the bulk
/// path, when the body is small enough for `h.n` discs; None when it is not, or not the plain
/// case, or the file changed length meanwhile (then the line-by-line reader must parse the
/// input from the start).
fn bulk_body(f: &std::fs::File, h: &Header, at: u64, size: u64) -> Option<Scene> {
    // Checked before anything is allocated: memory follows the discs declared.
    let len = size.checked_sub(at).filter(|&len| len <= body_limit(h))?;
    let body = super::bulk::Body::File {
        file: f,
        at,
        len: len as usize,
    };
    bulk_scene(super::bulk::discs(body, h.n)?, h)
}

/// The most bytes the bulk path takes for the body of a scene with this header.
fn body_limit(h: &Header) -> u64 {
    h.n as u64 * super::bulk::BYTES_PER_DISC + MAX_BLANK as u64
}

/// [`bulk_body`] of a body already in memory.
fn bulk_slice(body: &[u8], h: &Header) -> Option<Scene> {
    if body.len() as u64 > body_limit(h) {
        return None;
    }
    bulk_scene(super::bulk::discs(super::bulk::Body::Mem(body), h.n)?, h)
}

/// The scene of a header and the columns of its body.
fn bulk_scene([x, y, vx, vy]: [Vec<f64>; 4], h: &Header) -> Option<Scene> {
    let mut scene = Scene::new(h.l as f64, h.r as f64, h.s as u64);
    (scene.x, scene.y, scene.vx, scene.vy) = (x, y, vx, vy);
    Some(scene)
}

pub(super) fn parse_header<B: std::io::BufRead>(lines: &mut Lines<B>) -> Result<Header> {
    let path = lines.path;
    let (_, n) = header(lines, 1, "N, the number of discs")?;
    let (l_no, l) = header(lines, 2, "L, the side of the square")?;
    let (r_no, r) = header(lines, 3, "r, the radius")?;
    let (s_no, s) = header(lines, 4, "S, the number of steps")?;
    if n < 0 {
        return Err(Error::parse(
            path,
            1,
            format!("N must not be negative, found {n}"),
        ));
    }
    if l <= 0 {
        return Err(Error::parse(
            path,
            l_no,
            format!("L must be positive, found {l}"),
        ));
    }
    if r <= 0 {
        return Err(Error::parse(
            path,
            r_no,
            format!("r must be positive, found {r}"),
        ));
    }
    if s < 0 {
        return Err(Error::parse(
            path,
            s_no,
            format!("S must not be negative, found {s}"),
        ));
    }
    if n > u32::MAX as i64 / 2 {
        return Err(Error::parse(
            path,
            1,
            format!(
                "N = {n} is more discs than collide supports ({})",
                u32::MAX / 2
            ),
        ));
    }
    Ok(Header {
        n: n as usize,
        l,
        r,
        s,
        s_no,
    })
}

fn parse_body<B: std::io::BufRead>(lines: &mut Lines<B>, h: &Header) -> Result<Scene> {
    let path = lines.path;
    let (n, l, r, s, s_no) = (h.n, h.l, h.r, h.s, h.s_no);
    // Grown as lines arrive (not sized by the header up front), so a short file that declares
    // a billion discs costs what it holds.
    let mut discs: Vec<DiscLine> = Vec::with_capacity(n.min(1 << 16));
    let mut last_no = s_no;
    let mut blank = 0usize;
    while let Some((no, line)) = lines.next_line()? {
        last_no = no;
        if let Some(d) = body_line(path, no, line, n, discs.len(), &mut blank)? {
            discs.push(d);
        }
    }
    if discs.len() < n {
        return Err(missing_lines(path, n, discs.len(), last_no));
    }
    // Every id is below N and there are N lines, so the ids are 0..N exactly when none repeats;
    // of the repeats, the one met first in the file is reported. Files in id order (the
    // common case) need no sort.
    if !discs.iter().enumerate().all(|(k, d)| d.id as usize == k) {
        discs.sort_unstable_by_key(|d| (d.id, d.no));
    }
    if let Some(dup) = first_repeat(discs.iter().map(|d| (d.id, d.no))) {
        return Err(repeated_id(path, dup));
    }
    let mut scene = Scene::new(l as f64, r as f64, s as u64);
    for d in &discs {
        scene.push(d.v[0], d.v[1], d.v[2], d.v[3]);
    }
    Ok(scene)
}

/// Line `no` of a body declaring `n` discs, after `before` disc lines and `blank` bytes of
/// blank lines (which a blank line adds to): the disc it holds, None for a blank line, or
/// what is wrong with it.
pub(super) fn body_line(
    path: &Path,
    no: usize,
    line: &str,
    n: usize,
    before: usize,
    blank: &mut usize,
) -> Result<Option<DiscLine>> {
    if line.trim().is_empty() {
        *blank += line.len() + 1;
        if *blank > MAX_BLANK {
            return Err(Error::parse(
                path,
                no,
                format!("more than {MAX_BLANK} bytes of blank lines: not a scene file"),
            ));
        }
        return Ok(None);
    }
    if before == n {
        return Err(Error::parse(
            path,
            no,
            format!(
                "extra line: the header says N = {n} discs, but there is more after the last one"
            ),
        ));
    }
    disc_line(path, no, line, n).map(Some)
}

/// The error of a body that ends after `found` of its `n` disc lines, on line `last_no`.
pub fn missing_lines(path: &Path, n: usize, found: usize, last_no: usize) -> Error {
    Error::parse(
        path,
        last_no,
        format!("missing lines: the header says N = {n} discs, but the file has only {found}"),
    )
}

/// Of `(id, line)` pairs sorted by id and then line, the repeat the reader reports: the one
/// whose second line comes first in the file, as (that line, the id, the line before it).
pub fn first_repeat(sorted: impl Iterator<Item = (u32, usize)>) -> Option<(usize, u32, usize)> {
    let mut prev: Option<(u32, usize)> = None;
    let mut best: Option<(usize, u32, usize)> = None;
    for (id, no) in sorted {
        if let Some((pid, pno)) = prev
            && pid == id
            && best.is_none_or(|b| no < b.0)
        {
            best = Some((no, id, pno));
        }
        prev = Some((id, no));
    }
    best
}

/// The error of a repeat from [`first_repeat`].
pub fn repeated_id(path: &Path, (no, id, first): (usize, u32, usize)) -> Error {
    Error::parse(
        path,
        no,
        format!("id {id} appears twice (first on line {first})"),
    )
}

/// A disc line `id x y vx vy` (not blank) of a scene of `n` discs, checked: line `no` of
/// `path` in messages.
pub(super) fn disc_line(path: &Path, no: usize, line: &str, n: usize) -> Result<DiscLine> {
    let mut toks = line.split_ascii_whitespace();
    let mut f = [""; 5];
    let mut k = 0;
    for t in toks.by_ref() {
        if k < 5 {
            f[k] = t;
        }
        k += 1;
    }
    if k != 5 {
        return Err(Error::parse(
            path,
            no,
            format!("expected 5 values 'id x y vx vy', found {k}"),
        ));
    }
    let id: i64 = f[0]
        .parse()
        .map_err(|_| Error::parse(path, no, format!("id: '{}' is not an integer", f[0])))?;
    if id < 0 || id as u64 >= n as u64 {
        return Err(Error::parse(
            path,
            no,
            format!("id {id} is out of range 0..{}", n.saturating_sub(1)),
        ));
    }
    let v = [
        decimal(path, no, f[1], "x")?,
        decimal(path, no, f[2], "y")?,
        decimal(path, no, f[3], "vx")?,
        decimal(path, no, f[4], "vy")?,
    ];
    Ok(DiscLine {
        id: id as u32,
        no,
        v,
    })
}

/// The course's text trace (`step i x y vx vy`), read step by step (through
/// [`super::TraceReader`]).
pub(super) struct TextTrace<'a> {
    path: &'a Path,
    input: &'a Scene,
    lines: Lines<'a, std::io::BufReader<std::fs::File>>,
    /// The line read ahead (the first of the next step), if any.
    ahead: Option<(usize, String)>,
    next_step: u64,
    last_no: usize,
}

/// One step of a trace.
pub struct TraceStep {
    /// The step number.
    pub step: u64,
    /// The state, by id (NaN where an id was missing).
    pub scene: Scene,
    /// How often each id appeared.
    pub counts: Vec<u32>,
}

/// Open a text trace written for `input` (which gives N, L, r and S).
pub(super) fn open_text<'a>(path: &'a Path, input: &'a Scene) -> Result<TextTrace<'a>> {
    let f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    Ok(TextTrace {
        path,
        input,
        lines: Lines::new(path, std::io::BufReader::with_capacity(1 << 20, f)),
        ahead: None,
        next_step: 1,
        last_no: 0,
    })
}

impl TextTrace<'_> {
    fn parse_line(&self, no: usize, line: &str) -> Result<(u64, usize, [f64; 4])> {
        let path = self.path;
        let f: Vec<&str> = line.split_ascii_whitespace().collect();
        if f.len() != 6 {
            return Err(Error::parse(
                path,
                no,
                format!("expected 6 values 'step id x y vx vy', found {}", f.len()),
            ));
        }
        let step: u64 = f[0].parse().map_err(|_| {
            Error::parse(
                path,
                no,
                format!("step: '{}' is not a non-negative integer", f[0]),
            )
        })?;
        let id: usize = f[1].parse().map_err(|_| {
            Error::parse(
                path,
                no,
                format!("id: '{}' is not a non-negative integer", f[1]),
            )
        })?;
        if id >= self.input.n() {
            return Err(Error::parse(
                path,
                no,
                format!(
                    "id {id} is out of range 0..{}",
                    self.input.n().saturating_sub(1)
                ),
            ));
        }
        let v = [
            decimal(path, no, f[2], "x")?,
            decimal(path, no, f[3], "y")?,
            decimal(path, no, f[4], "vx")?,
            decimal(path, no, f[5], "vy")?,
        ];
        Ok((step, id, v))
    }

    /// The next step, or None after step S. Steps must come in order 1..S with none skipped.
    pub(super) fn next_step(&mut self) -> Result<Option<TraceStep>> {
        let n = self.input.n();
        let step = self.next_step;
        let mut scene = Scene::new(self.input.l, self.input.r, self.input.steps);
        scene.x = vec![f64::NAN; n];
        scene.y = vec![f64::NAN; n];
        scene.vx = vec![f64::NAN; n];
        scene.vy = vec![f64::NAN; n];
        let mut counts = vec![0u32; n];
        let mut lines_seen = 0usize;
        loop {
            if self.ahead.is_none() {
                self.ahead = self.lines.next_line()?.map(|(no, l)| (no, l.to_string()));
            }
            let Some((no, line)) = &self.ahead else { break };
            let no = *no;
            if line.trim().is_empty() {
                self.ahead = None;
                continue;
            }
            let (s, id, v) = self.parse_line(no, line)?;
            if s != step {
                if lines_seen > 0 && s == step + 1 {
                    break;
                }
                return Err(Error::parse(
                    self.path,
                    no,
                    format!("expected step {step} here, found step {s}"),
                ));
            }
            if lines_seen == 2 * n + 64 {
                // Repeated ids are the validator's to report, and fold into the same N
                // slots; but a step of endless lines must end too.
                return Err(Error::parse(
                    self.path,
                    no,
                    format!(
                        "step {step} has more than {} lines (N = {n}): not a trace of this scene",
                        2 * n + 64
                    ),
                ));
            }
            self.last_no = no;
            self.ahead = None;
            lines_seen += 1;
            counts[id] += 1;
            scene.x[id] = v[0];
            scene.y[id] = v[1];
            scene.vx[id] = v[2];
            scene.vy[id] = v[3];
        }
        if lines_seen == 0 {
            if step <= self.input.steps && n > 0 {
                return Err(Error::parse(
                    self.path,
                    self.last_no,
                    format!("the trace ends before step {step} of {}", self.input.steps),
                ));
            }
            return Ok(None);
        }
        if step > self.input.steps {
            return Err(Error::parse(
                self.path,
                self.last_no,
                format!("the trace goes on past the last step {}", self.input.steps),
            ));
        }
        // A short step followed by the next one is the validator's to report (ids missing);
        // a short step at the end of the file is a cut-off trace.
        if lines_seen < n && self.ahead.is_none() {
            return Err(Error::parse(
                self.path,
                self.last_no,
                format!("the trace ends inside step {step}: {lines_seen} of its {n} lines"),
            ));
        }
        self.next_step += 1;
        Ok(Some(TraceStep {
            step,
            scene,
            counts,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(t: &str) -> Result<Scene> {
        parse_scene(Path::new("t.in"), t)
    }

    #[test]
    fn parses_out_of_order_ids() {
        let s = parse("2\n10\n1\n5\n1 1 2 3 4\n0 5 6 7 8\n").unwrap();
        assert_eq!(s.x, vec![5.0, 1.0]);
        assert_eq!(s.vy, vec![8.0, 4.0]);
        assert_eq!(s.steps, 5);
    }

    #[test]
    fn messages_name_line_and_problem() {
        let e = parse("2\n10\n1\n5\n0 1 2 3 4\n0 5 6 7 8\n")
            .unwrap_err()
            .to_string();
        assert_eq!(e, "t.in:6: id 0 appears twice (first on line 5)");
        let e = parse("1\n10\n1\n5\n0 1 2 nan 4\n").unwrap_err().to_string();
        assert!(e.starts_with("t.in:5: vx:"), "{e}");
        let e = parse("1\n10\n0\n5\n").unwrap_err().to_string();
        assert_eq!(e, "t.in:3: r must be positive, found 0");
    }

    #[test]
    fn empty_scene_is_legal() {
        let s = parse("0\n10\n1\n0\n").unwrap();
        assert_eq!(s.n(), 0);
    }
}
