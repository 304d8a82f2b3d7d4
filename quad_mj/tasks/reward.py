"""The weights of the paper's shaped reward (31)-(32).

The reward itself is computed with the rest of a decision's per-period bookkeeping in C, in
``shaped_reward`` of ``quad_mj/envs/periods.c`` (:class:`quad_mj.envs.periods.PeriodKernel`):

    r = r_d(d) - sum_k kappa_k |eta_k| - lambda_v |v_b|^2 - lambda_w (P^2 + Q^2 + rho^2 R^2) + b_live,
    r_d(d) = w_d e^(-beta d) for d <= d_th, -2 d beyond                                  (31), (32)

with d the distance to the goal, eta the Z-Y-X Euler angles, v_b the body velocity and (P, Q, R)
the body rates. Every term is reported separately (``info["reward/<term>"]``), in the order of
:data:`TERM_NAMES`. Its numpy reference, which the tests hold it to, is ``tests/task_oracle.py``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

TERM_NAMES = ("distance", "attitude", "velocity", "rate", "living")


@dataclasses.dataclass(frozen=True)
class RewardWeights:
    """Weights of (31)-(32); the defaults are the paper's (Sec. V-C)."""

    w_d: float = 30.0
    """Peak of the exponential distance well inside d_th."""
    beta: float = 3.0
    """Decay rate of the well [1/m]."""
    d_th: float = 0.5
    """Radius at which the well switches to the linear penalty -2 d [m]."""
    kappa: tuple[float, float, float] = (2 * 180 / math.pi,) * 3
    """Attitude penalty gains (kappa_phi, kappa_theta, kappa_psi) [1/rad]."""
    lambda_v: float = 0.01
    """Body-velocity penalty [s^2/m^2]."""
    lambda_w: float = 0.003
    """Body-rate penalty [s^2/rad^2]."""
    rho: float = 0.2
    """Relative weight of the yaw rate R in the rate penalty."""
    b_live: float = 1.0
    """Living bonus per step."""
    far_slope: float = 2.0
    """Slope of the linear penalty outside d_th (the paper's -2 d)."""

    def __post_init__(self) -> None:
        kappa = tuple(float(k) for k in self.kappa)
        if len(kappa) != 3:
            raise ValueError(f"RewardWeights.kappa must have three entries, got {self.kappa!r}")
        object.__setattr__(self, "kappa", kappa)
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not np.all(np.isfinite(value)):
                raise ValueError(f"RewardWeights.{f.name} must be finite, got {value!r}")
        if self.d_th < 0:
            raise ValueError(f"RewardWeights.d_th must be >= 0, got {self.d_th!r}")


PAPER_WEIGHTS = RewardWeights()
