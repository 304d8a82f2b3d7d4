"""The MJCF model, built from an :class:`~quad_mj.airframe.Airframe` with MjSpec.

``assets/mjcf/quadcopter.xml`` is the template (readable, Menagerie style); :func:`build_spec`
rewrites every number the airframe determines, so the compiled model and the airframe agree by
construction.
"""

from __future__ import annotations

import os
from pathlib import Path

import dataclasses

import mujoco
import numpy as np

from quad_mj import rotor
from quad_mj.airframe import Airframe
from quad_mj.cli import parse_overrides

ROTOR_NAMES = ("rotor1", "rotor2", "rotor3", "rotor4")
BODY_NAME = "quad"
INTEGRATORS = {
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
}
DEFAULT_TIMESTEP = 0.005
DEFAULT_INTEGRATOR = "Euler"


def asset_path() -> Path:
    """Path of the MJCF template; ``QUAD_MJ_MJCF`` overrides it."""
    override = os.environ.get("QUAD_MJ_MJCF")
    if override:
        return Path(override)
    return Path(__file__).resolve().parent.parent / "assets" / "mjcf" / "quadcopter.xml"


def load_template(path: str | os.PathLike | None = None) -> mujoco.MjSpec:
    path = Path(path) if path is not None else asset_path()
    if not path.is_file():
        raise FileNotFoundError(
            f"quad_mj MJCF template not found at {path}. Install quad_mj from its source tree "
            "(pip install -e .), which keeps assets/mjcf/ beside the package, or point the "
            "QUAD_MJ_MJCF environment variable at a copy of quadcopter.xml.")
    rotor.load()   # the template names the quad_mj.rotor plugin
    return mujoco.MjSpec.from_file(str(path))


def build_spec(airframe: Airframe | None = None, *, timestep: float = DEFAULT_TIMESTEP,
               integrator: str = DEFAULT_INTEGRATOR, floor: bool = False, motor_model: str = "rpm",
               template: str | os.PathLike | None = None) -> mujoco.MjSpec:
    """The template with every airframe-derived number rewritten from ``airframe``.

    ``motor_model='rpm'`` (the paper): the rotor activations are speeds [RPM] and ctrl is the
    commanded speed; ``'thrust'``: the activations are thrusts [N] and lag instead, ctrl is a
    thrust command (the rotor plugin's ``lag`` attribute).
    """
    airframe = airframe or Airframe()
    if motor_model not in ("rpm", "thrust"):
        raise ValueError(f"motor_model must be 'rpm' or 'thrust', got {motor_model!r}")
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {sorted(INTEGRATORS)}, got {integrator!r}")
    if not (np.isfinite(timestep) and 0 < timestep <= 0.05):
        raise ValueError(f"timestep must be in (0, 0.05] s, got {timestep!r}")
    spec = load_template(template)
    spec.option.timestep = timestep
    spec.option.integrator = INTEGRATORS[integrator]
    spec.option.gravity = [0.0, 0.0, -airframe.g]

    body = spec.body(BODY_NAME)
    body.mass = airframe.mass
    body.inertia = list(airframe.inertia)
    body.ipos = [0.0, 0.0, 0.0]

    thrust = motor_model == "thrust"
    ctrl_range = [airframe.thrust_min, airframe.thrust_max] if thrust else [airframe.rpm_min, airframe.rpm_max]
    hover = airframe.hover_thrust / 4.0 if thrust else airframe.hover_rpm
    spin_class = {1.0: "rotor_ccw", -1.0: "rotor_cw"}
    for spin, name in spin_class.items():
        spec.find_default(name).actuator.gainprm[:3] = [airframe.ct, airframe.rotor_inertia, spin]
    spec.find_default("rotor").actuator.dynprm[0] = airframe.motor_time_constant
    spec.find_default("rotor").actuator.ctrlrange = ctrl_range
    for i, (name, pos) in enumerate(zip(ROTOR_NAMES, airframe.rotor_positions)):
        spec.site(name).pos = pos.tolist()
        spec.geom(f"arm{i + 1}").fromto = [0.0, 0.0, 0.0, *pos.tolist()]
        prop = spec.geom(f"prop{i + 1}")
        prop.pos = [pos[0], pos[1], pos[2] + 0.01]
        prop.size = [airframe.rotor_radius, prop.size[1], 0.0]
        act = spec.actuator(name)
        act.dynprm[0] = airframe.motor_time_constant
        act.gainprm[:3] = [airframe.ct, airframe.rotor_inertia, airframe.spin_directions[i]]
        act.gear = [0.0, 0.0, 1.0, 0.0, 0.0, float(airframe.yaw_gear[i])]
        act.ctrlrange = ctrl_range
    if thrust:
        spec.plugins[0].config = {"lag": "thrust"}
    key = spec.key("hover")
    key.act = [hover] * 4
    key.ctrl = [hover] * 4

    if floor:
        spec.option.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[10, 10, 0.1],
                                rgba=[0.8, 0.8, 0.8, 1])
        spec.geom("hub").contype = 1
        spec.geom("hub").conaffinity = 1
    return spec


def build_model(airframe: Airframe | None = None, **kwargs) -> mujoco.MjModel:
    """Compiled model for ``airframe`` (keyword arguments as :func:`build_spec`)."""
    return rotor.compile_spec(build_spec(airframe, **kwargs))


def to_xml(airframe: Airframe | None = None, **kwargs) -> str:
    """The MJCF text of the model for ``airframe`` (e.g. to open it in MuJoCo's viewer)."""
    return build_spec(airframe, **kwargs).to_xml()


def export_main(args: list[str]) -> int:
    """``quad-mj export-mjcf out=FILE [mass=.. arm_length=.. layout=x|+ ...]``."""
    pairs, _ = parse_overrides(args)
    out = pairs.pop("out", "quadcopter.xml")
    fields = {f.name: f for f in dataclasses.fields(Airframe)}
    values = {}
    for key, raw in pairs.items():
        if key not in fields:
            raise ValueError(f"unknown Airframe field {key!r}; fields: {sorted(fields)}")
        if key == "layout":
            values[key] = raw
        elif key == "inertia":
            values[key] = tuple(float(v) for v in raw.strip("()[]").split(","))
        else:
            values[key] = float(raw)
    Path(out).write_text(to_xml(Airframe(**values)))
    print(f"wrote {out}")
    return 0
