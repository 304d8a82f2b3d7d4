"""What a task is: the stages as frozen dataclasses, the reward weights, and the sim-to-real
conditions a task may carry.

* :mod:`quad_mj.tasks.task`: :class:`Task`, the built-in :data:`HOVER`, :data:`PITCH` and
  :data:`GOAL3D`, the samplers, the bounds and the one observation function;
* :mod:`quad_mj.tasks.reward`: the weights of (31)-(32);
* :mod:`quad_mj.tasks.sim2real`: plant randomization, sensors, latency and wind as named options.

The names below are the public face (``quad_mj.tasks.get_task("pitch")``); the modules hold the rest.
"""

from quad_mj.tasks.reward import PAPER_WEIGHTS, RewardWeights
from quad_mj.tasks.task import (CRASH_REASONS, GOAL3D, HOVER, PITCH, TASKS, AltitudeGoal, Bounds, BoxGoal, EndReason,
                                FixedGoal, InitialStateSampler, Task, crashed, get_task, observation)

__all__ = ["Task", "get_task", "TASKS", "HOVER", "PITCH", "GOAL3D", "EndReason", "CRASH_REASONS", "crashed",
           "InitialStateSampler", "FixedGoal", "AltitudeGoal", "BoxGoal", "Bounds", "RewardWeights", "PAPER_WEIGHTS", "observation"]
