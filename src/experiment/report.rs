//! `collide report DIR`: a sweep's results (or a folder of sweeps, such as `make lab` writes)
//! as one self-contained HTML page, `DIR/report.html`: the machine and the pinning each
//! configuration got, the commands and study files, the summary tables, every chart embedded
//! as a data URI, and the Amdahl / Karp-Flatt fits. What a student hands in and a researcher
//! pastes from: it opens anywhere, with nothing beside it.

use super::plot::read_csv;
use crate::error::{Error, Result};
use base64::Engine as _;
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
        if get("engine") == "reference" {
            continue;
        }
        let key = format!(
            "{} {} T={} pin {}",
            get("engine"),
            get("strategy"),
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

fn section(out: &mut String, dir: &Path) -> Result<usize> {
    let name = dir
        .file_name()
        .map_or("sweep".into(), |n| n.to_string_lossy().into_owned());
    let _ = writeln!(out, "<h2 id=\"{0}\">{0}</h2>", esc(&name));
    if let Some(m) = read(&dir.join("machine.txt")) {
        let _ = writeln!(out, "<h3>Machine</h3><pre>{}</pre>", esc(m.trim()));
    }
    let pins = pinning(dir);
    if !pins.is_empty() {
        out.push_str("<details><summary>Pinning obtained (CPU of each worker, per configuration)</summary><table><tr><th>configuration</th><th>workers on CPUs</th></tr>");
        for (k, g) in &pins {
            let _ = write!(out, "<tr><td>{}</td><td>{}</td></tr>", esc(k), esc(g));
        }
        out.push_str("</table></details>\n");
    }
    out.push_str("<h3>Commands</h3>");
    match read(&dir.join("command.txt")) {
        Some(c) => {
            let _ = write!(out, "<pre>{}</pre>", esc(c.trim()));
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
    let rows = read_csv(&dir.join("summary.csv"))?;
    let cols: Vec<&str> = COLUMNS
        .iter()
        .copied()
        .filter(|c| rows.first().is_some_and(|r| r.contains_key(*c)))
        .collect();
    out.push_str("<h3>Results (medians of the repetitions)</h3><table><tr>");
    for c in &cols {
        let _ = write!(out, "<th>{}</th>", esc(c));
    }
    out.push_str("</tr>");
    for r in &rows {
        out.push_str("<tr>");
        for c in &cols {
            let v = r.get(*c).map_or("", |s| s.as_str());
            let cell = match v.parse::<f64>() {
                Ok(x) if c.starts_with("wall") => format!("{x:.4}"),
                Ok(x) if *c == "speedup" || *c == "efficiency" => format!("{x:.2}"),
                Ok(x) if c.ends_with("error") || *c == "kurtosis_rms" => format!("{x:.2e}"),
                _ => v.to_string(),
            };
            let _ = write!(out, "<td>{}</td>", esc(&cell));
        }
        out.push_str("</tr>");
    }
    out.push_str("</table>\n");
    if let Some(fit) = read(&dir.join("fit.txt")) {
        let _ = write!(
            out,
            "<h3>Amdahl and Karp-Flatt fits</h3><pre>{}</pre>",
            esc(fit.trim())
        );
    }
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
    pngs.sort();
    if !pngs.is_empty() {
        out.push_str("<h3>Charts</h3>");
    }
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
    Ok(pngs.len())
}

/// Write `dir/report.html`; returns its path and how many charts it embeds.
pub fn report(dir: &Path) -> Result<(PathBuf, usize)> {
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
    let toc: String = dirs
        .iter()
        .filter_map(|d| d.file_name())
        .map(|n| format!("<a href=\"#{0}\">{0}</a> ", esc(&n.to_string_lossy())))
        .collect();
    let html = format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{t}</title>\n<style>\
         body{{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}}\
         table{{border-collapse:collapse;font-size:13px;margin:.5em 0}}td,th{{border:1px solid #bbb;padding:2px 6px;text-align:right}}\
         th{{background:#eee}}pre{{background:#f6f6f6;padding:.6em;overflow-x:auto}}\
         figure{{margin:1em 0}}img{{max-width:100%;border:1px solid #ddd}}figcaption{{font-size:13px;color:#555}}\
         </style></head><body>\n<h1>{t}</h1>\n<p>Made by <code>collide report {d}</code> ({v}). Sections: {toc}</p>\n{body}\n</body></html>\n",
        t = esc(&title),
        d = esc(&dir.display().to_string()),
        v = concat!("collide ", env!("CARGO_PKG_VERSION")),
    );
    let path = dir.join("report.html");
    let mut f = crate::format::AtomicFile::create(&path)?;
    f.write_all(html.as_bytes())?;
    f.commit()?;
    Ok((path, charts))
}
