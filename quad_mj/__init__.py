"""quad_mj: the paper's physics-aware quadcopter on MuJoCo (dm_control, gymnasium, TorchRL).

>>> import quad_mj
>>> sim = quad_mj.Simulator()                      # Table I airframe
>>> env = quad_mj.make_torchrl_env("pitch", num_envs=64)
"""

from quad_mj import tasks
from quad_mj.airframe import Airframe
from quad_mj.envs import QuadEnv, QuadVectorEnv, make_torchrl_env, register_envs
from quad_mj.mixer import Mixer
from quad_mj.physics import BatchSimulator, QuadState, Simulator
from quad_mj.tasks import GOAL3D, HOVER, PITCH, Task, get_task

__version__ = "0.1.0"
__all__ = ["Airframe", "Mixer", "Simulator", "BatchSimulator", "QuadState", "Task", "get_task",
           "HOVER", "PITCH", "GOAL3D", "QuadEnv", "QuadVectorEnv", "make_torchrl_env", "tasks"]

register_envs()
