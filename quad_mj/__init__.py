"""quad_mj: the paper's physics-aware quadcopter on MuJoCo (dm_control, gymnasium, TorchRL).

>>> import quad_mj
>>> sim = quad_mj.Simulator()                      # Table I airframe
>>> env = quad_mj.make_torchrl_env("pitch", num_envs=64)

The package is split by layer, each importing only the ones below it (docs/architecture.md):
:mod:`quad_mj.sim` (the plant), :mod:`quad_mj.tasks` (what a task is), :mod:`quad_mj.envs` (the
shared decision core and its gymnasium, TorchRL and dm_control front ends), :mod:`quad_mj.eval`
(rollouts, suites, metrics, the baseline controller), :mod:`quad_mj.rl` (training), and on top
:mod:`quad_mj.viz`, :mod:`quad_mj.deploy` and :mod:`quad_mj.cli`.
"""

from quad_mj import _moved

_moved.install()

from quad_mj import tasks  # noqa: E402
from quad_mj.envs import QuadEnv, QuadVectorEnv, make_torchrl_env, register_envs  # noqa: E402
from quad_mj.sim.airframe import Airframe  # noqa: E402
from quad_mj.sim.mixer import Mixer  # noqa: E402
from quad_mj.sim.physics import BatchSimulator, QuadState, Simulator  # noqa: E402
from quad_mj.tasks import GOAL3D, HOVER, PITCH, Task, get_task  # noqa: E402

__version__ = "0.2.0"
__all__ = ["Airframe", "Mixer", "Simulator", "BatchSimulator", "QuadState", "Task", "get_task",
           "HOVER", "PITCH", "GOAL3D", "QuadEnv", "QuadVectorEnv", "make_torchrl_env", "tasks", "suite"]


def __getattr__(name: str):
    if name == "suite":                    # dm_control is imported only when asked for
        import importlib
        return importlib.import_module("quad_mj.suite")
    why = _moved.message(f"quad_mj.{name}")
    if why is not None:
        raise AttributeError(why)
    raise AttributeError(f"module 'quad_mj' has no attribute {name!r}")


register_envs()
