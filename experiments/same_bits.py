#!/usr/bin/env python3
"""Same bits from two builds: the final state (and, where asked, the observables) of every
combination of the schedule's settings, from a binary before a change and one after, compared
byte for byte. The check behind a refactoring that must change no result (notes/design.md,
"The step written once").

Usage: experiments/same_bits.py BEFORE AFTER [--preset rush-10k-0.9] [--steps 40]
The combinations: --strategy (5) x --rows (5) x --subpass-sync (2) x -t 1, 3, under
`--team fixed --tiles 2 --sweep alternate` (100 runs); then the pinned engine with
--team 3,1,2, --skin auto, --precision f32, --observe with --stats-json (-t 1 and 3), --stats,
--pair-streams 1 and --tiles 3 -t 5; the rayon engine at -t 1 and 3 (and -t 1 with --observe and
--stats-json), the reference engine, and the exact engine on a gas at -t 1 and 2 (with both).
Of --stats-json the figures that are the scene's and the options' are compared (SUMMARY_FIGURES
and every step's record), never its times. Prints one line per differing run and a last line with the count.
"""
import argparse, hashlib, itertools, json, os, subprocess, sys, tempfile

# --stats-json's figures that are functions of the scene and the options (notes/design.md,
# "Every number is a function of the scene and the options"): every step's record and these
# summary fields. The rest are times, places, learned speeds and the scheduler's own counts.
SUMMARY_FIGURES = ("collisions_mean", "pairs_mean", "passes_mean", "passes_max",
                   "unresolved_steps", "reused_bins_steps", "observables", "events")


def digest(paths):
    h = hashlib.sha256()
    for p in paths:
        if p.endswith(".json"):
            doc = json.load(open(p))
            figures = {"steps": doc.get("steps"),
                       "summary": {k: doc["summary"].get(k) for k in SUMMARY_FIGURES}}
            h.update(json.dumps(figures, sort_keys=True).encode())
            continue
        with open(p, "rb") as f:
            h.update(f.read())
    return h.hexdigest()


def run(binary, scene, args, tmp, tag):
    out = os.path.join(tmp, f"{tag}.out")
    files = [out]
    extra = []
    if "--observe" in args:
        i = args.index("--observe")
        obs = os.path.join(tmp, f"{tag}.obs.csv")
        args = args[:i + 1] + [obs] + args[i + 1:]
        files.append(obs)
    if "--stats-json" in args:
        i = args.index("--stats-json")
        js = os.path.join(tmp, f"{tag}.stats.json")
        args = args[:i + 1] + [js] + args[i + 1:]
        files.append(js)
    cmd = [binary, "run", scene, "--out", out] + args + extra
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed:\n{r.stderr}")
    return digest(files)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("before")
    ap.add_argument("after")
    ap.add_argument("--preset", default="rush-10k-0.9")
    ap.add_argument("--steps", type=int, default=40)
    a = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="collide-same-")
    scene = os.path.join(tmp, "scene.in")
    gas = os.path.join(tmp, "gas.in")
    subprocess.run([a.after, "gen", "--preset", a.preset, "--steps", str(a.steps), "--out", scene], check=True)
    subprocess.run([a.after, "gen", "--preset", "gas-2000-0.5", "--steps", "20", "--out", gas], check=True)
    settings = []
    for strategy, rows, sync, t in itertools.product(
        ["cell", "supercell", "rows", "components", "graph-color"],
        ["block", "cyclic", "steal", "rebalance", "dynamic"],
        ["barrier", "neighbours"],
        [1, 3],
    ):
        settings.append((scene, ["--strategy", strategy, "--rows", rows, "--subpass-sync", sync,
                                 "-t", str(t), "--team", "fixed", "--tiles", "2", "--sweep", "alternate"]))
    for extra in (["--team", "3,1,2", "-t", "3"], ["--skin", "auto", "-t", "3"],
                  ["--precision", "f32", "-t", "3"], ["--observe", "--stats-json", "-t", "1"],
                  ["--observe", "--stats-json", "-t", "3"], ["--stats", "-t", "3"],
                  ["--pair-streams", "1", "-t", "3"], ["--tiles", "3", "-t", "5"]):
        settings.append((scene, extra))
    for engine, t in (("rayon", 1), ("rayon", 3), ("reference", 1)):
        settings.append((scene, ["--engine", engine, "-t", str(t)]))
    settings.append((scene, ["--engine", "rayon", "-t", "1", "--observe", "--stats-json"]))
    for t in (1, 2):
        settings.append((gas, ["--engine", "exact", "-t", str(t), "--observe", "--stats-json"]))
    differ = 0
    for k, (path, args) in enumerate(settings):
        b = run(a.before, path, args, tmp, f"b{k}")
        n = run(a.after, path, args, tmp, f"a{k}")
        if b != n:
            differ += 1
            print(f"differs: {' '.join(args)}")
    print(f"{len(settings)} runs compared ({a.preset}, {a.steps} steps; gas-2000-0.5, 20 steps): "
          f"{differ} differ")
    sys.exit(1 if differ else 0)


if __name__ == "__main__":
    main()
