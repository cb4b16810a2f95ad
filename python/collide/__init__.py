"""collide: elastic hard discs in a square box, from Python.

The simulator's engines (the pinned worker team, its rayon twin, the serial reference and the
exact event-driven engine) behind NumPy arrays, with the same bits as the command line: this
module calls the same library, with the same option parser.

    import collide
    scene = collide.gen("gas-10k-0.5", kt=1.0, seed=1, steps=20)
    result = collide.run(scene, engine="exact", observe=True)
    result.state                        # (N, 4) float64: x, y, vx, vy in id order
    result.observables["Z_virial"]      # one value per step
    for t, state in collide.steps(scene, threads=2):   # each step, without a file
        ...

Scenes are immutable: `run` and `steps` start from a copy and return new states.
`run(scene, checkpoint="c.ckpt")` saves where a run stopped (at its end, or at Ctrl-C);
`collide.resume("c.ckpt")` continues it to the scene's last step, as `collide run c.ckpt`
does, to the same bits.
`Scene.x`, `.y`, `.vx`, `.vy` and `.state` are read-only views of one (N, 4) array.

Options of `collide run` are keyword arguments under their long names, dashes as
underscores (`strategy="rows"`, `substeps=4`, `precision="f32"`, `skin="auto"`,
`check=True`, `stats=True`, `observe=True`, ...); `collide run --help` explains each. A bad
option raises `UsageError`, a `ValueError`, with the command line's message.

Errors are `collide.Error` subclasses with the command line's messages: `InputError` (a bad
file, naming its line), `UsageError` (bad options or a scene an engine refuses),
`JamError` (a step that did not converge), `ValidationError` (`check=True` found a
violation), `IOError`. Ctrl-C raises `KeyboardInterrupt` within a step and leaves no thread
behind. The GIL is released while an engine runs.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from typing import Any, Dict, Iterator, Optional, Tuple

import numpy as np

from . import _collide

__version__ = _collide.__version__

__all__ = [
    "Scene", "Result", "gen", "run", "resume", "steps", "presets",
    "Error", "InputError", "UsageError", "JamError", "ValidationError", "IOError",
]


class Error(Exception):
    """Every error collide raises; the message is the command line's."""


class InputError(Error, ValueError):
    """Malformed input: a file (the message names it, the line and what is wrong), or a
    Scene's arrays (the disc and the column)."""


class UsageError(Error, ValueError):
    """A bad option, or a scene an engine refuses (the exact engine names an overlapping pair)."""


class JamError(Error):
    """A step whose resolution did not converge (a jammed pile), or an exact run stuck in time."""


class ValidationError(Error):
    """`check=True`: a step broke one of MODEL.md's rules."""


class IOError(Error, OSError):  # noqa: A001 - collide's I/O error, an OSError too
    """A file could not be read or written."""


def _keyword_message(msg: str) -> str:
    """The command line's parser speaks of flags ('--strategy <STRATEGY>', "try '--help'"); a
    Python caller passed keywords, so say it in those."""
    m = re.search(r"unexpected argument '--([\w-]+)'", msg)
    if m:
        near = re.search(r"a similar argument exists: '--([\w-]+)'", msg)
        hint = f"; did you mean {near.group(1).replace('-', '_')}=?" if near else ""
        return (f"unknown keyword {m.group(1).replace('-', '_')}={hint} (the keywords are "
                f"`collide run --help`'s long options, with _ for -)")
    m = re.search(r"invalid value '([^']*)' for '--([\w-]+)(?: <\w+>)?'(?::\s*(.*))?", msg)
    if m:
        rest = m.group(3) or ""
        values = re.search(r"\[possible values: ([^\]]*)\]", msg)
        if values:
            rest = (rest + "; " if rest else "") + "one of " + values.group(1)
        return f"{m.group(2).replace('-', '_')}={m.group(1)!r}: {rest or 'not a value it takes'}"
    return msg


def _py(call, *args):
    """Call the extension, with the command line's parser errors said as keywords."""
    try:
        return call(*args)
    except UsageError as e:
        said = _keyword_message(str(e))
        if said == str(e):
            raise
        raise UsageError(said) from None


def _steps(v, what: str = "steps") -> int:
    """A step count as the command line takes it: a whole number, at least 0."""
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
        if isinstance(v, (float, np.floating)) and float(v).is_integer() and v >= 0:
            return int(v)
        raise UsageError(f"{what} must be a whole number of steps, at least 0, not {v!r}")
    if v < 0:
        raise UsageError(f"{what} must be a whole number of steps, at least 0, not {v}")
    return int(v)


def _threads(v) -> Optional[int]:
    """A thread count as `-t` takes it: None (every CPU), or a whole number in 1..1024."""
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= 1024:
        raise UsageError(f"threads must be a whole number between 1 and 1024 (or None: every "
                         f"CPU), not {v!r}")
    return int(v)


