//! `collide report DIR`: a sweep's results (or a folder of sweeps, such as `make lab` writes)
//! as one self-contained HTML page, `DIR/report.html`: the machine and the pinning each
//! configuration got, the commands and study files, the summary tables, every chart embedded
//! as a data URI, and the Amdahl / Karp-Flatt fits. What a student hands in and a researcher
//! pastes from: it opens anywhere, with nothing beside it.

use super::plot::read_csv;
use base64::Engine as _;
use collide::error::{Error, Result};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The sweep folders under `dir`: `dir` itself if it holds a `summary.csv`, else each
/// subfolder that does, by name.
fn sweeps(dir: &Path) -> Result<Vec<PathBuf>> {
    if dir.join("summary.csv").is_file() {
        return Ok(vec![dir.to_path_buf()]);
    }
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("summary.csv").is_file())
        .collect();
    v.sort();
    if v.is_empty() {
        return Err(Error::Usage(format!(
            "{}: no summary.csv here or in a subfolder (run `collide sweep STUDY --out DIR --plot` first)",
            dir.display()
        )));
    }
    Ok(v)
}

/// The name of the study a sweep folder holds (its `machine.txt` says it), else the folder's.
fn study_name(d: &Path) -> String {
    let named = std::fs::read_to_string(d.join("machine.txt"))
        .ok()
        .and_then(|text| {
            let line = text.lines().find_map(|l| l.strip_prefix("study: "))?;
            let name = line.split(" (").next()?.trim().to_string();
            (!name.is_empty()).then_some(name)
        });
    named.unwrap_or_else(|| {
        d.file_name()
            .map_or(String::new(), |n| n.to_string_lossy().into_owned())
    })
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn read(p: &Path) -> Option<String> {
    std::fs::read_to_string(p).ok()
}

/// The summary's columns a reader compares, in this order (those present).
const COLUMNS: [&str; 19] = [
    "input",
    "config",
    "n",
    "density",
    "engine",
    "strategy",
    "ranks",
    "threads",
    "pin",
    "supercell",
    "cell_radii",
    "wall_median_s",
    "wall_min_s",
    "wall_max_s",
    "speedup",
    "efficiency",
    "z_error",
    "approach_error",
    "kurtosis_rms",
];

/// The pinning each configuration obtained (`pinned_to` of its runs), from `runs.csv`.
fn pinning(dir: &Path) -> Vec<(String, String)> {
    let Ok(rows) = read_csv(&dir.join("runs.csv")) else {
        return Vec::new();
    };
    let mut seen: Vec<(String, String)> = Vec::new();
    for r in rows {
        let get = |k: &str| r.get(k).cloned().unwrap_or_default();
        if super::one_thread(&get("engine")) {
            continue;
        }
        let key = format!(
            "{} T={} pin {}",
            super::engine_label(&get("engine"), &get("strategy")),
            get("threads"),
            get("pin")
        );
        let got = get("pinned_to");
        let got = if got.trim().is_empty() {
            "-".into()
        } else {
            got
        };
        if !seen.iter().any(|(k, g)| *k == key && *g == got) {
            seen.push((key, got));
        }
    }
    seen
}

/// `x` in plain notation to 3 significant digits (0.0282, 12.3, 1234), "—" where it is
/// not a number; times (`secs`) in the unit of their size (1.41 s, 12.0 ms, 350 µs).
fn plain(x: f64, secs: bool) -> String {
    if !x.is_finite() {
        return "—".into();
    }
    let (x, unit) = match (secs, x.abs()) {
        (false, _) => (x, ""),
        (true, a) if a >= 1.0 || a == 0.0 => (x, " s"),
        (true, a) if a >= 1e-3 => (x * 1e3, " ms"),
        (true, _) => (x * 1e6, " µs"),
    };
    let a = x.abs();
    let digits = if a == 0.0 || a >= 100.0 {
        0
    } else {
        (2 - a.log10().floor() as i32).max(0) as usize
    };
    if a != 0.0 && a < 1e-6 {
        return format!("{x:.2e}{unit}");
    }
    format!("{x:.digits$}{unit}")
}

/// A cell of the results table: numbers in plain notation, "—" for an empty or NaN field.
fn cell(col: &str, v: &str) -> String {
    match v.trim() {
        "" | "NaN" | "nan" => "—".into(),
        s => match s.parse::<f64>() {
            Ok(x) if col.starts_with("wall") => plain(x, true),
            Ok(x) if s.contains(['.', 'e', 'E']) => plain(x, false),
            _ => s.to_string(),
        },
    }
}

/// One paragraph of findings, computed from the rows: the fastest configuration of each
/// input, the best speed-up at the largest thread count, and where the summary measures
/// an error against the exact engine, the Pareto front of error against wall time.
fn findings(rows: &[super::plot::Row]) -> String {
    let num = |r: &super::plot::Row, k: &str| {
        r.get(k)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    let what = |r: &super::plot::Row| {
        let get = |k: &str| r.get(k).map_or("", |s| s.as_str());
        let mut s = match r.get("config") {
            Some(c) if !c.is_empty() => c.clone(),
            _ => super::engine_label(get("engine"), get("strategy")),
        };
        if let Some(t) = r.get("threads").filter(|t| !t.is_empty()) {
            s.push_str(&format!(" at T = {t}"));
        }
        s
    };
    let mut inputs: Vec<&str> = rows
        .iter()
        .filter_map(|r| r.get("input"))
        .map(|s| s.as_str())
        .collect();
    inputs.sort();
    inputs.dedup();
    let mut items = Vec::new();
    for input in inputs {
        let mine: Vec<_> = rows
            .iter()
            .filter(|r| r.get("input").map(|s| s.as_str()) == Some(input))
            .collect();
        let mut line = format!("<b>{}</b>: ", esc(input));
        // A trade's front starts with its fastest setting; a sweep names its fastest.
        let trade = mine.iter().any(|r| num(r, "z_error").is_finite());
        if !trade
            && let Some(best) = mine
                .iter()
                .filter(|r| num(r, "wall_median_s").is_finite())
                .min_by(|a, b| num(a, "wall_median_s").total_cmp(&num(b, "wall_median_s")))
        {
            line += &format!(
                "fastest {} ({})",
                esc(&what(best)),
                plain(num(best, "wall_median_s"), true)
            );
        }
        let tmax = mine
            .iter()
            .map(|r| num(r, "threads"))
            .filter(|t| t.is_finite())
            .fold(0.0, f64::max);
        if tmax > 1.0
            && let Some(top) = mine
                .iter()
                .filter(|r| num(r, "threads") == tmax && num(r, "speedup").is_finite())
                .max_by(|a, b| num(a, "speedup").total_cmp(&num(b, "speedup")))
        {
            let speedup = num(top, "speedup");
            line += &if speedup < 1.0 {
                // Every configuration lost time to its threads: say so, not "a speed-up of 0.58".
                format!(
                    "; at T = {tmax} (the most measured) every configuration ran slower than \
                     on one thread: the least slow, {}, took {}x its one-thread time \
                     (speed-up {}x)",
                    esc(&what(top)),
                    plain(1.0 / speedup, false),
                    plain(speedup, false)
                )
            } else {
                format!(
                    "; at T = {tmax} (the most measured) the best speed-up is {}x, {} \
                     (efficiency {})",
                    plain(speedup, false),
                    esc(&what(top)),
                    plain(num(top, "efficiency"), false)
                )
            };
        }
        if trade {
            // A trade: the settings on the front, the most accurate time-stepped one, and the
            // exact engine's cost.
            let label = |r: &super::plot::Row| r.get("config").cloned().unwrap_or_default();
            let pts: Vec<(f64, f64)> = mine
                .iter()
                .map(|r| (num(r, "wall_median_s"), num(r, "z_error").abs()))
                .collect();
            let front: Vec<String> = super::plot::pareto_front(&pts)
                .iter()
                .filter_map(|p| mine.iter().zip(&pts).find(|(_, q)| *q == p))
                .map(|(r, _)| esc(&label(r)))
                .collect();
            line += &format!("Pareto front (Z error against time): {}", front.join(", "));
            let stepped = mine
                .iter()
                .filter(|r| r.get("engine").is_some_and(|e| super::time_stepped(e)))
                .filter(|r| num(r, "z_error").is_finite())
                .min_by(|a, b| num(a, "z_error").abs().total_cmp(&num(b, "z_error").abs()));
            if let Some(r) = stepped {
                line += &format!(
                    "; most accurate time-stepped: {} (Z error {}, {})",
                    esc(&label(r)),
                    plain(num(r, "z_error").abs(), false),
                    plain(num(r, "wall_median_s"), true)
                );
            }
            if let Some(r) = mine
                .iter()
                .find(|r| r.get("engine").is_some_and(|e| !super::time_stepped(e)))
            {
                line += &format!("; exact {}", plain(num(r, "wall_median_s"), true));
            }
        }
        items.push(format!("<li>{line}.</li>"));
    }
    // A study of many scenes keeps its first findings in view and folds the rest, so that
    // its first chart still shows on the first screen (a reader sees the charts, not a page
    // of text, when the report opens).
    const SHOWN: usize = 4;
    if items.len() > SHOWN + 1 {
        let (shown, rest) = items.split_at(SHOWN);
        return format!(
            "<h3>Findings</h3><ul class=\"findings\">{}</ul><details><summary>{} more \
             findings</summary><ul class=\"findings\">{}</ul></details>\n",
            shown.join(""),
            rest.len(),
            rest.join("")
        );
    }
    format!(
        "<h3>Findings</h3><ul class=\"findings\">{}</ul>\n",
        items.join("")
    )
}

/// The charts of a sweep in reading order: the comparison and the trade-off charts first,
/// then speed-up, time, efficiency, latency and phases.
fn chart_order(p: &Path) -> (usize, String) {
    let name = p
        .file_name()
        .map_or(String::new(), |n| n.to_string_lossy().into_owned());
    let rank = [
        "comparison",
        "z_error",
        "speedup",
        "approach_error",
        "time_vs_threads",
        "efficiency",
        "latency",
        "kurtosis",
        "phases",
    ]
    .iter()
    .position(|k| name.starts_with(k))
    .unwrap_or(9);
    (rank, name)
}

fn section(out: &mut String, dir: &Path) -> Result<usize> {
    let name = dir
        .file_name()
        .map_or("sweep".into(), |n| n.to_string_lossy().into_owned());
    let _ = writeln!(
        out,
        "<h2 id=\"{0}\">{1}</h2>",
        esc(&name),
        esc(&study_name(dir))
    );
    let rows = read_csv(&dir.join("summary.csv"))?;
    // Findings first, then the charts, then the tables and records, folded.
    out.push_str(&findings(&rows));
    let list = || -> Result<Vec<PathBuf>> {
        Ok(std::fs::read_dir(dir)
            .map_err(|e| Error::io(dir, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "png"))
            .collect())
    };
    let mut pngs = list()?;
    if pngs.is_empty() {
        // A sweep run without --plot: draw its charts now, beside its summary.
        super::plot::plot_summary(&dir.join("summary.csv"), dir)?;
        pngs = list()?;
    }
    pngs.sort_by_key(|p| chart_order(p));
    for p in &pngs {
        let bytes = std::fs::read(p).map_err(|e| Error::io(p, e))?;
        let title = p
            .file_stem()
            .map_or(String::new(), |s| s.to_string_lossy().replace('_', " "));
        let _ = write!(
            out,
            "<figure><img alt=\"{0}\" src=\"data:image/png;base64,{1}\"><figcaption>{0}</figcaption></figure>",
            esc(&title),
            base64::engine::general_purpose::STANDARD.encode(bytes)
        );
    }
    let cols: Vec<&str> = COLUMNS
        .iter()
        .copied()
        .filter(|c| rows.first().is_some_and(|r| r.contains_key(*c)))
        .collect();
    out.push_str("<details><summary>Results (medians of the repetitions)</summary><table><tr>");
    for c in &cols {
        let _ = write!(out, "<th>{}</th>", esc(c));
    }
    out.push_str("</tr>");
    for r in &rows {
        out.push_str("<tr>");
        let engine = r.get("engine").map_or("", |s| s.as_str());
        for c in &cols {
            let v = match r.get(*c) {
                // An engine without strategies ran none, whatever an older file says.
                Some(_) if *c == "strategy" && !super::takes_strategy(engine) => "",
                v => v.map_or("", |s| s.as_str()),
            };
            let _ = write!(out, "<td>{}</td>", esc(&cell(c, v)));
        }
        out.push_str("</tr>");
    }
    out.push_str("</table></details>\n");
    if let Some(fit) = read(&dir.join("fit.txt")) {
        let _ = write!(
            out,
            "<details><summary>Amdahl and Karp-Flatt fits</summary><pre>{}</pre></details>",
            esc(fit.trim())
        );
    }
    if let Some(m) = read(&dir.join("machine.txt")) {
        let _ = writeln!(
            out,
            "<details><summary>Machine</summary><pre>{}</pre></details>",
            esc(m.trim())
        );
    }
    let pins = pinning(dir);
    if !pins.is_empty() {
        out.push_str("<details><summary>Pinning obtained (CPU of each worker, per configuration)</summary><table><tr><th>configuration</th><th>workers on CPUs</th></tr>");
        for (k, g) in &pins {
            let _ = write!(out, "<tr><td>{}</td><td>{}</td></tr>", esc(k), esc(g));
        }
        out.push_str("</table></details>\n");
    }
    match read(&dir.join("command.txt")) {
        Some(c) => {
            let _ = write!(
                out,
                "<details><summary>Commands</summary><pre>{}</pre></details>",
                esc(c.trim())
            );
        }
        None => out.push_str("<p>(the sweep recorded no command)</p>"),
    }
    if let Some(study) = read(&dir.join("study.toml")) {
        let _ = write!(
            out,
            "<details><summary>Study file</summary><pre>{}</pre></details>",
            esc(&study)
        );
    }
    Ok(pngs.len())
}

/// A sweep's machine in one line: its CPU, its shape (or, for sweeps recorded before shapes
/// were, its cores and threads), the quota where there was one, and the commit.
fn machine_line(text: &str) -> String {
    let field = |k: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(k).and_then(|v| v.strip_prefix(": ")))
            .map(|v| v.trim().to_string())
    };
    let mut parts = vec![field("cpu").unwrap_or_else(|| "unknown CPU".into())];
    match field("shape") {
        Some(s) => parts.push(s),
        None => parts.push(format!(
            "{} cores, {} hardware threads",
            field("physical cores").unwrap_or_else(|| "?".into()),
            field("hardware threads").unwrap_or_else(|| "?".into())
        )),
    }
    if let Some(q) = field("cpu quota").filter(|q| q != "none" && q != "unknown") {
        parts.push(format!("CPU quota {q}"));
    }
    if let Some(k) = field("kernel") {
        parts.push(format!("kernel {k}"));
    }
    if let Some(c) = field("commit") {
        parts.push(format!("commit {c}"));
    }
    parts.join(" · ")
}

