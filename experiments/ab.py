#!/usr/bin/env python3
"""Side-by-side timing of a few `collide run` settings on one scene: interleaved repetitions
(so drifting host load hits every setting alike), medians, minima and maxima of the engine's
own `wall time` (the simulation alone). The tool behind the A/B tables in notes/design.md.

Usage: experiments/ab.py (--preset NAME | --scene FILE) [--reps 15] [--bin BIN ...] "ARGS" ...
  e.g. experiments/ab.py --preset rush-100k-0.7 --reps 40 "-t 2 --rows steal" "-t 2 --rows cyclic"
With --bin given more than once, every setting runs with each binary in turn (an older commit built elsewhere
against this one, say), all in the same interleaved loop.
With --phases move,detect,... each run also takes `--stats`, and the table gives the median and
the minimum over the runs of each phase's p50 busy time per step and worker (µs); with --same,
each run writes its final state, and the last line says whether all settings gave the same bytes.
"""
import argparse, hashlib, os, re, shlex, statistics, subprocess, sys, tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release", "collide")


def main():
    ap = argparse.ArgumentParser()
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--preset", help="a `collide gen --list` preset")
    src.add_argument("--scene", help="a scene file")
    ap.add_argument("--reps", type=int, default=15)
    ap.add_argument("--bin", action="append", dest="bins", help="a collide binary (repeat to compare)")
    ap.add_argument("--phases", default="", help="comma-separated `--stats` phases to report")
    ap.add_argument("--same", action="store_true", help="check the final states are byte-equal")
    ap.add_argument("settings", nargs="+", help="extra `collide run` arguments, one string each")
    a = ap.parse_args()
    a.bins = a.bins or [BIN]
    path = a.scene
    if a.preset:
        path = os.path.join(tempfile.mkdtemp(prefix="collide-ab-"), a.preset + ".in")
        subprocess.run([a.bins[0], "gen", "--preset", a.preset, "--out", path], check=True)
    runs = [(b, s) for s in a.settings for b in a.bins]
    name = lambda b, s: f"{b} {s}" if len(a.bins) > 1 else s
    walls = {name(b, s): [] for b, s in runs}
    phases = [p for p in a.phases.split(",") if p]
    times = {name(b, s): {p: [] for p in phases} for b, s in runs}
    out = os.path.join(tempfile.mkdtemp(prefix="collide-ab-"), "final.txt")
    digests = set()
    for _ in range(a.reps):
        for b, s in runs:
            cmd = [b, "run", path] + shlex.split(s)
            cmd += ["--stats"] if phases else []
            cmd += ["--out", out] if a.same else []
            p = subprocess.run(cmd, capture_output=True, text=True)
            m = re.search(r"wall time ([0-9.]+) s", p.stdout)
            if p.returncode != 0 or not m:
                sys.exit(f"ab: {' '.join(cmd)} failed:\n{p.stderr}")
            walls[name(b, s)].append(float(m.group(1)))
            for line in (p.stdout + p.stderr).splitlines():
                f = line.split()
                if len(f) > 1 and f[0] in phases:
                    times[name(b, s)][f[0]].append(float(f[1]))
            if a.same:
                with open(out, "rb") as fh:
                    digests.add(hashlib.sha256(fh.read()).hexdigest())
    cols = "".join(f" {p} µs median / min |" for p in phases)
    print(f"| setting | median s | min s | max s | runs |{cols}")
    print("|---|---|---|---|---|" + "---|" * len(phases))
    for s, w in walls.items():
        ph = "".join(
            f" {statistics.median(times[s][p]):.1f} / {min(times[s][p]):.1f} |" if times[s][p] else " - |"
            for p in phases
        )
        print(f"| `{s}` | {statistics.median(w):.3f} | {min(w):.3f} | {max(w):.3f} | {len(w)} |{ph}")
    if a.same:
        print(f"final states byte-equal across all settings: {'yes' if len(digests) == 1 else 'NO'}")


if __name__ == "__main__":
    main()
