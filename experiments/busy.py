#!/usr/bin/env python3
"""The busy-neighbour bench: the pinned engine beside one CPU-bound process
(`sh -c 'while :; do :; done'`, started before and killed after each run) at every team size
from 1 to 4x the cores, against the rayon engine at the same size and against itself alone.
Runs are interleaved and each figure is the median of --reps runs of the simulation's own wall
time ("wall time" in the summary: reading the scene and starting the process are left out).

Scenes: rush-100k-0.9 and rush-100k-0.7 (100 steps each), and a jammed scene of 1500 discs at
density 1.3 (`--pair-streams 8`), where a lockstep team of 6 used to take 300-400x its time
alone beside a busy process over 50 steps; the bench runs it for 200 steps, since 50 steps take
about 50 ms, within the jitter of a shared virtual machine.

Targets: beside the busy process, the pinned engine at every T within 1.3x of its best time
there (the better of T = 1 and T = 2) and never slower than rayon at the same T; alone, T = 2x
cores within 1.3x of T = cores.

`diagnose` finds where the time goes instead: one run per T = 1..8 beside 0, 1 and 2 busy
processes, `--stats-json`, summing over the workers the time spent working, waiting for other
workers, and runnable without a CPU (the kernel's run-queue wait, /proc/thread-self/schedstat),
for the fixed lockstep team and the adaptive one (shorter scene: 30 steps).

Usage: experiments/busy.py [--reps 3] [--out FILE] [--scenes NAME ...]
       experiments/busy.py diagnose [--out FILE]
"""
import argparse, json, os, re, statistics, subprocess, sys, tempfile, time

from bench import cpu_model

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release", "collide")
CORES = os.cpu_count() or 1

# (name, `collide gen` arguments, extra run arguments)
SCENES = [
    ("rush-100k-0.9", ["--preset", "rush-100k-0.9"], []),
    ("rush-100k-0.7", ["--preset", "rush-100k-0.7"], []),
    ("jam-1500-1.3", ["--n", "1500", "--density", "1.3", "--steps", "200"], ["--pair-streams", "8"]),
]


def hogs(k):
    return [subprocess.Popen(["sh", "-c", "while :; do :; done"]) for _ in range(k)]


def stop(ps):
    for p in ps:
        p.kill()
        p.wait()


def run(path, args, busy):
    """One run beside `busy` spinning processes: the summary's wall time, and its stdout."""
    hs = hogs(busy)
    try:
        p = subprocess.run([BIN, "run", path] + args, capture_output=True, text=True)
    finally:
        stop(hs)
    if p.returncode != 0:
        sys.exit(f"busy: run failed ({' '.join(args)}):\n{p.stderr}")
    return float(re.search(r"wall time ([0-9.]+) s", p.stdout).group(1)), p.stdout


def header(what):
    commit = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"],
                            capture_output=True, text=True).stdout.strip()
    return (f"machine: {cpu_model()}, {CORES} CPUs; commit {commit}; "
            f"{time.strftime('%Y-%m-%d %H:%M')} UTC; {what}")


def gen(tmp, name, gargs, steps=None):
    path = os.path.join(tmp, name + ".in")
    extra = ["--steps", str(steps)] if steps else []
    subprocess.run([BIN, "gen"] + gargs + extra + ["--out", path], check=True,
                   capture_output=True)
    return path


