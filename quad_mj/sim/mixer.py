"""Action2RPM, eqs. (25)-(29): normalized action -> body wrench -> rotor speeds.

The mixer is one C function (``quad_mj/sim/kernels/mixer.c``, through :class:`Mixer`), batched over
any leading axes: expand and clip the action, (25)-(26), (28)-(29). The tests hold it to a
hand-written allocation matrix and an exact solve.

Action layout. The full action is ``a = (a_T, a_tau_x, a_tau_y, a_tau_z)``. A task unlocks some
of these channels (Stage 1: thrust only, ``channels=(0,)``); the agent's action holds just the
unlocked ones, in this order, and the locked ones are zero, i.e. hover thrust / zero torque.

Saturation (:data:`SATURATIONS`). ``"clamp"`` is the paper's (29): each rotor speed is clamped to
[rpm_min, rpm_max] alone, so a command beyond a rotor's range loses the torque that rotor was to
make (a full-thrust command loses all of it). ``"torque_priority"`` keeps the torques and gives up
thrust, as flight controllers desaturate their mixers (the Crazyflie firmware's power distribution
lowers every motor by the excess of the highest): the roll and pitch torques are kept whole when
some thrust lets every rotor make them (scaled down together by the largest share that does
otherwise), then the yaw torque likewise, and the thrust is the one closest to the command that
is left. A command that every rotor can make is mixed the same, to the bit, either way.

Out-of-range actions: components with |a| > 1 are clipped to [-1, 1] (a policy with a Gaussian
head may overshoot its bounds, and the paper's action space is the box). NaN or inf raises
``ValueError``: a non-finite action is a bug upstream, and silently flying it would hide it.
"""

from __future__ import annotations

import ctypes
import dataclasses
from typing import Callable, Sequence

import numpy as np

from quad_mj.sim.airframe import Airframe
from quad_mj.sim.kernels import LIB, Pointers, pointer

CHANNEL_NAMES = ("thrust", "tau_x", "tau_y", "tau_z")
SATURATIONS = ("clamp", "torque_priority")
"""What the mixer gives up when a rotor cannot make its command: ``clamp`` (the paper's (29), each
rotor clamped alone) or ``torque_priority`` (thrust before torques; the module docstring)."""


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


class _MixArgs(ctypes.Structure):
    """``QuadMixer`` of mixer.c, field for field."""

    _fields_ = [("n", ctypes.c_int64), ("num_channels", ctypes.c_int64), ("channels", ctypes.c_int64 * 4),
                ("hover_thrust", ctypes.c_double), ("alpha_thrust", ctypes.c_double),
                ("tau_scale", ctypes.c_double * 3), ("pinv", ctypes.c_double * 16),
                ("rpm_min", ctypes.c_double), ("rpm_max", ctypes.c_double),
                ("torque_priority", ctypes.c_int64), ("action", ctypes.c_void_p), ("full_action", ctypes.c_void_p), ("rpm", ctypes.c_void_p)]


_mix = LIB.quad_mj_mix
_mix.argtypes = [ctypes.POINTER(_MixArgs)]
_mix.restype = ctypes.c_int64


def _refuse_non_finite(flat_index: int, shape: tuple, name: str) -> None:
    index = np.unravel_index(int(flat_index), shape)
    raise ValueError(f"{name} contains NaN or inf at index {tuple(int(i) for i in index)}; "
                     "check the policy output (the plant was not stepped)")


