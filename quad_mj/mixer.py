"""Action2RPM, eqs. (25)-(29): normalized action -> body wrench -> rotor speeds.

All functions are pure numpy and batched over any leading axes; none loops over drones.

Action layout. The full action is ``a = (a_T, a_tau_x, a_tau_y, a_tau_z)``. A task unlocks some
of these channels (Stage 1: thrust only, ``channels=(0,)``); the agent's action holds just the
unlocked ones, in this order, and the locked ones are zero, i.e. hover thrust / zero torque.

Out-of-range actions: components with |a| > 1 are clipped to [-1, 1] (a policy with a Gaussian
head may overshoot its bounds, and the paper's action space is the box). NaN or inf raises
``ValueError``: a non-finite action is a bug upstream, and silently flying it would hide it.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from quad_mj.airframe import Airframe

CHANNEL_NAMES = ("thrust", "tau_x", "tau_y", "tau_z")


def check_action(action: np.ndarray, num_channels: int, name: str = "action") -> np.ndarray:
    """Validate an action array: last axis has ``num_channels`` entries, all finite."""
    action = np.asarray(action, dtype=np.float64)
    if action.ndim == 0 or action.shape[-1] != num_channels:
        raise ValueError(
            f"{name} must have {num_channels} entries in its last axis (one per unlocked channel), "
            f"got shape {action.shape}")
    if not np.all(np.isfinite(action)):
        bad = np.argwhere(~np.isfinite(action))
        raise ValueError(f"{name} contains NaN or inf at index {tuple(bad[0])}; "
                         "check the policy output (the plant was not stepped)")
    return action


def expand_action(action: np.ndarray, channels: Sequence[int]) -> np.ndarray:
    """Place the unlocked channels of ``action`` into a full 4-channel action (locked = 0)."""
    full = np.zeros(action.shape[:-1] + (4,))
    full[..., list(channels)] = action
    return full


def action_to_wrench(full_action: np.ndarray, hover_thrust: float, alpha_thrust: float,
                     tau_scale: np.ndarray) -> np.ndarray:
    """Eqs. (25)-(26): (T, tau_x, tau_y, tau_z) from a full action clipped to [-1, 1].

    T = T_hover (1 + alpha_T a_1), tau = diag(tau_scale) (a_2, a_3, a_4).
    """
    a = np.clip(full_action, -1.0, 1.0)
    wrench = np.empty_like(a)
    wrench[..., 0] = hover_thrust * (1.0 + alpha_thrust * a[..., 0])
    wrench[..., 1:] = a[..., 1:] * tau_scale
    return wrench


def wrench_to_rpm(wrench: np.ndarray, allocation_pinv: np.ndarray, rpm_min: float,
                  rpm_max: float) -> np.ndarray:
    """Eqs. (28)-(29): w^2 = M^+ u, w = sqrt(max(w^2, 0)) clamped to [rpm_min, rpm_max]."""
    # Written out rather than ``wrench @ allocation_pinv.T``: a BLAS product may round
    # differently with the batch size, and one drone must match a row of a batch to the bit.
    p = allocation_pinv
    w_squared = (wrench[..., 0:1] * p[:, 0] + wrench[..., 1:2] * p[:, 1]
                 + wrench[..., 2:3] * p[:, 2] + wrench[..., 3:4] * p[:, 3])
    return np.clip(np.sqrt(np.maximum(w_squared, 0.0)), rpm_min, rpm_max)


@dataclasses.dataclass(frozen=True)
class Mixer:
    """Action2RPM for one airframe and one set of unlocked channels.

    ``tau_scale`` is the (x, y, z) torque of a full-scale action [N m] of (26); ``alpha_thrust``
    is alpha_T of (25).
    """

    airframe: Airframe = dataclasses.field(default_factory=Airframe)
    channels: tuple[int, ...] = (0, 1, 2, 3)
    alpha_thrust: float = 0.2
    tau_scale: tuple[float, float, float] = (0.0, 0.001, 0.0)

    def __post_init__(self) -> None:
        channels = tuple(int(c) for c in self.channels)
        if not channels or sorted(set(channels)) != list(channels) or not set(channels) <= {0, 1, 2, 3}:
            raise ValueError(f"Mixer.channels must be increasing, distinct indices in 0..3 "
                             f"({CHANNEL_NAMES}), got {self.channels!r}")
        object.__setattr__(self, "channels", channels)
        tau = tuple(float(t) for t in self.tau_scale)
        if len(tau) != 3 or not all(np.isfinite(tau)) or min(tau) < 0:
            raise ValueError(f"Mixer.tau_scale must be three non-negative numbers, got {self.tau_scale!r}")
        object.__setattr__(self, "tau_scale", tau)
        if not (np.isfinite(self.alpha_thrust) and 0 <= self.alpha_thrust <= 1):
            raise ValueError(f"Mixer.alpha_thrust must be in [0, 1], got {self.alpha_thrust!r}")
        object.__setattr__(self, "_pinv", self.airframe.allocation_pinv)
        object.__setattr__(self, "_tau", np.array(tau))

    @property
    def num_channels(self) -> int:
        return len(self.channels)

    def full_action(self, action) -> np.ndarray:
        """Validated (..., k) action -> (..., 4) full action, unclipped."""
        return expand_action(check_action(action, self.num_channels), self.channels)

    def wrench(self, full_action: np.ndarray) -> np.ndarray:
        return action_to_wrench(full_action, self.airframe.hover_thrust, self.alpha_thrust, self._tau)

    def rpm_from_full_action(self, full_action: np.ndarray) -> np.ndarray:
        return wrench_to_rpm(self.wrench(full_action), self._pinv, self.airframe.rpm_min,
                             self.airframe.rpm_max)

    def __call__(self, action) -> np.ndarray:
        """(..., k) action of the unlocked channels -> (..., 4) commanded rotor speeds [RPM]."""
        return self.rpm_from_full_action(self.full_action(action))