def _column(c, name: str) -> np.ndarray:
    """A column of positions or velocities as float64; numbers only (a bool or complex array
    would pass NumPy's cast and mean nothing)."""
    a = np.asarray(c)
    if a.dtype.kind not in "fiu":
        raise UsageError(f"{name} must hold real numbers (a float or integer array), not "
                         f"{a.dtype} values")
    return a.astype(np.float64, copy=False)


def _state(x, y, vx, vy) -> np.ndarray:
    cols = [_column(c, n) for c, n in zip((x, y, vx, vy), ("x", "y", "vx", "vy"))]
    shapes = {c.shape for c in cols}
    if len(shapes) != 1 or len(cols[0].shape) != 1:
        raise ValueError(f"x, y, vx and vy must be 1-D arrays of one length, not {sorted(shapes)}")
    state = np.empty((cols[0].shape[0], 4), dtype=np.float64)
    for k, c in enumerate(cols):
        state[:, k] = c
    return state


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


class Scene:
    """N discs of radius r in the box [0, L] x [0, L], with a step count.

    Scene(L, r, x, y, vx, vy, steps=1): positions and velocities (per step) as arrays of
    any float dtype, copied once into the scene's own (N, 4) float64 state (a scene never
    changes; its arrays are read-only views of that state).
    """

    __slots__ = ("L", "r", "steps", "_state")

    def __init__(self, L: float, r: float, x, y, vx, vy, steps: int = 1):
        self._init(float(L), float(r), _steps(steps), _state(x, y, vx, vy))

    def _init(self, L: float, r: float, steps: int, state: np.ndarray) -> None:
        self.L, self.r, self.steps = L, r, _steps(steps)
        self._state = _frozen(np.ascontiguousarray(state, dtype=np.float64))

    @classmethod
    def _of(cls, L: float, r: float, steps: int, state: np.ndarray) -> "Scene":
        s = cls.__new__(cls)
        s._init(L, r, steps, state)
        return s

    @classmethod
    def load(cls, path) -> "Scene":
        """A scene file in the course's format (`N`, `L`, `r`, `S`, then `id x y vx vy` lines)."""
        return cls._of(*_collide.load(os.fspath(path)))

    def save(self, path) -> None:
        """Write the scene in the course's format (whole, or not at all)."""
        _collide.save(os.fspath(path), self.L, self.r, self.steps, self._state)

    def with_steps(self, steps: int) -> "Scene":
        """The same discs with another step count (no copy of the state)."""
        s = Scene.__new__(Scene)
        s.L, s.r, s.steps, s._state = self.L, self.r, _steps(steps), self._state
        return s

    @property
    def n(self) -> int:
        """Number of discs."""
        return self._state.shape[0]

    @property
    def state(self) -> np.ndarray:
        """(N, 4) float64: x, y, vx, vy of each disc in id order (read-only)."""
        return self._state

    @property
    def x(self) -> np.ndarray:
        """x of each disc (a read-only view of `state`)."""
        return self._state[:, 0]

    @property
    def y(self) -> np.ndarray:
        """y of each disc (a read-only view of `state`)."""
        return self._state[:, 1]

    @property
    def vx(self) -> np.ndarray:
        """x velocity of each disc, per step (a read-only view of `state`)."""
        return self._state[:, 2]

    @property
    def vy(self) -> np.ndarray:
        """y velocity of each disc, per step (a read-only view of `state`)."""
        return self._state[:, 3]

    @property
    def density(self) -> float:
        """N pi r^2 / L^2."""
        return self.n * np.pi * self.r**2 / self.L**2

    def __len__(self) -> int:
        return self.n

    def __repr__(self) -> str:
        return f"Scene(N={self.n}, L={self.L:g}, r={self.r:g}, steps={self.steps}, density={self.density:.3f})"


def presets() -> Dict[str, str]:
    """The presets of `collide gen --list`: name -> what it is, the families last (rush-N-D,
    random-N-D and gas-N-ETA: a pattern, with the N and densities each takes, such as
    "gas-10k-0.5")."""
    return dict(_collide.presets())


def _options(options: Dict[str, Any]) -> list:
    args = []
    for k, v in options.items():
        if v is None or v is False:
            continue
        flag = "--" + k.replace("_", "-")
        if v is True:
            args.append(flag)
        elif isinstance(v, (list, tuple)):
            args += [flag, ",".join(str(x) for x in v)]
        else:
            args += [flag, str(v)]
    return args


def gen(name: Optional[str] = None, **options) -> Scene:
    """The scene `collide gen --preset NAME ...` makes: any preset of `presets()` or family
    member (rush-N-D, random-N-D, gas-N-ETA), with `collide gen`'s options as keywords
    (`kt`, `seed`, `steps`, `n`, `speeds`, `l`, `r`, `density`, `vmin`, `vmax`)."""
    args = (["--preset", name] if name else []) + _options(options)
    return Scene._of(*_py(_collide.generate, args))


