#!/usr/bin/env python3
"""The MPI engine past this machine, on paper: memory per rank, input and output, and the step
time (`comm_model.step_times`) for 10^7 to 10^9 discs on up to 1024 ranks, today (every rank
holds the whole scene; rank 0 reads, broadcasts, gathers and writes) and with the distributed
design of notes/mpi.md (a rank holds its strip and halo; every rank reads and writes its own
part of one shared file). Writes markdown on stdout (notes/mpi.md, "Memory, input and output at
scale").

Measured inputs (the command line says where each comes from):
  --bytes-disc    bytes a process holds per disc, one pinned process (make bench-mpi-memory)
  --bytes-rank    bytes per disc of the whole scene that each rank held before the distributed
                  input and output (every rank held the scene; the bench at 897fa41)
  --bytes-held    bytes a rank of the distributed engine holds per disc of its strip, its
                  messages and output blocks included (the bench at P = 4: peak RSS less
                  --rank-mb, over N / 4)
  --rank-mb       what a rank holds whatever its discs: the program and the MPI library (MB)
  --line-bytes    bytes of one line of the course's text format (file size / discs)
  --parse-mbs     read rate of a scene file per core, MB/s (the bench's P = 1 read, a process
                  whose bulk reader uses every core of this machine, over its cores)
  --format-mbs    rate of formatting and writing the final state per core, MB/s (likewise)
Assumed (a cluster, stated here and in the notes):
  --node-gbs      a node's bandwidth to the parallel file system, GB/s (2: one client link)
  --fs-gbs        the file system's aggregate bandwidth, GB/s (100: a mid-size Lustre)
  --net-gbs       a node's network bandwidth for broadcasts, gathers, all-to-alls, GB/s (10)
  --ranks-node    ranks per node (cores per node at one thread per rank)
  --node-gb       memory per node, GB
The step time uses the dense family's measured compute and InfiniBand-class messages (the
inputs of experiments/mpi_model.sh).
"""
import argparse, math, types

from comm_model import scene, step_times

DENSE = dict(disc_ns=726, passes=105, active=0.05, imbalance=1.07, sync=0.22,
             alpha_us=1.5, beta_ns=0.1, reduce_us=2.0)


def memory(n, p, a):
    """Bytes per rank, today and distributed, for n discs on p ranks (dense family)."""
    _, dim, rows = scene(n, 0.9, 34)
    today = a.bytes_rank * n if p > 1 else a.bytes_disc * n
    # A rank's strip is dim / p cell rows; its halo is one cell row on each side.
    cell_rows = dim / p
    halo = min(1.0, 2.0 / cell_rows) if p > 1 else 0.0
    after = a.bytes_held * n / p * (1 + halo) + a.rank_mb * 1e6
    return today, after, rows


