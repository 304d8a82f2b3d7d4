"""``quad-mj bench``: the speed table, each rate a ratio to a baseline run in the same process.

The measurements and their baselines (the hand-written reference learners among them) are test
and benchmark code, kept in the source tree's ``benchmarks/`` rather than in the installed
package; this command runs ``benchmarks/bench.py`` of the checkout it finds: ``QUAD_MJ_BENCHMARKS``,
else ``benchmarks/`` beside the package's source directory, else ``./benchmarks``.
"""

from __future__ import annotations

import importlib
import os
import sys
from pathlib import Path

ENV = "QUAD_MJ_BENCHMARKS"


def benchmarks_dir() -> Path:
    """The ``benchmarks/`` folder of a quad_mj checkout, or FileNotFoundError saying how to get one."""
    candidates = [Path(os.environ[ENV])] if os.environ.get(ENV) else []
    candidates += [Path(__file__).resolve().parents[2] / "benchmarks", Path.cwd() / "benchmarks"]
    for path in candidates:
        if (path / "bench.py").is_file() and (path / "reference_learners.py").is_file():
            return path
    raise FileNotFoundError(
        "quad-mj bench needs the benchmarks/ folder of a quad_mj source checkout (its baselines are not part "
        f"of the installed package); run it from the checkout, or set {ENV}=/path/to/quad_mj/benchmarks")


def main(args: list[str]) -> int:
    folder = str(benchmarks_dir())
    if folder not in sys.path:
        sys.path.insert(0, folder)
    return importlib.import_module("bench").main(args)
