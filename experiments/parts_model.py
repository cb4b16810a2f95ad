#!/usr/bin/env python3
"""The pinned team on parts this machine is not: an i7-13700 (8 P-cores x 2 threads, 8 E-cores
in 2 clusters), two 28-core Xeon Platinum 8280s with SNC2 (4 nodes), and a 64-core EPYC 7763 in
NPS4 (8 L3s, 4 nodes), under `--pin compact` and `--pin spread`, with equal static splits and
with splits weighed by each worker's speed. Writes markdown on stdout (notes/topology.md).

The placements are not modelled: they are what collide itself plans on each part, read from
fixture trees of the part's sysfs files (tests/fixtures/topology/make.py writes them; the
Xeon and EPYC of 28 and 64 cores come from the same functions) through
`collide topology --sysroot TREE --json --pin P -t T`: each worker's CPU, its core kind, its
physical core (so which workers share one), its L3, node and package.

Measured on this machine (--calib: `collide run --preset rush-100k-0.9 -t T --stats-json`, at
T = 1 and T = 2): each phase's busy time per step at T = 1, and how much more busy time the
same phase takes in all at T = 2 (what splitting it costs: borders, lost cache), the passes
per step, and the time a worker waits per sync at T = 2 (imbalance and the handover).

The step, for a scene of N discs (default 10^6, dense as rush-100k-0.9, its work 10x):
- statically split phases (move, prefix, scatter, write-back, and resolve's per-pass blocks)
  run at the pace of the slowest worker: max over workers of (its share of the work) / (its
  speed); equal splits give every worker 1/T, speed shares give worker w s_w / sum(s);
- gather and detect hand unstarted rows to idle workers (`--rows rebalance`): work / sum(s);
- splitting costs work: each phase's busy time in all grows by what it grew by from T = 1 to
  T = 2 here, whatever T (the excess is not border work: 36 supercell rows have one or two
  borders between two workers, far too few for it; it is caches and coherence);
- resolve waits, sub-pass by sub-pass, for its slowest block: the measured wait at T = 2 as a
  share of a worker's work per sync, times 1 + ln(T / 2) (the expected largest of T delays);
- memory-bound phases (move, prefix, scatter, gather, write-back) also take at least their
  bytes (roofline notes: 52, 80 and 68 B a disc for move, sort and write-back) over the
  bandwidth of the nodes their workers are on (each node's share of the bytes over its
  bandwidth, pages first written by their owners); with every page on one node (`--numa
  off`), the whole team's bytes over that one node's bandwidth;
- every sub-pass (9 a pass) hands over to a neighbour and every phase barrier (10 a step)
  climbs log2 T levels, each at the handover latency of the team's widest span (one L3,
  several L3s, several packages).
Assumed, not measured (published figures; named in the table's header):
- speeds: an E-core does 0.6 of a P-core's compute-bound work and 0.85 of its memory-bound
  work (Intel's Raptor Lake E-cores: 0.5-0.7 on integer/FP code); two workers on one core
  get 0.6 (compute) and 0.55 (memory) of it each;
- bandwidth per node, GB/s at 80% of peak: i7-13700 DDR5-4800 x 2 channels 61; Xeon 8280
  DDR4-2933 x 6 channels a socket, 3 a SNC2 node 56; EPYC 7763 DDR4-3200 x 8 channels a
  socket, 2 an NPS4 node 41;
- handover latency, ns: same L3 40 (i7 P-P 30-40, E cluster 45; Zen 3 CCX 20-30), across
  L3s 110 (Zen 3 CCX to CCX, one socket), across packages 150 (two-socket Cascade Lake).

    python3 experiments/parts_model.py --calib T1.json T2.json [--discs 1e6]
"""
import argparse, json, math, os, subprocess, sys, tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(ROOT, "tests", "fixtures", "topology"))
import make  # noqa: E402

