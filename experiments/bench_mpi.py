#!/usr/bin/env python3
"""`make bench-mpi`: the MPI engine against the pinned engine at 2 threads, side by side in one
run, medians of repeated interleaved runs.

Configurations on the 100 000-disc corner rushes (densities 0.91 and 0.71, 100 steps): pinned
at T = 2 (one process), and `--engine mpi` at P x T = 1x2, 2x1 and 2x2 (ranks x threads per
rank). Each rank gets its own cores when P x T fits the machine (`--map-by slot:PE=T
--bind-to core`), else runs unbound and oversubscribed. Every run reads the scene from a file
and writes its final state (`--out`); the table gives two times: the simulation alone, as rank
0 reports it, and the whole process (`mpirun` and all, from start to exit: reading, the run,
writing), with a digest of each final state; the bench exits non-zero unless all of them equal
the pinned engine's (the MPI engine's promise is the same bytes at any P and T).

The MPI engine's target on a 2-core machine: the whole process of 2 ranks x 1 thread at most
1.3x the pinned engine's at 2 threads on both scenes.

Usage: experiments/bench_mpi.py [--reps 5] [--out notes/results/bench-mpi.md]
"""
import argparse, hashlib, os, re, statistics, subprocess, sys, tempfile, time

from bench import cpu_model

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release", "collide")
ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")


def command(path, cfg, extra=()):
    ranks, threads = cfg
    run = [BIN, "run", path, "-t", str(threads)] + list(extra)
    if ranks == 0:
        return run
    hw = os.cpu_count() or 1
    bind = (["--map-by", f"slot:PE={threads}", "--bind-to", "core"] if ranks * threads <= hw
            else ["--oversubscribe", "--bind-to", "none"])
    return ["mpirun", "-n", str(ranks)] + bind + run + ["--engine", "mpi"]


def timed(path, cfg, out):
    """(simulation s, whole process s, digest of the final state) of one run."""
    cmd = command(path, cfg, ["--out", out])
    t0 = time.monotonic()
    p = subprocess.run(cmd, capture_output=True, text=True, env=ENV)
    whole = time.monotonic() - t0
    if p.returncode != 0:
        sys.exit(f"bench-mpi: {' '.join(cmd)} failed:\n{p.stderr}")
    with open(out, "rb") as f:
        dig = hashlib.sha256(f.read()).hexdigest()[:12]
    return float(re.search(r"wall time ([0-9.]+) s", p.stdout).group(1)), whole, dig


def label(cfg):
    return f"pinned, T = {cfg[1]}" if cfg[0] == 0 else f"mpi, {cfg[0]} x {cfg[1]}"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--out", default=None)
    ap.add_argument("--presets", default="rush-100k-0.9,rush-100k-0.7")
    a = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="collide-bench-mpi-")
    configs = [(0, 2), (1, 2), (2, 1), (2, 2)]  # (ranks, threads); 0 ranks: the pinned engine
    version = subprocess.run(["mpirun", "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    commit = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    lines = [f"machine: {cpu_model()}, {os.cpu_count()} CPUs; {version}; commit {commit}; "
             f"{time.strftime('%Y-%m-%d %H:%M')}; median of {a.reps} interleaved runs after a warm-up", "",
             "| scene | configuration | simulation, median s | x pinned T=2 | whole process, median s | min s | max s | x pinned T=2 | final state |",
             "|---|---|---|---|---|---|---|---|---|"]
    failures = []
    for preset in a.presets.split(","):
        path = os.path.join(tmp, preset + ".in")
        subprocess.run([BIN, "gen", "--preset", preset, "--out", path], check=True)
        runs = {c: [] for c in configs}
        for rep in range(a.reps + 1):
            order = configs if rep % 2 == 0 else configs[::-1]
            for c in order:
                r = timed(path, c, os.path.join(tmp, f"final-{c[0]}x{c[1]}.txt"))
                if rep > 0:
                    runs[c].append(r)
        digests = {c: {r[2] for r in runs[c]} for c in configs}
        med = lambda c, k: statistics.median(r[k] for r in runs[c])
        for c in configs:
            whole = [r[1] for r in runs[c]]
            lines.append(f"| {preset} | {label(c)} | {med(c, 0):.3f} | {med(c, 0) / med((0, 2), 0):.2f} | "
                         f"{med(c, 1):.3f} | {min(whole):.3f} | {max(whole):.3f} | "
                         f"{med(c, 1) / med((0, 2), 1):.2f} | {', '.join(sorted(digests[c]))} |")
        digests = {c: ",".join(sorted(d)) for c, d in digests.items()}
        if len(set(digests.values())) != 1:
            failures.append(f"{preset}: the MPI engine's final state differs from the pinned engine's")
    text = "\n".join(lines) + "\n"
    print(text)
    if a.out:
        os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
        with open(a.out, "w") as f:
            f.write(text)
    if failures:
        sys.exit("bench-mpi: " + "; ".join(failures))


if __name__ == "__main__":
    main()
