#!/usr/bin/env python3
"""The speed/accuracy trade, measured against the exact engine (`make trade`).

For each packing fraction (0.1, 0.3, 0.5, 0.7; 0.7 is the liquid-hexatic coexistence, Engel et
al., PRE 87 (2013) 042134, so its figures compare engines with each other, not with any
equation of state) and each regime (a step is a small, a medium or a large fraction of the mean
free time: 0.02, 0.2 and 2 collisions per disc per step):

1. equilibrate a gas-N-ETA scene with the exact engine (60 collisions per disc, from its
   lattice start), and take its positions; give every disc the same speed in the direction
   its equilibrated velocity had, at the regime's kT (kurtosis 1: the start whose relaxation
   to Maxwell-Boltzmann is the kurtosis curve);
2. run that start for 40 mean collision times with the exact engine (one core) and with each
   time-stepped setting (pinned engine at 2 threads unless said: substeps k, f32, tolerance,
   pass cap with --on-cap continue, strategy; the reference engine), and with the exact
   engine on a team of 2, all with --observe;
3. errors against the exact run: Z_virial and the approach speed (block averages over the
   last half, relative; error bars from both runs' block errors), the kurtosis curve (RMS of
   the difference over every step); cost: the run's wall time (the summary's).

Writes notes/results/trade/summary.csv (one row per run; `collide report notes/results/trade`
turns it into a page), a CSV and Pareto charts per scene (log axes, a label per point, the
front, error bars), and trade.md with the tables.

Usage: experiments/trade.py [--n 5000] [--reps 3] [--quick]
"""
import argparse, json, math, os, platform, struct, subprocess, sys, tempfile, time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import exact  # noqa: E402  (its helpers: the machine, the commit, the binary)

ROOT, BIN = exact.ROOT, exact.BIN
OUT = os.path.join(ROOT, "notes", "results", "trade")

# (label, series, engine, extra arguments)
SETTINGS = [
    ("k=1", "substeps", "pinned", []),
    ("k=2", "substeps", "pinned", ["--substeps", "2"]),
    ("k=4", "substeps", "pinned", ["--substeps", "4"]),
    ("k=8", "substeps", "pinned", ["--substeps", "8"]),
    ("k=16", "substeps", "pinned", ["--substeps", "16"]),
    ("k=32", "substeps", "pinned", ["--substeps", "32"]),
    ("k=64", "substeps", "pinned", ["--substeps", "64"]),
    ("f32", "precision", "pinned", ["--precision", "f32"]),
    ("tol 1e-4", "tolerance", "pinned", ["--tolerance", "1e-4"]),
    ("tol 1e-2", "tolerance", "pinned", ["--tolerance", "1e-2"]),
    ("cap 1", "pass cap", "pinned", ["--max-passes", "1", "--on-cap", "continue"]),
    ("cap 3", "pass cap", "pinned", ["--max-passes", "3", "--on-cap", "continue"]),
    ("components", "strategy", "pinned", ["--strategy", "components"]),
    ("graph-color", "strategy", "pinned", ["--strategy", "graph-color"]),
    ("cell", "strategy", "pinned", ["--strategy", "cell"]),
    ("reference", "reference", "reference", []),
    # The exact engine on the team: the same bits as the serial run (its errors are the
    # serial run's own), at its own cost.
    ("exact T=2", "exact", "exact", ["-t", "2", "--team", "fixed"]),
]
REGIMES = [("small", 0.02), ("medium", 0.2), ("large", 2.0)]


def sh(cmd):
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"{' '.join(cmd)}:\n{p.stderr}")
    return p


def last_frame(path, n):
    """The last step's state by id from a float64 `.npy` trace of (S, N, 4): the exact bits,
    read without NumPy (the frame is the file's last N * 32 bytes, little-endian)."""
    with open(path, "rb") as f:
        f.seek(-32 * n, os.SEEK_END)
        raw = f.read(32 * n)
    vals = struct.unpack(f"<{4 * n}d", raw)
    return [list(vals[4 * i:4 * i + 4]) for i in range(n)]


