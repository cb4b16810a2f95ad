//! `collide report A B ...`: sweeps from different machines side by side, as one
//! self-contained HTML page. Each machine's shape (packages, NUMA nodes, L3s, cores by kind,
//! SMT, quota, kernel, governor; from its `machine.txt`) heads the page, and each scene and
//! configuration the sweeps share gets one speed-up chart and one time chart with a line per
//! machine, so an i7's curve and a Xeon's can be read against each other.

use super::plot::{Extras, Row, Series, f, read_csv};
use super::{one_thread, runs_ranks};
use base64::Engine as _;
use collide::error::{Error, Result};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One sweep and the machine that ran it.
struct Side {
    dir: PathBuf,
    /// `machine.txt`, field by field.
    machine: BTreeMap<String, String>,
    rows: Vec<Row>,
    label: String,
}

impl Side {
    fn load(dir: &Path) -> Result<Side> {
        let summary = dir.join("summary.csv");
        if !summary.is_file() {
            return Err(Error::Usage(format!(
                "{}: no summary.csv (give each sweep's output folder)",
                dir.display()
            )));
        }
        let rows = read_csv(&summary)?;
        let machine: BTreeMap<String, String> = std::fs::read_to_string(dir.join("machine.txt"))
            .unwrap_or_default()
            .lines()
            .filter_map(|l| {
                let (k, v) = l.split_once(": ")?;
                Some((k.trim().to_string(), v.trim().to_string()))
            })
            .collect();
        let cpu = machine
            .get("cpu")
            .cloned()
            .or_else(|| rows.first().and_then(|r| r.get("cpu").cloned()))
            .unwrap_or_else(|| "machine unknown".into());
        Ok(Side {
            dir: dir.to_path_buf(),
            machine,
            rows,
            label: cpu,
        })
    }

    fn field(&self, k: &str) -> &str {
        self.machine.get(k).map_or("—", |s| s.as_str())
    }

    /// The machine's shape in one line: the recorded one, or what older sweeps recorded.
    fn shape(&self) -> String {
        match self.machine.get("shape") {
            Some(s) => s.clone(),
            None => format!(
                "{} physical cores, {} hardware threads (recorded before shapes were)",
                self.field("physical cores"),
                self.field("hardware threads")
            ),
        }
    }
}

