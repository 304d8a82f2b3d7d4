"""The per-period bookkeeping of a decision (``quad_mj/sim/kernels/periods.c``), called through ctypes.

:class:`PeriodKernel` runs the task's reward (31)-(32), goal dwell, bounds, non-finite checks
and episode ends over the (N, k) states one :meth:`~quad_mj.sim.physics.BatchSimulator.advance`
returns, in one C call for all drones and periods. Every front end books its decisions here:
the batched core (:class:`~quad_mj.envs.core.QuadTaskCore`), hence the gymnasium and TorchRL
envs, and the dm_control task. The numpy reference it is tested against is
``tests/task_oracle.py``.
"""

from __future__ import annotations

import ctypes
import dataclasses
import math

import numpy as np

from quad_mj.sim.kernels import LIB, pointer
from quad_mj.sim.physics import Periods
from quad_mj.tasks.reward import TERM_NAMES
from quad_mj.tasks.task import Task

PERIOD_TERMS = TERM_NAMES + ("crash",)
"""The reward terms the kernel sums: those of (32), with their signs, and the crash penalty."""

_d, _i64, _p = ctypes.c_double, ctypes.c_int64, ctypes.c_void_p


class _Args(ctypes.Structure):
    """``QuadPeriods`` of periods.c, field for field."""

    _fields_ = [("n", _i64), ("k", _i64), ("nq", _i64), ("nv", _i64),
                ("w_d", _d), ("beta", _d), ("d_th", _d), ("kappa", _d * 3), ("lambda_v", _d),
                ("lambda_w", _d), ("rho", _d), ("b_live", _d), ("far_slope", _d), ("crash_penalty", _d),
                ("goal_radius", _d), ("dwell_steps", _i64), ("max_steps", _i64),
                ("max_position_error", _d), ("max_tilt", _d), ("max_rate", _d),
                ("na", _i64), ("period", _d), ("qpos", _p), ("qvel", _p), ("act", _p), ("time", _p),
                ("start_time", _p), ("goal", _p), ("steps_in_goal", _p), ("step_count", _p),
                ("kinematics", _p), ("reward", _p), ("terms", _p), ("terminated", _p), ("truncated", _p),
                ("reason", _p), ("distance", _p), ("last_period", _p), ("steps_in_goal_out", _p),
                ("period_reward", _p), ("period_terms", _p), ("period_reason", _p),
                ("period_terminated", _p), ("period_kinematics", _p)]


_periods = LIB.quad_mj_periods
_periods.argtypes = [ctypes.POINTER(_Args)]
_periods.restype = None
_kinematics = LIB.quad_mj_kinematics
_kinematics.argtypes = [ctypes.c_int64, _p, _p, ctypes.c_int64, _p, ctypes.c_int64, _p, _p]
_kinematics.restype = None


def kinematics_now(qpos: np.ndarray, qvel: np.ndarray, goal: np.ndarray,
                   rows: np.ndarray | None = None) -> np.ndarray:
    """(n, 12) position error, Z-Y-X Euler angles (12), body velocity (22)-(23) and body rates of
    drones ``rows`` (all by default), from their (N, nq) qpos, (N, nv) qvel and (N, 3) goal rows:
    the kernel's own arithmetic, so what a reset shows is computed as a decision books it. The
    rows of qpos and qvel may be strided (MuJoCo's batch views); their entries must be
    contiguous."""
    for name, x in (("qpos", qpos), ("qvel", qvel)):
        if x.dtype != np.float64 or x.ndim != 2 or x.strides[1] != 8 or x.strides[0] % 8:
            raise ValueError(f"kinematics_now: {name} must be an (N, m) float64 array with contiguous rows")
    goal = np.ascontiguousarray(goal, dtype=np.float64)
    if rows is None:
        n, rows_ptr = qpos.shape[0], None
    else:
        rows = np.ascontiguousarray(rows, dtype=np.int64)
        if rows.size and (rows.min() < 0 or rows.max() >= qpos.shape[0]):
            raise IndexError(f"kinematics_now: rows must be in [0, {qpos.shape[0]})")
        n, rows_ptr = rows.size, pointer(rows)
    out = np.empty((n, 12))
    _kinematics(n, rows_ptr, pointer(qpos), qpos.strides[0] // 8, pointer(qvel), qvel.strides[0] // 8,
                pointer(goal), pointer(out))
    return out


@dataclasses.dataclass
class DecisionOutcome:
    """What one decision came to, per drone (reward, terms, ends, end kinematics); (N, k) arrays
    only when asked for per period.

    The arrays are the kernel's buffers, overwritten by its next call."""

    kinematics: np.ndarray        # (N, 12) error, euler, body velocity, rates at the counted end period
    reward: np.ndarray            # (N,) summed over the counted periods
    terms: np.ndarray             # (N, len(PERIOD_TERMS)) likewise
    terminated: np.ndarray        # (N,) bool
    truncated: np.ndarray         # (N,) bool
    reason: np.ndarray            # (N,) EndReason values
    distance: np.ndarray          # (N,)
    last_period: np.ndarray       # (N,) index of the counted end period
    steps_in_goal: np.ndarray     # (N,) dwell count after the decision's last period
    period_reward: np.ndarray | None = None       # (N, k)
    period_terms: np.ndarray | None = None        # (N, k, len(PERIOD_TERMS))
    period_reason: np.ndarray | None = None       # (N, k)
    period_terminated: np.ndarray | None = None   # (N, k) bool
    period_kinematics: np.ndarray | None = None   # (N, k, 12), when asked for

    @property
    def position_error(self) -> np.ndarray:
        return self.kinematics[:, 0:3]

    @property
    def euler(self) -> np.ndarray:
        return self.kinematics[:, 3:6]

    @property
    def body_velocity(self) -> np.ndarray:
        return self.kinematics[:, 6:9]

    @property
    def body_rates(self) -> np.ndarray:
        return self.kinematics[:, 9:12]


