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

from quad_mj.cli.args import Option, Spec

ENV = "QUAD_MJ_BENCHMARKS"
SECTIONS = "env,single,learner,training"

SPEC = Spec(
    "bench", "Env, learner and training speed, each rate a ratio to a baseline measured round-robin in the "
             "same run: the batched env against mujoco.rollout, single envs against a bare gymnasium MujocoEnv, "
             "each learner against a hand-written PyTorch update, training runs against raw stepping.",
    options=(
        Option("sections", "which sections to run, comma-separated", default=SECTIONS),
        Option("min_s", "seconds per timed block", default=0.5, kind=float, minimum=0.01),
        Option("repeats", "timed blocks per row (the median is reported)", default=5, kind=int, minimum=1),
        Option("sizes", "env section: drones per batch, comma-separated", default="32,128,1024"),
        Option("repeat", "env section: control periods per decision", default=10, kind=int, minimum=1),
        Option("threads", "env section: MuJoCo threads, comma-separated", default="1,2"),
        Option("training_s", "training section: seconds per training run", default=30.0, kind=float, minimum=1.0),
        Option("out", "also write the table (markdown) to this file"),
        Option("json", "also write the rows as a results file (docs/results/speed.json's format)"),
        Option("machine", "json: the machine and what else ran on it (default: cores, CPU, versions)"),
    ),
    description="It needs the benchmarks/ folder of a source checkout (the baselines are not installed).",
    examples=("quad-mj bench", "quad-mj bench sections=learner repeats=3 out=learner.md",
              "quad-mj bench json=docs/results/speed.json machine='2-core x86_64, nothing else running'"),
)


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
