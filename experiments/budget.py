#!/usr/bin/env python3
"""Is `collide run --max-error E` right on scenes nobody tuned it on? (`make bench-budget`)

Held-out gases (`collide gen --preset gas-N-ETA --seed S --speeds maxwell`: seeds, sizes and
a start that the fit, on equilibrated 5000-disc gases from equal speeds, never saw), each at a
collision rate set through kT. For each gas:

1. the exact engine's run: the reference pressure Z_virial (block averages, 10 blocks over
   the last half, with its standard error);
2. the brute-force grid: the exact engine and the pinned engine at k = 1, 2, 4, ..., 64
   sub-steps (each k whose run is not absurdly long), timed, and each one's pressure error;
3. `--max-error E` for each budget: its choice, its predicted error, its measured error
   against the exact run, and its whole time (the pilot's included) against the cheapest grid
   setting whose measured error met E, the two run in turn, medians of --reps rounds.

A case counts as within the budget when |Z / Z_exact - 1| <= E + 3 sigma, sigma the two
runs' block standard errors combined (relative), and the collision rate's error is within E
plus three times its counting noise: the budget holds the larger of the two errors. A grid
setting met the budget when both its errors were within E. Writes notes/results/budget/: cases.csv,
budget.md (the table and the two targets' tallies), summary.csv (a row a case) and
machine.txt, predicted-vs-measured.png and one map of the choice over packing fraction and
collisions per disc per step per budget, and the lab report of them all (report.html).

Usage: experiments/budget.py [--quick] [--threads 2]
"""
import argparse, json, math, os, subprocess, sys, tempfile, time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import exact  # noqa: E402  (the machine, the commit, the binary)

ROOT, BIN = exact.ROOT, exact.BIN
OUT = os.path.join(ROOT, "notes", "results", "budget")

# (N, eta, collisions per disc per step, seed): none of them the fit's.
GASES = [
    (6000, 0.05, 0.02, 101), (6000, 0.05, 0.5, 102),
    (8000, 0.2, 0.05, 103), (8000, 0.2, 1.0, 104),
    (12000, 0.4, 0.01, 105), (12000, 0.4, 0.3, 106), (12000, 0.4, 3.0, 107),
    (20000, 0.6, 0.1, 108), (20000, 0.6, 1.5, 109),
    (30000, 0.7, 0.05, 110), (30000, 0.7, 0.8, 111),
    (100000, 0.3, 0.2, 112), (200000, 0.5, 0.6, 113),
]
QUICK = [(6000, 0.2, 0.2, 201), (6000, 0.5, 1.0, 202)]
BUDGETS = [0.01, 0.03, 0.1, 0.2]
KS = [1, 2, 4, 8, 16, 32, 64]


def sh(cmd):
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"{' '.join(cmd)}:\n{p.stderr}")
    return p