@dataclass
class Result:
    """What a run gives back."""

    #: The final state, (N, 4) float64 in id order (read-only).
    state: np.ndarray
    #: The observables of every step (`observe=True`): column name -> array, the columns of
    #: the command line's `--observe` CSV; a pandas DataFrame with `as_frame=True`; None
    #: without `observe`.
    observables: Any
    #: The summary's figures (`stats["summary"]`) and, with `stats=True`, the phase
    #: percentiles: the document `--stats-json` writes.
    stats: Dict[str, Any]
    #: The text the command line prints.
    summary: str
    #: The final state as a scene (the input's frame and step count).
    scene: Scene = field(repr=False)


def _run_args(engine: Optional[str], threads: Optional[int], options: Dict[str, Any]) -> list:
    opts = dict(options)
    observe = opts.pop("observe", False)
    if not isinstance(observe, (bool, np.bool_)):
        raise UsageError(
            f"observe takes True or False, not {observe!r}: the observables come back in "
            "Result.observables (the command line's --observe CSV; "
            "pandas: run(..., as_frame=True).observables.to_csv(path))")
    threads = _threads(threads)
    args = (["--engine", engine] if engine is not None else []) + \
        (["--threads", str(threads)] if threads is not None else [])
    if observe:
        # The command line's --observe names a file; here the values come back instead.
        args += ["--observe", "-"]
    return args + _options(opts)


def run(scene: Scene, steps: Optional[int] = None, engine: Optional[str] = None,
        threads: Optional[int] = None, as_frame: bool = False, **options) -> Result:
    """Run `scene` for `steps` steps (default: the scene's) with `engine` (pinned, the
    default, rayon, reference or exact) on `threads` workers (default: every CPU), and
    `collide run`'s other options as keywords. The scene is not changed. Returns a `Result`;
    with `as_frame=True` its observables are a pandas DataFrame. With `max_error=0.03` (or
    "3%") the error budget chooses the engine and sub-steps (within `engine` if one is
    named), as `collide run --max-error` does: `Result.stats["summary"]["budget"]` says what
    it chose and why."""
    if steps is not None:
        scene = scene.with_steps(steps)
    ran = _py(_collide.run, scene.L, scene.r, scene.steps, scene.state,
              _run_args(engine, threads, options))
    return _result(scene.L, scene.r, scene.steps, ran, as_frame)


def resume(path, engine: Optional[str] = None, threads: Optional[int] = None,
           as_frame: bool = False, **options) -> Result:
    """Continue the checkpoint at `path` (written by `run(..., checkpoint=path)` or by
    `collide run --checkpoint`) where it stopped, to its scene's last step: what
    `collide run CHECKPOINT` does, to the same bits. It goes on under the engine that wrote
    it unless `engine` names another; `threads` and the other keywords are `run`'s. Returns
    a `Result` as `run` does."""
    L, r, steps, ran = _py(_collide.resume, os.fspath(path), _run_args(engine, threads, options))
    return _result(L, r, steps, ran, as_frame)


def _result(L: float, r: float, steps: int, ran, as_frame: bool) -> Result:
    state, obs, stats, summary = ran
    if obs is not None:
        # t is a whole step number; the counts stay float64, NaN where an engine did not count.
        obs["t"] = obs["t"].astype(np.int64)
        obs = {k: _frozen(v) for k, v in obs.items()}
        if as_frame:
            try:
                import pandas as pd
            except ImportError as e:
                raise Error(
                    "as_frame=True needs pandas, the 'frame' extra: "
                    "pip install './python[frame]' (or pip install pandas); "
                    "without it the observables are a dict of NumPy arrays"
                ) from e
            obs = pd.DataFrame(obs)
    final = Scene._of(L, r, steps, state)
    return Result(state=final.state, observables=obs, stats=json.loads(stats),
                  summary=summary, scene=final)


def steps(scene: Scene, steps: Optional[int] = None, engine: str = "pinned",
          threads: Optional[int] = None, **options) -> Iterator[Tuple[int, np.ndarray]]:
    """Each step's (t, state) of a run, t = 1..S, state an (N, 4) float64 array, without
    writing a file. The run goes on a thread of its own, one step ahead at most, so memory
    stays O(N) whatever the step count; leaving the loop early ends the run."""
    if steps is not None:
        scene = scene.with_steps(steps)
    if options.get("observe"):
        raise UsageError("observe=True is for run(); steps() yields the states")
    stream = _py(_collide.Stream, scene.L, scene.r, scene.steps, scene.state,
                 _run_args(engine, threads, options))
    try:
        for t, state in stream:
            yield t, _frozen(state)
    finally:
        stream.close()
