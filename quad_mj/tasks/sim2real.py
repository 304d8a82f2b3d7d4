"""What separates the simulator from a real flight, as named options (all off by default).

A :class:`Sim2Real` bundles them; a task carries one (``Task.sim2real``) and every batched front
end applies it (:class:`quad_mj.envs.core.QuadTaskCore`):

* :class:`PlantRandomization`: each drone's plant drawn anew at every reset, per parameter a
  range of multipliers of the nominal airframe (the controller, mixer included, keeps the nominal
  model, as it would on a real drone);
* :class:`SensorModel`: Gaussian noise and a per-episode bias on the observed position error,
  attitude, body velocity and body rates, and an observation latency in control periods;
* ``action_latency``: control periods between a decision and the rotors' command (MuJoCo's own
  actuator delay); ``motor_noise``: relative noise on each commanded rotor speed;
* :class:`WindModel`: a constant wind force per episode, gusts (a first-order, Dryden-type
  filtered noise) and random pushes, through the disturbance force F_dist of (17).

docs/sim2real.md has the ranges, where they come from, and what they do to the policies.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Mapping

import numpy as np

from quad_mj.sim.airframe import Airframe, allocation_matrix
from quad_mj.tasks.layout import Layout

Range = tuple[float, float]

PLANT_STATE = Layout(("mass", ()), ("inertia", 3), ("arm_length", ()), ("ct", ()), ("cq", ()),
                     ("motor_time_constant", ()), ("motor_time_constant_down", ()), ("rpm_min", ()), ("rpm_max", ()),
                     ("com_offset", 3), ("rotor_mismatch", 4))
"""A plant draw, by field (the dict of :meth:`PlantRandomization.sample`, in its order of draws):
every multiplier of the nominal plant, per principal moment for ``inertia`` and per rotor for
``rotor_mismatch``, and the centre-of-mass offset [m]. As a vector, the row of
:attr:`quad_mj.envs.conditions.FlightConditions.plant_state` and the privileged state's ``plant``."""

PLANT_PARAMETERS = PLANT_STATE.names
"""The plant parameters a :class:`PlantRandomization` can vary."""


def _check_range(owner: str, name: str, value, positive: bool = True) -> Range | None:
    if value is None:
        return None
    try:
        low, high = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}.{name} must be a range [low, high], got {value!r}") from None
    if not (math.isfinite(low) and math.isfinite(high) and low <= high):
        raise ValueError(f"{owner}.{name} must be a finite range with low <= high, got {value!r}")
    if positive and low <= 0:
        raise ValueError(f"{owner}.{name} = [{low}, {high}]: a multiplier of the nominal value must be > 0 "
                         "(a plant with a zero or negative value is not physical)")
    return (low, high)


