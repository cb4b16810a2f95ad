#!/usr/bin/env python3
"""The roofline table (each phase against the machine's floors): for each phase and scene, the work a step does, the time
per unit of work at 1 thread, the machine's floor for that unit and how far the phase is from
it. Floors come from `examples/roofline.rs` (copy bandwidth; the latency of one collision in a
dependent chain and among independent pairs); phase times from `collide run -t 1 --stats-json`
(mean busy time per step).

Byte counts per unit are what each phase must at least stream: move reads x, y, vx, vy and
writes x, y and a cell key (52 B a disc); sorting (prefix, scatter, gather) reads and writes
the four values and the id, and the keys and offsets (about 80 B a disc); detection reads
each disc's position once and writes each pair kept (16 B a disc + 32 B a pair); write-back
reads the sorted set and writes the scene (68 B a disc). Resolution is bounded by latency, not
bandwidth: a collision that depends on the one before costs at least the chain latency, one
that does not at least the independent throughput.

With `--skin R`, a slow scene (100 000 discs of r 30 moving at most 1.4 a step, L 20000: where
the detection skin pays) is measured both without and with `--skin R`; under the skin the
sort runs only in the steps that rebuild, and detection's time per step averages the steps
that rebuild the list and the steps that scan it.

Usage: experiments/roofline.py [--out FILE] [--skin R]   (run after `cargo build --release --examples`)
"""
import argparse, json, os, re, subprocess, sys, tempfile, time

from bench import cpu_model

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release", "collide")
FLOORS = os.path.join(ROOT, "target", "release", "examples", "roofline")
DATA = os.path.join(ROOT, "tests", "data", "standard")


def floors():
    out = subprocess.run([FLOORS], capture_output=True, text=True, check=True).stdout
    bw = float(re.search(r"1 thread: ([0-9.]+) GB/s", out).group(1))
    chain = float(re.search(r"dependent chain: ([0-9.]+) ns", out).group(1))
    indep = float(re.search(r"independent pairs: ([0-9.]+) ns", out).group(1))
    return bw, chain, indep, out


def phases(path, extra=()):
    with tempfile.NamedTemporaryFile(suffix=".json") as f:
        subprocess.run([BIN, "run", path, "-t", "1", "--team", "fixed", "--stats-json", f.name, "-q", *extra], check=True)
        d = json.load(open(f.name))
    steps = d["steps"]
    mean = lambda k: sum(s[k] for s in steps) / len(steps)
    busy = {p: v["busy"]["mean_us"] for p, v in d["phases"].items()}
    return d["summary"]["n"], mean("pairs"), mean("examined"), mean("collisions"), busy


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=None)
    ap.add_argument("--skin", default=None, help="also measure a slow scene with this skin (radii)")
    a = ap.parse_args()
    bw, chain, indep, raw = floors()
    commit = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    lines = [f"machine: {cpu_model()}, {os.cpu_count()} CPUs; commit {commit}; {time.strftime('%Y-%m-%d %H:%M')}; 1 thread",
             f"floors: copy {bw:.2f} GB/s, collision chain {chain:.2f} ns, independent collision {indep:.2f} ns", "",
             "| scene | phase | work per step | us per step | ns per unit | floor ns per unit | x floor |",
             "|---|---|---|---|---|---|---|"]
    tmp = tempfile.mkdtemp(prefix="collide-roofline-")
    scenes = []
    for preset in ["rush-100k-0.9", "rush-100k-0.7"]:
        p = os.path.join(tmp, preset + ".in")
        subprocess.run([BIN, "gen", "--preset", preset, "--out", p], check=True)
        scenes.append((preset, p))
    for name in ["10k_density_0.9", "10k_density_0.7"]:
        p = os.path.join(DATA, name + ".in")
        if os.path.exists(p):
            scenes.append((name, p))
    scenes = [(name, p, ()) for name, p in scenes]
    if a.skin:
        p = os.path.join(tmp, "drift.in")
        subprocess.run([BIN, "gen", "--n", "100000", "--l", "20000", "--r", "30", "--vmin", "-1", "--vmax", "1",
                        "--steps", "100", "--seed", "3", "--out", p], check=True)
        scenes += [("drift-100k-0.7", p, ()), (f"drift-100k-0.7, skin {a.skin} r", p, ("--skin", a.skin))]
    ns_per_byte = 1.0 / bw  # GB/s = bytes per ns
    for scene, path, extra in scenes:
        n, pairs, examined, hits, busy = phases(path, extra)
        sort_us = busy.get("prefix", 0) + busy.get("scatter", 0) + busy.get("gather", 0)
        rows = [
            ("move", f"{n} discs", busy["move"], n, 52 * ns_per_byte),
            ("sort (prefix, scatter, gather)", f"{n} discs", sort_us, n, 80 * ns_per_byte),
            ("detect", f"{pairs:.0f} pairs", busy["detect"], n, (16 + 32 * pairs / n) * ns_per_byte),
            ("resolve, per collision (chain floor)", f"{hits:.0f} collisions, {examined:.0f} examined", busy["resolve"], hits, chain),
            ("resolve, per collision (independent floor)", "", busy["resolve"], hits, indep),
            # Every examined pair costs a pair rule, whether it collides or not: this row
            # splits the distance above into the pairs examined per collision and the cost
            # of one examination against the independent floor.
            ("resolve, per examined pair (independent floor)", "", busy["resolve"], examined, indep),
            ("write-back", f"{n} discs", busy["writeback"], n, 68 * ns_per_byte),
        ]
        for phase, work, us, units, floor in rows:
            per = us * 1e3 / max(units, 1)
            lines.append(f"| {scene} | {phase} | {work} | {us:.0f} | {per:.1f} | {floor:.1f} | {per / floor:.1f} |")
    text = "\n".join(lines) + "\n\nfloors measured by examples/roofline.rs:\n\n```\n" + raw + "```\n"
    print(text)
    if a.out:
        open(a.out, "w").write(text)


if __name__ == "__main__":
    main()
