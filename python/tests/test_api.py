"""The Python module against the command line: shapes, dtypes, views, errors, interrupts,
threads, streaming, and the same bits as `collide run` on every engine.

The command line is the release binary of the checkout (`target/release/collide`, built by
`cargo build --release`), or $COLLIDE_BIN.
"""
import csv
import json
import os
import pydoc
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import collide

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BIN = os.environ.get("COLLIDE_BIN", os.path.join(ROOT, "target", "release", "collide"))
DATA = os.path.join(ROOT, "tests", "data")


def cli(*args, check=True):
    p = subprocess.run([BIN, *map(str, args)], capture_output=True, text=True)
    if check and p.returncode != 0:
        raise AssertionError(f"collide {' '.join(map(str, args))}: {p.stderr}")
    return p


def same_bits(a, b):
    a, b = np.ascontiguousarray(a, np.float64), np.ascontiguousarray(b, np.float64)
    return a.shape == b.shape and a.view(np.uint64).tobytes() == b.view(np.uint64).tobytes()


@pytest.fixture(scope="module")
def gas(tmp_path_factory):
    p = tmp_path_factory.mktemp("gas") / "gas.in"
    cli("gen", "--preset", "gas-1k-0.5", "--kt", "1", "--steps", "12", "--out", p)
    return p


@pytest.fixture(scope="module")
def rush(tmp_path_factory):
    p = tmp_path_factory.mktemp("rush") / "rush.in"
    cli("gen", "--n", "3000", "--l", "1700", "--r", "15", "--steps", "15", "--out", p)
    return p


def test_scenes_from_arrays_of_any_float_dtype_copy_once_and_are_read_only():
    x = np.array([10, 20], dtype=np.int32)
    s = collide.Scene(100, 2, x, np.float32([30, 40]), [1.5, -1.0], (0, 0), steps=3)
    assert s.state.dtype == np.float64 and s.state.shape == (2, 4)
    assert (s.n, s.L, s.r, s.steps) == (2, 100.0, 2.0, 3)
    assert list(s.x) == [10.0, 20.0] and list(s.vx) == [1.5, -1.0]
    for view in (s.x, s.y, s.vx, s.vy):
        assert np.shares_memory(view, s.state)
    for a in (s.state, s.x):
        with pytest.raises(ValueError):
            a[0] = 1.0
    x[0] = 99  # the caller's array is not the scene's
    assert s.x[0] == 10.0
    with pytest.raises(ValueError):
        collide.Scene(100, 2, [1, 2], [1], [0, 0], [0, 0])


def test_load_and_save_keep_the_course_s_bytes(tmp_path):
    src = os.path.join(DATA, "small", "random10.in")
    s = collide.Scene.load(src)
    assert s.n == 1000 and s.state.shape == (1000, 4)
    out = tmp_path / "again.in"
    s.save(out)
    again = collide.Scene.load(out)
    assert same_bits(again.state, s.state) and (again.L, again.r, again.steps) == (s.L, s.r, s.steps)


def test_gen_is_collide_gen(tmp_path):
    for name, extra in [("gas-1k-0.3", {"kt": 0.5, "seed": 7}), ("random-1k", {}),
                        ("rush-10k-0.9", {"steps": 5})]:
        p = tmp_path / f"{name}.in"
        args = ["gen", "--preset", name, "--out", p]
        for k, v in extra.items():
            args += [f"--{k}", v]
        cli(*args)
        s = collide.gen(name, **extra)
        mine = tmp_path / f"{name}-py.in"
        s.save(mine)
        assert mine.read_bytes() == p.read_bytes(), name
    names = collide.presets()
    assert "rush-100k-0.9" in names and all(isinstance(v, str) for v in names.values())
    assert {"rush-N-D", "random-N-D", "gas-N-ETA"} <= set(names)
    assert "0.85" in names["gas-N-ETA"]
    with pytest.raises(collide.UsageError, match="unknown preset"):
        collide.gen("nope")
    # A family's name with a value past its limit names the limit.
    with pytest.raises(collide.UsageError, match="up to 0.85"):
        collide.gen("gas-400-0.9")


# Engines and settings whose final states and every step must be the command line's bits.
RUNS = [
    ("rush", "pinned", 1, {}),
    ("rush", "pinned", 2, {}),
    ("rush", "rayon", 2, {}),
    ("rush", "reference", None, {}),
    ("rush", "pinned", 2, {"substeps": 3}),
    ("rush", "pinned", 2, {"precision": "f32"}),
    ("rush", "pinned", 2, {"strategy": "rows", "skin": "auto"}),
    ("gas", "exact", None, {}),
]