@dataclasses.dataclass(frozen=True)
class PlantRandomization:
    """Per-drone, per-episode plant variation; each field is a range ``(low, high)``, drawn
    uniformly at every reset, or None (nominal).

    Multipliers of the nominal airframe, one draw per drone: ``mass``, ``inertia`` (each
    principal moment drawn on its own), ``arm_length``, ``ct``, ``cq``, ``motor_time_constant``,
    ``rpm_min`` and ``rpm_max`` (the limits the motors can reach). ``motor_time_constant_down``:
    the time constant of slowing down, as a multiple of the drawn speeding-up one (an asymmetric
    lag; None: the same). ``rotor_mismatch``: a further multiplier of each rotor's thrust and drag
    coefficients, drawn per rotor (motor-to-motor spread). ``com_offset``: the centre of mass
    displaced by this range [m] on each body axis (absolute, not a multiplier).
    """

    mass: Range | None = None
    inertia: Range | None = None
    arm_length: Range | None = None
    ct: Range | None = None
    cq: Range | None = None
    motor_time_constant: Range | None = None
    motor_time_constant_down: Range | None = None
    rpm_min: Range | None = None
    rpm_max: Range | None = None
    com_offset: Range | None = None
    rotor_mismatch: Range | None = None

    def __post_init__(self) -> None:
        for name in PLANT_PARAMETERS:
            checked = _check_range("PlantRandomization", name, getattr(self, name), positive=name != "com_offset")
            object.__setattr__(self, name, checked)
        if self.com_offset is not None and max(abs(v) for v in self.com_offset) > 0.05:
            raise ValueError(f"PlantRandomization.com_offset = {self.com_offset}: a centre-of-mass offset is "
                             "a few millimetres to centimetres; keep it within +-0.05 m")

    @property
    def active(self) -> bool:
        return any(getattr(self, name) is not None for name in PLANT_PARAMETERS)

    def sample(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """One drone's draw: every parameter's multipliers (1 where nominal), com offset [m]."""
        draw = {}
        for name, shape in PLANT_STATE.fields:
            bounds = getattr(self, name)
            nominal = 0.0 if name == "com_offset" else 1.0
            draw[name] = np.full(shape, nominal) if bounds is None else rng.uniform(bounds[0], bounds[1], shape)
        return draw


SIM2REAL_PLANT = PlantRandomization(mass=(0.8, 1.2), inertia=(0.8, 1.2), arm_length=(0.95, 1.05),
                                    ct=(0.9, 1.1), cq=(0.8, 1.2), motor_time_constant=(0.6, 1.3),
                                    motor_time_constant_down=(1.0, 2.0), rpm_min=(0.9, 1.1),
                                    rpm_max=(0.95, 1.05), com_offset=(-0.001, 0.001),
                                    rotor_mismatch=(0.99, 1.01))
"""The documented ranges (docs/sim2real.md): +-20 % mass and inertia as Molchanov et al. and L2F
randomize, +-10 % thrust coefficient with +-1 % between rotors, a motor lag from 0.6 to 1.3 x
the nominal 76 ms, slowing down up to twice as slowly (measured Crazyflie motors: 0.05-0.09 s up,
0.07-0.3 s down), and a 1 mm centre-of-mass offset per axis. The last two are sized by the
task's torque scale (0.05 N m roll and pitch, the paper's): 1 mm of offset takes 0.010 N m and 1 %
on one rotor 0.005 N m of it; 3 mm and 3 % would take 0.029 and 0.016 N m, more than a
policy limited to a fraction of that scale can hold (docs/sim2real.md). Together, on the heaviest,
thrust-poorest draws, the steady torque command that holds a drawn plant level
(:func:`holding_command`) reaches 0.53 of the scale: a policy needs a torque bound
(``network.action_limit``) above that, and room to turn with on top."""


@dataclasses.dataclass(frozen=True)
class SensorModel:
    """Observation noise and latency. ``noise`` and ``bias``: standard deviations of Gaussian
    noise drawn at every decision, and of a bias drawn at every reset, on (position error [m],
    Euler angles [rad], body velocity [m/s], body rates [rad/s]); ``latency``: the observation
    shows the state this many control periods old."""

    noise: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    bias: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    latency: int = 0

    def __post_init__(self) -> None:
        for name in ("noise", "bias"):
            value = tuple(float(v) for v in getattr(self, name))
            if len(value) != 4 or not all(math.isfinite(v) and v >= 0 for v in value):
                raise ValueError(f"SensorModel.{name} must be four standard deviations >= 0 (position error, "
                                 f"euler, body velocity, body rates), got {getattr(self, name)!r}")
            object.__setattr__(self, name, value)
        if isinstance(self.latency, bool) or int(self.latency) != self.latency or self.latency < 0:
            raise ValueError(f"SensorModel.latency must be a whole number of control periods >= 0, "
                             f"got {self.latency!r}")
        object.__setattr__(self, "latency", int(self.latency))

    @property
    def active(self) -> bool:
        return any(self.noise) or any(self.bias) or self.latency > 0

    def per_component(self, field: str) -> np.ndarray:
        """The (12,) standard deviations of ``noise`` or ``bias`` over the observed kinematics."""
        return np.repeat(np.asarray(getattr(self, field)), 3)


@dataclasses.dataclass(frozen=True)
class WindModel:
    """Disturbance forces through F_dist of (17), inertial frame [N].

    ``constant``: a horizontal force of a magnitude drawn in this range at every reset, in a
    random direction; ``gust``: the standard deviation of a gust force per axis, a first-order
    (Dryden-type) filtered white noise of time constant ``gust_time_constant`` [s];
    ``push_force``: with probability ``push_probability`` per episode, a push of this force in a
    random direction for ``push_duration`` [s], at a random time in the first half of the
    episode."""

    constant: Range | None = None
    gust: float = 0.0
    gust_time_constant: float = 0.5
    push_force: float = 0.0
    push_duration: float = 0.1
    push_probability: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "constant", _check_range("WindModel", "constant", self.constant, positive=False))
        if self.constant is not None and self.constant[0] < 0:
            raise ValueError(f"WindModel.constant is a force magnitude range [N], >= 0, got {self.constant}")
        for name in ("gust", "push_force"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"WindModel.{name} must be >= 0 [N], got {getattr(self, name)!r}")
        if not (self.gust_time_constant > 0 and self.push_duration > 0):
            raise ValueError("WindModel.gust_time_constant and push_duration must be > 0 [s]")
        if not 0 <= self.push_probability <= 1:
            raise ValueError(f"WindModel.push_probability must be in [0, 1], got {self.push_probability!r}")

    @property
    def active(self) -> bool:
        return self.constant is not None or self.gust > 0 or (self.push_force > 0 and self.push_probability > 0)


