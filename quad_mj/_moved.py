"""Import paths of quad_mj 0.1 that moved in 0.2, and the error that says where to.

The package is split by layer (docs/architecture.md). An old path such as
``import quad_mj.physics`` or ``quad_mj.physics.Simulator`` raises an ``ImportError`` (or
``AttributeError``) that names the new module, instead of a bare "no module named".
"""

from __future__ import annotations

import importlib.abc
import sys

MOVED = {
    "quad_mj.airframe": "quad_mj.sim.airframe",
    "quad_mj.model": "quad_mj.sim.model",
    "quad_mj.physics": "quad_mj.sim.physics",
    "quad_mj.mixer": "quad_mj.sim.mixer",
    "quad_mj.rotor": "quad_mj.sim.rotor",
    "quad_mj.kernels": "quad_mj.sim.kernels",
    "quad_mj.reward": "quad_mj.tasks.reward",
    "quad_mj.sim2real": "quad_mj.tasks.sim2real",
    "quad_mj.rollouts": "quad_mj.eval.rollouts",
    "quad_mj.evaluation": "quad_mj.eval.evaluation",
    "quad_mj.metrics": "quad_mj.eval.metrics",
    "quad_mj.control": "quad_mj.eval.control",
    "quad_mj.export": "quad_mj.deploy.export",
    "quad_mj.overrides": "quad_mj.cli.args",
    "quad_mj.demo": "quad_mj.cli.demo",
    "quad_mj.viz.recording": "quad_mj.eval.recording",
}
"""Old module -> its module in this version."""

REMOVED = {
    "quad_mj.bench": "the speed benchmarks live in the source tree's benchmarks/bench.py; run `quad-mj bench` "
                     "from a checkout",
    "quad_mj.rl.reference": "the hand-written reference learners are test and benchmark baselines: "
                            "benchmarks/reference_learners.py in the source tree",
    "quad_mj.validation": "the open-loop comparison with an independent ODE is a test oracle: tests/validation.py",
    "quad_mj.reference_ode": "the independent ODE of (12)-(30) is a test oracle: tests/reference_ode.py",
}
"""Old module -> where what it held went (no longer part of the installed package)."""


def message(name: str) -> str | None:
    """Why ``name`` cannot be imported and what to import instead, or None if it never moved."""
    for old, new in MOVED.items():
        if name == old or name.startswith(old + "."):
            return (f"{name} moved in quad_mj 0.2 to {new + name[len(old):]}: "
                    f"write `import {new + name[len(old):]}` (docs/architecture.md lists the layers)")
    if name in REMOVED:
        return f"{name} was removed from the package in quad_mj 0.2: {REMOVED[name]}"
    return None


class MovedModule(ModuleNotFoundError):
    """An old import path of quad_mj: the message names the new one."""


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        if fullname.startswith("quad_mj."):
            why = message(fullname)
            if why is not None:
                raise MovedModule(why, name=fullname)
        return None


def install() -> None:
    """Put the finder first on ``sys.meta_path``, once: an old path gets its message even where a
    stale file of 0.1 is still on disk (an upgrade over an old install)."""
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder())
