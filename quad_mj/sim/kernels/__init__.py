"""The env's hot-path kernels in C: Action2RPM (``mixer.c``) and a decision's per-period
bookkeeping (``periods.c``). ``pip install -e .`` compiles them (setup.py) into one plain shared
library with no MuJoCo dependency, loaded here with ctypes; :mod:`quad_mj.sim.mixer` and
:mod:`quad_mj.envs.periods` wrap them. Their numpy references are the test oracles
(tests/test_mixer.py, tests/task_oracle.py).
"""

from __future__ import annotations

import ctypes
import importlib.machinery
from pathlib import Path

import numpy as np


def _load() -> ctypes.CDLL:
    here = Path(__file__).resolve().parent
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = here / f"_kernels{suffix}"
        if path.is_file():
            return ctypes.CDLL(str(path))
    raise ImportError(f"quad_mj's C kernels are not built (no _kernels*.so in {here}); run "
                      "`pip install -e .` in the quad_mj source tree (a C compiler such as gcc is needed)")


LIB = _load()


def pointer(array) -> int:
    """The address of a numpy array's data (for a ctypes ``c_void_p`` field)."""
    return array.__array_interface__["data"][0]


class Pointers:
    """:func:`pointer` for the arrays a kernel is handed again and again (its callers' own
    buffers): ``__array_interface__`` builds a dict per call, about a tenth of a single drone's
    step. An entry holds its array, so that array's id cannot pass to another while cached."""

    def __init__(self, size: int = 8):
        self._cache: dict[int, tuple[np.ndarray, int]] = {}
        self._size = size

    def __call__(self, array: np.ndarray) -> int:
        hit = self._cache.get(id(array))
        if hit is not None and hit[0] is array:
            return hit[1]
        if len(self._cache) >= self._size:
            self._cache.clear()
        address = pointer(array)
        self._cache[id(array)] = (array, address)
        return address