@pytest.mark.parametrize("scene,engine,threads,opts", RUNS)
def test_states_are_the_command_line_s_bits(scene, engine, threads, opts, gas, rush, tmp_path):
    path = {"gas": gas, "rush": rush}[scene]
    trace = tmp_path / "trace.npy"
    args = ["run", path, "--engine", engine, "-q", "--trace", trace]
    if threads:
        args += ["-t", threads]
    for k, v in opts.items():
        args += ["--" + k.replace("_", "-"), v]
    cli(*args)
    want = np.load(trace)
    s = collide.Scene.load(path)
    r = collide.run(s, engine=engine, threads=threads, **opts)
    assert r.state.shape == (s.n, 4) and r.state.dtype == np.float64
    assert same_bits(r.state, want[-1]), f"{engine} {opts}: final state"
    seen = 0
    for t, state in collide.steps(s, engine=engine, threads=threads, **opts):
        assert same_bits(state, want[t - 1]), f"{engine} {opts}: step {t}"
        seen += 1
    assert seen == s.steps
    # The input scene is untouched.
    assert same_bits(s.state, collide.Scene.load(path).state)


def test_observables_are_the_command_line_s(gas, tmp_path):
    csv_path = tmp_path / "obs.csv"
    cli("run", gas, "--engine", "exact", "-q", "--observe", csv_path)
    rows = list(csv.DictReader(open(csv_path)))
    r = collide.run(collide.Scene.load(gas), engine="exact", observe=True)
    obs = r.observables
    assert len(rows) == len(obs["t"]) == 12
    for name, col in obs.items():
        for row, v in zip(rows, col):
            text = row[name]
            if text == "":
                assert np.isnan(v), name
            elif name in ("t", "collisions", "wall_hits"):
                assert int(text) == v, name
            else:
                # The CSV writes each value's shortest exact digits: the same bits.
                assert np.float64(text).view(np.uint64) == np.float64(v).view(np.uint64), (name, text, v)
    import pandas as pd
    frame = collide.run(collide.Scene.load(gas), engine="exact", observe=True, as_frame=True).observables
    assert isinstance(frame, pd.DataFrame) and list(frame["Z_virial"]) == list(obs["Z_virial"])


def test_stats_and_summary_are_the_command_line_s(rush, tmp_path):
    doc = tmp_path / "stats.json"
    p = cli("run", rush, "-t", 2, "--stats", "--stats-json", doc)
    want = json.loads(doc.read_text())
    r = collide.run(collide.Scene.load(rush), threads=2, stats=True)
    assert sorted(r.stats) == sorted(want)
    assert sorted(r.stats["summary"]) == sorted(want["summary"])
    # Set by timing: the learned speeds are measured times, the places follow the pins got.
    timing = ("wall_s", "pinned_to", "pinned_places", "speeds", "team_steps", "helped_rows_mean")
    for k, v in want["summary"].items():
        if k not in timing:
            assert r.stats["summary"][k] == v, k
    assert r.stats["phases"]["move"]["busy"]["p50_us"] > 0
    # The summary is the command line's text. Lines that hold timings, or that only appear
    # when the machine was busy (the adaptive team's "team:", "rows helped:"), may differ;
    # the run's own figures may not.
    def fixed(text):
        keep = ("collide:", "per step:", "validation:", "passes per step:")
        return [line for line in text.splitlines() if line.startswith(keep)]
    assert fixed(r.summary) == fixed(p.stdout) and len(fixed(p.stdout)) == 4, p.stdout
    assert "per-phase time per step" in r.summary
    plain = collide.run(collide.Scene.load(rush), threads=2)
    assert list(plain.stats) == ["summary"]


def test_scene_arrays_are_held_to_the_course_s_format():
    ok = dict(L=100, r=2, x=[10], y=[10], vx=[0], vy=[0])
    for change, what in [({"L": 100.5}, "L must be a positive integer"),
                         ({"r": 0}, "r must be a positive integer"),
                         ({"x": [np.nan]}, "disc 0: x is NaN"),
                         ({"vy": [np.inf]}, "disc 0: vy is inf")]:
        with pytest.raises(collide.InputError, match=what):
            collide.run(collide.Scene(**{**ok, **change}))
    with pytest.raises(ValueError, match="1-D arrays of one length"):
        collide.Scene(100, 2, [[1, 2]], [[1, 2]], [[0, 0]], [[0, 0]])
    # Discs may sit outside the box (MODEL.md); nothing clamps them. This one moves to 151,
    # overlaps the right wall moving into it and turns, and is back at 150 after step 2.
    out = collide.run(collide.Scene(100, 2, [150], [10], [1], [0], steps=2))
    assert list(out.state[0]) == [150.0, 10.0, -1.0, 0.0]
    empty = collide.run(collide.Scene(100, 2, [], [], [], [], steps=3))
    assert empty.state.shape == (0, 4)
    assert list(collide.steps(collide.Scene(100, 2, [], [], [], [], steps=2))) != []