@dataclasses.dataclass(frozen=True)
class Sim2Real:
    """Every sim-to-real option of a task; the default is the paper's exact, noise-free plant."""

    plant: PlantRandomization = PlantRandomization()
    sensors: SensorModel = SensorModel()
    wind: WindModel = WindModel()
    action_latency: int = 0
    """Control periods between a decision and its command reaching the rotors."""
    motor_noise: float = 0.0
    """Relative standard deviation of each commanded rotor speed."""
    motor_noise_hold: float = 0.05
    """How long each motor-noise draw is held [s], whatever the policy's decision rate: a
    policy that decides every 5 ms and one that decides every 50 ms meet the same noise. A
    draw is renewed at the first decision that starts at least this long after the last."""

    proportional: bool = True
    """The absolute quantities (the centre-of-mass offset, the rotor mismatch, the wind, gusts and
    pushes) are stated for the Table I airframe and scale to the airframe flown
    (:meth:`for_airframe`), so that one preset means the same on a 27 g and on a 1 kg drone;
    False: they are taken as they are, on any airframe."""

    def __post_init__(self) -> None:
        if isinstance(self.action_latency, bool) or int(self.action_latency) != self.action_latency \
                or self.action_latency < 0:
            raise ValueError(f"Sim2Real.action_latency must be a whole number of control periods >= 0, "
                             f"got {self.action_latency!r}")
        object.__setattr__(self, "action_latency", int(self.action_latency))
        if not (math.isfinite(self.motor_noise) and 0 <= self.motor_noise < 0.5):
            raise ValueError(f"Sim2Real.motor_noise is a relative standard deviation in [0, 0.5), "
                             f"got {self.motor_noise!r}")
        if not (math.isfinite(self.motor_noise_hold) and self.motor_noise_hold > 0):
            raise ValueError(f"Sim2Real.motor_noise_hold is the time a motor-noise draw is held [s], > 0, "
                             f"got {self.motor_noise_hold!r}")

    def for_airframe(self, airframe: Airframe) -> "Sim2Real":
        """These conditions on ``airframe`` (:attr:`proportional`; the ranges are Table I's):

        * the centre-of-mass offset scales with size, the arm length's ratio;
        * the wind, gusts and pushes with weight, m g's ratio (3 % of the weight stays 3 %);
        * the rotor mismatch and the motor noise with authority: their spread times the ratio of
          the thrust headroom over hover (thrust to weight - 1), so that a mismatched or noisy
          rotor takes the same share of the torque the airframe can make (the task's torque scale
          follows that share too, :meth:`quad_mj.tasks.task.Task.for_airframe`);
        * the draws that move the hover thrust against the thrust there is (the mass, c_t and
          rpm_max multipliers) with authority too: their spread about 1 times the same ratio, so
          that the heaviest, thrust-poorest draw takes the same share of the headroom (Table I's
          +-20 % mass leaves a drone of thrust to weight 4.8 at least 3.3; on a Crazyflie of 1.5
          it would leave 1.06, which cannot turn);
        * an airframe with an identified falling motor lag (``Airframe.motor_time_constant_down``)
          draws it within x (0.8, 1.25) of its identification, not the (1, 2) that stands in
          for an unidentified asymmetry.

        The other multipliers (inertia, arm, c_q, motor lag, rpm_min), the sensors and the
        latencies stay as they are. The Table I airframe gets ``self`` back."""
        reference = Airframe()
        if not self.proportional or not self.active:
            return self
        size = airframe.arm_length / reference.arm_length
        weight = airframe.hover_thrust / reference.hover_thrust
        headroom = (4 * airframe.thrust_max / airframe.hover_thrust - 1) / (
            4 * reference.thrust_max / reference.hover_thrust - 1)
        if size == 1.0 and weight == 1.0 and headroom == 1.0 and airframe.motor_time_constant_down is None:
            return self
        plant, wind = self.plant, self.wind
        changes = {}
        if plant.com_offset is not None:
            changes["com_offset"] = tuple(v * size for v in plant.com_offset)
        for name in ("rotor_mismatch", "mass", "ct", "rpm_max"):
            if getattr(plant, name) is not None:
                changes[name] = tuple(1.0 + (v - 1.0) * headroom for v in getattr(plant, name))
        if plant.motor_time_constant_down is not None and airframe.motor_time_constant_down is not None:
            changes["motor_time_constant_down"] = (0.8, 1.25)
        wind = dataclasses.replace(wind, constant=None if wind.constant is None else tuple(v * weight for v in wind.constant),
                                   gust=wind.gust * weight, push_force=wind.push_force * weight)
        return dataclasses.replace(self, plant=dataclasses.replace(plant, **changes), wind=wind,
                                   motor_noise=self.motor_noise * headroom)

    @property
    def active(self) -> bool:
        return (self.plant.active or self.sensors.active or self.wind.active or self.action_latency > 0
                or self.motor_noise > 0)


