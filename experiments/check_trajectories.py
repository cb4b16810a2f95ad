#!/usr/bin/env python3
"""The trajectories as their users' tools read them: `--trace FILE.npy` with
numpy.load(mmap_mode="r") and `--trace FILE.xyz` with ASE's extended-XYZ reader (the reader
OVITO's format follows), compared value by value with the text trace of the same run. CI runs
it after installing numpy and ase; `python3 experiments/check_trajectories.py [BIN]`."""
import os, subprocess, sys, tempfile

import numpy as np
import ase.io

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "target", "release", "collide")


def fixed8(v):
    s = "%.8f" % v
    return "0.00000000" if s == "-0.00000000" else s


def main():
    tmp = tempfile.mkdtemp(prefix="collide-traj-")
    scene = os.path.join(tmp, "s.in")
    subprocess.run([BIN, "gen", "--preset", "rush-10k-0.7", "--steps", "20", "--out", scene], check=True)
    paths = {k: os.path.join(tmp, "t." + k) for k in ("trace", "npy", "xyz")}
    for p in paths.values():
        subprocess.run([BIN, "run", scene, "-t", "2", "-q", "--trace", p], check=True)
    rows = [l.split() for l in open(paths["trace"])]
    n = int(open(scene).readline())
    steps = len(rows) // n
    a = np.load(paths["npy"], mmap_mode="r")
    assert a.shape == (steps, n, 4) and a.dtype == np.float64, (a.shape, a.dtype)
    assert isinstance(a, np.memmap), "numpy could not memory-map the trajectory"
    frames = ase.io.read(paths["xyz"], index=":")
    assert len(frames) == steps, len(frames)
    for k, row in enumerate(rows):
        s, i = divmod(k, n)
        want = row[2:]
        got = [fixed8(v) for v in a[s, i]]
        assert got == want, (s + 1, i, got, want)
        f = frames[s]
        pos, vel = f.get_positions()[i], f.arrays["velo"][i]
        assert int(f.arrays["id"][i]) == i
        assert [fixed8(pos[0]), fixed8(pos[1]), fixed8(vel[0]), fixed8(vel[1])] == want, (s + 1, i)
    print(f"trajectories: numpy (memory-mapped) and ASE read {steps} steps of {n} discs, equal to the text trace")


if __name__ == "__main__":
    main()
