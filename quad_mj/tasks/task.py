"""Tasks as data: the paper's two curriculum stages and a full-3D stage beyond it.

A :class:`Task` bundles everything a front end needs: unlocked action channels and their
scales (the mixer), the initial-state and goal samplers, the bounds, the reward weights, the
goal ball and dwell time, the horizon and control period. The observation function here is the
only one, and the reward and episode end of a task are computed once, by the periods kernel
(:mod:`quad_mj.envs.periods`) from these numbers; the dm_control task, the gymnasium envs and the
batched TorchRL env all call them.

Define a new task without editing the package::

    import dataclasses, quad_mj
    far = dataclasses.replace(quad_mj.tasks.PITCH, name="pitch_far",
                              goal=quad_mj.tasks.FixedGoal((2.0, 0.0, 1.0)))
    env = quad_mj.make_torchrl_env(far, num_envs=64)
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import math

import numpy as np

from quad_mj.sim.airframe import Airframe
from quad_mj.sim.mixer import SATURATIONS, Mixer
from quad_mj.sim.model import CONTROL_PERIOD
from quad_mj.sim.physics import euler_zyx
from quad_mj.tasks.layout import Layout
from quad_mj.tasks.reward import PAPER_WEIGHTS, RewardWeights
from quad_mj.tasks.sim2real import NOMINAL, Sim2Real

OBSERVATION_LAYOUT = Layout(
    ("position_error", 3), ("euler", 3), ("body_velocity", 3), ("body_rates", 3),
    ("previous_action", 4),
)
"""The paper's observation (Sec. V-A / VI-C); every task's observation starts with it."""
ROTOR_OBSERVATION = ("rotor_speed", 4)
"""The field ``Task.rotor_speed_observation`` appends."""
ERROR_INTEGRAL_OBSERVATION = ("error_integral", 3)
"""The field ``Task.error_integral`` appends, after the action history."""


@functools.lru_cache(maxsize=None)
def observation_layout_for(rotor_speed: bool = False, action_history: int = 0, error_integral: bool = False) -> Layout:
    """The observation's layout: :data:`OBSERVATION_LAYOUT`, then the rotor speeds, the
    ``action_history`` earlier full actions (a field of shape (action_history, 4), most recent
    first) and the position-error integral, where on (:attr:`Task.observation_layout`)."""
    return Layout(*OBSERVATION_LAYOUT.fields, *((ROTOR_OBSERVATION,) if rotor_speed else ()),
                  *((("action_history", (action_history, 4)),) if action_history else ()),
                  *((ERROR_INTEGRAL_OBSERVATION,) if error_integral else ()))


class EndReason(enum.IntEnum):
    """Why an episode ended (``info["end_reason"]``)."""

    RUNNING = 0
    SUCCESS = 1          # dwelt in the goal ball: truncated (not terminal for bootstrapping)
    OUT_OF_BOUNDS = 2    # position error, tilt or rate out of bounds: terminal
    NON_FINITE = 3       # the state diverged (NaN/inf): terminal
    TIME_LIMIT = 4       # horizon reached: truncated


CRASH_REASONS = frozenset({EndReason.OUT_OF_BOUNDS, EndReason.NON_FINITE})
"""The end reasons that are crashes: the terminal ones. The one definition of "crashed" in the
package (:func:`crashed`); the periods kernel's ``terminated`` flag (periods.c) is the same set."""

_CRASH_CODES = tuple(sorted(int(r) for r in CRASH_REASONS))


def crashed(reason):
    """Whether the end reason ``reason`` (an :class:`EndReason` or its int) is a crash: a bool;
    for an array of reasons, a bool array of its shape."""
    if isinstance(reason, (int, np.integer)):
        return int(reason) in _CRASH_CODES
    reason = np.asarray(reason)
    out = np.zeros(reason.shape, bool)
    for code in _CRASH_CODES:
        out |= reason == code
    return bool(out) if out.ndim == 0 else out


