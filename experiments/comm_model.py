#!/usr/bin/env python3
"""The MPI engine's communication model: bytes and messages per step from the strip edges and
the passes per step, priced with per-message and per-byte costs, predicting strong and weak
scaling to 64 ranks for 1M and 10M discs (notes/mpi.md, "Past this machine").

Inputs (all on the command line, so every figure in the notes has its command):
  --alpha-us, --beta-ns, --reduce-us   one-way latency, inverse bandwidth and an 8-byte
                                       all-reduce on 2 ranks (examples/mpi_pingpong.rs here;
                                       stated assumptions for a cluster)
  --disc-ns                            compute per disc per step on one core, from a measured
                                       one-process run of the scene family
  --passes                             resolution passes per step of the scene family
  --active                             fraction of an edge row's supercells that a velocity
                                       exchange carries (measured: bytes per exchange at P = 2
                                       over a whole edge row's)
Writes a markdown table on stdout and, with --csv, the points for `collide chart`.

Per step, for a rank with two neighbours (strips of whole supercell rows; one row of cells is
the halo, see core/src/engine/mpi/mod.rs):
  halo        2 messages, one cell row of discs (36 B each) each way
  exchanges   7 per pass, 2 messages each (one per edge); each carries the active supercells'
              discs of one cell row (16 B each) plus 8 B per supercell
  counts      passes + 3 all-reduces (8-32 B), log2 P rounds each
  migration   one all-to-all: P - 1 messages, about 5% of a cell row's discs each way per edge
              (speeds of a few units per step against cells 2r wide)
Compute is the one-process cost divided by P and multiplied by the strips' imbalance (the
rush's pile sits in one corner: balance moves the cuts, but strips are whole supercell rows)
plus the share lost waiting for the slower neighbour inside each group (--sync, measured at
P = 2; the model holds it constant, which is optimistic once a few strips hold the pile).
"""
import argparse, math


def scene(n, density, r):
    """Box side, cells per side and supercell rows of a scene of the generator's families."""
    side = math.sqrt(n * math.pi * r * r / density)
    dim = min(int(side / (2 * r)), int(2 * math.sqrt(n)))
    return side, dim, math.ceil(dim / 8)


def step_times(n, density, r, ranks, a):
    side, dim, rows = scene(n, density, r)
    per_cell_row = n / dim
    supercells = math.ceil(dim / 24)
    alpha, beta = a.alpha_us * 1e-6, a.beta_ns * 1e-9
    reduce = a.reduce_us * 1e-6 * max(1.0, math.log2(ranks)) if ranks > 1 else 0.0
    compute = a.disc_ns * 1e-9 * n / ranks * ((a.imbalance + a.sync) if ranks > 1 else 1.0)
    if ranks == 1:
        return compute, 0.0, 0, 0, rows
    edges = 2
    halo = edges * (alpha + 36 * per_cell_row * beta)
    ex_bytes = a.active * (16 * per_cell_row + 8 * supercells)
    exchanges = a.passes * 7 * edges * (alpha + ex_bytes * beta)
    counts = (a.passes + 3) * reduce
    mig_bytes = 0.05 * per_cell_row * 36 * edges
    migrate = (ranks - 1) * alpha + mig_bytes * beta
    comm = halo + exchanges + counts + migrate
    messages = edges + a.passes * 7 * edges + (ranks - 1)
    nbytes = 36 * per_cell_row * edges + a.passes * 7 * edges * ex_bytes + mig_bytes
    return compute, comm, messages, nbytes, rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--alpha-us", type=float, required=True)
    ap.add_argument("--beta-ns", type=float, required=True)
    ap.add_argument("--reduce-us", type=float, required=True)
    ap.add_argument("--disc-ns", type=float, required=True)
    ap.add_argument("--passes", type=float, required=True)
    ap.add_argument("--active", type=float, default=0.3)
    ap.add_argument("--imbalance", type=float, default=1.1)
    ap.add_argument("--sync", type=float, default=0.0,
                    help="share of compute lost waiting for the slower neighbour in each sub-pass group "
                         "(measured at P = 2: exchange wait over step time); assumed constant in P")
    ap.add_argument("--density", type=float, default=0.9)
    ap.add_argument("--radius", type=float, default=34)
    ap.add_argument("--label", default="")
    ap.add_argument("--csv", default=None)
    a = ap.parse_args()
    ranks = [1, 2, 4, 8, 16, 32, 64]
    print(f"model: {a.label}: alpha {a.alpha_us} us, beta {a.beta_ns} ns/B, all-reduce {a.reduce_us} us, "
          f"{a.disc_ns} ns per disc-step, {a.passes} passes per step, active {a.active}, imbalance {a.imbalance}, sync {a.sync}")
    print()
    print("| scaling | N (at P = 1) | P | supercell rows | messages / step / rank | KB / step / rank | compute ms | comm ms | speed-up | efficiency |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    points = []
    for n0 in (1_000_000, 10_000_000):
        base = step_times(n0, a.density, a.radius, 1, a)[0]
        for p in ranks:
            for kind in ("strong", "weak"):
                n = n0 if kind == "strong" else n0 * p
                comp, comm, msgs, nb, rows = step_times(n, a.density, a.radius, p, a)
                if p > rows:
                    continue
                t = comp + comm
                if kind == "strong":
                    speedup, eff = base / t, base / t / p
                else:
                    speedup, eff = p * base / t, base / t
                print(f"| {kind} | {n0 / 1e6:g}M | {p} | {rows} | {msgs:.0f} | {nb / 1e3:.1f} | {comp * 1e3:.2f} | "
                      f"{comm * 1e3:.3f} | {speedup:.1f} | {eff:.2f} |")
                points.append((f"{kind} {n0 / 1e6:g}M {a.label}".strip(), p, speedup, eff))
    if a.csv:
        with open(a.csv, "a") as f:
            if f.tell() == 0:
                f.write("series,ranks,speedup,efficiency\n")
            for s, p, sp, e in points:
                f.write(f"{s},{p},{sp:.3f},{e:.4f}\n")


if __name__ == "__main__":
    main()
