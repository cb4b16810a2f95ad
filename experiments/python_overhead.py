#!/usr/bin/env python3
"""What the Python path costs against the command line (`make bench-python`).

On one scene (default rush-100k-0.9, its 100 steps) at T threads (default 2), interleaved in
ABBA order, REPS times each:

- `collide run IN -t T --out OUT`: the process's wall time, and the summary's engine time;
- a fresh `python3` that imports collide, then `collide.run(collide.Scene.load(IN), threads=T)`:
  the call's wall time (load, arrays in and out, the run) measured inside, the engine time
  of the result's summary, and the whole process's wall time (interpreter and NumPy start
  included).

Prints the medians and their ratios (Python / command line) as a Markdown table. The module
must be installed (`python3 -m pip install ./python`) and the binary built (`cargo build
--release`).

Usage: experiments/python_overhead.py [--preset rush-100k-0.9] [--threads 2] [--reps 7]
"""
import argparse, json, os, statistics, subprocess, sys, tempfile, time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import exact  # noqa: E402  (its helpers: the machine, the commit, the binary)

CALL = r"""
import json, sys, time
import collide
t0 = time.perf_counter()
r = collide.run(collide.Scene.load(sys.argv[1]), threads=int(sys.argv[2]))
call = time.perf_counter() - t0
print(json.dumps({"call": call, "engine": r.stats["summary"]["wall_s"]}))
"""


def engine_time(stdout):
    for line in stdout.splitlines():
        if line.startswith("wall time "):
            return float(line.split()[2])
    raise SystemExit(f"no 'wall time' line in:\n{stdout}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="rush-100k-0.9")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=7)
    a = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="collide-py-")
    scene, out = os.path.join(tmp, "scene.in"), os.path.join(tmp, "final.txt")
    subprocess.run([exact.BIN, "gen", "--preset", a.preset, "--out", scene], check=True,
                   stdout=subprocess.DEVNULL)
    cli = {"process": [], "engine": []}
    py = {"process": [], "call": [], "engine": []}
    def run_cli():
        t0 = time.perf_counter()
        p = subprocess.run([exact.BIN, "run", scene, "-t", str(a.threads), "--out", out],
                           check=True, capture_output=True, text=True)
        cli["process"].append(time.perf_counter() - t0)
        cli["engine"].append(engine_time(p.stdout))

    def run_python():
        t0 = time.perf_counter()
        p = subprocess.run([sys.executable, "-c", CALL, scene, str(a.threads)], check=True,
                           capture_output=True, text=True, cwd=tmp)
        py["process"].append(time.perf_counter() - t0)
        got = json.loads(p.stdout)
        py["call"].append(got["call"])
        py["engine"].append(got["engine"])

    # ABBA order, so that neither side always runs first after the other.
    for rep in range(a.reps):
        for f in ((run_cli, run_python) if rep % 2 == 0 else (run_python, run_cli)):
            f()
    med = {k: statistics.median(v) for k, v in cli.items()}
    pym = {k: statistics.median(v) for k, v in py.items()}
    print(f"{a.preset} at T = {a.threads}, medians of {a.reps} interleaved runs each; "
          f"{exact.machine()}; commit {exact.commit()}, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    print()
    print("| what | command line (s) | Python (s) | Python / command line |")
    print("|---|---|---|---|")
    rows = [
        ("engine (the summary's wall time)", med["engine"], pym["engine"]),
        ("read, run, give the state back (CLI process; Python call)", med["process"], pym["call"]),
        ("whole process (Python: interpreter and NumPy start too)", med["process"], pym["process"]),
    ]
    for what, c, p in rows:
        print(f"| {what} | {c:.3f} | {p:.3f} | {p / c:.3f}x |")


if __name__ == "__main__":
    main()