/// Write the report of the sweeps under `dir` to `path` (the command line's default is
/// `dir/report.html`); returns its path and how many charts it embeds.
pub fn report(dir: &Path, path: &Path) -> Result<(PathBuf, usize)> {
    let dirs = sweeps(dir)?;
    let mut body = String::new();
    let mut charts = 0;
    for d in &dirs {
        charts += section(&mut body, d)?;
    }
    let title = format!(
        "collide lab report: {}",
        dirs.iter()
            .map(|d| study_name(d))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let toc: String = if dirs.len() > 1 {
        let links: String = dirs
            .iter()
            .filter_map(|d| d.file_name().map(|n| (d, n)))
            .map(|(d, n)| {
                format!(
                    "<li><a href=\"#{}\">{}</a></li>",
                    esc(&n.to_string_lossy()),
                    esc(&study_name(d))
                )
            })
            .collect();
        format!("<nav><b>Contents</b><ul class=\"toc\">{links}</ul></nav>")
    } else {
        String::new()
    };
    // The machine under the title, where a reader of a scaling chart looks first.
    let mut machines: Vec<String> = dirs
        .iter()
        .filter_map(|d| read(&d.join("machine.txt")))
        .map(|m| machine_line(&m))
        .collect();
    machines.dedup();
    let machine = machines
        .iter()
        .map(|m| format!("<p class=\"machine\"><b>Machine:</b> {}</p>", esc(m)))
        .collect::<String>();
    let html = format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{t}</title>\n<style>\
         body{{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}}\
         table{{border-collapse:collapse;font-size:13px;margin:.5em 0}}td,th{{border:1px solid #bbb;padding:2px 6px;text-align:right}}\
         th{{background:#eee}}pre{{background:#f6f6f6;padding:.6em;overflow-x:auto}}\
         figure{{margin:1em 0}}img{{max-width:100%;border:1px solid #ddd}}figcaption{{font-size:13px;color:#555}}\
         ul.toc li{{display:inline;margin-right:1.2em}}ul.findings{{font-size:14px}}details{{margin:.4em 0}}\
         </style></head><body>\n<h1>{t}</h1>\n{machine}<p>Made by <code>collide report {d}</code> ({v}).</p>{toc}\n{body}\n</body></html>\n",
        t = esc(&title),
        d = esc(&dir.display().to_string()),
        v = concat!("collide ", env!("CARGO_PKG_VERSION")),
    );
    let mut f = collide::format::AtomicFile::create(path)?;
    f.write_all(html.as_bytes())?;
    f.commit()?;
    Ok((path.to_path_buf(), charts))
}
