#!/usr/bin/env python3
"""Replay a run's resolve tasks (`collide run ... --task-log LOG.csv`) under several schedules
and a simple cost model, to compare synchronisation and row schedules without the host's
noise: the task list is the same for every thread count and every machine, so the comparison
is exact for the model, whatever the machine is doing.

Model: a task (one supercell row in one sub-pass) costs TASK_NS plus PAIR_NS per examined
candidate. A barrier costs BARRIER_NS after the last arrival. Under neighbour sync a task waits
until the tasks it depends on have finished (see `engine::flow`): each worker has one progress
counter, a task's dependencies on one other worker fold into one value, and only a value past
what it last read of that worker costs CHECK_NS (a cache miss on that counter). Weights for the
rebalanced split are what the engine uses: candidates (PAIR_NS each) plus a floor a task. Rows belong to
workers in cyclic chunks of CHUNK rows, or (rebalanced) in one block per worker per pass, split
by the work of the pass before (pass 0: its candidates). Supercell sub-passes 0-2 (inside, +x) stay in their
row; the others reach one row up.

Tiles (`collide run --tiles K`): a log recorded with K tiles per row is replayed with any
count that divides K (`--tiles 1 2 K`), by adding up the tasks of the tiles each coarser tile
covers. A task waits, as in the engine (`resolve::neighbour_deps`), for each of the eight
tasks around it, for the latest earlier sub-pass whose units there share a supercell with its
own (`dep_table`; with whole rows that is the row rule of `sim_neighbours`). A tile visit
costs `--visit-share` of a row's TASK_NS in full plus its share of the rest: 0 (the default)
is the old assumption that a tile costs its share of the row; 0.85 is what a tile visit was
measured to cost (notes/design.md, "One progress counter per worker").

The exact engine's protocol on the team has its own model (`--exact TEAM.csv`, from
`experiments/exact.py team`): see `exact_model`.

Usage: experiments/schedsim.py --exact notes/results/exact/team.csv [--workers 4 16 64]
         [--discs 1e6 1e7]
       experiments/schedsim.py LOG.csv [--threads 2 3 4] [--chunk 4] [--task-ns 100]
         [--pair-ns 4] [--barrier-ns 1000] [--check-ns 150] [--steps N] [--tiles 1 2 ...]
         [--only-tiles] [--visit-share 0.85]
"""
import argparse, bisect, collections, csv, math, sys


def reach(sub):
    return 0 if sub < 3 else 1


# The unit direction of each supercell sub-pass: inside, then +x, (-1, 1), (0, 1), (1, 1) in
# two parities each (`grid::FORWARD`).
DIRS = [(0, 0)] + [d for d in [(1, 0), (-1, 1), (0, 1), (1, 1)] for _ in range(2)]


def touched(d, width):
    """{row offset: columns} a task of a tile `0..width` touches with units of direction d."""
    dc, dr = d
    if dr == 0:
        return {0: set(range(0, width + max(dc, 0)))}
    return {0: set(range(width)), dr: set(range(dc, width + dc))}


def conflict(dx, dy, drow, dk):
    """Whether a task of direction dx at (row + drow, tile + dk) shares a supercell with one
    of direction dy at (row, tile), for tiles of any width of at least 2."""
    for width in (2, 3):
        ty = touched(dy, width)
        tx = {drow + r: {c + dk * width for c in cs} for r, cs in touched(dx, width).items()}
        if any(ty.get(r, set()) & cs for r, cs in tx.items()):
            return True
    return False


def dep_table(subs_in_order):
    """For the i-th sub-pass of a pass, {(drow, dk): latest earlier index i' whose task at
    that offset conflicts}: what a task must wait for, and nothing more."""
    table = []
    for i, sy in enumerate(subs_in_order):
        t = {}
        for drow in (-1, 0, 1):
            for dk in (-1, 0, 1):
                if (drow, dk) == (0, 0):
                    continue
                for j in range(i - 1, -1, -1):
                    if conflict(DIRS[subs_in_order[j]], DIRS[sy], drow, dk):
                        t[(drow, dk)] = j
                        break
        table.append(t)
    return table


