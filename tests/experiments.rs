//! The experiment tooling end to end: a tiny sweep writes its CSV rows and charts, `render`
//! writes real PNG and GIF files, and a bad study file is a clear error.

mod common;
use common::*;

fn is_png(p: &std::path::Path) -> bool {
    std::fs::read(p)
        .map(|b| b.starts_with(b"\x89PNG\r\n\x1a\n") && b.len() > 1000)
        .unwrap_or(false)
}

#[test]
fn a_tiny_sweep_writes_rows_charts_and_a_fit() {
    let dir = tmpdir("sweep");
    let input = data("small/random10.in");
    let study = dir.join("tiny.toml");
    std::fs::write(
        &study,
        format!(
            "name = \"tiny\"\ninputs = [\"{}\", \"preset:random-1k\"]\nsteps = 5\nengines = [\"reference\", \"pinned\", \"rayon\"]\nthreads = [1, 2, 3]\nreps = 2\nwarmup = 0\n",
            input.display()
        ),
    )
    .unwrap();
    let out = dir.join("out");
    collide_ok(&[
        "sweep",
        study.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--plot",
        "--quiet",
    ]);
    // Per input: reference once, pinned and rayon at 3 thread counts: 7 configurations.
    let runs = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    assert_eq!(runs.lines().count(), 1 + 2 * 7 * 2, "{runs}");
    let summary = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert_eq!(summary.lines().count(), 1 + 2 * 7);
    let head: Vec<&str> = summary.lines().next().unwrap().split(',').collect();
    for col in [
        "cpu",
        "hw_threads",
        "commit",
        "wall_median_s",
        "wall_min_s",
        "wall_max_s",
        "speedup",
        "efficiency",
        "resolve_p50_us",
    ] {
        assert!(head.contains(&col), "summary lacks {col}");
    }
    let row: Vec<&str> = summary.lines().nth(2).unwrap().split(',').collect();
    let at = |c: &str| row[head.iter().position(|h| *h == c).unwrap()];
    let (med, lo, hi): (f64, f64, f64) = (
        at("wall_median_s").parse().unwrap(),
        at("wall_min_s").parse().unwrap(),
        at("wall_max_s").parse().unwrap(),
    );
    assert!(lo <= med && med <= hi && lo > 0.0);
    // The reference engine runs no strategy, and no row or label says it does.
    let engine_at = head.iter().position(|h| *h == "engine").unwrap();
    let strategy_at = head.iter().position(|h| *h == "strategy").unwrap();
    for line in summary.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let named = !f[strategy_at].is_empty();
        assert_eq!(named, f[engine_at] != "reference", "{line}");
    }
    let one = dir.join("one.html");
    collide_ok(&[
        "report",
        out.to_str().unwrap(),
        "--out",
        one.to_str().unwrap(),
    ]);
    let html = std::fs::read_to_string(&one).unwrap();
    assert!(html.contains("<td>reference</td><td>—</td>"), "{html}");
    assert!(!html.contains("reference supercell"), "{html}");
    for name in [
        "speedup_random10.png",
        "time_vs_threads_random10.png",
        "phases_random10.png",
        "latency_random-1k.png",
        "comparison.png",
    ] {
        assert!(is_png(&out.join(name)), "{name} is not a PNG");
    }
    // The machine's shape, in machine.txt and on every row; each worker's place in runs.csv.
    let machine = std::fs::read_to_string(out.join("machine.txt")).unwrap();
    for field in [
        "packages: ",
        "numa nodes: ",
        "l3 domains: ",
        "p-cores: ",
        "e-cores: ",
        "smt: ",
        "cpu quota: ",
        "kernel: ",
        "governor: ",
        "shape: ",
    ] {
        assert!(
            machine.contains(field),
            "machine.txt lacks {field}: {machine}"
        );
    }
    for col in [
        "packages",
        "numa_nodes",
        "l3s",
        "p_cores",
        "e_cores",
        "smt",
        "quota_cpus",
        "kernel",
        "governor",
    ] {
        assert!(head.contains(&col), "summary lacks {col}");
    }
    assert!(runs.lines().next().unwrap().contains(",pinned_places,"));
    assert!(runs.contains("L3 #"), "{runs}");
    // Two machines side by side: the same sweep as if another machine had run it.
    let other = dir.join("other");
    std::fs::create_dir_all(&other).unwrap();
    for f in ["summary.csv", "runs.csv"] {
        std::fs::copy(out.join(f), other.join(f)).unwrap();
    }
    std::fs::write(
        other.join("machine.txt"),
        machine.replace(machine.lines().next().unwrap(), "cpu: Another CPU"),
    )
    .unwrap();
    let page = dir.join("side.html");
    let o = collide_ok(&[
        "report",
        out.to_str().unwrap(),
        other.to_str().unwrap(),
        "--out",
        page.to_str().unwrap(),
    ]);
    let said = String::from_utf8_lossy(&o.stdout);
    let html = std::fs::read_to_string(&page).unwrap();
    let charts = html.matches("src=\"data:image/png;base64,").count();
    // Two scenes, each run by pinned and rayon at 1..3 threads: a speed-up and a time chart each.
    assert_eq!(charts, 2 * 2 * 2, "{said}");
    assert!(said.contains(&format!("{charts} charts")), "{said}");
    assert!(
        html.contains("Another CPU") && html.contains("against"),
        "{html}"
    );
    assert!(html.matches("<tr><td>").count() >= 2);
    // A folder that is not a sweep is refused, and nothing is written.
    let page2 = dir.join("none.html");
    let o = collide(&[
        "report",
        out.to_str().unwrap(),
        dir.to_str().unwrap(),
        "--out",
        page2.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("no summary.csv"), "{}", stderr(&o));
    assert!(!page2.exists());
    // A fit per input and engine; where no thread count beat one thread (tiny scenes on a
    // busy machine), it says so instead of predicting a speed-up of 1.00.
    let fit = std::fs::read_to_string(out.join("fit.txt")).unwrap();
    let lines: Vec<&str> = fit.lines().filter(|l| l.contains(" / ")).collect();
    assert!(!lines.is_empty(), "{fit}");
    for l in lines {
        assert!(
            (l.contains("Amdahl serial fraction")
                && (l.contains("PREDICTED") && l.contains("x on ")
                    || l.contains("no prediction: ")))
                || l.contains("no speed-up on 1.."),
            "{l}"
        );
    }
}