def bench(a):
    tmp = tempfile.mkdtemp(prefix="collide-busy-")
    ts = list(range(1, 4 * CORES + 1))
    lines = [header(f"median of {a.reps} interleaved runs, simulation wall time in seconds"), "",
             "| scene | T | pinned alone | pinned beside busy | rayon beside busy | "
             "pinned busy / best busy | pinned / rayon busy | steps at 1, 2, ... workers (busy) |",
             "|---|---|---|---|---|---|---|---|"]
    verdicts = []
    for name, gargs, rargs in [sc for sc in SCENES if not a.scenes or sc[0] in a.scenes]:
        path = gen(tmp, name, gargs)
        res, sizes = {}, {}
        for _ in range(a.reps):
            for t in ts:
                for engine in ("pinned", "rayon"):
                    for busy in (0, 1):
                        if engine == "rayon" and not busy and t not in (CORES, 2 * CORES):
                            continue
                        w, out = run(path, ["-t", str(t), "--engine", engine] + rargs, busy)
                        res.setdefault((engine, t, busy), []).append(w)
                        m = re.search(r"team size: steps (.*) worker", out)
                        if engine == "pinned" and busy:
                            sizes[t] = m.group(1) if m else f"all at {t}"
        med = {k: statistics.median(v) for k, v in res.items()}
        best = min(med[("pinned", 1, 1)], med[("pinned", 2, 1)])
        worst_ratio, worst_vs_rayon = 0.0, 0.0
        for t in ts:
            pb, rb = med[("pinned", t, 1)], med[("rayon", t, 1)]
            worst_ratio = max(worst_ratio, pb / best)
            worst_vs_rayon = max(worst_vs_rayon, pb / rb)
            lines.append(f"| {name} | {t} | {med[('pinned', t, 0)]:.3f} | {pb:.3f} | {rb:.3f} | "
                         f"{pb / best:.2f} | {pb / rb:.2f} | {sizes[t]} |")
        alone = med[("pinned", 2 * CORES, 0)] / med[("pinned", CORES, 0)]
        verdicts.append(
            f"| {name} | {worst_ratio:.2f} {'ok' if worst_ratio <= 1.3 else 'MISSED'} | "
            f"{worst_vs_rayon:.2f} {'ok' if worst_vs_rayon <= 1.0 else 'MISSED'} | "
            f"{alone:.2f} {'ok' if alone <= 1.3 else 'MISSED'} | "
            f"{med[('rayon', 2 * CORES, 0)] / med[('rayon', CORES, 0)]:.2f} |")
    lines += ["", "Targets (worst over T = 1.." + str(4 * CORES) + "):", "",
              "| scene | pinned busy / best busy (<= 1.3) | pinned / rayon busy (<= 1.0) | "
              f"pinned alone T={2 * CORES} / T={CORES} (<= 1.3) | rayon alone T={2 * CORES} / T={CORES} |",
              "|---|---|---|---|---|"] + verdicts
    return "\n".join(lines) + "\n"


def diagnose(a):
    tmp = tempfile.mkdtemp(prefix="collide-busy-")
    path = gen(tmp, "rush-100k-0.7", ["--preset", "rush-100k-0.7"], steps=30)
    js = os.path.join(tmp, "stats.json")
    lines = [header("one run each, rush-100k-0.7 for 30 steps; seconds summed over the workers"), "",
             "| team | busy processes | T | wall s | working | waiting for others | "
             "runnable without a CPU | steps at 1, 2, ... workers |",
             "|---|---|---|---|---|---|---|---|"]
    for team in ("fixed", "adapt"):
        for busy in (0, 1, 2):
            for t in range(1, 9):
                w, _ = run(path, ["-t", str(t), "--team", team, "--stats-json", js], busy)
                doc = json.load(open(js))
                pw = doc["per_worker"]
                s = lambda k: sum(x[k] for x in pw) / 1e9
                lines.append(f"| {team} | {busy} | {t} | {w:.3f} | {s('busy_ns'):.3f} | "
                             f"{s('wait_ns'):.3f} | {s('run_queue_ns'):.3f} | "
                             f"{doc['summary']['team_steps']} |")
    return "\n".join(lines) + "\n"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", nargs="?", default="bench", choices=["bench", "diagnose"])
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--out", default=None)
    ap.add_argument("--scenes", nargs="*", default=None, help="only these scenes (by name)")
    a = ap.parse_args()
    text = bench(a) if a.mode == "bench" else diagnose(a)
    print(text)
    if a.out:
        with open(a.out, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
