"""A task's sim-to-real conditions (:class:`quad_mj.tasks.sim2real.Sim2Real`) applied to N drones.

:class:`FlightConditions` is the part of :class:`~quad_mj.envs.core.QuadTaskCore` that draws each
drone's plant, sensor bias, wind and pushes at its resets (from the drone's own random stream,
after its start and goal), and at every decision perturbs the rotor command, holds the wind
force and turns the true kinematics into what the sensors show (latency, bias, noise). With the
default, nominal conditions it does nothing and costs nothing.
"""

from __future__ import annotations

import numpy as np

from quad_mj.sim.airframe import Airframe
from quad_mj.sim.model import CONTROL_PERIOD
from quad_mj.sim.physics import BatchSimulator
from quad_mj.tasks.sim2real import PLANT_STATE, PlantRandomization, Sim2Real, plant_draw_fields, toward_nominal

PLANT_STATE_DIM = PLANT_STATE.size
"""The plant draw as the privileged state shows it (:data:`~quad_mj.tasks.sim2real.PLANT_STATE`):
every multiplier, and the com offset [m]."""


def plant_draw_of(vector: np.ndarray) -> dict[str, np.ndarray]:
    """A row of :attr:`FlightConditions.plant_state` back into the draw it came from (the dict of
    :meth:`quad_mj.tasks.sim2real.PlantRandomization.sample`), by the fields of
    :data:`~quad_mj.tasks.sim2real.PLANT_STATE`: the one reader of the row (the inverse of
    :meth:`FlightConditions._plant_vector`)."""
    return {name: np.asarray(value, dtype=float) for name, value in PLANT_STATE.split(vector).items()}


def unit_vectors(rng: np.random.Generator, n: int, horizontal: bool = False) -> np.ndarray:
    v = rng.standard_normal((n, 3))
    if horizontal:
        v[:, 2] = 0.0
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)