# ---- samplers ---------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class InitialStateSampler:
    """Independent per-axis draws of the initial state; each field is (x, y, z).

    ``distribution='normal'``: position ~ N(mean, std^2), truncated at ``clip`` standard
    deviations; ``'uniform'``: position ~ U(mean - std, mean + std). Euler angles, body rates
    and inertial velocities are drawn the same way around zero. Draws use a fixed order
    (position, euler, rates, velocity) from the generator given, one drone at a time.

    Two wider starts, drawn after those twelve numbers (so a sampler without them draws the
    same stream), as L2F's initial-state sampler draws them (docs/crazyflie.md):

    * ``rotation_max`` [rad] > 0: the attitude is a rotation by an angle uniform in
      [0, rotation_max] about a uniformly drawn axis (instead of the Euler draw, so
      ``euler_std`` must then be zero);
    * ``rotor_speed`` (low, high): each rotor spins, and is commanded, at a speed uniform in
      [low, high] x the airframe's hover speed (None: at hover). L2F's motor states of
      [0, 0.5] are 0.22-0.67 of a Crazyflie's hover speed.
    """

    position_mean: tuple[float, float, float] = (0.0, 0.0, 0.0)
    position_std: tuple[float, float, float] = (1.0, 0.0, 1.0)
    euler_std: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rate_std: tuple[float, float, float] = (0.0, 0.0, 0.0)
    velocity_std: tuple[float, float, float] = (0.0, 0.0, 0.0)
    distribution: str = "normal"
    clip: float = 2.5
    rotation_max: float = 0.0
    rotor_speed: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if self.distribution not in ("normal", "uniform"):
            raise ValueError(f"InitialStateSampler.distribution must be 'normal' or 'uniform', "
                             f"got {self.distribution!r}")
        for name in ("position_mean", "position_std", "euler_std", "rate_std", "velocity_std"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise ValueError(f"InitialStateSampler.{name} must be three finite numbers")
            if name != "position_mean" and np.any(value < 0):
                raise ValueError(f"InitialStateSampler.{name} must be >= 0")
        if not (isinstance(self.rotation_max, (int, float)) and 0.0 <= self.rotation_max <= math.pi):
            raise ValueError(f"InitialStateSampler.rotation_max is the largest start rotation [rad], in "
                             f"[0, pi] (0: the Euler draw), got {self.rotation_max!r}")
        if self.rotation_max > 0 and any(self.euler_std):
            raise ValueError("InitialStateSampler.rotation_max replaces the Euler draw: set euler_std to "
                             f"(0, 0, 0), got {tuple(self.euler_std)}")
        if self.rotor_speed is not None:
            speed = np.asarray(self.rotor_speed, dtype=float)
            if speed.shape != (2,) or not np.all(np.isfinite(speed)) or not 0.0 <= speed[0] <= speed[1]:
                raise ValueError(f"InitialStateSampler.rotor_speed is (low, high) of the hover speed with "
                                 f"0 <= low <= high (or None: at hover), got {self.rotor_speed!r}")

    def sample(self, rng: np.random.Generator, hover_rpm: float | None = None) -> dict[str, np.ndarray]:
        """One start: position, euler, body_rates, velocity, and ``rotor_rpm`` when
        :attr:`rotor_speed` is set (which needs the airframe's ``hover_rpm``)."""
        # One draw of 12 numbers is the same stream as four draws of 3 in the fixed order.
        spread = self._spread
        if self.distribution == "uniform":
            draw = rng.uniform(-1.0, 1.0, (4, 3)) * spread
        else:
            draw = np.clip(rng.standard_normal((4, 3)), -self.clip, self.clip) * spread
        start = {"position": self._position_mean + draw[0], "euler": draw[1], "body_rates": draw[2],
                 "velocity": draw[3]}
        if self.rotation_max > 0:
            axis = rng.standard_normal(3)
            axis /= max(float(np.linalg.norm(axis)), 1e-12)
            angle = rng.uniform(0.0, self.rotation_max)
            quat = np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])
            start["euler"] = euler_zyx(quat)
        if self.rotor_speed is not None:
            if hover_rpm is None:
                raise ValueError("InitialStateSampler.rotor_speed draws speeds in units of the hover speed: "
                                 "sample(rng, hover_rpm=airframe.hover_rpm)")
            start["rotor_rpm"] = rng.uniform(self.rotor_speed[0], self.rotor_speed[1], 4) * float(hover_rpm)
        return start

    @functools.cached_property
    def _spread(self) -> np.ndarray:
        return np.array([self.position_std, self.euler_std, self.rate_std, self.velocity_std], dtype=float)

    @functools.cached_property
    def _position_mean(self) -> np.ndarray:
        return np.asarray(self.position_mean, dtype=float)


