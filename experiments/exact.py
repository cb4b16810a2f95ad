#!/usr/bin/env python3
"""The exact engine against the literature, and its speed.

  experiments/exact.py eos      Z at packing fractions 0.3 and 0.5 for several N, the wall's
                                finite-size term fitted in 1/sqrt(N) and extrapolated, against
                                Kolafa and Rottner (Mol. Phys. 104 (2006) 3435); the mean
                                normal approach speed of colliding pairs against sqrt(pi kT).
  experiments/exact.py kurtosis From an equal-speed start (kurtosis 1), the kurtosis of the
                                speeds against time in mean collision times, to 2N/(N+1).
  experiments/exact.py bench    `make bench-exact`: collisions per second on one core on
                                gas-100k-0.5 and gas-10k-0.3, events of each kind, peak RSS.
  experiments/exact.py regimes  collisions per second at 3, 0.2 and 0.02 collisions per disc
                                per step on one N (`make bench-exact` runs it too).
  experiments/exact.py team     `make bench-exact` too: the engine on the team, T = 1 and 2,
                                on gas-100k-0.5, gas-1m-0.5 and a small-step regime, with the
                                share of border events, roll-backs and waits of each run.
  experiments/exact.py start    `make bench-exact` too: the whole process of a 3-step run of
                                gas-1m-0.5 at T = 1 and 2 (reading, the check, the start, the
                                output), where the start is half the run.

Each writes a Markdown table (and CSV / PNG beside it) under notes/results/exact/ and prints it.
Every run is `collide run SCENE --engine exact --observe O.csv --stats-json S.json`; the Z and
approach-speed figures are the summary's block averages over the last half of the run (10
blocks; error = standard error of the block means).
"""
import argparse, csv, json, math, os, platform, re, statistics, subprocess, sys, tempfile, time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release", "collide")
OUT = os.path.join(ROOT, "notes", "results", "exact")

# Kolafa and Rottner's hard-disc Z at the two yardstick packing fractions, and Liu's fluid
# equation of state (arXiv:2010.10624, within 0.05% of them there) for its slope, to move the
# yardstick to the packing fraction a box actually hit.
KR = {0.3: 2.0633, 0.5: 4.1064}


def liu(eta):
    return (1 + eta**2 / 8 + eta**3 / 18 - 4 * eta**4 / 21) / (1 - eta) ** 2


def kr_at(eta0, eta):
    h = 1e-6
    slope = (liu(eta0 + h) - liu(eta0 - h)) / (2 * h)
    return KR[eta0] + slope * (eta - eta0)


def machine():
    cpu = "unknown"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} hardware threads, {platform.node()}"


def commit():
    try:
        return subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True).stdout.strip()
    except OSError:
        return "unknown"