def run(scene, tmp, args):
    js = os.path.join(tmp, "s.json")
    t0 = time.perf_counter()
    sh([BIN, "run", scene, *args, "--observe", os.path.join(tmp, "o.csv"), "--stats-json", js, "-q"])
    whole = time.perf_counter() - t0
    doc = json.load(open(js))["summary"]
    z = doc["observables"]["z_virial"]
    return doc, z["mean"], z["err"], whole


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="two small gases, for CI")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=3, help="rounds of the two times compared")
    ap.add_argument("--collisions", type=float, default=100,
                    help="collisions per disc of each run up to 30 000 discs, fewer for bigger gases "
                         "(enough for a 1%% pressure: 3 sigma below it)")
    a = ap.parse_args()
    if not os.path.exists(BIN):
        sys.exit("build first: cargo build --release")
    out = OUT if not a.quick else os.path.join(OUT, "quick")
    os.makedirs(out, exist_ok=True)
    t = ["-t", str(a.threads)]
    cases = []
    with tempfile.TemporaryDirectory() as tmp:
        for n, eta, rate, seed in (QUICK if a.quick else GASES):
            name = f"gas-{n}-{eta}"
            g = os.path.join(tmp, "g.in")
            sh([BIN, "gen", "--preset", name, "--seed", str(seed), "--kt", "1", "--steps", "3",
                "--speeds", "maxwell", "--out", g])
            probe = run(g, tmp, ["--engine", "exact", *t])[0]
            rate1 = probe["collisions_mean"] * 2 / probe["n"]
            kt = (rate / rate1) ** 2
            # A big gas needs fewer collisions a disc for the same statistical error (it goes
            # as 1 / sqrt(N x collisions)): at least 30 a disc, or what 30 000 discs need.
            per_disc = max(30.0, a.collisions * min(1.0, 30000 / n))
            steps = max(20, math.ceil(per_disc / rate))
            scene = os.path.join(tmp, f"{name}-{rate}.in")
            sh([BIN, "gen", "--preset", name, "--seed", str(seed), "--kt", repr(kt), "--steps",
                str(steps), "--speeds", "maxwell", "--out", scene])
            ex, z0, e0, t_ex = run(scene, tmp, ["--engine", "exact", *t])
            c = ex["collisions_mean"] * 2 / ex["n"]
            # The collision rate's error, and its counting noise (both runs' c N S / 2 pair
            # collisions each): the budget holds the larger of it and the pressure's.
            c0 = ex["collisions_mean"]
            rate_noise = math.sqrt(2 * 2 / (c * ex["n"] * steps))
            rate = lambda doc: doc["collisions_mean"] / c0 - 1
            # Engine wall times (the summary's) throughout, as the budget's own record.
            t_ex = ex["wall_s"]
            grid = {"exact": (0.0, e0 / z0, t_ex, 0.0)}
            for k in KS:
                # Past the exact engine's time by far, a finer grid only costs more.
                if k * steps > 50000 or (k > 1 and grid[f"k={k // 2}"][2] > 8 * t_ex):
                    break
                dk, z, e, tk = run(scene, tmp, ["--substeps", str(k), *t])
                grid[f"k={k}"] = (z / z0 - 1, math.hypot(e / z0, e0 / z0), dk["wall_s"], rate(dk))
            for E in BUDGETS:
                p = subprocess.run([BIN, "run", scene, "--max-error", repr(E), *t, "--observe",
                                    os.path.join(tmp, "o.csv"), "--stats-json",
                                    os.path.join(tmp, "b.json"), "-q"], capture_output=True, text=True)
                if p.returncode != 0:
                    cases.append(dict(gas=name, n=n, eta=eta, c=c, budget=E, chosen="refused",
                                      predicted=float("nan"), measured=float("nan"), sigma=float("nan"),
                                      rate=float("nan"),
                                      within=False, seconds=float("nan"), best="-", best_seconds=float("nan"),
                                      ratio=float("nan"), note=p.stderr.strip().splitlines()[-1][:120]))
                    continue
                doc = json.load(open(os.path.join(tmp, "b.json")))["summary"]
                b = doc["budget"]
                z = doc["observables"]["z_virial"]
                measured = z["mean"] / z0 - 1
                sigma = math.hypot(z["err"] / z0, e0 / z0)
                measured_rate = rate(doc) if doc["engine"] != "exact" else 0.0
                chosen = "exact" if b["chosen"]["engine"] == "exact" else f"k={b['chosen']['substeps']}"
                met = {s: v for s, v in grid.items() if abs(v[0]) <= E and abs(v[3]) <= E}
                best = min(met, key=lambda s: met[s][2]) if met else "-"
                # The two times side by side: the budget's run (pilot included) and the
                # cheapest setting that met the budget, in turn, medians of a.reps rounds
                # (this host swings 20-40% between runs of one setting).
                mine, theirs = [doc["wall_s"] + b["pilot"]["seconds"]], []
                for rnd in range(a.reps):
                    if rnd > 0:
                        # As the grid's runs and the first: with --observe, which the
                        # exact engine pays for with a write-back a step.
                        p = subprocess.run([BIN, "run", scene, "--max-error", repr(E), *t, "--observe",
                                            os.path.join(tmp, "o.csv"), "--stats-json",
                                            os.path.join(tmp, "b.json"), "-q"], capture_output=True, text=True)
                        d = json.load(open(os.path.join(tmp, "b.json")))["summary"]
                        mine.append(d["wall_s"] + d["budget"]["pilot"]["seconds"])
                    if met:
                        args = (["--engine", "exact"] if best == "exact" else ["--substeps", best[2:]])
                        theirs.append(run(scene, tmp, [*args, *t])[0]["wall_s"])
                med = lambda v: sorted(v)[len(v) // 2]
                seconds = med(mine)
                best_s = med(theirs) if met else float("nan")
                cases.append(dict(gas=name, n=n, eta=eta, c=c, budget=E, chosen=chosen,
                                  predicted=b["predicted_error"], measured=measured, sigma=sigma,
                                  rate=measured_rate,
                                  within=abs(measured) <= E + 3 * sigma
                                  and abs(measured_rate) <= E + 3 * rate_noise,
                                  seconds=seconds, best=best,
                                  best_seconds=best_s, ratio=seconds / best_s if met else float("nan"),
                                  note=""))
                print(f"{name} c={c:.3f} E={E}: {chosen}, measured {measured:+.3%} (sigma {sigma:.2%}), "
                      f"{seconds:.2f} s vs best {best} {best_s:.2f} s", file=sys.stderr)
    keys = list(cases[0].keys())
    with open(os.path.join(out, "summary.csv"), "w") as f:
        f.write(",".join(keys) + "\n")
        for w in cases:
            f.write(",".join(str(w[k]) for k in keys) + "\n")
    ran = [w for w in cases if w["chosen"] != "refused"]
    inside = sum(1 for w in ran if w["within"])
    ratios = sorted(w["ratio"] for w in ran if not math.isnan(w["ratio"]))
    fast = sum(1 for r in ratios if r <= 1.5)
    commit, cpu = exact.commit(), exact.machine()
    cmd = "python3 experiments/budget.py " + " ".join(sys.argv[1:])
    lines = [f"# The error budget on held-out gases\n\nCommand: `{cmd}`; commit {commit}; "
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; {cpu}; -t {a.threads}.\n",
             f"Within the budget (pressure and collision rate, |error| <= E + 3 sigma): {inside} of {len(ran)} runs "
             f"({inside / max(1, len(ran)):.0%}; target 95%). Time, pilot included, at most 1.5x the "
             f"cheapest grid setting that met the budget: {fast} of {len(ratios)} "
             f"(median ratio {ratios[len(ratios) // 2] if ratios else float('nan'):.2f}). "
             f"Refused: {len(cases) - len(ran)}.\n",
             "| gas | c | E | chosen | predicted | pressure error | 3 sigma | rate error | within | s (pilot incl.) | cheapest that met E | its s | ratio |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for w in cases:
        lines.append(f"| {w['gas']} | {w['c']:.3f} | {w['budget']:.0%} | {w['chosen']} | {w['predicted']:.2%} | "
                     f"{w['measured']:+.2%} | {3 * w['sigma']:.2%} | {w['rate']:+.2%} | {'yes' if w['within'] else 'NO'} | "
                     f"{w['seconds']:.2f} | {w['best']} | {w['best_seconds']:.2f} | {w['ratio']:.2f} |"
                     + (f" {w['note']}" if w['note'] else ""))
    open(os.path.join(out, "budget.md"), "w").write("\n".join(lines) + "\n")
    open(os.path.join(out, "command.txt"), "w").write(cmd + "\n")
    open(os.path.join(out, "machine.txt"), "w").write(
        f"{cpu}; commit {commit}; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}\n")
    draw(out, cases)
    sh([BIN, "report", out])
    print("\n".join(lines))


def draw(out, cases):
    """Predicted against measured error (log-log, points, the diagonal), and a map of the
    choice per budget (points over packing fraction and collisions per disc per step), drawn
    by `collide chart`."""
    csv = os.path.join(out, "points.csv")
    with open(csv, "w") as f:
        f.write("predicted,measured,budget,label\n")
        for w in cases:
            if w["chosen"] not in ("refused", "exact") and w["predicted"] > 0:
                f.write(f"{w['predicted']},{max(abs(w['measured']), 1e-5)},{w['budget']:.0%},"
                        f"{w['gas']} {w['chosen']}\n")
    sh([BIN, "chart", csv, "--x", "predicted", "--y", "measured", "--series", "budget",
        "--points", "--diagonal", "--out", os.path.join(out, "predicted-vs-measured.png"),
        "--title", "Error budget: predicted against measured pressure error",
        "--xdesc", "predicted |Z_virial error| (model, before its margin)",
        "--ydesc", "measured |Z_virial error| against the exact engine"])
    for E in BUDGETS:
        m = os.path.join(out, f"map-{int(round(E * 100))}pct.csv")
        with open(m, "w") as f:
            f.write("eta,c,choice,label\n")
            for w in cases:
                if w["budget"] == E:
                    f.write(f"{w['eta']},{w['c']},{w['chosen'].split('=')[0]},{w['chosen']}\n")
        sh([BIN, "chart", m, "--x", "eta", "--y", "c", "--series", "choice", "--labels", "label",
            "--points", "--logy", "--out", m.replace(".csv", ".png"),
            "--title", f"Choice of --max-error {E:.0%} over the held-out gases",
            "--xdesc", "packing fraction", "--ydesc", "collisions per disc per step (exact engine)"])


if __name__ == "__main__":
    main()
