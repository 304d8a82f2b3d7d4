"""The env's hot-path kernels in C: Action2RPM (``mixer.c``) and a decision's per-period
bookkeeping (``periods.c``). ``pip install -e .`` compiles them (setup.py) into one plain shared
library with no MuJoCo dependency, loaded here with ctypes; :mod:`quad_mj.mixer` and
:mod:`quad_mj.envs.periods` wrap them. Their numpy references are the test oracles
(tests/test_mixer.py, tests/task_oracle.py).
"""

from __future__ import annotations

import ctypes
import importlib.machinery
from pathlib import Path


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
