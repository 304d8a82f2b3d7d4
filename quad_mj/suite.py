"""The dm_control suite of the quadcopter domain, as ``from dm_control import suite`` reads:

>>> from quad_mj import suite
>>> env = suite.load("quadcopter", "pitch", task_kwargs={"random": 0})

The domain itself is :mod:`quad_mj.envs.dm_control_env`; this module is its public name.
"""

from quad_mj.envs.dm_control_env import ALL_TASKS, DOMAINS, SUITE, Physics, QuadTask, load

__all__ = ["load", "ALL_TASKS", "DOMAINS", "SUITE", "Physics", "QuadTask"]