NOMINAL = Sim2Real()
SIM2REAL = Sim2Real(plant=SIM2REAL_PLANT,
                    sensors=SensorModel(noise=(0.003, 0.003, 0.01, 0.02), bias=(0.005, 0.002, 0.0, 0.005), latency=1),
                    wind=WindModel(constant=(0.0, 0.3), gust=0.05, gust_time_constant=0.5, push_force=0.5,
                                   push_duration=0.1, push_probability=0.5),
                    action_latency=1, motor_noise=0.005)
"""The ``sim2real`` preset (docs/sim2real.md says where each number comes from): the plant of
:data:`SIM2REAL_PLANT`; sensor noise of 3 mm, 3 mrad, 1 cm/s and 0.02 rad/s with biases of 5 mm,
2 mrad and 0.005 rad/s (a motion-capture or well-tuned onboard estimate); one control period
(5 ms) of observation and of action latency; 0.5 % motor-speed noise; a wind of up to 0.3 N (3 %
of the weight) with 0.05 N gusts, and a 0.5 N push of 0.1 s in half of the episodes."""
ROBUST_SUITE = SIM2REAL
"""The conditions of the held-out robustness suite (``quad-mj eval suite=robust``): the preset's
ranges, on draws of a seed no training run uses."""
PRESETS = {"nominal": NOMINAL, "sim2real": SIM2REAL}