/// A sweep into the folder of an older one replaces its results and removes the charts and
/// report drawn from them, saying so: no chart stands beside a CSV it was not drawn from.
#[test]
fn a_sweep_over_an_older_one_removes_its_charts() {
    let dir = tmpdir("sweep-again");
    let out = dir.join("out");
    std::fs::create_dir_all(out.join("runs")).unwrap();
    for old in [
        "summary.csv",
        "old-chart.png",
        "report.html",
        "runs/old.json",
    ] {
        std::fs::write(out.join(old), "older").unwrap();
    }
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let study = dir.join("s.toml");
    std::fs::write(
        &study,
        "name = \"again\"\ninputs = [\"preset:random-1k\"]\nsteps = 2\nengines = [\"reference\"]\nthreads = [1]\nreps = 1\nwarmup = 0\n",
    )
    .unwrap();
    let o = collide_ok(&[
        "sweep",
        study.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(stderr(&o).contains("held an older sweep"), "{}", stderr(&o));
    for gone in ["old-chart.png", "report.html", "runs/old.json"] {
        assert!(!out.join(gone).exists(), "{gone}");
    }
    assert!(std::fs::read_to_string(out.join("summary.csv")).unwrap() != "older");
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "mine"
    );
    // The report is titled by the study's name, not the folder's.
    collide_ok(&["report", out.to_str().unwrap()]);
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(
        html.contains("<title>collide lab report: again</title>"),
        "title"
    );
}

#[test]
fn render_writes_frames_and_a_gif() {
    let dir = tmpdir("render");
    let input = data("correctness/cradle.in");
    collide_ok(&[
        "render",
        input.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--frames",
        "2",
        "--steps",
        "10",
        "--size",
        "128",
        "--color",
        "component",
    ]);
    let gif = std::fs::read(dir.join("run.gif")).unwrap();
    assert!(gif.starts_with(b"GIF89a"));
    let pngs = std::fs::read_dir(&dir)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "png")
        })
        .count();
    assert_eq!(pngs, 2, "as many frames as asked: steps 1 and 10");
}

#[test]
fn a_bad_study_names_the_file_and_line() {
    let dir = tmpdir("badstudy");
    let study = dir.join("bad.toml");
    std::fs::write(&study, "name = \"bad\"\ninputs = []\nthreadz = [1]\n").unwrap();
    let o = collide(&[
        "sweep",
        study.to_str().unwrap(),
        "--out",
        dir.join("o").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(
        err.contains("bad.toml:3:") && err.contains("threadz"),
        "{err}"
    );
}

#[test]
fn the_lab_report_embeds_every_chart_and_table_of_a_sweep() {
    let dir = tmpdir("report");
    let study = dir.join("r.toml");
    std::fs::write(
        &study,
        "name = \"r\"\ninputs = [\"preset:random-1k\"]\nsteps = 5\nengines = [\"reference\", \"pinned\"]\nthreads = [1, 2]\npins = [\"compact\", \"spread\"]\nreps = 1\nwarmup = 0\n",
    )
    .unwrap();
    // Two sweeps in one folder, as `make lab` leaves them: one page with a section each. The
    // second ran without --plot: the report draws its charts.
    // An output folder is made, but not its parent (one rule for every output).
    std::fs::create_dir_all(dir.join("lab")).unwrap();
    for (name, plot) in [("a", true), ("b", false)] {
        let out = dir.join("lab").join(name);
        let out = out.to_str().unwrap();
        let mut args = vec!["sweep", study.to_str().unwrap(), "--out", out, "--quiet"];
        if plot {
            args.push("--plot");
        }
        collide_ok(&args);
    }
    let lab = dir.join("lab");
    let o = collide_ok(&["report", lab.to_str().unwrap()]);
    let html = std::fs::read_to_string(lab.join("report.html")).unwrap();
    let counts: Vec<usize> = ["a", "b"]
        .iter()
        .map(|n| {
            std::fs::read_dir(lab.join(n))
                .unwrap()
                .filter(|e| {
                    e.as_ref()
                        .unwrap()
                        .path()
                        .extension()
                        .is_some_and(|x| x == "png")
                })
                .count()
        })
        .collect();
    assert!(
        counts[0] >= 4 && counts[1] == counts[0],
        "{counts:?} charts"
    );
    let pngs: usize = counts.iter().sum();
    assert_eq!(html.matches("src=\"data:image/png;base64,").count(), pngs);
    assert!(String::from_utf8_lossy(&o.stdout).contains(&format!("({pngs} charts)")));
    for needle in [
        "<h2 id=\"a\">",
        "<h2 id=\"b\">",
        "hardware threads",
        "Pinning obtained",
        "collide sweep",
        "wall_median_s",
        "Karp-Flatt",
        "spread",
    ] {
        assert!(html.contains(needle), "report lacks {needle}");
    }
    // Nothing outside the page: no link to a file beside it.
    assert!(!html.contains("src=\"http") && !html.contains(".png\""));
    // A folder with no sweep is a clear error.
    let o = collide(&["report", dir.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no summary.csv"), "{}", stderr(&o));
}