class PeriodKernel:
    """The bookkeeping of ``task`` for ``num_envs`` drones; see periods.c for what it computes.
    ``time_limit=False``: no episode ends at the task's horizon (a front end that keeps its own
    time limit)."""

    def __init__(self, task: Task, num_envs: int, time_limit: bool = True):
        self.task, self.n = task, int(num_envs)
        w, b = task.reward_weights, task.bounds
        self._args = _Args(n=self.n, w_d=w.w_d, beta=w.beta, d_th=w.d_th, kappa=(_d * 3)(*w.kappa),
                           lambda_v=w.lambda_v, lambda_w=w.lambda_w, rho=w.rho, b_live=w.b_live,
                           far_slope=w.far_slope, crash_penalty=task.crash_penalty,
                           goal_radius=task.goal_radius, dwell_steps=task.dwell_steps,
                           max_steps=task.max_steps if time_limit and math.isfinite(task.horizon) else 0,
                           max_position_error=b.max_position_error, max_tilt=b.max_tilt, max_rate=b.max_rate)
        n, nt = self.n, len(PERIOD_TERMS)
        self.outcome = DecisionOutcome(np.zeros((n, 12)), np.zeros(n), np.zeros((n, nt)), np.zeros(n, bool),
                                 np.zeros(n, bool), np.zeros(n, np.int64), np.zeros(n), np.zeros(n, np.int64),
                                 np.zeros(n, np.int64))
        for name in ("kinematics", "reward", "terms", "terminated", "truncated", "reason", "distance",
                     "last_period"):
            setattr(self._args, name, pointer(getattr(self.outcome, name)))
        self._args.steps_in_goal_out = pointer(self.outcome.steps_in_goal)
        self._per_period: dict[int, tuple] = {}
        self._kinematics: np.ndarray | None = None
        self._bound: tuple = ()

    def _period_buffers(self, k: int) -> tuple:
        buffers = self._per_period.get(k)
        if buffers is None:
            n = self.n
            buffers = self._per_period[k] = (np.zeros((n, k)), np.zeros((n, k, len(PERIOD_TERMS))),
                                             np.zeros((n, k), np.int64), np.zeros((n, k), bool))
        return buffers

    def __call__(self, periods: Periods, goal: np.ndarray, steps_in_goal: np.ndarray,
                 step_count: np.ndarray, per_period: bool = False, kinematics: bool = False) -> DecisionOutcome:
        """Book one decision from its periods; ``steps_in_goal`` and ``step_count`` (N,) int64 are
        the counters before it, ``goal`` (N, 3). ``per_period``: also every period's reward, terms,
        reason and end; ``kinematics``: every period's kinematics."""
        a = self._args
        b = self._bound
        if not b or periods is not b[0] or goal is not b[1] or steps_in_goal is not b[2] or step_count is not b[3]:
            given = (periods, goal, steps_in_goal, step_count)
            inputs = [np.ascontiguousarray(x, dtype=np.float64) for x in
                      (periods.qpos, periods.qvel, periods.act, periods.time, periods.start_time, goal)]
            counters = [np.ascontiguousarray(x, dtype=np.int64) for x in (steps_in_goal, step_count)]
            if any(x is not y for x, y in zip(inputs + counters, (periods.qpos, periods.qvel, periods.act,
                                                                 periods.time, periods.start_time, goal,
                                                                 steps_in_goal, step_count))):
                self._keep = inputs + counters      # converted copies: valid for this call only
                bound = ()
            else:
                bound = given
            qpos, qvel, act = inputs[:3]
            if qpos.shape[0] != self.n:
                raise ValueError(f"PeriodKernel for {self.n} drones got {qpos.shape[0]}")
            a.k, a.nq, a.nv, a.na = qpos.shape[1], qpos.shape[2], qvel.shape[2], act.shape[2]
            a.period = periods.period
            a.qpos, a.qvel, a.act, a.time, a.start_time, a.goal = (pointer(x) for x in inputs)
            a.steps_in_goal, a.step_count = (pointer(x) for x in counters)
            self._bound = bound
        outcome = self.outcome
        if per_period:
            buffers = self._period_buffers(int(a.k))
            a.period_reward, a.period_terms, a.period_reason, a.period_terminated = (pointer(x) for x in buffers)
            outcome.period_reward, outcome.period_terms, outcome.period_reason, outcome.period_terminated = buffers
        else:
            a.period_reward = a.period_terms = a.period_reason = a.period_terminated = None
            outcome.period_reward = outcome.period_terms = outcome.period_reason = outcome.period_terminated = None
        if kinematics:
            k = int(a.k)
            if self._kinematics is None or self._kinematics.shape[1] != k:
                self._kinematics = np.zeros((self.n, k, 12))
            a.period_kinematics, outcome.period_kinematics = pointer(self._kinematics), self._kinematics
        else:
            a.period_kinematics, outcome.period_kinematics = None, None
        _periods(ctypes.byref(a))
        return outcome