@dataclasses.dataclass(frozen=True)
class FixedGoal:
    """The same goal every episode [m]."""

    position: tuple[float, float, float] = (1.0, 0.0, 1.0)

    def sample(self, rng: np.random.Generator, start: np.ndarray) -> np.ndarray:
        return np.asarray(self.position, dtype=float).copy()


@dataclasses.dataclass(frozen=True)
class AltitudeGoal:
    """Stage 1: the goal altitude above the start's (X, Y): thrust alone cannot move X or Y."""

    altitude: float = 1.0

    def sample(self, rng: np.random.Generator, start: np.ndarray) -> np.ndarray:
        return np.array([start[0], start[1], self.altitude])


@dataclasses.dataclass(frozen=True)
class BoxGoal:
    """A goal uniform in the box centre +- half_size [m]."""

    center: tuple[float, float, float] = (0.0, 0.0, 1.0)
    half_size: tuple[float, float, float] = (2.0, 2.0, 2.0)

    def sample(self, rng: np.random.Generator, start: np.ndarray) -> np.ndarray:
        return self._center + rng.uniform(-1.0, 1.0, 3) * self._half_size

    @functools.cached_property
    def _center(self) -> np.ndarray:
        return np.asarray(self.center, dtype=float)

    @functools.cached_property
    def _half_size(self) -> np.ndarray:
        return np.asarray(self.half_size, dtype=float)


@dataclasses.dataclass(frozen=True)
class Bounds:
    """Out of bounds (terminal) when any limit is exceeded."""

    max_position_error: float = 5.0
    """Distance from the goal [m]."""
    max_tilt: float = 1.0
    """|roll| or |pitch| [rad]."""
    max_rate: float = 10.0
    """Any |P|, |Q|, |R| [rad/s]."""


