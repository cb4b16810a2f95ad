#!/usr/bin/env python3
"""`make bench`: time the reference engine, the rayon baseline and the pinned engine side by
side in one run, medians of repeated runs, and print the ratios the targets are stated in.

Scenes: the generated 100 000-disc corner rushes (L 20000, r 30 and 34, velocities in [2, 5],
100 steps) and the course's 10k standard inputs. Wall time is the simulation alone, as the
engine reports it (`wall time` in the summary); peak RSS is the whole process (/usr/bin/time).

Usage: experiments/bench.py [--reps 3] [--quick] [--out notes/results/bench.md]
"""
import argparse, os, platform, re, statistics, subprocess, sys, tempfile, time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release", "collide")
DATA = os.path.join(ROOT, "..", "shared", "data", "standard")


def cpu_model():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def run_once(path, engine, threads):
    cmd = [BIN, "run", path, "--engine", engine, "-t", str(threads)]
    timer = ["/usr/bin/time", "-f", "RSS %M"] if os.path.exists("/usr/bin/time") else []
    p = subprocess.run(timer + cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"bench: {' '.join(cmd)} failed:\n{p.stderr}")
    wall = float(re.search(r"wall time ([0-9.]+) s", p.stdout).group(1))
    m = re.search(r"RSS (\d+)", p.stderr)
    return wall, (int(m.group(1)) / 1024 if m else float("nan"))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="10k scenes only")
    ap.add_argument("--out", default=None, help="also write the table (markdown) here")
    a = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="collide-bench-")
    scenes = []
    if not a.quick:
        for preset in ["rush-100k-0.9", "rush-100k-0.7"]:
            path = os.path.join(tmp, preset + ".in")
            subprocess.run([BIN, "gen", "--preset", preset, "--out", path], check=True)
            scenes.append((preset, path))
    for name in ["10k_density_0.9.in", "10k_density_0.7.in"]:
        path = os.path.join(DATA, name)
        if os.path.exists(path):
            scenes.append((name[:-3], path))
    configs = [("reference", 1), ("rayon", 1), ("pinned", 1), ("rayon", 2), ("pinned", 2)]
    rows = []
    for scene, path in scenes:
        res = {}
        # Interleave repetitions so that drifting machine load hits every config alike.
        for rep in range(a.reps + 1):
            for engine, t in configs:
                wall, rss = run_once(path, engine, t)
                if rep > 0:  # rep 0 is the warm-up
                    res.setdefault((engine, t), []).append((wall, rss))
        ref = statistics.median(w for w, _ in res[("reference", 1)])
        for (engine, t), v in res.items():
            walls = [w for w, _ in v]
            med = statistics.median(walls)
            one = statistics.median(w for w, _ in res[(engine, 1)])
            rows.append((scene, engine, t, med, min(walls), max(walls), max(r for _, r in v), ref / med, one / med))
        pin2 = statistics.median(w for w, _ in res[("pinned", 2)])
        ray2 = statistics.median(w for w, _ in res[("rayon", 2)])
        rows.append((scene, "pinned vs rayon at 2 threads", 2, pin2, 0, 0, 0, ray2 / pin2, float("nan")))
    head = (f"machine: {cpu_model()}, {os.cpu_count()} CPUs; commit "
            f"{subprocess.run(['git', '-C', ROOT, 'rev-parse', '--short', 'HEAD'], capture_output=True, text=True).stdout.strip()}; "
            f"{time.strftime('%Y-%m-%d %H:%M')}; median of {a.reps} runs after a warm-up")
    lines = [head, "", "| scene | engine | T | median s | min s | max s | peak RSS MB | x reference | x own 1 thread |",
             "|---|---|---|---|---|---|---|---|---|"]
    for scene, engine, t, med, lo, hi, rss, xref, x1 in rows:
        if engine.startswith("pinned vs"):
            lines.append(f"| {scene} | **{engine}** | {t} | | | | | rayon/pinned = {xref:.2f} | |")
        else:
            lines.append(f"| {scene} | {engine} | {t} | {med:.3f} | {lo:.3f} | {hi:.3f} | {rss:.1f} | {xref:.2f} | {x1:.2f} |")
    text = "\n".join(lines) + "\n"
    print(text)
    if a.out:
        os.makedirs(os.path.dirname(a.out), exist_ok=True)
        with open(a.out, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