def io_times(n, p, a):
    """Seconds to read and to write the scene, today and distributed."""
    size = n * a.line_bytes
    nodes = max(1, math.ceil(p / a.ranks_node))
    state = 36 * n  # id, x, y, vx, vy on the wire
    # Today: rank 0 alone reads (its parse rate, or its node's file-system link), then the
    # whole state goes to every rank (a pipelined broadcast: about twice the bytes over one
    # link); the end gathers every strip on rank 0, which formats and writes alone.
    # Rank 0's bulk reader and writer use every core of its node.
    one = min(a.parse_mbs * 1e6 * a.ranks_node, a.node_gbs * 1e9)
    bcast = 2 * state / (a.net_gbs * 1e9) if p > 1 else 0.0
    read_today = size / one + bcast
    write_one = min(a.format_mbs * 1e6 * a.ranks_node, a.node_gbs * 1e9)
    gather = state / (a.net_gbs * 1e9) if p > 1 else 0.0
    write_today = gather + size / write_one
    # Distributed: every rank parses its byte range at its own rate, limited by its node's
    # link shared with the node's other ranks and by the file system's aggregate; then one
    # all-to-all sends each disc to its strip's owner (at most the whole state across the
    # network's bisection, spread over the nodes).
    # A rank has one core of its own while the node is full; fewer ranks share the node's cores.
    cores = a.ranks_node / min(p, a.ranks_node)
    per_rank = min(a.parse_mbs * 1e6 * cores, a.node_gbs * 1e9 / min(p, a.ranks_node),
                   a.fs_gbs * 1e9 / p)
    route = state / nodes / (a.net_gbs * 1e9) if p > 1 else 0.0
    read_after = size / p / per_rank + route
    per_rank_w = min(a.format_mbs * 1e6 * cores, a.node_gbs * 1e9 / min(p, a.ranks_node),
                     a.fs_gbs * 1e9 / p)
    write_after = route + size / p / per_rank_w
    return read_today, read_after, write_today, write_after


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bytes-disc", type=float, required=True)
    ap.add_argument("--bytes-rank", type=float, required=True)
    ap.add_argument("--bytes-held", type=float, required=True)
    ap.add_argument("--rank-mb", type=float, required=True)
    ap.add_argument("--line-bytes", type=float, required=True)
    ap.add_argument("--parse-mbs", type=float, required=True)
    ap.add_argument("--format-mbs", type=float, required=True)
    ap.add_argument("--node-gbs", type=float, default=2.0)
    ap.add_argument("--fs-gbs", type=float, default=100.0)
    ap.add_argument("--net-gbs", type=float, default=10.0)
    ap.add_argument("--ranks-node", type=int, default=64)
    ap.add_argument("--node-gb", type=float, default=256.0)
    ap.add_argument("--nodes", type=int, default=64)
    a = ap.parse_args()
    cm = types.SimpleNamespace(**DENSE)
    gb = 1e9
    print(f"inputs: {a.bytes_disc:.0f} B per disc in one process, {a.bytes_rank:.0f} B per disc of the "
          f"whole scene on every rank before (\"today\" below), {a.bytes_held:.0f} B per disc a "
          f"distributed rank holds plus {a.rank_mb:.0f} MB a rank, {a.line_bytes:.1f} B a line, read {a.parse_mbs:.0f} MB/s and "
          f"write {a.format_mbs:.0f} MB/s per process; assumed: {a.node_gbs:g} GB/s per node to the file "
          f"system, {a.fs_gbs:g} GB/s aggregate, {a.net_gbs:g} GB/s network per node, {a.ranks_node} ranks "
          f"per node, {a.node_gb:g} GB per node")
    print()
    print("**Memory per rank** (GB; dense family; supercell rows bound the ranks a strip "
          "decomposition can use):")
    print()
    print("| N | P | supercell rows | rows per rank | today GB/rank | today GB/node | distributed GB/rank | distributed GB/node |")
    print("|---|---|---|---|---|---|---|---|")
    for n in (10**7, 10**8, 10**9):
        for p in (1, 4, 16, 64, 256, 1024):
            today, after, rows = memory(n, p, a)
            per_node = min(p, a.ranks_node)
            mark = "" if p <= rows else " (more ranks than rows)"
            print(f"| {n:.0e} | {p} | {rows} | {rows / p:.1f}{mark} | {today / gb:.2f} | "
                  f"{today * per_node / gb:.1f} | {after / gb:.3f} | {after * per_node / gb:.2f} |")
    print()
    print("**Input and output** (seconds for the whole scene):")
    print()
    print("| N | P | read today | read distributed | write today | write distributed |")
    print("|---|---|---|---|---|---|")
    for n in (10**7, 10**8, 10**9):
        for p in (1, 4, 16, 64, 256, 1024):
            rt, ra, wt, wa = io_times(n, p, a)
            print(f"| {n:.0e} | {p} | {rt:.2f} | {ra:.3f} | {wt:.2f} | {wa:.3f} |")
    print()
    print("**Step time, strong and weak scaling** (dense family, InfiniBand-class messages; "
          "- where the ranks outnumber the supercell rows):")
    print()
    print("| scaling | N at P = 1 | P | N | rows per rank | step s | speed-up | efficiency |")
    print("|---|---|---|---|---|---|---|---|")
    for n0 in (10**7, 10**8, 10**9):
        base = sum(step_times(n0, 0.9, 34, 1, cm)[:2])
        for kind in ("strong", "weak"):
            for p in (1, 16, 64, 256, 1024):
                n = n0 if kind == "strong" else n0 * p
                if kind == "weak" and n > 10**10:
                    continue
                comp, comm, _, _, rows = step_times(n, 0.9, 34, p, cm)
                if p > rows:
                    print(f"| {kind} | {n0:.0e} | {p} | {n:.3g} | {rows / p:.2f} | - | - | - |")
                    continue
                t = comp + comm
                sp = base / t if kind == "strong" else p * base / t
                print(f"| {kind} | {n0:.0e} | {p} | {n:.3g} | {rows / p:.1f} | {t:.3f} | {sp:.1f} | {sp / p:.2f} |")
    print()
    # The largest scene on a cluster of `nodes` nodes: today every rank holds it whole, so one
    # rank per node (and threads inside it) is the best case; distributed, the whole cluster's
    # memory holds one copy plus the halos.
    cluster = a.nodes * a.node_gb * gb
    one_rank = a.node_gb * gb / a.bytes_rank
    all_ranks = a.node_gb * gb / (a.bytes_rank * a.ranks_node)
    distributed = (cluster - a.nodes * a.ranks_node * a.rank_mb * 1e6) / (a.bytes_held * 1.05)
    print(f"**The largest scene on {a.nodes} nodes of {a.node_gb:g} GB:** today "
          f"{one_rank:.2e} discs with one rank per node (threads inside it), {all_ranks:.2e} with "
          f"{a.ranks_node} ranks per node; distributed {distributed:.2e} discs (a 5% halo and "
          f"buffer margin), {distributed / one_rank:.0f}x more.")


if __name__ == "__main__":
    main()
