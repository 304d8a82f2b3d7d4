"""``quad-mj export`` (a trained policy as ONNX or C, :mod:`quad_mj.deploy.export`, or as a
Crazyflie firmware app, :mod:`quad_mj.deploy.crazyflie`) and
``quad-mj export-mjcf`` (the MJCF of an airframe, :mod:`quad_mj.sim.model`)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from quad_mj.cli.args import Option, Spec, UsageError

SPEC = Spec(
    "export", "A trained policy out of the simulator: ONNX, one C99 file with Action2RPM, or a Crazyflie "
              "firmware app (an out-of-tree controller; docs/deploy-crazyflie.md).",
    options=(
        Option("checkpoint", "the quad-mj train run directory (required)"),
        Option("format", "what to write", default="onnx", choices=("onnx", "c", "crazyflie")),
        Option("out", "the file to write (crazyflie: the app's folder)", default_text="policy.FORMAT (crazyflie: quad_mj_crazyflie)"),
        Option("task", "the task the policy flies", default_text="the run's"),
        Option("goal", "crazyflie: the goal x,y,z [m] relative to where the policy is armed, where the commander "
                       "gives no absolute position", default_text="0,0,0: hold the armed position"),
    ),
    examples=("quad-mj export checkpoint=runs/ppo_goal3d_fast3d_s0 format=onnx out=policy.onnx",
              "quad-mj export checkpoint=runs/ppo_goal3d_fast3d_s0 format=c out=policy.c",
              "quad-mj export checkpoint=runs/crazyflie_s0 format=crazyflie out=cf_app goal=0,0,0.5"),
)


def _airframe_options() -> tuple[Option, ...]:
    from quad_mj.sim.airframe import Airframe

    nominal = Airframe()
    return (Option("out", "the MJCF file to write", default="quadcopter.xml"),) + tuple(
        Option(f.name, "Airframe." + f.name + (" (x or +)" if f.name == "layout" else
                                              " (three numbers, e.g. 0.01,0.01,0.02)" if f.name == "inertia" else ""),
               default=getattr(nominal, f.name))
        for f in dataclasses.fields(Airframe))


def mjcf_spec() -> Spec:
    return Spec("export-mjcf", "The MJCF of an airframe (Table I by default), to open in MuJoCo's viewer.",
                options=_airframe_options(),
                examples=("quad-mj export-mjcf out=quadcopter.xml", "quad-mj export-mjcf out=heavy.xml mass=1.5"))


def main(args: list[str]) -> int:
    from quad_mj.deploy.export import export

    p = SPEC.parse(args)
    if not p["checkpoint"]:
        raise UsageError("give checkpoint=RUN_DIR (a quad-mj train run directory)")
    if p["format"] == "crazyflie":
        from quad_mj.deploy.crazyflie import export_crazyflie, summary
        app = export_crazyflie(p["checkpoint"], p["out"] or "quad_mj_crazyflie", p["task"], goal=p["goal"])
        print(f"wrote the Crazyflie app {app.folder} (README.md there: build, flash, bench check, fly)")
        print(summary(app.report))
        return 0
    if p["goal"] is not None:
        raise UsageError("goal= is format=crazyflie's option (the app's goal relative to the armed position)")
    out = p["out"] or f"policy.{p['format']}"
    path = export(p["checkpoint"], p["format"], out, p["task"])
    print(f"wrote {path}")
    return 0


def mjcf_main(args: list[str]) -> int:
    """``quad-mj export-mjcf out=FILE [mass=.. arm_length=.. layout=x|+ ...]``."""
    from quad_mj.sim.airframe import Airframe
    from quad_mj.sim.model import to_xml

    p = mjcf_spec().parse(args)
    values = {}
    for key in p.given - {"out"}:
        raw = p.values[key]
        try:
            if key == "layout":
                values[key] = raw
            elif key == "inertia":
                values[key] = tuple(float(v) for v in raw.strip("()[]").split(","))
            else:
                values[key] = float(raw)
        except ValueError:
            raise UsageError(f"{key}={raw!r}: expected a number" + (" triple" if key == "inertia" else "")) from None
    Path(p["out"]).write_text(to_xml(Airframe(**values)))
    print(f"wrote {p['out']}")
    return 0
