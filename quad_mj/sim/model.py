"""The MJCF model, built from an :class:`~quad_mj.sim.airframe.Airframe` with MjSpec.

``assets/mjcf/quadcopter.xml`` is the template (readable, Menagerie style); :func:`build_spec`
rewrites every number the airframe determines, so the compiled model and the airframe agree by
construction.
"""

from __future__ import annotations

import os
from pathlib import Path


import mujoco
import numpy as np

from quad_mj.sim import rotor
from quad_mj.sim.airframe import Airframe

ROTOR_NAMES = ("rotor1", "rotor2", "rotor3", "rotor4")
BODY_NAME = "quad"
INTEGRATORS = {
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
}
CONTROL_PERIOD = 0.005
"""Ts, the agent's control period [s] (Sec. VI-A)."""
DEFAULT_TIMESTEP = CONTROL_PERIOD
DEFAULT_INTEGRATOR = "Euler"

# The visual scene (:func:`add_scene`): names and defaults.
GOAL_BODY = "goal"
"""Mocap body of the goal marker (move it with ``data.mocap_pos[model.body_mocapid[id]]``)."""
GOAL_GEOM = "goal_marker"
GOAL_RADIUS = 0.10
"""The goal marker's radius [m]: the default task goal ball's (``Task.goal_radius``)."""
GOAL_RGBA = (0.15, 0.75, 0.30, 0.35)
"""Translucent green."""
FLOOR_GEOM = "scene_floor"
SCENE_FLOOR_HEIGHT = -3.0
"""Where :func:`add_scene` puts the floor by default [m]: below every start (z >= -2.5 m) and
goal (z >= -1 m) of the built-in tasks, so nothing starts under it; the paper's plant has no
ground, so the floor is only a visual reference (no contacts) and the drone may fall through."""
OVERVIEW_CAMERA = "overview"


def asset_path() -> Path:
    """Path of the MJCF template: ``quad_mj/data/mjcf/quadcopter.xml`` in an installed wheel,
    ``assets/mjcf/quadcopter.xml`` of a source checkout; ``QUAD_MJ_MJCF`` overrides both."""
    override = os.environ.get("QUAD_MJ_MJCF")
    if override:
        return Path(override)
    package = Path(__file__).resolve().parents[1]
    installed = package / "data" / "mjcf" / "quadcopter.xml"
    return installed if installed.is_file() else package.parent / "assets" / "mjcf" / "quadcopter.xml"


def load_template(path: str | os.PathLike | None = None) -> mujoco.MjSpec:
    path = Path(path) if path is not None else asset_path()
    if not path.is_file():
        raise FileNotFoundError(
            f"quad_mj MJCF template not found at {path}: the installed quad_mj lacks its data; reinstall "
            "it (pip install quad_mj, or pip install -e . in a checkout, which keeps assets/mjcf/ beside "
            "the package), or point the QUAD_MJ_MJCF environment variable at a copy of quadcopter.xml.")
    rotor.load()   # the template names the quad_mj.rotor plugin
    return mujoco.MjSpec.from_file(str(path))


MOTOR_MODELS = ("rpm", "thrust", "command")
"""What the motor lag acts on. 'rpm': the paper's lag (30) on rotor speed (default); 'thrust': the
same lag on thrust; 'command': the lag on the normalized motor command u, whose thrust is the
airframe's identified curve (:attr:`quad_mj.sim.airframe.Airframe.thrust_curve`), as L2F models a
Crazyflie's motors. The rotor speed of 'thrust' and 'command' is the one with the same thrust,
sqrt(T / ct)."""


def check_motor_model(airframe: Airframe, motor_model: str) -> str:
    """``motor_model`` if ``airframe`` can fly it, else a ValueError naming the choices or the
    missing thrust curve."""
    if motor_model not in MOTOR_MODELS:
        raise ValueError(f"motor_model must be one of {', '.join(MOTOR_MODELS)}, got {motor_model!r}")
    if motor_model == "command" and airframe.thrust_curve is None:
        raise ValueError("motor_model 'command' lags the normalized motor command through the airframe's "
                         "identified thrust curve, and this airframe has none (Airframe.thrust_curve is None); "
                         "use an airframe that has one (crazyflie) or motor_model rpm")
    return motor_model


def thrust_from_rpm(rpm: np.ndarray, ct: float) -> np.ndarray:
    """Per-rotor thrust ct w^2 of (16) [N]."""
    return ct * np.square(rpm)


def rotor_rpm_from_act(act: np.ndarray, airframe: Airframe, motor_model: str = "rpm") -> np.ndarray:
    """Realized rotor speeds [RPM] from the actuators' activations: the speed itself
    (``motor_model='rpm'``), else the speed of the same thrust, sqrt(T / ct), with T the
    activation ('thrust') or the thrust curve of the command ('command')."""
    if motor_model == "thrust":
        return np.sqrt(np.maximum(act, 0.0) / airframe.ct)
    if motor_model == "command":
        return np.sqrt(np.maximum(airframe.thrust_curve.thrust(act), 0.0) / airframe.ct)
    return np.array(act, dtype=np.float64)