def leave_one_out(conditions: Sim2Real) -> dict[str, Sim2Real]:
    """``conditions`` with one family of them switched off at a time, by family name (only the
    families that are on): the plant draw, the sensors (noise, bias, latency), their noise alone,
    the wind (constant, gusts, pushes), its gusts alone, the action latency and the motor noise.
    Flying a suite under each says which condition costs a policy the most
    (``benchmarks/robust_ablation.py``)."""
    sensors, wind = conditions.sensors, conditions.wind
    families = {
        "plant": (conditions.plant.active, {"plant": PlantRandomization()}),
        "sensors": (sensors.active, {"sensors": SensorModel()}),
        "sensor noise": (any(sensors.noise), {"sensors": dataclasses.replace(sensors, noise=(0.0,) * 4)}),
        "wind": (wind.active, {"wind": WindModel()}),
        "gusts": (wind.gust > 0, {"wind": dataclasses.replace(wind, gust=0.0)}),
        "action latency": (conditions.action_latency > 0, {"action_latency": 0}),
        "motor noise": (conditions.motor_noise > 0, {"motor_noise": 0.0}),
    }
    return {name: dataclasses.replace(conditions, **change) for name, (on, change) in families.items() if on}


def from_config(spec: Mapping | str | None) -> Sim2Real:
    """A :class:`Sim2Real` from a config value: None, a preset name, or a mapping with the keys
    ``preset``, ``plant``, ``sensors``, ``wind``, ``action_latency``, ``motor_noise``, ``motor_noise_hold``,
    ``proportional`` (a preset's
    fields overridden by the others). Errors name the field."""
    if spec is None:
        return NOMINAL
    if isinstance(spec, str):
        if spec not in PRESETS:
            raise ValueError(f"config: unknown sim2real preset {spec!r}; known: {', '.join(PRESETS)}")
        return PRESETS[spec]
    spec = dict(spec)
    unknown = set(spec) - {"preset", "plant", "sensors", "wind", "action_latency", "motor_noise", "motor_noise_hold",
                           "proportional"}
    if unknown:
        raise ValueError(f"config: unknown sim2real option(s) {sorted(unknown)}; known: preset, plant, sensors, "
                         "wind, action_latency, motor_noise, motor_noise_hold, proportional")
    base = from_config(spec.pop("preset", None))
    changes = {}
    for key, cls in (("plant", PlantRandomization), ("sensors", SensorModel), ("wind", WindModel)):
        if key in spec:
            part = dict(spec.pop(key) or {})
            fields = {f.name for f in dataclasses.fields(cls)}
            if set(part) - fields:
                raise ValueError(f"config: unknown {key} option(s) {sorted(set(part) - fields)}; known: {sorted(fields)}")
            changes[key] = dataclasses.replace(getattr(base, key), **part)
    return dataclasses.replace(base, **changes, **spec)


def toward_nominal(draw: Mapping[str, np.ndarray], scale: float) -> dict[str, np.ndarray]:
    """A plant draw of :meth:`PlantRandomization.sample` moved toward the nominal plant, for a
    curriculum on the conditions: every multiplier m becomes 1 + scale (m - 1), the centre-of-mass
    offset scale x offset (scale 1: the draw itself; 0: the nominal plant)."""
    if scale == 1.0:
        return dict(draw)
    return {name: scale * np.asarray(v) if name == "com_offset" else 1.0 + scale * (np.asarray(v) - 1.0)
            for name, v in draw.items()}