class FlightConditions:
    """The sim-to-real conditions of ``n`` drones of one simulator."""

    def __init__(self, conditions: Sim2Real, sim: BatchSimulator, nominal: Airframe, max_steps: int,
                 repeat: int, seed: int | None):
        self.c, self.sim, self.nominal = conditions, sim, nominal
        n = sim.num_drones
        self.active = conditions.active
        self.wind_active, self.sensors_active = conditions.wind.active, conditions.sensors.active
        self.motor_noise = conditions.motor_noise
        self.noise_hold = max(1, round(conditions.motor_noise_hold / CONTROL_PERIOD))   # control periods
        self.noise_factor = np.ones((n, 4))
        self.noise_age = np.full(n, self.noise_hold, dtype=np.int64)  # periods since each drone's last draw
        self.plant_state = np.tile(self._plant_vector(PlantRandomization().sample(np.random.default_rng(0))), (n, 1))
        self.bias = np.zeros((n, 12))
        self.wind_constant = np.zeros((n, 3))
        self.gust = np.zeros((n, 3))
        self.push = np.zeros((n, 3))
        self.push_at = np.full(n, -1, dtype=np.int64)       # the decision a push starts at (-1: none)
        self.push_left = np.zeros(n, dtype=np.int64)
        self.decision = np.zeros(n, dtype=np.int64)
        self.max_steps, self.repeat = max_steps, repeat
        self.latency = conditions.sensors.latency
        self.history: np.ndarray | None = None              # (n, latency, 12) the periods before
        self.noise_sigma = conditions.sensors.per_component("noise")
        self.scale = 1.0
        """How much of the conditions new episodes and decisions get (a curriculum's ramp): plant
        draws moved toward the nominal plant (:func:`~quad_mj.tasks.sim2real.toward_nominal`), sensor
        noise and bias, motor noise, wind and pushes times this; latencies are not scaled."""
        self.seed(seed)

    def seed(self, seed: int | None) -> None:
        """Restart the noise stream (sensor and motor noise, gusts) as ``seed`` starts it: a stream
        of its own, apart from every drone's generator (a spawn key no drone row has)."""
        self.noise_rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2**31 - 1,)))

    @staticmethod
    def _plant_vector(draw: dict) -> np.ndarray:
        """A plant draw as the row of :attr:`plant_state`: the one writer of the row."""
        return PLANT_STATE.pack(draw)

    # ---- resets ---------------------------------------------------------------------------------

    def reset(self, idx: np.ndarray, rngs: list[np.random.Generator], kinematics: np.ndarray | None) -> None:
        """Draw the conditions of drones ``idx`` (each from its own generator) and start their
        observation history at ``kinematics`` (len(idx), 12), the reset state (needed only with
        a sensor latency)."""
        if not self.active:
            return
        c = self.c
        if c.plant.active:
            draws = [toward_nominal(c.plant.sample(rngs[i]), self.scale) for i in idx]
            self.sim.set_plant(idx, [plant_draw_fields(self.nominal, d) for d in draws])
            self.plant_state[idx] = np.stack([self._plant_vector(d) for d in draws])
        if any(c.sensors.bias):
            sigma = c.sensors.per_component("bias")
            self.bias[idx] = np.stack([rngs[i].standard_normal(12) for i in idx]) * (sigma * self.scale)
        w = c.wind
        if w.constant is not None:
            magnitude = np.array([rngs[i].uniform(*w.constant) for i in idx]) * self.scale
            self.wind_constant[idx] = magnitude[:, None] * np.stack([unit_vectors(rngs[i], 1, True)[0] for i in idx])
        self.gust[idx] = 0.0
        self.push[idx], self.push_left[idx], self.push_at[idx] = 0.0, 0, -1
        if w.push_force > 0 and w.push_probability > 0:
            decisions = max(1, self.max_steps // self.repeat)
            for i in idx:
                r = rngs[i]
                if r.random() < w.push_probability:
                    self.push_at[i] = int(r.integers(0, max(1, decisions // 2)))
                    self.push[i] = (w.push_force * self.scale) * unit_vectors(r, 1)[0]
        self.decision[idx] = 0
        self.noise_age[idx] = self.noise_hold
        if self.latency:
            if self.history is None:
                self.history = np.zeros((self.sim.num_drones, self.latency, 12))
            self.history[idx] = kinematics[:, None, :]

    # ---- decisions ------------------------------------------------------------------------------

    def command(self, rpm: np.ndarray, periods: int) -> np.ndarray:
        """The rotor command of a decision of ``periods`` control periods, perturbed by
        motor-speed noise (within the nominal limits). Each drone's draw is held for
        ``motor_noise_hold`` on the simulator's clock, not per decision: with decisions of that
        length or longer every decision draws anew, with shorter ones the draw spans several.
        One (N, 4) draw is taken at every decision, so the random stream does not depend on
        which drones renew."""
        if self.motor_noise <= 0:
            return rpm
        draw = self.noise_rng.standard_normal(rpm.shape)
        due = self.noise_age >= self.noise_hold
        self.noise_factor[due] = 1.0 + (self.motor_noise * self.scale) * draw[due]
        self.noise_age[due] = 0
        self.noise_age += periods
        return np.clip(rpm * self.noise_factor, self.nominal.rpm_min, self.nominal.rpm_max)

    def hold_wind(self, periods: int) -> None:
        """The wind force of this decision (constant + gust + push), held for its periods; the
        gust follows g <- g a + sigma sqrt(1 - a^2) e, a = exp(-dt / tau), dt the decision's
        duration."""
        if not self.wind_active:
            return
        w = self.c.wind
        if w.gust > 0:
            a = np.exp(-periods * CONTROL_PERIOD / w.gust_time_constant)
            self.gust = self.gust * a + (w.gust * self.scale) * np.sqrt(1.0 - a * a) * \
                self.noise_rng.standard_normal(self.gust.shape)
        force = self.wind_constant + self.gust
        if w.push_force > 0:
            starting = self.decision == self.push_at
            self.push_left[starting] = max(1, int(round(w.push_duration / (periods * CONTROL_PERIOD))))
            pushing = self.push_left > 0
            force = force + np.where(pushing[:, None], self.push, 0.0)
            self.push_left[pushing] -= 1
        self.decision += 1
        self.sim.set_disturbance(force)

    @property
    def wind_force(self) -> np.ndarray:
        """(n, 3) the disturbance force held now [N]."""
        return self.sim.force_world

    def measure(self, end_kinematics: np.ndarray, period_kinematics: np.ndarray | None,
                last_period: np.ndarray | None, rows: np.ndarray | None = None) -> np.ndarray:
        """What the sensors show at the end of a decision: the kinematics ``latency`` periods old
        (from this decision's periods and the ones before), with the bias and fresh noise added;
        or, with ``rows``, what drones ``rows`` show at a reset (``end_kinematics`` theirs only)."""
        if not self.active:
            return end_kinematics
        kin = end_kinematics
        if self.latency and period_kinematics is not None:
            n, k = period_kinematics.shape[:2]
            timeline = np.concatenate([self.history, period_kinematics], axis=1)   # (n, L + k, 12)
            kin = timeline[np.arange(n), last_period]       # period last is at L + last: L periods before it
            self.history = timeline[:, -self.latency:].copy()
        if self.sensors_active:
            kin = kin + (self.bias if rows is None else self.bias[rows])
            if any(self.c.sensors.noise):
                # One draw for every drone, the rows' taken: the noise stream does not depend on
                # how many drones a reset has.
                noise = self.noise_rng.standard_normal((self.sim.num_drones, 12))
                kin = kin + (self.noise_sigma * self.scale) * (noise if rows is None else noise[rows])
        return kin