def act_from_rpm(rpm: np.ndarray, airframe: Airframe, motor_model: str = "rpm") -> np.ndarray:
    """The activation (or ctrl) that means rotor speed ``rpm``: the inverse of
    :func:`rotor_rpm_from_act` (for 'command', clipped to the command range [0, 1])."""
    if motor_model == "thrust":
        return thrust_from_rpm(np.asarray(rpm, dtype=np.float64), airframe.ct)
    if motor_model == "command":
        return airframe.thrust_curve.command(thrust_from_rpm(np.asarray(rpm, dtype=np.float64), airframe.ct))
    return np.array(rpm, dtype=np.float64)


def build_spec(airframe: Airframe | None = None, *, timestep: float = DEFAULT_TIMESTEP,
               integrator: str = DEFAULT_INTEGRATOR, floor: bool = False, motor_model: str = "rpm",
               template: str | os.PathLike | None = None, scene: bool = False,
               action_latency: int = 0, movable_com: bool = False) -> mujoco.MjSpec:
    """The template with every airframe-derived number rewritten from ``airframe``.

    ``motor_model='rpm'`` (the paper): the rotor activations are speeds [RPM] and ctrl is the
    commanded speed; ``'thrust'``: the activations are thrusts [N] and lag instead, ctrl is a
    thrust command; ``'command'``: the activations are normalized motor commands u in [0, 1] that
    lag, the thrust is the airframe's ``thrust_curve`` of u (the rotor plugin's ``lag`` attribute;
    :data:`MOTOR_MODELS`).

    ``floor=True`` adds a *physical* floor at z = 0 (contacts on). ``scene=True`` adds the visual
    scene of :func:`add_scene` (skybox, visual-only floor, goal marker, ``overview`` camera) with
    its defaults; it leaves the dynamics unchanged but costs about 4 % per ``mj_step`` (its mocap
    body), so only the rendering and dm_control models use it.
    """
    airframe = airframe or Airframe()
    check_motor_model(airframe, motor_model)
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {sorted(INTEGRATORS)}, got {integrator!r}")
    if not (np.isfinite(timestep) and 0 < timestep <= 0.05):
        raise ValueError(f"timestep must be in (0, 0.05] s, got {timestep!r}")
    spec = load_template(template)
    spec.option.timestep = timestep
    spec.option.integrator = INTEGRATORS[integrator]
    spec.option.gravity = [0.0, 0.0, -airframe.g]

    body = spec.body(BODY_NAME)
    if movable_com:      # a centre of mass off the body frame (plant randomization): no 'simple' body
        body.simple = 0
    body.mass = airframe.mass
    body.inertia = list(airframe.inertia)
    body.ipos = [0.0, 0.0, 0.0]

    ctrl_range = act_from_rpm(np.array([airframe.rpm_min, airframe.rpm_max]), airframe, motor_model).tolist()
    hover = float(act_from_rpm(np.array(airframe.hover_rpm), airframe, motor_model))
    curve = airframe.thrust_curve.as_tuple() if motor_model == "command" else (0.0, 0.0, 0.0)
    spin_class = {1.0: "rotor_ccw", -1.0: "rotor_cw"}
    for spin, name in spin_class.items():
        spec.find_default(name).actuator.gainprm[:3] = [airframe.ct, airframe.rotor_inertia, spin]
    spec.find_default("rotor").actuator.dynprm[0] = airframe.motor_time_constant
    spec.find_default("rotor").actuator.dynprm[1] = airframe.motor_time_constant_down or 0.0
    spec.find_default("rotor").actuator.ctrlrange = ctrl_range
    for i, (name, pos) in enumerate(zip(ROTOR_NAMES, airframe.rotor_positions)):
        spec.site(name).pos = pos.tolist()
        spec.geom(f"arm{i + 1}").fromto = [0.0, 0.0, 0.0, *pos.tolist()]
        prop = spec.geom(f"prop{i + 1}")
        prop.pos = [pos[0], pos[1], pos[2] + 0.01]
        prop.size = [airframe.rotor_radius, prop.size[1], 0.0]
        act = spec.actuator(name)
        act.dynprm[0] = airframe.motor_time_constant
        act.dynprm[1] = airframe.motor_time_constant_down or 0.0   # 0: slowing down as speeding up
        act.gainprm[:6] = [airframe.ct, airframe.rotor_inertia, airframe.spin_directions[i], *curve]
        act.gear = [0.0, 0.0, 1.0, 0.0, 0.0, float(airframe.yaw_gear[i])]
        act.ctrlrange = ctrl_range
    if motor_model != "rpm":
        spec.plugins[0].config = {"lag": motor_model}
    if action_latency:
        # MuJoCo's own actuator delay: the rotors see each command action_latency periods late
        # (quad_mj.sim.physics.BatchSimulator fills the history of a reset with the reset's command)
        steps = int(round(action_latency * CONTROL_PERIOD / timestep))
        for name in ROTOR_NAMES:
            spec.actuator(name).delay = steps * timestep
            spec.actuator(name).nsample = steps + 2
    key = spec.key("hover")
    key.act = [hover] * 4
    key.ctrl = [hover] * 4

    if floor:
        spec.option.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[10, 10, 0.1],
                                rgba=[0.8, 0.8, 0.8, 1])
        spec.geom("hub").contype = 1
        spec.geom("hub").conaffinity = 1
    if scene:
        add_scene(spec)
    return spec