def write_scene(path, n, l, r, steps, discs):
    with open(path, "w") as f:
        f.write(f"{n}\n{int(l)}\n{int(r)}\n{steps}\n")
        for i, (x, y, vx, vy) in enumerate(discs):
            f.write(f"{i} {x!r} {y!r} {vx!r} {vy!r}\n")


def run(scene, tmp, name, engine, extra):
    """One run of a setting: its summary and its kurtosis curve."""
    obs, js = os.path.join(tmp, name + ".csv"), os.path.join(tmp, name + ".json")
    # The time-stepped engines at 2 threads; the exact engine serial unless a setting says.
    threads = [] if engine == "reference" or "-t" in extra else ["-t", "1" if engine == "exact" else "2"]
    sh([BIN, "run", scene, "--engine", engine, *threads, *extra, "--observe", obs,
        "--stats-json", js, "-q"])
    doc = json.load(open(js))["summary"]
    rows = [l.split(",") for l in open(obs).read().splitlines()]
    kurt = [float(r[6]) for r in rows[1:]]
    return doc, kurt


CHARTS = [("z_error", "Z_virial error", "relative error of Z_virial against the exact engine"),
          ("approach_error", "Approach-speed error", "relative error of the mean approach speed"),
          ("kurtosis_rms", "Kurtosis-curve error", "RMS difference of the kurtosis curve")]