def load(path, steps):
    """({(step, pass): {index: (sub, {(row, tile): examined})}} in run order, tiles per row)."""
    passes = collections.OrderedDict()
    tiles = 1
    with open(path) as f:
        for r in csv.DictReader(f):
            step = int(r["step"])
            if steps and step > steps:
                break
            key = (step, int(r["pass"]))
            subs = passes.setdefault(key, collections.OrderedDict())
            idx = int(r["index"])
            if idx not in subs:
                subs[idx] = (int(r["sub"]), {})
            tile = int(r.get("tile") or 0)
            tiles = max(tiles, tile + 1)
            subs[idx][1][(int(r["row"]), tile)] = int(r["examined"])
    return passes, tiles


def coarsen(passes, logged, tiles):
    """The passes with `logged` tiles per row merged into `tiles` (which must divide it), as
    {(step, pass): {index: (sub, {task: examined})}} with task = row * tiles + tile."""
    assert logged % tiles == 0, f"--tiles {tiles} does not divide the log's {logged}"
    f = logged // tiles
    out = collections.OrderedDict()
    for k, subs in passes.items():
        o = out[k] = collections.OrderedDict()
        for idx, (sub, ts) in subs.items():
            m = collections.defaultdict(int)
            for (r, t), ex in ts.items():
                m[r * tiles + t // f] += ex
            o[idx] = (sub, dict(m))
    return out


def owners(rows, t, chunk):
    """Cyclic chunks: chunk c of `chunk` rows belongs to worker c mod t."""
    return {r: (r // chunk) % t for r in range(rows)}


def dealt(rows, t, chunk, weight):
    """Chunks dealt by weight (the previous step's work), heaviest first to the least loaded."""
    chunks = [list(range(c, min(c + chunk, rows))) for c in range(0, rows, chunk)]
    load, own = [0.0] * t, {}
    for ch in sorted(chunks, key=lambda ch: -sum(weight.get(r, 0.0) for r in ch)):
        w = min(range(t), key=lambda k: load[k])
        load[w] += sum(weight.get(r, 0.0) for r in ch)
        for r in ch:
            own[r] = w
    return own


def rebalanced(rows, t, weight, floor):
    """One contiguous block of rows per worker, split by `weight` (+ `floor` a row), as the
    pinned engine's `--rows rebalance` (engine::world::split_by_weight)."""
    w = [weight.get(r, 0.0) + floor for r in range(rows)]
    total, acc, part, bounds = max(sum(w), 1e-9), 0.0, 1, [0] * (t + 1)
    for i, x in enumerate(w):
        acc += x
        while part < t and acc * t >= total * part:
            bounds[part] = i + 1
            part += 1
    for k in range(part, t + 1):
        bounds[k] = rows
    return {r: k for k in range(t) for r in range(bounds[k], bounds[k + 1])}


def sim_barrier(subs, rows, own, t, cost, bar):
    """Barrier after every group of consecutive row-local sub-passes, as the pinned engine."""
    total, group = 0.0, [0.0] * t
    items = list(subs.values())
    for j, (sub, tasks) in enumerate(items):
        for r, ex in tasks.items():
            group[own[r]] += cost(ex)
        fused = j + 1 < len(items) and reach(sub) == 0 and reach(items[j + 1][0]) == 0
        if not fused:
            total += max(group) + bar
            group = [0.0] * t
    return total


def sim_tiles(subs, rows, tiles, own, t, cost, bar, check, visits, counters="worker"):
    """As `sim_neighbours`, with each row cut into `tiles` tasks (task = row * tiles + k); a
    task visits `visits` of the row's supercells' worth of `cost(0)` (the per-task floor).
    `own` is one owner map for the pass, or a dict of one per sub-pass index.

    counters="worker" is the engine (`engine::flow`): one progress counter per worker, which
    counts the tasks it has finished in the pass; a task's dependencies on one other worker
    fold into one value, and a value seen once covers every later one it exceeds, so only a
    dependency past what was last seen of that worker costs a check. counters="task" is the
    engine before it: a counter per task, a check for every dependency on another worker."""
    ntasks = rows * tiles
    clock = [0.0] * t
    per_sub = isinstance(own, dict) and own and isinstance(next(iter(own.values())), dict)
    def blocks(o):
        return [[q for q in range(ntasks) if o[q] == w] for w in range(t)]
    order = None if per_sub else blocks(own)
    finish = {}
    table = dep_table([sub for sub, _ in subs.values()])
    # Per worker: the finish times of its tasks in run order, and each task's place in it
    # (1-based), for the per-worker counters; what each worker has seen of the others.
    done = [[] for _ in range(t)]
    place = {}
    seen = [[0] * t for _ in range(t)]
    for n, (idx, (sub, tasks)) in enumerate(subs.items()):
        o = own[idx] if per_sub else own
        ordr = blocks(o) if per_sub else order
        for w in range(t):
            now = clock[w]
            for q in ordr[w]:
                r, k = divmod(q, tiles)
                deps = []
                for (drow, dk), j in table[idx].items():
                    rr, kk = r + drow, k + dk
                    if 0 <= rr < rows and 0 <= kk < tiles:
                        deps.append((rr * tiles + kk, j))
                if counters == "task" or per_sub:
                    for (j, v) in deps:
                        if o[j] != w:
                            now = max(now, finish.get((j, v), 0.0)) + check
                else:
                    need = {}
                    for (j, v) in deps:
                        if o[j] != w:
                            need[o[j]] = max(need.get(o[j], 0), place[(j, v)])
                    for ow, pos in need.items():
                        if seen[w][ow] >= pos:
                            continue
                        now = max(now, done[ow][pos - 1]) + check
                        # What the load returns: every task the owner has finished by then
                        # (of those simulated so far; the rest finish later anyway).
                        seen[w][ow] = bisect.bisect_right(done[ow], now)
                ex = tasks.get(q, 0)
                now += cost(ex) - cost(0) * (1 - visits)
                finish[(q, idx)] = now
                done[w].append(now)
                place[(q, idx)] = len(done[w])
            clock[w] = now
    return max(clock) + bar


def sim_neighbours(subs, rows, own, t, cost, bar, check):
    """One barrier per pass; a row's task waits for the neighbouring rows it depends on, with
    a counter per row (the engine before `engine::flow`; `sim_tiles` with one tile is the
    engine now)."""
    clock = [0.0] * t
    order = [[r for r in range(rows) if own[r] == w] for w in range(t)]
    finish = {}  # (row, index) -> time
    last_wide = None
    for idx, (sub, tasks) in subs.items():
        wide = reach(sub) > 0
        for w in range(t):
            now = clock[w]
            for r in order[w]:
                deps = []
                if last_wide is not None and r > 0:
                    deps.append((r - 1, last_wide))
                if wide and r + 1 < rows and idx > 0:
                    deps.append((r + 1, idx - 1))
                for (j, q) in deps:
                    if own[j] != w:
                        now = max(now, finish.get((j, q), 0.0)) + check
                now += cost(tasks.get(r, 0))
                finish[(r, idx)] = now
            clock[w] = now
        if wide:
            last_wide = idx
    return max(clock) + bar


# E[max of P standard normals]: the lead of the slowest of P regions over their mean, in
# units of one region's spread (P = 1: 0).
def expected_max(p):
    if p <= 1:
        return 0.0
    # Blom's approximation of the top order statistic.
    from statistics import NormalDist
    return NormalDist().inv_cdf((p - 0.375) / (p + 0.25))


def exact_model(a):
    """The exact engine's protocol on the team (`engine/exact/neighbours.rs`: border events
    agreed between the blocks they touch) as a cost model, calibrated on
    `experiments/exact.py team`'s measured runs (its CSV) at T = 1 and 2, and its speed-up
    predicted at more workers and more discs.

    Per run of E events on P workers, each worker's time is its share of:
      - the events, at the team's cost of one f e1 (logging, requests, trimming: f from the
        T=2 run's working time, all it did but wait), e1 the serial event's (T=1);
      - the events taken back and run again: rho of E, rho = rho2 sqrt(b / b2) (each border
        event takes back what the neighbour ran ahead of it, about its lead over the other
        in events, which grows as the square root of the events between two border events,
        1 / (2 b));
      - the border events: a share b of E, b = b2 (P - 1) sqrt(N2 / N) (strips: P - 1 border
        lines of sqrt(N)-many cells), each costing W of waiting in all (the initiator for its
        neighbour, the neighbour stopped): W = h + kappa sqrt(1 / (2 b)) f e1, a handshake h
        (--handshake-ns, assumed: the T=2 run cannot tell it from the lag) and the lag's
        part, kappa from the T=2 run's waits. A border event involves two workers whatever P,
        so the wait a worker bears is W b E / P;
      - three team-wide barriers a step (c0 + c1 P each), whatever P.
    Not in the model: border events touching three blocks (strips of one or two rows), the
    cascades of taken-back border events (measured rare: `undone_borders`), memory bandwidth
    (two serial runs side by side kept their speed here, notes/exact.md).
    """
    rows = list(csv.DictReader(open(a.exact)))
    by = collections.defaultdict(dict)
    for r in rows:
        by[r["scene"]][r["config"]] = r
    out = ["| calibrated on | discs | workers | border share | events between a block's border events | predicted speed-up | time lost to: waits / taken back / team's bookkeeping / barriers | bound by |",
           "|---|---|---|---|---|---|---|---|"]
    h = a.handshake_ns * 1e-9
    for scene, cfgs in by.items():
        if "T=1" not in cfgs or "T=2" not in cfgs or "small" in scene:
            continue
        one, two = cfgs["T=1"], cfgs["T=2"]
        n2, steps = float(two["n"]), float(two["steps"])
        events = float(two["events"])
        rate1, rate2 = float(one["median_rate"]), float(two["median_rate"])
        speed2 = rate2 / rate1
        wall2 = float(two["wall_s"])
        e1 = wall2 * speed2 / events
        border, rolled = float(two["border_events"]), float(two["rolled_back"])
        wait = float(two["wait_s"])
        b2, rho2 = border / events, rolled / events
        work = 2 * wall2 - wait
        f = work / ((events + rolled) * e1)
        w2 = wait / border
        m2 = 1 / (2 * b2)
        kappa = max(w2 - h, 0.0) / (math.sqrt(m2) * f * e1)
        out.append(f"| {scene}: T=2 measured {speed2:.2f}x | {int(n2):.0e} | 2 | {b2:.2%} | {m2:.0f} | (calibration: f = {f:.2f}, W = {w2 * 1e6:.1f} us a border event, kappa = {kappa:.2f}, rho = {rho2:.2%}) | | |")
        for n in a.discs:
            for p in a.workers:
                b = min(1.0, b2 * (p - 1) * math.sqrt(n2 / n))
                ev = events * n / n2
                m = 1 / (2 * b)
                rho = rho2 * math.sqrt(b / b2)
                w = h + kappa * math.sqrt(m) * f * e1
                t_work = ev * f * e1 / p
                t_back = ev * rho * f * e1 / p
                t_wait = w * b * ev / p
                t_bar = steps * 3 * (a.barrier_c0 + a.barrier_c1 * p) * 1e-9
                total = t_work + t_back + t_wait + t_bar
                serial = ev * e1
                lost = [t_wait, t_back, t_work - serial / p, t_bar]
                share = " / ".join(f"{x / total:.0%}" for x in lost)
                names = ["waits at border events", "events taken back", "the team's bookkeeping", "barriers"]
                bound = names[max(range(4), key=lambda k: lost[k])]
                out.append(f"| {scene} | {n:.0e} | {p} | {b:.2%} | {m:.0f} | {serial / total:.1f}x | {share} | {bound} |")
    text = "\n".join(out)
    print(text)
    return text


def main():
    if "--exact" in sys.argv:
        ap = argparse.ArgumentParser()
        ap.add_argument("--exact", required=True, help="experiments/exact.py team's CSV")
        ap.add_argument("--workers", type=int, nargs="+", default=[4, 16, 64])
        ap.add_argument("--discs", type=float, nargs="+", default=[1e6, 1e7])
        ap.add_argument("--barrier-c0", type=float, default=500, help="ns of a barrier, fixed")
        ap.add_argument("--barrier-c1", type=float, default=100, help="ns a worker arriving")
        ap.add_argument("--handshake-ns", type=float, default=2000,
                        help="ns of a border event's handshake (request, stop, locks), assumed")
        exact_model(ap.parse_args())
        return
    ap = argparse.ArgumentParser()
    ap.add_argument("log")
    ap.add_argument("--threads", type=int, nargs="+", default=[2, 3, 4])
    ap.add_argument("--chunk", type=int, nargs="+", default=[4])
    ap.add_argument("--task-ns", type=float, default=100)
    ap.add_argument("--pair-ns", type=float, default=4)
    ap.add_argument("--barrier-ns", type=float, default=1000)
    ap.add_argument("--check-ns", type=float, default=150)
    ap.add_argument("--steps", type=int, default=0, help="only the first N steps")
    ap.add_argument("--visit-share", type=float, default=0.0,
                    help="the part of a row visit's TASK_NS that every tile visit costs in full")
    ap.add_argument("--tiles", type=int, nargs="+", default=[], help="tile counts to replay")
    ap.add_argument("--only-tiles", action="store_true", help="skip the whole-row schedules")
    a = ap.parse_args()
    fine, logged = load(a.log, a.steps)
    rows = 1 + max(r for subs in fine.values() for _, ts in subs.values() for (r, _) in ts)
    passes = coarsen(fine, logged, 1)
    cost = lambda ex: a.task_ns + a.pair_ns * ex
    serial = sum(cost(ex) for subs in passes.values() for _, ts in subs.values() for ex in ts.values())
    print(f"{len(passes)} passes, {rows} rows; serial resolve {serial / 1e6:.1f} ms "
          f"(task {a.task_ns} ns + {a.pair_ns} ns/candidate; barrier {a.barrier_ns} ns, check {a.check_ns} ns)\n")
    print("| threads | chunk | schedule | simulated ms | x serial | share of ideal |")
    print("|---|---|---|---|---|---|")
    # Each step's work per row, for dealing the next step's chunks.
    step_work = collections.defaultdict(lambda: collections.defaultdict(float))
    for (step, _), subs in passes.items():
        for _, ts in subs.values():
            for r, ex in ts.items():
                step_work[step][r] += cost(ex)
    # Each pass's cost per row: pass p is split by pass p - 1's (pass 0 by its own candidates,
    # which detection counts; a candidate costs PAIR_NS, so weigh a row's floor the same way).
    pass_work = {k: collections.defaultdict(float) for k in passes}
    for k, subs in passes.items():
        for _, ts in subs.values():
            for r, ex in ts.items():
                pass_work[k][r] += a.pair_ns * ex
    nsubs = max(len(subs) for subs in passes.values())
    floor = nsubs * a.task_ns
    for tiles in a.tiles:
        tp = coarsen(fine, logged, tiles)
        tw = {k: collections.defaultdict(float) for k in tp}
        for k, subs in tp.items():
            for _, (_, ts) in subs.items():
                for q, ex in ts.items():
                    tw[k][q] += a.pair_ns * ex
        # A tile visit costs a fixed part of a row's (calling the task, its checks, its
        # arena: `--visit-share`) plus its share of the row's supercells.
        visits = a.visit_share + (1.0 - a.visit_share) / tiles
        for t in a.threads:
            total = 0.0
            for (step, p), subs in tp.items():
                weight = tw[(step, p - 1)] if p > 0 else {q: cost(ex) - a.task_ns for q, ex in subs[0][1].items()}
                own = rebalanced(rows * tiles, t, weight, floor * visits)
                total += sim_tiles(subs, rows, tiles, own, t, cost, a.barrier_ns, a.check_ns, visits)
            print(f"| {t} | {tiles} tiles | neighbours, rebalanced blocks per pass (the engine) | {total / 1e6:.2f} | {serial / total:.2f} | {serial / t / total:.1%} |")
            # The engine before `engine::flow`: a counter per task, and a whole row's floor
            # in the weight of every tile.
            total = 0.0
            for (step, p), subs in tp.items():
                weight = tw[(step, p - 1)] if p > 0 else {q: cost(ex) - a.task_ns for q, ex in subs[0][1].items()}
                own = rebalanced(rows * tiles, t, weight, floor)
                total += sim_tiles(subs, rows, tiles, own, t, cost, a.barrier_ns, a.check_ns, visits, "task")
            print(f"| {t} | {tiles} tiles | the same, a counter per task (before) | {total / 1e6:.2f} | {serial / total:.2f} | {serial / t / total:.1%} |")
            # Blocks split anew for every sub-pass, by what that sub-pass cost each task in the
            # pass before (pass 0: the pass's candidates, for every sub-pass).
            total = 0.0
            for (step, p), subs in tp.items():
                prev = tp.get((step, p - 1))
                own = {}
                for idx, (sub, ts) in subs.items():
                    if prev and idx in prev:
                        wsub = {q: cost(ex) for q, ex in prev[idx][1].items()}
                    else:
                        wsub = {q: cost(ex) - a.task_ns for q, ex in subs[0][1].items()}
                    own[idx] = rebalanced(rows * tiles, t, wsub, a.task_ns * visits)
                total += sim_tiles(subs, rows, tiles, own, t, cost, a.barrier_ns, a.check_ns, visits)
            print(f"| {t} | {tiles} tiles | neighbours, rebalanced blocks per sub-pass (not built) | {total / 1e6:.2f} | {serial / total:.2f} | {serial / t / total:.1%} |")
    if a.only_tiles:
        return
    for t in a.threads:
        reb = {}
        for (step, p), subs in passes.items():
            weight = pass_work[(step, p - 1)] if p > 0 else {r: cost(ex) - a.task_ns for r, ex in subs[0][1].items()}
            reb[(step, p)] = rebalanced(rows, t, weight, floor)
        total = sum(sim_neighbours(subs, rows, reb[k], t, cost, a.barrier_ns, a.check_ns) for k, subs in passes.items())
        print(f"| {t} | - | neighbours, rebalanced blocks per pass | {total / 1e6:.2f} | {serial / total:.2f} | {serial / t / total:.1%} |")
        for chunk in a.chunk:
            cyc = owners(rows, t, chunk)
            by_work = {}  # step -> owners dealt by the step before's work
            for step in {k[0] for k in passes}:
                prev = step_work.get(step - 1)
                by_work[step] = dealt(rows, t, chunk, prev) if prev else cyc
            for name, f in [
                ("barrier", lambda k, s: sim_barrier(s, rows, cyc, t, cost, a.barrier_ns)),
                ("neighbours", lambda k, s: sim_neighbours(s, rows, cyc, t, cost, a.barrier_ns, a.check_ns)),
                ("neighbours, chunks dealt by last step's work",
                 lambda k, s: sim_neighbours(s, rows, by_work[k[0]], t, cost, a.barrier_ns, a.check_ns)),
            ]:
                total = sum(f(k, subs) for k, subs in passes.items())
                print(f"| {t} | {chunk} | {name} | {total / 1e6:.2f} | {serial / total:.2f} | {serial / t / total:.1%} |")


if __name__ == "__main__":
    main()