# ---- the task ---------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Task:
    """A quadcopter task: every number a front end needs, and nothing else."""

    name: str
    channels: tuple[int, ...]
    """Unlocked channels of (a_T, a_tau_x, a_tau_y, a_tau_z); the action holds only these."""
    tau_scale: tuple[float, float, float]
    """Full-scale torque of (26) per axis [N m]."""
    initial_state: InitialStateSampler
    goal: FixedGoal | AltitudeGoal | BoxGoal
    alpha_thrust: float = 0.2
    bounds: Bounds = Bounds()
    reward_weights: RewardWeights = PAPER_WEIGHTS
    horizon: float = 10.0
    """Episode time limit [s] (truncation)."""
    control_period: float = CONTROL_PERIOD
    """Ts [s] (:data:`quad_mj.sim.model.CONTROL_PERIOD`)."""
    goal_radius: float = 0.10
    """Radius of the goal ball [m]."""
    dwell_time: float = 1.0
    """Time to stay in the goal ball for success [s]; ``math.inf`` disables success endings."""
    crash_penalty: float = 0.0
    """Reward added on the step that ends out of bounds or diverged. 0 is the paper's reward;
    a negative value is the named variant ``crash_penalty`` (docs/tasks.md explains why the
    paper's reward, negative far from the goal, can make an early crash the best return)."""
    rotor_speed_observation: bool = False
    """Append the realized rotor speeds, (w - w_hover) / w_hover, to the observation."""
    position_error_clip: float = math.inf
    """The observed position error is scaled down to at most this norm [m] (the reward and
    episode end still use the true one). ``inf`` is the paper's observation; a finite value is
    the named observation variant ``position_error_clip``: a goal farther away looks like one
    at this distance in the same direction, so what a policy learns near goals carries to far
    ones."""
    action_repeat: int = 1
    """Control periods each action is held for: the agent decides every ``action_repeat * Ts``
    while the mixer, motor lag, reward and episode end still run every Ts. 1 is the paper (a
    new action every 5 ms); an env step with k > 1 returns the sum of the k rewards (so an
    episode's undiscounted return is unchanged) and stops at the control period that ends the
    episode. docs/tasks.md explains why this helps learning at 200 Hz."""
    action_history: int = 0
    """Observation option: append the ``action_history`` full actions before the previous one
    (L2F observes 16-32); 0 is the paper's observation."""
    error_integral: float = 0.0
    """Observation option: append the integral of the observed position error over the episode
    [m s], each axis clipped to +-``error_integral`` (anti-windup); 0 is off. It is the memory a
    memoryless policy lacks to remove a steady offset."""
    error_integral_radius: float = math.inf
    """Anti-windup of the error integral by conditional integration: the integral grows only
    while the observed position error is within this norm [m] and holds its value outside it,
    so a far goal's approach does not wind it up; inf (the default) integrates always."""
    mixer_saturation: str = "clamp"
    """What Action2RPM gives up when a rotor cannot make its command
    (:data:`quad_mj.sim.mixer.SATURATIONS`): ``clamp``, the paper's (29), each rotor clamped
    alone; ``torque_priority``, thrust before torques, as flight controllers desaturate."""
    sim2real: Sim2Real = NOMINAL
    """Randomized plant, noisy and late sensors, action latency, motor noise, wind
    (:mod:`quad_mj.tasks.sim2real`); the default is the paper's exact plant."""
    description: str = ""

    def __post_init__(self) -> None:
        if self.mixer_saturation not in SATURATIONS:
            raise ValueError(f"Task.mixer_saturation must be one of {', '.join(SATURATIONS)}, "
                             f"got {self.mixer_saturation!r}")
        Mixer(channels=self.channels, tau_scale=self.tau_scale, alpha_thrust=self.alpha_thrust)
        if not (self.horizon > 0 and math.isfinite(self.horizon)):
            raise ValueError(f"Task.horizon must be a positive number of seconds, got {self.horizon!r}")
        if abs(self.control_period - CONTROL_PERIOD) > 1e-12:
            raise ValueError(f"Task.control_period must be the paper's Ts = {CONTROL_PERIOD} s "
                             "(the physics step is built around it)")
        if self.goal_radius <= 0 or self.dwell_time < 0:
            raise ValueError("Task.goal_radius must be > 0 and Task.dwell_time >= 0")
        if isinstance(self.action_repeat, bool) or int(self.action_repeat) != self.action_repeat \
                or self.action_repeat < 1:
            raise ValueError(f"Task.action_repeat must be an integer >= 1 (1 = a new action every "
                             f"Ts, the paper), got {self.action_repeat!r}")
        object.__setattr__(self, "action_repeat", int(self.action_repeat))
        if isinstance(self.action_history, bool) or int(self.action_history) != self.action_history \
                or not 0 <= self.action_history <= 64:
            raise ValueError(f"Task.action_history must be a whole number of actions in [0, 64], "
                             f"got {self.action_history!r}")
        object.__setattr__(self, "action_history", int(self.action_history))
        if not (math.isfinite(self.error_integral) and self.error_integral >= 0):
            raise ValueError(f"Task.error_integral is the integral's clip [m s], >= 0 (0: off), "
                             f"got {self.error_integral!r}")
        if not self.error_integral_radius > 0:
            raise ValueError(f"Task.error_integral_radius is the error norm [m] within which the error integral "
                             f"grows, > 0 (inf: always), got {self.error_integral_radius!r}")
        if not isinstance(self.sim2real, Sim2Real):
            raise ValueError(f"Task.sim2real must be a quad_mj.tasks.sim2real.Sim2Real, got {type(self.sim2real).__name__}")
        if not self.position_error_clip > 0:
            raise ValueError(f"Task.position_error_clip must be > 0 [m] (inf = no clipping, the paper), "
                             f"got {self.position_error_clip!r}")

    @property
    def action_dim(self) -> int:
        return len(self.channels)

    @property
    def observation_layout(self) -> Layout:
        """The fields of the observation, in order (:func:`observation_layout_for`; iterating it
        gives (name, size) of each part)."""
        return observation_layout_for(self.rotor_speed_observation, self.action_history, bool(self.error_integral))

    @property
    def observation_dim(self) -> int:
        return self.observation_layout.size

    @property
    def max_steps(self) -> int:
        return int(round(self.horizon / self.control_period))

    @property
    def dwell_steps(self) -> int:
        return int(round(self.dwell_time / self.control_period)) if math.isfinite(self.dwell_time) else -1

    def mixer(self, airframe: Airframe | None = None) -> Mixer:
        return Mixer(airframe or Airframe(), self.channels, self.alpha_thrust, self.tau_scale, self.mixer_saturation)

    def with_options(self, **changes) -> "Task":
        """``dataclasses.replace`` under a friendlier name (unknown fields raise TypeError)."""
        return dataclasses.replace(self, **changes)

    def for_airframe(self, airframe: Airframe) -> "Task":
        """The task scaled to another airframe: each full-scale torque of (26) the same share of
        the airframe's largest torque about that axis (:meth:`Airframe.max_body_torques`) as it is
        of Table I's, so that a full-scale action asks as much of either airframe (thrust is
        relative to hover already; positions, bounds and goals stay in metres; the sim-to-real
        conditions scale in :meth:`quad_mj.tasks.sim2real.Sim2Real.for_airframe`)."""
        ratio = airframe.max_body_torques() / Airframe().max_body_torques()
        return self.with_options(tau_scale=tuple(float(t) for t in np.asarray(self.tau_scale) * ratio))