def drawn_rotors(nominal: Airframe, draw: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each rotor's c_t and c_q (the draw's multipliers times its mismatch) and hub position (x and
    y scaled by the arm-length multiplier) -> (ct (4,), cq (4,), positions (4, 3))."""
    rotor = nominal.rotor_positions.copy()
    rotor[:, :2] *= draw["arm_length"]
    return (nominal.ct * draw["ct"] * draw["rotor_mismatch"], nominal.cq * draw["cq"] * draw["rotor_mismatch"],
            rotor)


def plant_allocation(nominal: Airframe, draw: Mapping[str, np.ndarray]) -> np.ndarray:
    """M of (27) for a drawn plant, about its centre of mass: (T, tau_x, tau_y, tau_z) = M w^2.

    Each rotor's c_t, c_q carry the draw's multipliers and its mismatch, its arm the arm-length
    multiplier, and its lever arm is taken from the displaced centre of mass c: the thrust of
    rotor i gives (y_i - c_y, -(x_i - c_x), 0) c_t,i w_i^2, as in (19).
    """
    ct, cq, rotor = drawn_rotors(nominal, draw)
    return allocation_matrix(ct, cq, rotor - np.asarray(draw["com_offset"]), nominal.spin_directions)


def holding_command(nominal: Airframe, draw: Mapping[str, np.ndarray]) -> np.ndarray:
    """The (T, tau_x, tau_y, tau_z) command [N, N m] the nominal mixer (28) must be given for a
    drawn plant to hover level: its weight in thrust and no torque about its centre of mass.

    The mixer turns a command u into w^2 = M_nom^+ u, the plant makes M_plant w^2
    (:func:`plant_allocation`), so u solves M_plant M_nom^+ u = (m g, 0, 0, 0). A centre-of-mass
    offset and a rotor mismatch need a steady torque command; a policy whose torque channels are
    bounded below it (``network.action_limit`` times the task's ``tau_scale``) cannot hold the
    drone level at all. Rotor-speed limits are not applied (hover is far inside them).
    """
    mass = nominal.mass * float(draw["mass"])
    through = plant_allocation(nominal, draw) @ nominal.allocation_pinv
    return np.linalg.solve(through, np.array([mass * nominal.g, 0.0, 0.0, 0.0]))


def torque_share_to_hold(nominal: Airframe, draws: list[Mapping[str, np.ndarray]],
                         tau_scale) -> np.ndarray:
    """(n, 3) |tau| of :func:`holding_command` as a share of the task's torque scale, per draw
    and axis: the least torque bound (``network.action_limit``) a policy needs to hold each
    drawn plant level (axes whose scale is 0 read 0)."""
    scale = np.asarray(tau_scale, dtype=float)
    need = np.abs(np.stack([holding_command(nominal, d)[1:] for d in draws]))
    return np.divide(need, scale, out=np.zeros_like(need), where=scale > 0)


def torque_bound_shortfall(plant: PlantRandomization, nominal: Airframe, tau_scale, channels,
                           bound, draws: int = 2000, seed: int = 0) -> tuple[float, np.ndarray]:
    """How many of ``plant``'s draws a policy bounded to ``bound`` (its action bound per unlocked
    channel of ``channels``, as ``network.action_limit``) cannot hold level, and the bound each
    unlocked torque channel would need to hold them all: -> (share of draws, needed bound per
    channel, 0 for the thrust). ``draws`` draws of a fixed seed (:func:`torque_share_to_hold`);
    a locked torque axis is not counted (the task does not fly it)."""
    rng = np.random.default_rng(seed)
    share = torque_share_to_hold(nominal, [plant.sample(rng) for _ in range(int(draws))], tau_scale)
    needed, short = np.zeros(len(channels)), np.zeros(len(share), dtype=bool)
    for k, channel in enumerate(channels):
        if channel == 0:
            continue
        need = share[:, channel - 1]
        needed[k] = need.max()
        short |= need > bound[k]
    return float(short.mean()), needed


# ---- applying a plant draw to a batch's per-simulation model fields ----------------------------

def plant_draw_fields(nominal: Airframe, draw: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The values of :data:`~quad_mj.sim.physics.PLANT_FIELDS` for the quad's body, rotor sites and rotor actuators
    for one drone's draw (the rotor sites' x and y scaled by the arm-length multiplier)."""
    ct, cq, rotor = drawn_rotors(nominal, draw)
    spin = nominal.spin_directions
    tm = nominal.motor_time_constant * draw["motor_time_constant"]
    nominal_down = (nominal.motor_time_constant_down or nominal.motor_time_constant) / nominal.motor_time_constant
    down = tm * nominal_down * draw["motor_time_constant_down"]
    return {"body_mass": nominal.mass * draw["mass"],
            "body_inertia": np.asarray(nominal.inertia) * draw["inertia"],
            "body_ipos": draw["com_offset"],
            "site_pos": rotor,
            "ct": ct, "cq": cq, "spin": spin, "tm": np.full(4, tm),
            "tm_down": np.full(4, 0.0 if down == tm else down),
            "rpm_range": np.array([nominal.rpm_min * draw["rpm_min"], nominal.rpm_max * draw["rpm_max"]])}