MEMORY = ("move", "prefix", "scatter", "gather", "writeback")
STATIC = ("move", "prefix", "scatter", "writeback", "resolve")
BYTES = {"move": 52, "prefix": 0, "scatter": 40, "gather": 40, "writeback": 68}
PHASES = ("move", "prefix", "scatter", "gather", "detect", "resolve", "writeback")
E_SPEED = {"compute": 0.6, "memory": 0.85}
SMT_SPEED = {"compute": 0.6, "memory": 0.55}
LATENCY_NS = {"l3": 40, "cross_l3": 110, "cross_package": 150}
PARTS = [
    ("i7-13700", "13th Gen Intel Core i7-13700", 61, [8, 16, 24]),
    ("xeon-2x28-snc2", "2 x Xeon Platinum 8280, SNC2", 56, [8, 28, 56, 112]),
    ("epyc-7763-nps4", "EPYC 7763 (64 cores), NPS4", 41, [8, 32, 64, 128]),
]


def calibrate(t1, t2):
    def busy(d):
        return {p: v["busy"]["mean_us"] * v["busy"]["count"] / 1e3 for p, v in d["phases"].items()}
    steps = t1["summary"]["steps"]
    b1, b2 = busy(t1), busy(t2)
    work = {p: b1.get(p, 0.0) / steps for p in PHASES}  # ms a step at T = 1
    excess = {p: (b2.get(p, 0.0) / max(b1.get(p, 1e-9), 1e-9)) - 1.0 for p in PHASES}
    waits = sum(v["barrier_wait"]["mean_us"] * v["barrier_wait"]["count"] for v in t2["phases"].values())
    passes = t2["summary"]["passes_mean"]
    syncs = passes * 9 + 10
    wait_us = waits / 2 / t2["summary"]["steps"] / syncs  # per worker per sync
    # What a worker waits per sync, against its resolve work per sync at T = 2.
    per_sync_us = work["resolve"] * 1e3 * (1 + excess["resolve"]) / 2 / syncs
    imbalance = wait_us / per_sync_us
    return dict(work=work, excess=excess, passes=passes, syncs=syncs, wait_us=wait_us,
                imbalance=imbalance,
                wall1=t1["summary"]["wall_s"], wall2=t2["summary"]["wall_s"])


def trees(base):
    make.i7_13700(base)
    make.xeon_snc2(base, "xeon-2x28-snc2", 28, "Intel(R) Xeon(R) Platinum 8280 CPU @ 2.70GHz")
    make.epyc_nps4(base, "epyc-7763-nps4", 8, 8, "AMD EPYC 7763 64-Core Processor")


def plan(binary, tree, pin, t):
    out = subprocess.run([binary, "topology", "--sysroot", tree, "--json", "--pin", pin, "-t", str(t)],
                         check=True, capture_output=True, text=True).stdout
    d = json.loads(out)
    cpus = {c["cpu"]: c for c in d["cpus"]}
    return [cpus[c] for c in d["plan"]]


def speeds(workers):
    core_of = [(w["package"], min(w["threads"])) for w in workers]
    out = []
    for w, core in zip(workers, core_of):
        share = core_of.count(core)
        s = {}
        for cls in ("compute", "memory"):
            v = E_SPEED[cls] if w["kind"] == "E" else 1.0
            s[cls] = v * (SMT_SPEED[cls] if share > 1 else 1.0)
        out.append(s)
    return out


