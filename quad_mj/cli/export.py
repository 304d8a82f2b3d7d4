"""``quad-mj export`` (a trained policy as ONNX or C, :mod:`quad_mj.deploy.export`) and
``quad-mj export-mjcf`` (the MJCF of an airframe, :mod:`quad_mj.sim.model`)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from quad_mj.cli.args import parse_overrides
from quad_mj.deploy.export import export
from quad_mj.sim.airframe import Airframe
from quad_mj.sim.model import to_xml


def main(args: list[str]) -> int:
    pairs, rest = parse_overrides(args)
    known = {"checkpoint", "format", "out", "task"}
    if rest or set(pairs) - known:
        raise ValueError(f"unknown export option(s) {sorted(set(pairs) - known) + rest}; known: {sorted(known)}")
    if "checkpoint" not in pairs:
        raise ValueError("give checkpoint=RUN_DIR (a quad-mj train run directory)")
    fmt = pairs.get("format", "onnx")
    out = pairs.get("out", f"policy.{fmt}")
    path = export(pairs["checkpoint"], fmt, out, pairs.get("task"))
    print(f"wrote {path}")
    return 0



def mjcf_main(args: list[str]) -> int:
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