/// A configuration the charts compare across machines.
fn key(r: &Row) -> String {
    let mut k = format!(
        "{} pin {}",
        super::engine_label(&r["engine"], &r["strategy"]),
        r["pin"]
    );
    if r.get("ranks").is_some_and(|p| p != "1") || runs_ranks(&r["engine"]) {
        k.push_str(&format!(
            " P={}",
            r.get("ranks").map_or("1", |p| p.as_str())
        ));
    }
    k
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Write the comparison of the sweeps in `dirs` to `out`; returns how many charts it embeds.
pub fn compare(dirs: &[PathBuf], out: &Path) -> Result<usize> {
    let mut sides: Vec<Side> = dirs.iter().map(|d| Side::load(d)).collect::<Result<_>>()?;
    // Two sweeps of one machine are told apart by their folders.
    for i in 0..sides.len() {
        if sides.iter().filter(|s| s.label == sides[i].label).count() > 1 {
            let name = sides[i]
                .dir
                .file_name()
                .map_or(String::new(), |n| n.to_string_lossy().into_owned());
            let parent = sides[i]
                .dir
                .parent()
                .and_then(|p| p.file_name())
                .map_or(String::new(), |n| n.to_string_lossy().into_owned());
            sides[i].label = format!("{} ({parent}/{name})", sides[i].label);
        }
    }
    let tmp = std::env::temp_dir().join(format!("collide-compare-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
    let result = draw(&sides, &tmp);
    let charts = result.as_ref().map(|c| c.len()).unwrap_or(0);
    let body = result.and_then(|c| page(&sides, dirs, out, &c));
    let _ = std::fs::remove_dir_all(&tmp);
    let html = body?;
    let mut file = collide::format::AtomicFile::create(out)?;
    file.write_all(html.as_bytes())?;
    file.commit()?;
    Ok(charts)
}

/// The charts: for each scene and configuration that at least two sweeps ran at two or more
/// thread counts, speed-up and time against threads, a line per machine. (title, PNG bytes).
fn draw(sides: &[Side], tmp: &Path) -> Result<Vec<(String, Vec<u8>)>> {
    let mut by: BTreeMap<(String, String), Vec<Vec<&Row>>> = BTreeMap::new();
    for (i, s) in sides.iter().enumerate() {
        for r in s.rows.iter().filter(|r| !one_thread(&r["engine"])) {
            let v = by
                .entry((r["input"].clone(), key(r)))
                .or_insert_with(|| vec![Vec::new(); sides.len()]);
            v[i].push(r);
        }
    }
    let mut charts = Vec::new();
    for ((input, k), per) in &by {
        if per.iter().filter(|rows| rows.len() > 1).count() < 2 {
            continue;
        }
        let series = |y: &dyn Fn(&Row) -> f64| -> Vec<Series> {
            per.iter()
                .zip(sides)
                .filter(|(rows, _)| rows.len() > 1)
                .map(|(rows, s)| {
                    let mut pts: Vec<(f64, f64)> =
                        rows.iter().map(|r| (f(r, "threads"), y(r))).collect();
                    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                    (s.label.clone(), pts)
                })
                .collect()
        };
        let count = Extras {
            x_axis: super::plot::XAxis::Count,
            ..Extras::default()
        };
        let n = charts.len();
        let p = tmp.join(format!("speedup-{n}.png"));
        let title = format!("{input}, {k}: speed-up against threads, by machine");
        super::plot::speedup_chart(
            &p,
            &title,
            "speed-up over 1 thread (each machine's own)",
            &series(&|r| f(r, "speedup")),
            &count,
        )?;
        charts.push((title, std::fs::read(&p).map_err(|e| Error::io(&p, e))?));
        let p = tmp.join(format!("time-{n}.png"));
        let title = format!("{input}, {k}: time against threads, by machine");
        super::plot::time_chart(&p, &title, series(&|r| f(r, "wall_median_s")), &count)?;
        charts.push((title, std::fs::read(&p).map_err(|e| Error::io(&p, e))?));
    }
    if charts.is_empty() {
        return Err(Error::Usage(format!(
            "the sweeps in {} share no scene and configuration run at two or more thread \
             counts: nothing to draw side by side",
            sides
                .iter()
                .map(|s| s.dir.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    Ok(charts)
}

/// The page: the machines' table under the title, then the charts, then each sweep's record.
fn page(
    sides: &[Side],
    dirs: &[PathBuf],
    out: &Path,
    charts: &[(String, Vec<u8>)],
) -> Result<String> {
    let mut s = String::new();
    let title = format!(
        "collide: {} side by side",
        sides
            .iter()
            .map(|s| s.label.as_str())
            .collect::<Vec<_>>()
            .join(" against ")
    );
    let _ = write!(
        s,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{t}</title>\n<style>\
         body{{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}}\
         table{{border-collapse:collapse;font-size:13px;margin:.5em 0}}td,th{{border:1px solid #bbb;padding:2px 6px;text-align:left}}\
         th{{background:#eee}}pre{{background:#f6f6f6;padding:.6em;overflow-x:auto}}\
         figure{{margin:1em 0}}img{{max-width:100%;border:1px solid #ddd}}figcaption{{font-size:13px;color:#555}}details{{margin:.4em 0}}\
         </style></head><body>\n<h1>{t}</h1>\n",
        t = esc(&title)
    );
    s.push_str("<table><tr><th>machine</th><th>shape</th><th>quota</th><th>kernel</th><th>governor</th><th>commit</th><th>study</th><th>finished</th></tr>");
    for side in sides {
        let _ = write!(
            s,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(&side.label),
            esc(&side.shape()),
            esc(side.field("cpu quota")),
            esc(side.field("kernel")),
            esc(side.field("governor")),
            esc(side.field("commit")),
            esc(side.field("study")),
            esc(side.field("finished"))
        );
    }
    s.push_str("</table>\n<p>Each machine's speed-up is over its own one-thread time; the time charts put their absolute times side by side.</p>\n");
    for (title, png) in charts {
        let _ = writeln!(
            s,
            "<figure><img alt=\"{0}\" src=\"data:image/png;base64,{1}\"><figcaption>{0}</figcaption></figure>",
            esc(title),
            base64::engine::general_purpose::STANDARD.encode(png)
        );
    }
    for side in sides {
        let _ = writeln!(
            s,
            "<details><summary>{} ({})</summary><pre>{}</pre></details>",
            esc(&side.label),
            esc(&side.dir.display().to_string()),
            esc(&std::fs::read_to_string(side.dir.join("machine.txt")).unwrap_or_default())
        );
    }
    let _ = writeln!(
        s,
        "<p>Made by <code>collide report {} --out {}</code> ({}).</p></body></html>",
        esc(&dirs
            .iter()
            .map(|d| d.display().to_string())
            .collect::<Vec<_>>()
            .join(" ")),
        esc(&out.display().to_string()),
        concat!("collide ", env!("CARGO_PKG_VERSION"))
    );
    Ok(s)
}