def draw(out, name, eta, regime, rate, csv):
    """The Pareto charts of one scene: error against wall time, log axes, a label per point,
    the front, error bars (Z and approach speed at every packing fraction; the kurtosis
    curve at 0.5)."""
    for metric, what, ydesc in CHARTS:
        if metric == "kurtosis_rms" and eta != 0.5:
            continue
        png = os.path.join(out, f"{metric}-{name}-{regime}.png")
        args = [BIN, "chart", csv, "--x", "wall_median_s", "--y", metric, "--series", "series",
                "--labels", "config", "--front", "--logx", "--logy", "--out", png,
                "--xdesc", "wall time of the run (s; time-stepped: pinned engine at 2 threads; exact: 1 or 2)",
                "--ydesc", ydesc,
                "--title", f"{what}, {name}, {rate} collisions/disc/step"]
        if metric != "kurtosis_rms":
            args += ["--yerr", metric + "_err"]
        sh(args)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=5000)
    # 0.1 for the error budget's fit (`experiments/budget_fit.py`), which spans dilute gases.
    ap.add_argument("--etas", type=float, nargs="+", default=[0.1, 0.3, 0.5, 0.7])
    ap.add_argument("--collision-times", type=float, default=40)
    ap.add_argument("--reps", type=int, default=3,
                    help="rounds of every setting; wall time = median over the rounds")
    ap.add_argument("--charts", action="store_true", help="only redraw the charts from the CSVs")
    ap.add_argument("--quick", action="store_true", help="one regime, three settings, one run each (CI)")
    ap.add_argument("--merge", action="store_true",
                    help="keep summary.csv's rows of the other packing fractions (a study of --etas added to it)")
    a = ap.parse_args()
    if not os.path.exists(BIN):
        sys.exit("build first: cargo build --release")
    out = OUT if not a.quick else os.path.join(OUT, "quick")
    if a.quick:
        a.reps = 1
    os.makedirs(out, exist_ok=True)
    settings = SETTINGS if not a.quick else [SETTINGS[0], SETTINGS[1], SETTINGS[5], SETTINGS[-1]]
    if a.charts:
        for eta in a.etas:
            for regime, rate in REGIMES:
                name = f"gas-{a.n}-{eta}"
                csv = os.path.join(out, f"{name}-{regime}.csv")
                if os.path.exists(csv):
                    draw(out, name, eta, regime, rate, csv)
        return
    regimes = REGIMES if not a.quick else [REGIMES[1]]
    etas = a.etas if not a.quick else [0.5]
    summary = []
    md = []
    with tempfile.TemporaryDirectory() as tmp:
        for eta in etas:
            name = f"gas-{a.n}-{eta}"
            g = os.path.join(tmp, "g.in")
            sh([BIN, "gen", "--preset", name, "--kt", "1", "--steps", "4", "--out", g])
            probe, _ = run(g, tmp, "probe", "exact", [])
            n, l, r = probe["n"], probe["l"], probe["r"]
            rate1 = probe["collisions_mean"] * 2 / n  # pairs + walls per step, per disc
            eq_steps = max(4, math.ceil(60 / rate1))
            sh([BIN, "gen", "--preset", name, "--kt", "1", "--steps", str(eq_steps), "--out", g])
            tr = os.path.join(tmp, "eq.npy")
            sh([BIN, "run", g, "--engine", "exact", "--trace", tr, "-q"])
            eq = last_frame(tr, n)
            for regime, rate in regimes:
                kt = (rate / rate1) ** 2
                steps = max(20, math.ceil(a.collision_times / rate))
                speed = math.sqrt(2 * kt)
                discs = []
                for x, y, vx, vy in eq:
                    s = math.hypot(vx, vy) or 1.0
                    discs.append((x, y, speed * vx / s, speed * vy / s))
                scene = os.path.join(tmp, f"{name}-{regime}.in")
                write_scene(scene, n, l, r, steps, discs)
                ex, kex = run(scene, tmp, "exact", "exact", [])
                walls = {"exact T=1": [ex["wall_s"]]}
                done = [("exact T=1", "exact", [])]
                oz, oa = ex["observables"]["z_virial"], ex["observables"]["approach"]
                # What the error budget's model is fitted on (`experiments/budget_fit.py`): the
                # packing fraction, the exact engine's collisions per disc per step, the
                # sub-steps, and the signed relative errors of Z_virial and the collision rate.
                cpds = ex["collisions_mean"] * 2 / n
                rows = [dict(input=f"{name}-{regime}", regime=regime, config="exact T=1", series="exact", engine="exact",
                             strategy="-", threads=1, steps=steps, kt=kt, wall_median_s=ex["wall_s"],
                             z=oz["mean"], z_error=oz["err"] / oz["mean"], z_error_err=0.0,
                             approach_error=oa["err"] / oa["mean"], approach_error_err=0.0,
                             kurtosis_rms=float("nan"), eta=eta, cpds=cpds, k=0, z_rel=0.0, rate_rel=0.0)]
                for label, series, engine, extra in settings:
                    k = int(extra[1]) if extra[:1] == ["--substeps"] else 1
                    if k * steps > 40000:
                        continue
                    doc, kts = run(scene, tmp, "ts", engine, extra)
                    walls[label] = [doc["wall_s"]]
                    done.append((label, engine, extra))
                    o = doc["observables"]
                    if engine == "exact":
                        # The same bits as the serial run: its point sits at the statistical
                        # error, as the serial one's does.
                        if o != ex["observables"]:
                            sys.exit(f"{name} {regime}: {label} observed other values than T=1")
                        rows.append(dict(rows[0], config=label, threads=doc["threads"],
                                         wall_median_s=doc["wall_s"]))
                        continue
                    z, ap_ = o["z_virial"], o["approach"]
                    m = min(len(kts), len(kex))
                    rows.append(dict(
                        input=f"{name}-{regime}", regime=regime, config=label, series=series, engine=engine,
                        strategy=doc["strategy"], threads=doc["threads"], steps=steps, kt=kt,
                        wall_median_s=doc["wall_s"], z=z["mean"],
                        z_error=abs(z["mean"] / oz["mean"] - 1),
                        z_error_err=math.hypot(z["err"], oz["err"]) / oz["mean"],
                        approach_error=abs(ap_["mean"] / oa["mean"] - 1),
                        approach_error_err=math.hypot(ap_["err"], oa["err"]) / oa["mean"],
                        kurtosis_rms=math.sqrt(sum((kts[i] - kex[i]) ** 2 for i in range(m)) / m),
                        eta=eta, cpds=cpds, k=k if series == "substeps" else -1,
                        z_rel=z["mean"] / oz["mean"] - 1,
                        rate_rel=doc["collisions_mean"] / ex["collisions_mean"] - 1))
                    print(f"{name} {regime} {label}: Z {z['mean']:.4f} (exact {oz['mean']:.4f}), "
                          f"{doc['wall_s']:.3f} s", file=sys.stderr)
                # More rounds for the wall times only, every setting once a round, so that
                # the host's drifts (2x within minutes on this machine) hit all alike; the
                # observables are deterministic and come from the first round.
                for _ in range(a.reps - 1):
                    for label, engine, extra in done:
                        walls[label].append(run(scene, tmp, "t", engine, extra)[0]["wall_s"])
                for w in rows:
                    v = sorted(walls[w["config"]])
                    w["wall_median_s"] = v[len(v) // 2]
                summary += rows
                csv = os.path.join(out, f"{name}-{regime}.csv")
                keys = list(rows[0].keys())
                with open(csv, "w") as f:
                    f.write(",".join(keys) + "\n")
                    for w in rows:
                        f.write(",".join(str(w[k]) for k in keys) + "\n")
                draw(out, name, eta, regime, rate, csv)
    keys = list(summary[0].keys())
    path = os.path.join(out, "summary.csv")
    commit, cpu = exact.commit(), exact.machine()
    cmd = "python3 experiments/trade.py " + " ".join(sys.argv[1:])
    when = time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())
    runs = [f"`{cmd}`; commit {commit}; {when}; {cpu}"]
    if a.merge and os.path.exists(path):
        import csv as csvmod
        ours = {w["input"] for w in summary}
        kept = [r for r in csvmod.DictReader(open(path)) if r["input"] not in ours]
        summary = sorted(kept + [{k: str(v) for k, v in w.items()} for w in summary],
                         key=lambda w: (float(w["eta"]), [r for r, _ in REGIMES].index(w["regime"])))
        before = os.path.join(out, "command.txt")
        if os.path.exists(before):
            runs = [l.strip() for l in open(before) if l.strip()] + runs
    with open(path, "w") as f:
        f.write(",".join(keys) + "\n")
        for w in summary:
            f.write(",".join(str(w[k]) for k in keys) + "\n")
    open(os.path.join(out, "command.txt"), "w").write("\n".join(runs) + "\n")
    open(os.path.join(out, "machine.txt"), "w").write(f"{cpu}; commit {commit}; {when}\n")
    # The tables, a scene a table, from the summary (merged studies included).
    rate_of = dict(REGIMES)
    for inp in dict.fromkeys(w["input"] for w in summary):
        rows = [w for w in summary if w["input"] == inp]
        w0 = rows[0]
        md.append(f"\n### {inp.rsplit('-', 1)[0]}, {w0['regime']} steps: {rate_of[w0['regime']]} collisions per disc "
                  f"per step (kT {float(w0['kt']):.3g}, {w0['steps']} steps)\n\n| setting | wall s | Z_virial | "
                  "Z error | approach error | kurtosis RMS |\n|---|---|---|---|---|---|")
        for w in rows:
            md.append(f"| {w['config']} | {float(w['wall_median_s']):.3f} | {float(w['z']):.4f} | "
                      f"{float(w['z_error']):.2e} +- {float(w['z_error_err']):.1e} | "
                      f"{float(w['approach_error']):.2e} | {float(w['kurtosis_rms']):.3f} |")
    text = ("# The speed/accuracy trade against the exact engine\n\nCommands (each packing fraction's rows are "
            "its latest): " + "; then ".join(runs) + ". "
            "Errors against the exact engine's run of the same start; the exact row's errors are its "
            "own statistical errors (block standard error, relative).\n" + "\n".join(md) + "\n")
    open(os.path.join(out, "trade.md"), "w").write(text)
    print(text)


if __name__ == "__main__":
    main()