def test_help_explains_the_module():
    text = pydoc.render_doc(collide, renderer=pydoc.plaintext)
    for word in ("Scene", "run(", "steps(", "observables", "KeyboardInterrupt", "GIL"):
        assert word in text, word
    assert collide.run.__doc__ and collide.steps.__doc__ and collide.Scene.load.__doc__


def test_errors_carry_the_command_line_s_messages(tmp_path):
    bad = tmp_path / "bad.in"
    bad.write_text("2\n100\n1\n3\n0 10 10 1 1\n1 20 x 1 1\n")
    with pytest.raises(collide.InputError, match=r"bad.in:6:") as e:
        collide.Scene.load(bad)
    assert isinstance(e.value, collide.Error) and isinstance(e.value, ValueError)
    with pytest.raises(collide.IOError):
        collide.Scene.load(tmp_path / "missing.in")
    s = collide.gen("random-1k", steps=2)
    # The parser's errors in the caller's words: keywords, not flags and --help.
    with pytest.raises(ValueError, match=r"strategy='nope': one of cell, supercell") as e:
        collide.run(s, strategy="nope")
    assert "--help" not in str(e.value) and "<STRATEGY>" not in str(e.value)
    with pytest.raises(collide.UsageError, match=r"unknown keyword no_such_option=") as e:
        collide.run(s, no_such_option=3)
    assert "-- --" not in str(e.value)
    with pytest.raises(collide.UsageError, match="unknown keyword frobnicate="):
        list(collide.steps(s, frobnicate=1))
    with pytest.raises(collide.UsageError, match=r"threads must be a whole number between 1 and 1024"):
        collide.run(s, threads=0)
    with pytest.raises(collide.UsageError, match="between 1 and 1024"):
        collide.run(s, threads=2.5)
    # Steps: a whole number, at least 0, with the rule said.
    for bad in (-5, 2.7, "3", True):
        with pytest.raises(collide.UsageError, match="steps must be a whole number of steps"):
            collide.run(s, steps=bad)
    assert collide.run(s, steps=2.0).scene.steps == 2
    with pytest.raises(collide.UsageError, match="steps must be a whole number"):
        collide.Scene(10, 1, [5], [5], [0], [0], steps=-1)
    # observe is a switch: a file name would be ignored, so it is refused.
    with pytest.raises(collide.UsageError, match="observe takes True or False"):
        collide.run(s, observe="o.csv")
    # Positions and velocities are real numbers.
    for bad in ([True, False], [1 + 2j, 3j]):
        with pytest.raises(collide.UsageError, match="must hold real numbers"):
            collide.Scene(100, 1, bad, [5, 50], [0, 0], [0, 0])
    with pytest.raises(collide.UsageError, match=r"discs \d+ and \d+ overlap"):
        collide.run(s, engine="exact")
    with pytest.raises(collide.JamError, match="wall bounces"):
        collide.run(collide.Scene(10, 1, [5], [5], [1e300], [0]), engine="exact")
    with pytest.raises(collide.UsageError, match="--out is the command line's"):
        collide.run(s, out="x.txt")
    # More disc than box: gen refuses to make it, but the model takes such a file, which jams.
    with pytest.raises(collide.UsageError, match="more disc than box"):
        collide.gen(n=300, l=10, r=2, steps=2)
    rng = np.random.default_rng(1)
    x, y = rng.uniform(2, 8, 300), rng.uniform(2, 8, 300)
    vx, vy = rng.uniform(-0.5, 0.5, 300), rng.uniform(-0.5, 0.5, 300)
    jam = collide.Scene(10, 2, x, y, vx, vy, steps=2)
    with pytest.raises(collide.JamError):
        collide.run(jam, threads=1)


def test_the_gil_is_released_while_an_engine_runs():
    # Long enough (about 0.15 s on one core) that the ticks below measure the GIL, not the
    # thread's start: 60 steps once took 0.049 s and missed the floor.
    s = collide.gen("rush-10k-0.9", steps=200)
    ticks = [0]
    done = threading.Event()

    def count():
        while not done.is_set():
            ticks[0] += 1
            time.sleep(0.001)

    th = threading.Thread(target=count)
    th.start()
    t0 = time.perf_counter()
    collide.run(s, threads=1)
    took = time.perf_counter() - t0
    done.set()
    th.join()
    # A thread that sleeps 1 ms a tick gets hundreds of ticks a second when the GIL is free.
    assert took > 0.05 and ticks[0] > 20 * took, (ticks[0], took)