def step_ms(workers, cal, bw_gbs, n, shares, one_node=False):
    t = len(workers)
    sp = speeds(workers)
    scale = n / 1e5
    total = 0.0
    bound = {"bandwidth": 0.0}
    for p in PHASES:
        cls = "memory" if p in MEMORY else "compute"
        work = cal["work"][p] * scale * (1 + max(cal["excess"][p], 0.0) * (t > 1))
        s = [x[cls] for x in sp]
        if p in STATIC and shares == "equal":
            ms = max(work / t / v for v in s)
        else:
            ms = work / sum(s)
        if p == "resolve" and t > 1:
            # Sub-pass by sub-pass, the team waits for its slowest block: the measured share at
            # T = 2, growing as the expected largest of T delays (ln T).
            ms *= 1 + cal["imbalance"] * (1 + math.log(t / 2))
        if p in MEMORY and BYTES[p]:
            nodes = {}
            for w in workers:
                nodes[w["node"]] = nodes.get(w["node"], 0) + 1
            bytes_ = BYTES[p] * n
            if one_node:
                # `--numa off`: every page on the node of the thread that filled the set, so
                # one node's controllers serve the whole team.
                floor = bytes_ / (bw_gbs * 1e9) * 1e3
            else:
                floor = max(bytes_ * k / t / (bw_gbs * 1e9) for k in nodes.values()) * 1e3
            if floor > ms:
                bound["bandwidth"] += floor - ms
                ms = floor
        total += ms
        bound[p] = ms
    if t > 1:
        pkgs = {w["package"] for w in workers}
        l3s = {w["l3"] for w in workers}
        lat = LATENCY_NS["cross_package"] if len(pkgs) > 1 else (
            LATENCY_NS["cross_l3"] if len(l3s) > 1 else LATENCY_NS["l3"])
        # A sub-pass hands over to a neighbour; a barrier climbs a tree of log2 T levels.
        sync_ms = (cal["passes"] * 9 * lat + 10 * lat * math.ceil(math.log2(t))) / 1e6
    else:
        sync_ms = 0.0
    bound["sync"] = sync_ms
    return total + sync_ms, bound


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--calib", nargs=2, required=True, metavar=("T1.json", "T2.json"))
    ap.add_argument("--discs", type=float, default=1e6)
    ap.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "collide"))
    a = ap.parse_args()
    cal = calibrate(*(json.load(open(p)) for p in a.calib))
    here = json.loads(subprocess.run([a.bin, "topology", "--json"], check=True, capture_output=True,
                                     text=True).stdout)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip() or "unknown"
    import datetime
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    print("# The pinned team on parts this machine is not (a model)")
    print()
    print(f"Made by `python3 experiments/parts_model.py --calib {' '.join(a.calib)}` (`make parts-model`) "
          f"on {here['model']} ({here['shape']}), {now}, commit {commit}; the inputs and assumptions "
          f"are in the script's header and notes/topology.md.")
    print()
    n = a.discs
    print(f"Calibration (this machine, {a.calib[0]} and {a.calib[1]}): rush-100k-0.9 {cal['wall1']:.3f} s at "
          f"T = 1, {cal['wall2']:.3f} s at T = 2; per step at T = 1 (ms): "
          + ", ".join(f"{p} {cal['work'][p]:.2f}" for p in PHASES)
          + "; splitting in two costs " + ", ".join(f"{p} {100 * cal['excess'][p]:+.0f}%" for p in PHASES)
          + f"; {cal['passes']:.1f} passes a step, {cal['syncs']:.0f} syncs, {cal['wait_us']:.2f} us waited a sync at T = 2 "
          f"({100 * cal['imbalance']:.0f}% of a worker's resolve work per sync).")
    print()
    print(f"Scene: {n:.0e} discs, dense (rush-100k-0.9's work per disc). Speed-up over one worker on "
          f"the part's fastest core; then the shares of the speed-share step spent in handovers and "
          f"barriers and held up by memory bandwidth, and the speed-up with every page on one node "
          f"(`--numa off`: one thread first wrote the disc set) and what that costs.")
    print()
    print("| part | pin | T | workers (P / E / sharing a core) | nodes used | equal shares | speed shares | gain | sync | bandwidth | pages on one node |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as base:
        trees(base)
        for tree, name, bw, ts in PARTS:
            one = plan(a.bin, os.path.join(base, tree), "compact", 1)
            t1, _ = step_ms(one, cal, bw, n, "equal")
            for pin in ("compact", "spread"):
                for t in ts:
                    w = plan(a.bin, os.path.join(base, tree), pin, t)
                    eq, _ = step_ms(w, cal, bw, n, "equal")
                    spd, bound = step_ms(w, cal, bw, n, "speed")
                    off, _ = step_ms(w, cal, bw, n, "speed", one_node=True)
                    p = sum(1 for x in w if x["kind"] != "E")
                    e = t - p
                    cores = [(x["package"], min(x["threads"])) for x in w]
                    shared = sum(1 for c in cores if cores.count(c) > 1)
                    nodes = len({x["node"] for x in w})
                    print(f"| {name} | {pin} | {t} | {p} / {e} / {shared} | {nodes} | {t1 / eq:.1f}x | "
                          f"{t1 / spd:.1f}x | {eq / spd:.2f} | {100 * bound['sync'] / spd:.0f}% | "
                          f"{100 * bound['bandwidth'] / spd:.0f}% | {t1 / off:.1f}x ({100 * (off / spd - 1):+.0f}%) |")


if __name__ == "__main__":
    main()
