"""Types of collide's Rust half. The package `collide` wraps these; call them through it.

A scene crosses as (L, r, steps, state), state an (N, 4) float64 array of x, y, vx, vy in id
order; `args` are `collide run` (or `collide gen`) arguments.
"""

from typing import Dict, Iterator, List, Optional, Tuple

import numpy as np
import numpy.typing as npt

__version__: str

State = npt.NDArray[np.float64]
Parts = Tuple[float, float, int, State]

def load(path: str) -> Parts:
    """A scene file in the course's format; raises collide.InputError or collide.IOError."""

def save(path: str, l: float, r: float, steps: int, state: State) -> None:
    """The scene in the course's format, written whole or not at all."""

def generate(args: List[str]) -> Parts:
    """The scene `collide gen ARGS...` would write."""

def presets() -> List[Tuple[str, str]]:
    """The presets of `collide gen --list`: (name, what it is)."""

def run(
    l: float, r: float, steps: int, state: State, args: List[str]
) -> Tuple[State, Optional[Dict[str, npt.NDArray[np.float64]]], str, str]:
    """The run `collide run ARGS...` makes of the scene: (final state, observables or None,
    statistics as JSON text, the summary's text)."""

def resume(
    path: str, args: List[str]
) -> Tuple[float, float, int, Tuple[State, Optional[Dict[str, npt.NDArray[np.float64]]], str, str]]:
    """The run `collide run CHECKPOINT ARGS...` makes: (L, r, steps, and what `run` returns)."""

class Stream(Iterator[Tuple[int, State]]):
    """Each step's (t, state) of a run on a thread of its own, one step ahead at most."""

    def __init__(
        self, l: float, r: float, steps: int, state: State, args: List[str]
    ) -> None: ...
    def __iter__(self) -> "Stream": ...
    def __next__(self) -> Tuple[int, State]: ...
    def close(self) -> None:
        """End the run now (it stops at its next step) and wait for its thread."""
