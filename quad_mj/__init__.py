"""quad_mj: the paper's physics-aware quadcopter on MuJoCo (dm_control, gymnasium, TorchRL)."""

from quad_mj.airframe import Airframe
from quad_mj.mixer import Mixer
from quad_mj.physics import BatchSimulator, QuadState, Simulator

__version__ = "0.1.0"
__all__ = ["Airframe", "Mixer", "Simulator", "BatchSimulator", "QuadState"]
