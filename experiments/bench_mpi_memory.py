#!/usr/bin/env python3
"""`make bench-mpi-memory`: what a rank of the MPI engine holds and how long its input and output
take, at P = 1, 2 and 4 ranks x 1 thread, against the pinned engine on one process.

Scenes: the 10-million-disc presets `rush-10m-0.9` and `random-10m-0.7` (2 steps each, so the
run is about reading, the first binning and writing), generated once into a temporary folder.
For each configuration and repetition:

- peak resident memory of every rank (`/usr/bin/time -f %M` around each rank's process) and of
  the pinned process;
- "read": the summary's `I/O: input read in` (the pinned engine: the read; the MPI engine:
  rank 0's read plus the broadcast to every rank), and "write": the final state written
  (`--out`, by rank 0 after the gather of the last step);
- the whole process's wall time.

Medians of `--reps` interleaved repetitions. Every final state must equal the pinned engine's
(a digest of each), or the bench exits non-zero. The targets of the distributed work (per-rank
memory at most 0.3x the single process at P = 4, the ranks together at most 1.3x; read and
write at P = 2 at most 0.6x their time at P = 1) are printed beside the figures, met or not.

Usage: experiments/bench_mpi_memory.py [--reps 3] [--scenes rush-10m-0.9,random-10m-0.7]
       [--ranks 1,2,4] [--out notes/results/mpi-memory/bench.md]
"""
import argparse, hashlib, os, re, statistics, subprocess, sys, tempfile, time

from bench import cpu_model, emit

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release", "collide")
ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
TIME = "/usr/bin/time"


def command(path, ranks, out):
    run = [TIME, "-f", "PEAK %M", BIN, "run", path, "-t", "1", "--out", out]
    if ranks == 0:
        return run
    return ["mpirun", "-n", str(ranks), "--oversubscribe", "--bind-to", "none"] + run + [
        "--engine", "mpi"]


def once(path, ranks, out):
    t0 = time.monotonic()
    p = subprocess.run(command(path, ranks, out), capture_output=True, text=True, env=ENV)
    wall = time.monotonic() - t0
    if p.returncode != 0:
        sys.exit(f"bench-mpi-memory: {' '.join(command(path, ranks, out))} failed:\n{p.stderr}")
    peaks = [int(k) for k in re.findall(r"PEAK (\d+)", p.stderr)]
    io = re.search(r"input read in ([0-9.]+) ms, final state written in ([0-9.]+) ms", p.stdout)
    if not io or len(peaks) != max(ranks, 1):
        sys.exit(f"bench-mpi-memory: no I/O line or peaks in:\n{p.stdout}\n{p.stderr}")
    with open(out, "rb") as f:
        dig = hashlib.sha256(f.read()).hexdigest()[:12]
    return {"peaks_mb": [k / 1024 for k in peaks], "read_ms": float(io.group(1)),
            "write_ms": float(io.group(2)), "wall_s": wall, "digest": dig}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--scenes", default="rush-10m-0.9,random-10m-0.7")
    ap.add_argument("--ranks", default="1,2,4")
    ap.add_argument("--steps", type=int, default=2)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    if not os.path.exists(TIME):
        sys.exit("bench-mpi-memory needs /usr/bin/time (Debian: apt-get install time)")
    ranks = [int(r) for r in a.ranks.split(",")]
    configs = [0] + ranks
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True, cwd=ROOT).stdout.strip()
    lines = [f"machine: {cpu_model()}, {os.cpu_count()} CPUs; commit {commit}; "
             f"{time.strftime('%Y-%m-%d %H:%M')}; medians of {a.reps} interleaved runs, "
             f"{a.steps} steps, 1 thread per process",
             "",
             "| scene | configuration | peak RSS per rank, MB (max) | all ranks, MB | x pinned per rank | x pinned together | read ms | x P=1 | write ms | x P=1 | whole process s | final state |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        for scene in a.scenes.split(","):
            path = os.path.join(tmp, f"{scene}.in")
            subprocess.run([BIN, "gen", "--preset", scene, "--steps", str(a.steps), "--out", path],
                           check=True, env=ENV)
            runs = {c: [] for c in configs}
            for rep in range(a.reps):
                order = configs if rep % 2 == 0 else configs[::-1]
                for c in order:
                    runs[c].append(once(path, c, os.path.join(tmp, f"out-{c}.txt")))
            os.remove(path)
            med = lambda c, k: statistics.median(r[k] for r in runs[c])
            rank_max = lambda c: statistics.median(max(r["peaks_mb"]) for r in runs[c])
            total = lambda c: statistics.median(sum(r["peaks_mb"]) for r in runs[c])
            base = rank_max(0)
            p1 = ranks[0] if ranks else None
            want = runs[0][0]["digest"]
            for c in configs:
                same = all(r["digest"] == want for r in runs[c])
                ok &= same
                name = "pinned, 1 process" if c == 0 else f"mpi, {c} x 1"
                rel = lambda k: (f"{med(c, k) / med(p1, k):.2f}" if c and p1 else "")
                lines.append(
                    f"| {scene} | {name} | {rank_max(c):.0f} | {total(c):.0f} | "
                    f"{rank_max(c) / base:.2f} | {total(c) / base:.2f} | {med(c, 'read_ms'):.0f} | "
                    f"{rel('read_ms')} | {med(c, 'write_ms'):.0f} | {rel('write_ms')} | "
                    f"{med(c, 'wall_s'):.2f} | {runs[c][0]['digest']}{'' if same else ' DIFFERS'} |")
            if 4 in ranks and 2 in ranks and 1 in ranks:
                lines.append(
                    f"| {scene} | **targets** | P=4 per rank {rank_max(4) / base:.2f}x (<= 0.3), "
                    f"together {total(4) / base:.2f}x (<= 1.3); P=2 read "
                    f"{med(2, 'read_ms') / med(1, 'read_ms'):.2f}x, write "
                    f"{med(2, 'write_ms') / med(1, 'write_ms'):.2f}x of P=1 (<= 0.6) | | | | | | | | | | |")
    emit(lines, a.out)
    if not ok:
        sys.exit("bench-mpi-memory: a final state differs from the pinned engine's")


if __name__ == "__main__":
    main()