HOVER = Task(
    name="hover",
    channels=(0,),
    tau_scale=(0.0, 0.0, 0.0),
    initial_state=InitialStateSampler(position_mean=(0.0, 0.0, 0.0), position_std=(1.0, 0.0, 1.0)),
    goal=AltitudeGoal(1.0),
    description="Stage 1: thrust only; climb or descend to 1 m above the start X (X, Z ~ N(0, 1)).",
)

PITCH = Task(
    name="pitch",
    channels=(0, 2),
    tau_scale=(0.0, 0.001, 0.0),
    initial_state=InitialStateSampler(position_mean=(0.0, 0.0, 0.0), position_std=(1.0, 0.0, 1.0)),
    goal=FixedGoal((1.0, 0.0, 1.0)),
    description="Stage 2: thrust + pitch torque (0.001 N m); fly to (1, 0, 1) m from X, Z ~ N(0, 1).",
)

GOAL3D = Task(
    name="goal3d",
    channels=(0, 1, 2, 3),
    tau_scale=(0.05, 0.05, 0.01),
    initial_state=InitialStateSampler(
        position_mean=(0.0, 0.0, 1.0), position_std=(1.0, 1.0, 1.0), euler_std=(0.1, 0.1, 0.1),
        rate_std=(0.2, 0.2, 0.2), distribution="uniform"),
    goal=BoxGoal((0.0, 0.0, 1.0), (2.0, 2.0, 2.0)),
    bounds=Bounds(max_position_error=8.0, max_tilt=1.2, max_rate=12.0),
    description="Stage 3 (beyond the paper): all four channels; random goals in a +-2 m box, "
                "random start in a +-1 m box, small random attitude and rates.",
)

