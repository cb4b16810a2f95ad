#!/usr/bin/env python3
"""`make bench`: time the reference engine, the rayon baseline and the pinned engine side by
side in one run, medians of repeated runs, and print the ratios the targets are stated in.

Scenes: the generated 100 000-disc corner rushes (L 20000, r 30 and 34, velocities in [2, 5],
100 steps) and the course's 10k standard inputs. Wall time is the simulation alone, as the
engine reports it (`wall time` in the summary); peak RSS is the whole process (/usr/bin/time).

After timing, every configuration runs once more, untimed, with `--check` (the validator on
every step) and `--out`: the table says whether each result is valid and gives a digest of its
final state, so that "same result at every thread count and on rayon" is read off the table,
not assumed. The bench exits non-zero if any result is invalid or the parallel runs disagree.
T = 8 on a 2-core machine is the oversubscription row (target: within 3x of T = 2).

Usage: experiments/bench.py [--reps 3] [--quick] [--out notes/results/bench.md]
"""
import argparse, hashlib, os, platform, re, statistics, subprocess, sys, tempfile, time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release", "collide")
DATA = os.path.join(ROOT, "tests", "data", "standard")


def emit(lines, out):
    """Print a table's lines and, with `out`, write them there too (its folder made)."""
    text = "\n".join(lines) + "\n"
    print(text)
    if out:
        os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
        with open(out, "w") as f:
            f.write(text)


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


def check_once(path, engine, threads, tmp):
    """One untimed run with the validator on every step; returns (valid, digest of final state)."""
    out = os.path.join(tmp, f"final-{engine}-{threads}.txt")
    cmd = [BIN, "run", path, "--engine", engine, "-t", str(threads), "--check", "--out", out]
    p = subprocess.run(cmd, capture_output=True, text=True)
    valid = p.returncode == 0 and "validation: every step valid" in p.stdout
    if not valid:
        print(f"bench: {' '.join(cmd)} is not valid:\n{p.stdout}{p.stderr}", file=sys.stderr)
        return False, "-"
    with open(out, "rb") as f:
        digest = hashlib.sha256(f.read()).hexdigest()[:12]
    os.remove(out)
    return True, digest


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
    configs = [("reference", 1), ("rayon", 1), ("pinned", 1), ("rayon", 2), ("pinned", 2),
               ("rayon", 8), ("pinned", 8)]
    rows = []
    failures = []
    for scene, path in scenes:
        res = {}
        # Interleave repetitions so that drifting machine load hits every config alike.
        for rep in range(a.reps + 1):
            for engine, t in configs:
                wall, rss = run_once(path, engine, t)
                if rep > 0:  # rep 0 is the warm-up
                    res.setdefault((engine, t), []).append((wall, rss))
        checks = {c: check_once(path, *c, tmp) for c in configs}
        med = {c: statistics.median(w for w, _ in v) for c, v in res.items()}
        ref = med[("reference", 1)]
        for (engine, t), v in res.items():
            walls = [w for w, _ in v]
            valid, digest = checks[(engine, t)]
            rows.append(("run", scene, engine, t, med[(engine, t)], min(walls), max(walls),
                         max(r for _, r in v), ref / med[(engine, t)], med[(engine, 1)] / med[(engine, t)],
                         "yes" if valid else "NO", digest))
        # The reference engine walks its own serial schedule, so only the parallel engines
        # must agree bit for bit (MODEL.md asks validity of all three).
        parallel = {checks[c][1] for c in configs if c[0] != "reference"}
        same = len(parallel) == 1 and "-" not in parallel
        if not all(v for v, _ in checks.values()):
            failures.append(f"{scene}: a result is not valid")
        if not same:
            failures.append(f"{scene}: the parallel runs disagree on the final state")
        ratios = [f"rayon/pinned at T={t}: {med[('rayon', t)] / med[('pinned', t)]:.2f}" for t in (1, 2, 8)]
        ratios.append(f"pinned T=8 / T=2: {med[('pinned', 8)] / med[('pinned', 2)]:.2f}")
        ratios.append("rayon and pinned at every T bit-identical: " + ("yes" if same else "NO"))
        rows.append(("summary", scene, "; ".join(ratios)))
    head = (f"machine: {cpu_model()}, {os.cpu_count()} CPUs; commit "
            f"{subprocess.run(['git', '-C', ROOT, 'rev-parse', '--short', 'HEAD'], capture_output=True, text=True).stdout.strip()}; "
            f"{time.strftime('%Y-%m-%d %H:%M')}; median of {a.reps} runs after a warm-up")
    lines = [head, "", "| scene | engine | T | median s | min s | max s | peak RSS MB | x reference | x own 1 thread | valid | final state |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        if row[0] == "summary":
            lines.append(f"| {row[1]} | **{row[2]}** | | | | | | | | | |")
        else:
            _, scene, engine, t, m, lo, hi, rss, xref, x1, valid, digest = row
            lines.append(f"| {scene} | {engine} | {t} | {m:.3f} | {lo:.3f} | {hi:.3f} | {rss:.1f} | {xref:.2f} | {x1:.2f} | {valid} | {digest} |")
    emit(lines, a.out)
    if failures:
        sys.exit("bench: " + "; ".join(failures))


if __name__ == "__main__":
    main()