def gen(tmp, name, n, eta, kt, steps, seed=1, speeds="maxwell"):
    path = os.path.join(tmp, f"{name}.in")
    p = subprocess.run([BIN, "gen", "--preset", f"gas-{n}-{eta}", "--kt", str(kt), "--steps",
                        str(steps), "--seed", str(seed), "--speeds", speeds, "--out", path],
                       capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(p.stderr)
    return path


def head(path):
    with open(path) as f:
        n, l, r, s = (float(f.readline()) for _ in range(4))
    return int(n), l, r


def run(path, tmp, name, binary=BIN, observe=True, threads=1, extra=()):
    """One exact run, on `threads` workers (1: the serial engine, which the physics and
    one-core figures use)."""
    obs, js = os.path.join(tmp, f"{name}.csv"), os.path.join(tmp, f"{name}.json")
    timer = ["/usr/bin/time", "-f", "RSS %M"] if os.path.exists("/usr/bin/time") else []
    watch = ["--observe", obs] if observe else []
    p = subprocess.run(timer + [binary, "run", path, "--engine", "exact", "-t", str(threads),
                                *extra, *watch, "--stats-json", js],
                       capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"{name}: {p.stderr}")
    rss = re.search(r"RSS (\d+)", p.stderr)
    doc = json.load(open(js))["summary"]
    doc["rss_kb"] = int(rss.group(1)) if rss else None
    return doc, obs


def eos(a):
    os.makedirs(OUT, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for eta in (0.3, 0.5):
            for n in a.sizes:
                # kT sets the collisions per disc per step; the step count gives the run
                # `a.collisions` collisions per disc, the first half of them equilibration.
                path = gen(tmp, f"g{n}-{eta}", n, eta, a.kt, 1)
                _, l, r = head(path)
                probe, _ = run(gen(tmp, "probe", n, eta, a.kt, 4, seed=2), tmp, "probe")
                per_step = 2 * probe["events"]["collisions"] / 4 / n
                steps = max(40, int(a.collisions / per_step))
                path = gen(tmp, f"g{n}-{eta}", n, eta, a.kt, steps, seed=a.seed)
                t0 = time.time()
                doc, _ = run(path, tmp, f"g{n}-{eta}")
                o = doc["observables"]
                rows.append(dict(eta=eta, n=n, l=l, r=r, hit=doc["density"], steps=steps,
                                 coll=doc["events"]["collisions"], secs=time.time() - t0,
                                 zw=o["z_wall"], zv=o["z_virial"], ap=o["approach"], kt=o["kt"]))
                print(f"eta {eta} N {n}: {steps} steps, Z_virial {o['z_virial']['mean']:.4f}, "
                      f"Z_wall {o['z_wall']['mean']:.4f}", file=sys.stderr)
    lines = [f"# The exact engine against the hard-disc equation of state",
             "", f"Command: `python3 experiments/exact.py eos --sizes {' '.join(map(str, a.sizes))} "
             f"--collisions {a.collisions} --kt {a.kt} --seed {a.seed}`; commit {commit()}; "
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; {machine()}.", "",
             "Each run: a `gas-N-ETA` scene (lattice start), about "
             f"{a.collisions} collisions per disc, block averages over the last half "
             "(10 blocks, error = standard error of the block means). Z_KR is Kolafa-Rottner "
             "moved to the packing fraction the integer box hit (Liu's slope).", "",
             "| ETA asked | N | L | r | ETA hit | steps | collisions | Z_virial | Z_wall | Z_KR(hit) | approach / sqrt(pi kT) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for w in rows:
        want = math.sqrt(math.pi * w["kt"])
        lines.append(
            f"| {w['eta']} | {w['n']} | {w['l']:.0f} | {w['r']:.0f} | {w['hit']:.5f} | {w['steps']} | "
            f"{w['coll']} | {w['zv']['mean']:.4f} +- {w['zv']['err']:.4f} | "
            f"{w['zw']['mean']:.4f} +- {w['zw']['err']:.4f} | {kr_at(w['eta'], w['hit']):.4f} | "
            f"{w['ap']['mean'] / want:.5f} +- {w['ap']['err'] / want:.5f} |")
    lines += ["", "Extrapolated to N -> infinity (least squares in 1/sqrt(N), the wall's share of the box), "
              "each Z relative to Kolafa-Rottner at the packing fraction asked:", "",
              "| ETA | Z_virial(inf) | vs KR | Z_wall(inf) | vs KR | KR |", "|---|---|---|---|---|---|"]
    for eta in (0.3, 0.5):
        pts = [w for w in rows if w["eta"] == eta]

        def fit(key):
            # Each figure moved to the asked packing fraction first (Liu's slope).
            xs = [1 / math.sqrt(w["n"]) for w in pts]
            ys = [w[key]["mean"] - (kr_at(eta, w["hit"]) - KR[eta]) for w in pts]
            mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
            b = sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sum((x - mx) ** 2 for x in xs)
            return my - b * mx

        zv, zw = fit("zv"), fit("zw")
        lines.append(f"| {eta} | {zv:.4f} | {100 * (zv / KR[eta] - 1):+.2f}% | {zw:.4f} | "
                     f"{100 * (zw / KR[eta] - 1):+.2f}% | {KR[eta]} |")
    text = "\n".join(lines) + "\n"
    open(os.path.join(OUT, "eos.md"), "w").write(text)
    print(text)


def kurtosis(a):
    os.makedirs(OUT, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        path = gen(tmp, "k", a.n, a.eta, a.kt, a.steps, speeds="equal")
        doc, obs = run(path, tmp, "k")
        n = head(path)[0]
        rows = [l.split(",") for l in open(obs).read().splitlines()]
        hdr, rows = rows[0], rows[1:]
        c = {k: i for i, k in enumerate(hdr)}
        # Mean collision time: discs per collision pair over the collisions per step, from
        # the second half (equilibrium).
        late = rows[len(rows) // 2:]
        rate = 2 * sum(int(r[c["collisions"]]) for r in late) / len(late) / n
        out_csv = os.path.join(OUT, "kurtosis.csv")
        with open(out_csv, "w") as f:
            f.write("collision_times,kurtosis,series\n")
            f.write(f"0,1.0,exact\n")
            for r in rows:
                f.write(f"{int(r[c['t']]) * rate:.4f},{float(r[c['kurtosis']]):.6f},exact\n")
            f.write(f"0,{2 * n / (n + 1):.6f},2N/(N+1)\n")
            f.write(f"{len(rows) * rate:.4f},{2 * n / (n + 1):.6f},2N/(N+1)\n")
    png = os.path.join(OUT, "kurtosis.png")
    subprocess.run([BIN, "chart", out_csv, "--x", "collision_times", "--y", "kurtosis", "--series",
                    "series", "--title", f"Kurtosis of the speeds from an equal-speed start, "
                    f"gas-{a.n}-{a.eta}", "--out", png], check=True, capture_output=True)
    ks = [float(r[c["kurtosis"]]) for r in rows]
    kinf = 2 * n / (n + 1)
    # e-folding time of kinf - k(t), least squares of its log over the points still more than
    # 0.1 from the limit (beyond, the per-step noise of a finite gas takes over).
    pts = [((i + 1) * rate, math.log(kinf - k)) for i, k in enumerate(ks) if kinf - k > 0.1]
    pts = [(0.0, math.log(kinf - 1.0))] + pts
    mx, my = sum(p[0] for p in pts) / len(pts), sum(p[1] for p in pts) / len(pts)
    slope = sum((x - mx) * (y - my) for x, y in pts) / sum((x - mx) ** 2 for x, _ in pts)
    tau = -1 / slope
    noise = statistics.pstdev(ks[len(ks) // 2:])
    text = (f"# Kurtosis relaxation\n\nCommand: `python3 experiments/exact.py kurtosis --n {a.n} "
            f"--eta {a.eta} --kt {a.kt} --steps {a.steps}`; commit {commit()}; "
            f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; {machine()}.\n\n"
            f"{rate:.3f} collisions per disc per step (one mean collision time = {1 / rate:.3f} "
            f"steps). Kurtosis after 1, 2, 3, 5 collision times: " +
            ", ".join(f"{ks[min(len(ks) - 1, max(0, round(t / rate) - 1))]:.4f}" for t in (1, 2, 3, 5)) +
            f". The distance to 2N/(N+1) = {kinf:.5f} falls as exp(-t / tau) with tau = "
            f"{tau:.2f} mean collision times (least squares over the {len(pts)} points more than "
            f"0.1 away); over the second half the kurtosis is {statistics.mean(ks[len(ks) // 2:]):.4f} "
            f"with a spread of {noise:.4f} from step to step (the noise of {n} discs).\n\n"
            f"![kurtosis](kurtosis.png)\n")
    open(os.path.join(OUT, "kurtosis.md"), "w").write(text)
    print(text)


def bench(a):
    os.makedirs(OUT, exist_ok=True)
    bins = [("this", BIN)] + ([("against", a.against)] if a.against else [])
    against = (f" `--against` is `{a.against}` ({a.against_label}), run interleaved with this "
               "build on the same scenes." if a.against else "")
    lines = ["# `make bench-exact`: the exact engine's speed on one core", "",
             f"Command: `python3 experiments/exact.py bench --reps {a.reps}"
             + (f" --against {a.against} --against-label '{a.against_label}'" if a.against else "")
             + f"`; commit {commit()}; "
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; {machine()}. "
             f"{a.reps} runs of each build, interleaved; the wall time is the simulation's (the "
             "summary's `wall time`). The machine's last-level cache is shared with other guests, "
             "so a run's speed at 10^5 discs swings with their load: the median is the figure, "
             "the best run shows the engine with the cache to itself." + against, "",
             "| scene | build | kT | steps | collisions per disc per step | collisions/s (median) | best | runs | wall bounces | cell crossings | stale | pair tests per event | peak RSS |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        for (n, eta, kt, steps) in [(100000, 0.5, a.kt, a.steps), (10000, 0.3, a.kt, a.steps * 4)]:
            path = gen(tmp, f"b{n}", n, eta, kt, steps)
            rates = {k: [] for k, _ in bins}
            docs = {}
            for _ in range(a.reps):
                for k, b in bins:
                    docs[k], _ = run(path, tmp, f"b{n}", b)
                    rates[k].append(docs[k]["events"]["collisions"] / docs[k]["wall_s"])
            for k, _ in bins:
                e, doc = docs[k]["events"], docs[k]
                events = e["collisions"] + e["walls"] + e["cells"] + e["stale"]
                label = "this" if k == "this" else a.against_label
                lines.append(
                    f"| gas-{n}-{eta} | {label} | {kt} | {steps} | {2 * e['collisions'] / steps / n:.2f} | "
                    f"{statistics.median(rates[k]):.3e} | {max(rates[k]):.3e} | "
                    f"{', '.join(f'{r:.2e}' for r in rates[k])} | "
                    f"{e['walls']} | {e['cells']} | {e['stale']} | {e['pair_tests'] / events:.1f} | "
                    f"{doc['rss_kb'] / 1024:.0f} MB |")
            if a.against:
                ratio = statistics.median(rates["this"]) / statistics.median(rates["against"])
                lines.append(f"| gas-{n}-{eta} | this / {a.against_label}, medians | | | | {ratio:.2f}x | | | | | | | |")
    text = "\n".join(lines) + "\n"
    open(os.path.join(OUT, "bench.md"), "w").write(text)
    print(text)


def regimes(a):
    """Collisions/s on one N at three collision rates per disc per step (set by kT: the rate
    goes as sqrt(kT)), the slow ones run for more steps so each run has about as many
    collisions; the ratio of each rate to the fastest regime's is what keeping the queue
    across steps is for (a restart at every step made slow regimes pay a prediction per disc
    per step). No --observe: an observer reads the state at every step, O(N) a step."""
    os.makedirs(OUT, exist_ok=True)
    bins = [("this", BIN)] + ([("against", a.against)] if a.against else [])
    n = a.n
    cases = [(1.0, 10), (0.0035, 120), (4e-5, 1000)]
    lines = ["# Collisions/s across collision rates: the exact engine on one core", "",
             f"Command: `python3 experiments/exact.py regimes --n {n} --reps {a.reps}"
             + (f" --against {a.against} --against-label '{a.against_label}'" if a.against else "")
             + f"`; commit {commit()}; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; "
             f"{machine()}. gas-{n}-0.5 at three temperatures; {a.reps} runs of each build, "
             "interleaved; wall time is the summary's (the simulation, its first predictions "
             "included); no observer.", "",
             "| build | kT | steps | collisions per disc per step | collisions/s (median) | runs | slowdown against the fastest regime |",
             "|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        rates = {k: {} for k, _ in bins}
        per = {}
        for kt, steps in cases:
            path = gen(tmp, f"r{kt}", n, 0.5, kt, steps)
            for k, _ in bins:
                rates[k][kt] = []
            for _ in range(a.reps):
                for k, b in bins:
                    doc, _ = run(path, tmp, f"r{kt}", b, observe=False)
                    rates[k][kt].append(doc["events"]["collisions"] / doc["wall_s"])
                    per[kt] = 2 * doc["events"]["collisions"] / steps / n
        for k, _ in bins:
            label = "this" if k == "this" else a.against_label
            top = statistics.median(rates[k][cases[0][0]])
            for kt, steps in cases:
                med = statistics.median(rates[k][kt])
                lines.append(f"| {label} | {kt} | {steps} | {per[kt]:.3f} | {med:.3e} | "
                             f"{', '.join(f'{r:.2e}' for r in rates[k][kt])} | {top / med:.2f}x |")
    text = "\n".join(lines) + "\n"
    open(os.path.join(OUT, "regimes.md"), "w").write(text)
    print(text)


def team(a):
    """Collisions/s of the exact engine on the team against its serial run, interleaved:
    `-t 1` (one region: the serial engine), `-t 1 --regions 2` (the blocks' bookkeeping on
    one worker: two calendars merged, border events inline), `-t 2 --team fixed` (two blocks
    on two workers, border events agreed between them) and, with --against, the same T = 2
    run of another binary (an older commit: the global windows). Each run's share of events
    at borders and taken back, the border events taken back whole, the stops for a
    neighbour, the retries, each worker's seconds waiting for its neighbour and the
    team-wide barriers a step come from its --stats-json; the CSV beside the table feeds
    schedsim.py."""
    os.makedirs(OUT, exist_ok=True)
    configs = [("T=1", 1, (), BIN), ("T=1, 2 regions", 1, ("--regions", "2"), BIN),
               ("T=2", 2, ("--team", "fixed"), BIN)]
    if a.against:
        configs.append((f"T=2, {a.against_label}", 2, ("--team", "fixed"), a.against))
    scenes = [("gas-100k-0.5", 100000, 1.0, a.steps), ("gas-1m-0.5", 1000000, 1.0, a.big_steps),
              ("gas-100k-0.5 small steps", 100000, 4e-5, 1000)]
    lines = ["# The exact engine on the team: collisions/s at T = 1 and 2", "",
             f"Command: `python3 experiments/exact.py team --reps {a.reps} --steps {a.steps} "
             f"--big-steps {a.big_steps}" + (f" --against {a.against} --against-label '{a.against_label}'" if a.against else "")
             + f"`; commit {commit()}; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; {machine()}. "
             f"{a.reps} runs of each configuration, interleaved; the wall time is the summary's "
             "(the simulation, the start included); no observer. At borders: border events, as a "
             "share of all events; taken back: events run ahead and undone; whole: border events "
             "among them (each with what its blocks ran after it); stops: a worker let its block "
             "go for its neighbour's border event; waiting: each worker's seconds waiting for its "
             "neighbour (stopped, or gathering the blocks of its own border event); barriers: "
             "team-wide, a step.", "",
             "| scene | collisions per disc per step | run | collisions/s (median) | runs | against T=1 | at borders | taken back | whole | stops | retries | waiting (s, each worker) | barriers a step |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    table = [["scene", "n", "per_disc_step", "config", "threads", "median_rate", "steps", "events",
              "border_events", "rolled_back", "undone_borders", "stops", "retries", "wait_s",
              "barriers", "wall_s"]]
    with tempfile.TemporaryDirectory() as tmp:
        for name, n, kt, steps in scenes:
            path = gen(tmp, f"t{n}-{kt}", n, 0.5, kt, steps)
            rates = {c: [] for c, *_ in configs}
            docs = {}
            for _ in range(a.reps):
                for c, t, extra, binary in configs:
                    doc, _ = run(path, tmp, "t", binary=binary, observe=False, threads=t, extra=extra)
                    docs[c] = doc
                    rates[c].append(doc["events"]["collisions"] / doc["wall_s"])
            base = statistics.median(rates["T=1"])
            for c, t, *_ in configs:
                doc, e = docs[c], docs[c]["events"]
                x = doc.get("exact_team") or {}
                events = e["collisions"] + e["walls"] + e["cells"] + e["stale"]
                per = 2 * e["collisions"] / steps / n
                med = statistics.median(rates[c])
                pct = lambda k: f"{100 * x[k] / events:.2f}%" if x and k in x else "—"
                waits = x.get("neighbour_waits")
                wait = " / ".join(f"{w:.3f}" for w in waits) if waits else "—"
                bars = f"{x['global_barriers'] / steps:.1f}" if x else "—"
                lines.append(
                    f"| {name} | {per:.3f} | {c} | {med:.3e} | "
                    f"{', '.join(f'{r:.2e}' for r in rates[c])} | {med / base:.2f}x | "
                    f"{pct('border_events')} | {pct('rolled_back')} | {x.get('undone_borders', '—')} | "
                    f"{x.get('stops', '—')} | {x.get('retries', '—')} | {wait} | {bars} |")
                table.append([name, n, f"{per:.4f}", c, t, f"{med:.4e}", steps, events,
                              x.get("border_events", 0), x.get("rolled_back", 0),
                              x.get("undone_borders", 0), x.get("stops", 0), x.get("retries", 0),
                              sum(waits) if waits else x.get("wait_seconds", 0),
                              x.get("global_barriers", 0), doc["wall_s"]])
    text = "\n".join(lines) + "\n"
    open(os.path.join(OUT, "team.md"), "w").write(text)
    with open(os.path.join(OUT, "team.csv"), "w", newline="") as f:
        csv.writer(f).writerows(table)
    print(text)


def start(a):
    """The whole process, as a user times it, of a short run whose start is a large part:
    `collide run` on a gas of 10^6 discs for 3 steps (kT 0.01, the generator's default) at
    T = 1 and T = 2 (fixed), interleaved, each run writing its final state; with --against,
    another binary's runs beside them. Wall seconds of the process (reading the scene,
    checking it, the start, the steps and the output), medians and minima, and the summary's
    own parts of it."""
    os.makedirs(OUT, exist_ok=True)
    configs = [("T=1", 1, BIN, "this"), ("T=2", 2, BIN, "this")]
    if a.against:
        configs += [("T=1", 1, a.against, a.against_label), ("T=2", 2, a.against, a.against_label)]
    walls = {(c, b): [] for c, _, _, b in configs}
    engine = {(c, b): [] for c, _, _, b in configs}
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "g.in")
        p = subprocess.run([BIN, "gen", "--preset", f"gas-{a.n}-0.5", "--steps", str(a.steps),
                            "--out", path], capture_output=True, text=True)
        if p.returncode != 0:
            sys.exit(p.stderr)
        for _ in range(a.reps):
            for c, t, binary, label in configs:
                js, out = os.path.join(tmp, "s.json"), os.path.join(tmp, "o.out")
                t0 = time.perf_counter()
                p = subprocess.run([binary, "run", path, "--engine", "exact", "-t", str(t),
                                    "--team", "fixed", "--out", out, "--stats-json", js],
                                   capture_output=True, text=True)
                wall = time.perf_counter() - t0
                if p.returncode != 0:
                    sys.exit(p.stderr)
                walls[(c, label)].append(wall)
                engine[(c, label)].append(json.load(open(js))["summary"]["wall_s"])
    lines = [f"# The exact engine's whole process on gas-{a.n}-0.5, {a.steps} steps", "",
             f"Command: `python3 experiments/exact.py start --reps {a.reps} --n {a.n} --steps {a.steps}"
             + (f" --against {a.against} --against-label '{a.against_label}'" if a.against else "")
             + f"`; commit {commit()}; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; "
             f"{machine()}. {a.reps} runs of each, interleaved; the process's wall seconds (read, "
             "check, start, steps, output written) and the engine's (the summary's `wall time`: "
             "the check, the start and the steps), median (minimum).", "",
             "| binary | run | process (s) | engine (s) | process, T=1 / this |",
             "|---|---|---|---|---|"]
    for label in dict.fromkeys(b for *_, b in configs):
        base = statistics.median(walls[("T=1", label)])
        for c in ("T=1", "T=2"):
            w, e = walls[(c, label)], engine[(c, label)]
            lines.append(f"| {label} | {c} | {statistics.median(w):.3f} ({min(w):.3f}) | "
                         f"{statistics.median(e):.3f} ({min(e):.3f}) | "
                         f"{base / statistics.median(w):.2f}x |")
    text = "\n".join(lines) + "\n"
    open(os.path.join(OUT, "start.md"), "w").write(text)
    print(text)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("eos")
    e.add_argument("--sizes", type=int, nargs="+", default=[1000, 4000, 16000, 64000])
    e.add_argument("--collisions", type=float, default=400, help="per disc, over the run")
    e.add_argument("--kt", type=float, default=1.0)
    e.add_argument("--seed", type=int, default=1)
    k = sub.add_parser("kurtosis")
    k.add_argument("--n", type=int, default=10000)
    k.add_argument("--eta", type=float, default=0.3)
    k.add_argument("--kt", type=float, default=1.0)
    k.add_argument("--steps", type=int, default=40)
    g = sub.add_parser("regimes")
    g.add_argument("--n", type=int, default=100000)
    g.add_argument("--reps", type=int, default=5)
    g.add_argument("--against", help="another collide binary to run interleaved")
    g.add_argument("--against-label", default="against")
    t = sub.add_parser("team")
    t.add_argument("--reps", type=int, default=5)
    t.add_argument("--steps", type=int, default=10)
    t.add_argument("--big-steps", type=int, default=20, help="steps of the 10^6-disc gas")
    t.add_argument("--against", help="another collide binary to run interleaved at T = 2")
    t.add_argument("--against-label", default="against")
    st = sub.add_parser("start")
    st.add_argument("--reps", type=int, default=7)
    st.add_argument("--n", type=int, default=1000000)
    st.add_argument("--steps", type=int, default=3)
    st.add_argument("--against", help="another collide binary to run interleaved")
    st.add_argument("--against-label", default="against")
    b = sub.add_parser("bench")
    b.add_argument("--reps", type=int, default=5)
    b.add_argument("--against", help="another collide binary (say, an older commit's) to run "
                   "interleaved on the same scenes")
    b.add_argument("--against-label", default="against", help="its name in the table")
    b.add_argument("--kt", type=float, default=1.0)
    b.add_argument("--steps", type=int, default=10)
    a = ap.parse_args()
    if not os.path.exists(BIN):
        sys.exit("build first: cargo build --release")
    {"eos": eos, "kurtosis": kurtosis, "bench": bench, "regimes": regimes, "team": team,
     "start": start}[a.cmd](a)


if __name__ == "__main__":
    main()