TASKS = {t.name: t for t in (HOVER, PITCH, GOAL3D)}


def get_task(task: str | Task) -> Task:
    if isinstance(task, Task):
        return task
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; known tasks: {sorted(TASKS)} "
                         "(or pass a quad_mj.tasks.Task)")
    return TASKS[task]


# ---- observation, reward, episode end (batched; the only implementations) ----------------------

def clip_norm(vectors: np.ndarray, max_norm: float) -> np.ndarray:
    """``vectors`` (..., 3) scaled down to at most ``max_norm``, directions kept. The norm is
    written out term by term (no BLAS reduction), so one drone and a row of a batch clip to the
    same bits."""
    if not math.isfinite(max_norm):
        return vectors
    v = vectors
    norm = np.sqrt(v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1] + v[..., 2] * v[..., 2])[..., None]
    return vectors * np.minimum(1.0, max_norm / np.maximum(norm, 1e-300))


def observation(position_error: np.ndarray, euler: np.ndarray, body_velocity: np.ndarray,
                body_rates: np.ndarray, previous_action: np.ndarray,
                rotor_speed: np.ndarray | None = None, hover_rpm: float = 1.0,
                position_error_clip: float = math.inf, action_history: np.ndarray | None = None,
                error_integral: np.ndarray | None = None) -> np.ndarray:
    """The observation of Sec. V-A / VI-C, float32, (N, d): position error (clipped to
    ``position_error_clip`` in norm, the variant of that name), Euler angles, body velocity, body
    rates, the previous full action; then, when given, the rotor speeds as ``w / w_hover - 1``,
    the earlier actions (N, H, 4) and the position-error integral (N, 3), in the order of
    :attr:`Task.observation_layout` (:func:`observation_layout_for`): the one writer of the
    observation."""
    n = previous_action.shape[:-1]
    parts = [clip_norm(position_error, position_error_clip), euler, body_velocity, body_rates, previous_action]
    if rotor_speed is not None:
        parts.append(rotor_speed / hover_rpm - 1.0)
    history = 0
    if action_history is not None:
        parts.append(action_history.reshape(n + (-1,)))
        history = action_history.shape[-2]
    if error_integral is not None:
        parts.append(error_integral)
    # The parts in the layout's order (observation_layout_for lists them so); one concatenate into
    # float32 is the per-decision hot path of every single-drone front end, so no per-field checks.
    layout = observation_layout_for(rotor_speed is not None, history, error_integral is not None)
    return np.concatenate(parts, axis=-1, out=np.empty(n + (layout.size,), np.float32), casting="same_kind")


def shift_action_history(history: np.ndarray, previous: np.ndarray) -> None:
    """One decision's move of the action history (n, h, 4), in place: every entry one older, the
    full action before this decision's (``previous``, (n, 4)) in front. The env core, the L2F
    crosscheck and the firmware controller's reference keep the memory this one way."""
    history[:, 1:] = history[:, :-1]
    history[:, 0] = previous


def integrate_error(integral: np.ndarray, position_error: np.ndarray, dt: float, clip: float,
                    radius: float = math.inf) -> np.ndarray:
    """One decision's step of the observed position-error integral (N, 3) [m s]: ``integral +
    position_error dt``, each axis clipped to +-``clip``; rows whose error norm exceeds ``radius``
    keep their integral (conditional integration, the anti-windup of :attr:`Task.error_integral_radius`)."""
    grown = np.clip(integral + position_error * dt, -clip, clip)
    if math.isfinite(radius):
        far = np.einsum("ij,ij->i", position_error, position_error) > radius * radius
        grown[far] = integral[far]
    return grown