@dataclasses.dataclass(frozen=True)
class Mixer:
    """Action2RPM for one airframe and one set of unlocked channels.

    ``tau_scale`` is the (x, y, z) torque of a full-scale action [N m] of (26); ``alpha_thrust``
    is alpha_T of (25); ``saturation`` one of :data:`SATURATIONS`.
    """

    airframe: Airframe = dataclasses.field(default_factory=Airframe)
    channels: tuple[int, ...] = (0, 1, 2, 3)
    alpha_thrust: float = 0.2
    tau_scale: tuple[float, float, float] = (0.0, 0.001, 0.0)
    saturation: str = "clamp"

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
        if self.saturation not in SATURATIONS:
            raise ValueError(f"Mixer.saturation must be one of {', '.join(SATURATIONS)}, got {self.saturation!r}")
        if self.saturation == "torque_priority" and not np.all(np.asarray(self.airframe.allocation_pinv)[:, 0] > 0):
            raise ValueError("Mixer.saturation='torque_priority' needs every rotor to lift (a positive thrust "
                             f"column of the allocation's pseudo-inverse); airframe {self.airframe!r} has not")
        object.__setattr__(self, "_args", self._kernel_args(channels))
        object.__setattr__(self, "_full_args", self._kernel_args((0, 1, 2, 3)))
        object.__setattr__(self, "_pointers", Pointers())

    def _kernel_args(self, channels: tuple[int, ...]) -> _MixArgs:
        af = self.airframe
        return _MixArgs(num_channels=len(channels),
                        channels=(ctypes.c_int64 * 4)(*channels, *[0] * (4 - len(channels))),
                        hover_thrust=af.hover_thrust, alpha_thrust=self.alpha_thrust,
                        tau_scale=(ctypes.c_double * 3)(*self.tau_scale),
                        pinv=(ctypes.c_double * 16)(*np.ascontiguousarray(af.allocation_pinv).ravel()),
                        rpm_min=af.rpm_min, rpm_max=af.rpm_max,
                        torque_priority=int(self.saturation == "torque_priority"))

    def __reduce__(self):   # the kernel arguments are rebuilt, not pickled
        return (Mixer, (self.airframe, self.channels, self.alpha_thrust, self.tau_scale, self.saturation))

    @property
    def num_channels(self) -> int:
        return len(self.channels)

    def command(self, action, full_action: np.ndarray | None = None, rpm: np.ndarray | None = None,
                name: str = "action", _args: _MixArgs | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(..., k) action of the unlocked channels -> (full action clipped to [-1, 1], rotor
        speeds [RPM]), each (..., 4); written into ``full_action`` and ``rpm`` when given (C
        contiguous float64). A NaN or inf raises ValueError naming its index; nothing is written.
        One mixer must not be called from two threads at once."""
        a = self._args if _args is None else _args
        k = int(a.num_channels)
        action = np.asarray(action, dtype=np.float64)
        if action.ndim == 0 or action.shape[-1] != k:
            raise ValueError(f"{name} must have {k} entries in its last axis (one per "
                             f"unlocked channel), got shape {action.shape}")
        action = np.ascontiguousarray(action)
        shape = action.shape[:-1] + (4,)
        full_action = np.empty(shape) if full_action is None else full_action
        rpm = np.empty(shape) if rpm is None else rpm
        address = self._pointers
        a.n, a.action, a.full_action, a.rpm = action.size // k, address(action), address(full_action), address(rpm)
        bad = _mix(ctypes.byref(a))
        if bad >= 0:
            _refuse_non_finite(bad, action.shape, name)
        return full_action, rpm

    def bound(self, action: np.ndarray, full_action: np.ndarray, rpm: np.ndarray) -> Callable[[], None]:
        """:meth:`command` on buffers fixed once: ``action`` (n, k), ``full_action`` and ``rpm``
        (n, 4), C-contiguous float64, their addresses set here and not looked up again (a batched
        env mixes from the same three buffers at every decision). The function it returns writes
        ``full_action`` and ``rpm`` from what ``action`` holds then, or raises as :meth:`command`
        does for a NaN or inf, writing nothing."""
        k = len(self.channels)
        n = action.shape[0] if action.ndim == 2 else -1
        for name, x, width in (("action", action, k), ("full_action", full_action, 4), ("rpm", rpm, 4)):
            if x.dtype != np.float64 or not x.flags.c_contiguous or x.shape != (n, width):
                raise ValueError(f"Mixer.bound: {name} must be a C-contiguous float64 ({n}, {width}) array, "
                                 f"got {x.dtype} {x.shape}")
        args = self._kernel_args(self.channels)
        args.n, args.action, args.full_action, args.rpm = n, pointer(action), pointer(full_action), pointer(rpm)
        ref = ctypes.byref(args)

        def mix() -> None:
            bad = _mix(ref)
            if bad >= 0:
                _refuse_non_finite(bad, action.shape, "action")
        mix.buffers = (action, full_action, rpm, args)     # kept alive while the function is
        return mix

    def rpm_from_full_action(self, full_action: np.ndarray) -> np.ndarray:
        """(..., 4) full action -> (..., 4) commanded rotor speeds [RPM], (25)-(29)."""
        return self.command(full_action, _args=self._full_args)[1]

    def __call__(self, action) -> np.ndarray:
        """(..., k) action of the unlocked channels -> (..., 4) commanded rotor speeds [RPM]."""
        return self.command(action)[1]
