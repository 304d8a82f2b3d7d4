"""The paper's shaped reward (31)-(32) as a pure, batched function that returns its terms."""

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


def position_distance(position_error: np.ndarray) -> np.ndarray:
    """d_t = ||p_t - p*||_2, term by term."""
    e = position_error
    return np.sqrt(e[..., 0] * e[..., 0] + e[..., 1] * e[..., 1] + e[..., 2] * e[..., 2])


def distance_term(distance: np.ndarray, weights: RewardWeights = PAPER_WEIGHTS) -> np.ndarray:
    """r_d of (31): w_d e^(-beta d) for d <= d_th, -2 d beyond."""
    return np.where(distance <= weights.d_th, weights.w_d * np.exp(-weights.beta * distance),
                    -weights.far_slope * distance)


def shaped_reward(position_error: np.ndarray, euler: np.ndarray, body_velocity: np.ndarray,
                  body_rates: np.ndarray, weights: RewardWeights = PAPER_WEIGHTS
                  ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Reward (32) and its terms, batched over leading axes.

    r = r_d(d) - sum_k kappa_k |eta_k| - lambda_v |v_b|^2 - lambda_w (P^2 + Q^2 + rho^2 R^2) + b_live

    Returns ``(total, terms)``, with ``terms`` = distance, attitude, velocity, rate, living (each
    with its sign, so that they add up to the total).
    """
    # Written out term by term (no BLAS reductions), so that one drone and a row of a batch
    # give the same bits.
    distance = position_distance(position_error)
    p, q, r = body_rates[..., 0], body_rates[..., 1], body_rates[..., 2]
    k = weights.kappa
    u, v, w = body_velocity[..., 0], body_velocity[..., 1], body_velocity[..., 2]
    terms = {
        "distance": distance_term(distance, weights),
        "attitude": -(k[0] * np.abs(euler[..., 0]) + k[1] * np.abs(euler[..., 1])
                      + k[2] * np.abs(euler[..., 2])),
        "velocity": -weights.lambda_v * (u * u + v * v + w * w),
        "rate": -weights.lambda_w * (p * p + q * q + weights.rho**2 * r * r),
        "living": np.full(distance.shape, weights.b_live),
    }
    total = terms["distance"] + terms["attitude"] + terms["velocity"] + terms["rate"] + terms["living"]
    return total, terms