def add_scene(spec: mujoco.MjSpec, *, goal=(0.0, 0.0, 1.0), goal_radius: float = GOAL_RADIUS,
              floor_height: float = SCENE_FLOOR_HEIGHT, floor_center=(0.0, 0.0),
              shadows: bool = False) -> mujoco.MjSpec:
    """Add the visual scene to ``spec`` (in place; returns it): what a rendered frame shows.

    In the style of dm_control's domains (``suite/common/skybox.xml``, ``visual.xml``,
    ``materials.xml``): a gradient skybox, a chequered grid floor (a 60 m x 60 m plane at
    ``floor_height``), the headlight, the goal marker (mocap body :data:`GOAL_BODY` at ``goal``
    holding a translucent ball of ``goal_radius``; move it through ``data.mocap_pos``) and a fixed
    :data:`OVERVIEW_CAMERA` looking along +Y at the built-in tasks' goal region (x, y in +-2 m,
    z in -1..3 m), where the free camera looks too. Every geom added is visual only
    (``contype = conaffinity = 0``) and the contact flag is left as it is, so the dynamics are
    unchanged bit for bit (a test checks it).
    ``shadows=False`` turns the lights' shadows off: they triple the cost of a software-GL frame.
    Used by the dm_control domain (:mod:`quad_mj.suite`) and the flight videos
    (:mod:`quad_mj.viz.video`); the training and batched models are built without it.
    """
    if not goal_radius > 0:
        raise ValueError(f"goal_radius must be > 0 [m], got {goal_radius!r}")
    spec.add_texture(name="scene_skybox", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=[0.55, 0.70, 0.90],
                     rgb2=[0.95, 0.97, 1.0], width=128, height=128)
    spec.add_texture(name="scene_grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, mark=mujoco.mjtMark.mjMARK_EDGE,
                     rgb1=[0.32, 0.36, 0.40], rgb2=[0.22, 0.25, 0.28], markrgb=[0.45, 0.50, 0.55],
                     width=256, height=256)
    grid = spec.add_material(name="scene_grid", texrepeat=[1, 1], texuniform=True)
    grid.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "scene_grid"
    visual_only = dict(contype=0, conaffinity=0, group=0)
    world = spec.worldbody
    world.add_geom(name=FLOOR_GEOM, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[30.0, 30.0, 1.0],
                   pos=[float(floor_center[0]), float(floor_center[1]), float(floor_height)],
                   material="scene_grid", **visual_only)
    marker = world.add_body(name=GOAL_BODY, pos=[float(v) for v in goal], mocap=True)
    marker.add_geom(name=GOAL_GEOM, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[float(goal_radius), 0, 0],
                    rgba=list(GOAL_RGBA), **visual_only)
    world.add_camera(name=OVERVIEW_CAMERA, pos=[0.0, -8.0, 3.0], xyaxes=[1, 0, 0, 0, 2, 8])
    for light in spec.lights:
        light.castshadow = bool(shadows)
    headlight = spec.visual.headlight
    headlight.ambient = [0.35, 0.35, 0.35]
    headlight.diffuse = [0.7, 0.7, 0.7]
    headlight.specular = [0.1, 0.1, 0.1]
    spec.stat.center = [0.0, 0.0, 1.0]    # the free camera (dm_control's camera_id=-1) looks at
    spec.stat.extent = 3.0                 # the built-in tasks' region (extent: also znear, zfar)
    spec.visual.global_.offwidth = max(spec.visual.global_.offwidth, 1920)
    spec.visual.global_.offheight = max(spec.visual.global_.offheight, 1080)
    return spec


def build_model(airframe: Airframe | None = None, **kwargs) -> mujoco.MjModel:
    """Compiled model for ``airframe`` (keyword arguments as :func:`build_spec`)."""
    return rotor.compile_spec(build_spec(airframe, **kwargs))


def to_xml(airframe: Airframe | None = None, **kwargs) -> str:
    """The MJCF text of the model for ``airframe`` (e.g. to open it in MuJoCo's viewer)."""
    return build_spec(airframe, **kwargs).to_xml()