CHILD = r"""
import sys, threading, collide
s = collide.gen("rush-10k-0.9", steps=100000)
print("started", flush=True)
try:
    collide.%s
except KeyboardInterrupt:
    print("interrupted", threading.active_count(), flush=True)
    sys.exit(0)
sys.exit(3)
"""


@pytest.mark.parametrize("call", ["run(s, threads=2)", "steps(s, threads=2).__next__() and [x for x in collide.steps(s, threads=2)]"])
def test_ctrl_c_raises_keyboard_interrupt_within_a_step(call):
    p = subprocess.Popen([sys.executable, "-c", CHILD % call], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "started"
    time.sleep(0.5)
    t0 = time.perf_counter()
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=30)
    assert p.returncode == 0, err
    assert out.split() == ["interrupted", "1"], (out, err)  # no thread left behind
    assert time.perf_counter() - t0 < 5


def test_streaming_stops_when_the_loop_does():
    s = collide.gen("rush-10k-0.9", steps=100000)
    before = threading.active_count()
    for t, state in collide.steps(s, threads=2):
        assert state.shape == (s.n, 4)
        if t == 3:
            break
    assert threading.active_count() == before


def test_as_frame_without_pandas_names_the_extra(monkeypatch):
    import sys
    s = collide.gen("gas-1k-0.3", steps=2)
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(collide.Error, match=r"pip install './python\[frame\]'"):
        collide.run(s, observe=True, as_frame=True)
    # Without as_frame the observables are NumPy arrays, pandas or not.
    assert collide.run(s, observe=True).observables["Z_virial"].shape == (2,)


@pytest.mark.parametrize("engine", ["pinned", "exact"])
def test_a_checkpoint_continues_from_python_as_from_the_command_line(engine, gas, tmp_path):
    scene = collide.gen("gas-2000-0.5", seed=3, steps=40)
    whole = collide.run(scene, engine=engine, threads=2)
    ckpt = tmp_path / "c.ckpt"
    collide.run(scene, engine=engine, threads=2, checkpoint=str(ckpt), every=15)
    assert open(ckpt).readlines()[2].strip() == "step 30"
    # Continued under the engine that wrote it, at another thread count: the whole run's bits.
    went_on = collide.resume(ckpt, threads=3)
    assert same_bits(went_on.state, whole.state)
    assert went_on.stats["summary"]["steps"] == 10
    assert f"engine {engine}" in went_on.summary
    assert (went_on.scene.L, went_on.scene.r, went_on.scene.steps) == (scene.L, scene.r, 40)
    trace, out = tmp_path / "cli.npy", tmp_path / "cli.out"
    cli("run", ckpt, "-q", "-t", "2", "--trace", trace, "--out", out)
    assert same_bits(np.load(trace)[-1], went_on.state)
    # Scene.load names the call that continues a checkpoint; resume names what it is not.
    with pytest.raises(collide.UsageError, match=r"collide\.resume"):
        collide.Scene.load(ckpt)
    with pytest.raises(collide.UsageError, match="not a checkpoint"):
        collide.resume(out)
    with pytest.raises(collide.IOError):
        collide.resume(tmp_path / "missing.ckpt")
    with pytest.raises(collide.UsageError, match="substeps"):
        collide.resume(ckpt, substeps=4)


def test_max_error_chooses_as_the_command_line_does(gas, tmp_path):
    doc = tmp_path / "stats.json"
    p = cli("run", gas, "-t", 2, "--max-error", "20%", "--stats-json", doc)
    want = json.loads(doc.read_text())["summary"]["budget"]
    r = collide.run(collide.Scene.load(gas), threads=2, max_error="20%")
    got = r.stats["summary"]["budget"]
    # The pilot's physics and the predicted errors are the scene's; the seconds (and so the
    # choice between candidates of close cost) are this machine's at this moment.
    assert got["max_error"] == want["max_error"] == 0.2
    for k in ("eta", "collisions_per_disc_step"):
        assert got["pilot"][k] == want["pilot"][k], k
    errors = lambda b: {(c["engine"], c["substeps"]): c["predicted_error"] for c in b["candidates"]}
    assert errors(got) == errors(want)
    assert got["chosen"]["engine"] == r.stats["summary"]["engine"]
    assert r.stats["summary"]["substeps"] == got["chosen"]["substeps"]
    assert "budget 20%" in r.summary and "budget 20%" in p.stdout
    with pytest.raises(collide.UsageError, match="above 0 and below 1"):
        collide.run(collide.Scene.load(gas), max_error=2)
