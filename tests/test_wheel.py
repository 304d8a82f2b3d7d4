"""A wheel that trains anywhere: built with ``python -m build --wheel``, installed into a fresh
venv, and run from an empty directory outside the source tree, it runs ``quad-mj demo``,
``quad-mj train`` and ``quad-mj eval`` with the configs and the MJCF it carries.

Slow (it installs the package and its pinned dependencies into a new venv): ``pytest -m wheel``,
which ``.ci/run`` runs after the default tests.
"""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.wheel


def _run(args, cwd, env, timeout=900):
    proc = subprocess.run([str(a) for a in args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{' '.join(map(str, args))}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("dist")
    _run([sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", out, ROOT], ROOT, os.environ)
    wheels = sorted(out.glob("quad_mj-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


def test_the_wheel_carries_the_configs_the_mjcf_and_both_c_libraries(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for needed in ("quad_mj/data/experiments/config.yaml", "quad_mj/data/experiments/algo/td3.yaml",
                   "quad_mj/data/experiments/profile/fast3d.yaml", "quad_mj/data/mjcf/quadcopter.xml",
                   "quad_mj/sim/rotor/rotor.c"):
        assert needed in names, needed
    assert any(n.startswith("quad_mj/sim/rotor/_rotor") and n.endswith(".so") for n in names)
    assert any(n.startswith("quad_mj/sim/kernels/_kernels") and n.endswith(".so") for n in names)
    assert not any(n.startswith(("tests/", "benchmarks/", "experiments/", "assets/")) for n in names)


def test_installed_in_a_fresh_venv_it_trains_and_evaluates_outside_the_tree(wheel, tmp_path):
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", venv], tmp_path, os.environ)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "QUAD_MJ_", "VIRTUAL_ENV"))}
    env["MUJOCO_GL"] = "disable"
    _run([venv / "bin" / "pip", "install", "--quiet", wheel], tmp_path, env, timeout=1800)
    work = tmp_path / "empty"
    work.mkdir()
    where = _run([venv / "bin" / "python", "-c", "import quad_mj; print(quad_mj.__file__)"], work, env).stdout
    assert str(venv) in where and str(ROOT) not in where, where
    quad_mj = venv / "bin" / "quad-mj"
    _run([quad_mj, "demo", "minutes=0.1", "episodes=2", "out=demo"], work, env)
    assert (work / "demo" / "eval" / "metrics.json").is_file() and list((work / "demo" / "eval").glob("*.rrd"))
    _run([quad_mj, "train", "--quiet", "algo=td3", "task=hover", "profile=fast", "train.episodes=20",
          "eval.every_episodes=10", "eval.rollouts=2", "env.num_envs=4", "out=run"], work, env)
    assert (work / "run" / "best_policy.pt").is_file()
    _run([quad_mj, "eval", "checkpoint=run", "episodes=2", "out=ev", "record=false"], work, env)
    assert (work / "ev" / "metrics.json").is_file()
    assert not (work / "experiments").exists() and not (work / "assets").exists()
