"""``quad-mj export format=crazyflie``: a trained policy as an out-of-tree controller app of the
Crazyflie firmware (bitcraze/crazyflie-firmware).

    quad-mj export checkpoint=RUN format=crazyflie out=DIR [goal=0,0,0]

DIR is an app in the layout of the firmware's ``examples/app_out_of_tree_controller``: ``Makefile``
(``CRAZYFLIE_BASE`` is the firmware checkout), ``Kbuild``, ``app-config``, and ``src/`` with

* ``quad_mj_policy.c`` / ``.h``: the network and Action2RPM (the generators of
  :mod:`quad_mj.deploy.export`, the layer outputs in static RAM: the stabilizer task's stack is
  1.8 KB), the observation layout as offsets, the decision period, the motor-lag constants, the
  task's bounds and the motor order as macros;
* ``quad_mj_controller.c`` / ``.h``: the firmware entry points ``controllerOutOfTreeInit``,
  ``controllerOutOfTreeTest`` and ``controllerOutOfTree``, a ``quadmj`` param group (``arm``, the
  goal offset) and log group (the forces per motor, the action, the decision time);
* ``quad_mj_firmware.h``: quad_mj's own declarations of the firmware types the controller reads,
  for host builds with ``-DQUAD_MJ_SIL`` (:mod:`quad_mj.deploy.crazyflie_sil` flies it in MuJoCo);

and ``README.md`` and ``quad_mj_export.json`` with the conventions mapped and the memory the app
takes. docs/deploy-crazyflie.md is the whole procedure: train, check, export, build, bench, fly.

Conventions (checked against the firmware's interface; the tests hold them):

* frames: the firmware's world frame is z up and its body frame x forward, y left, z up, as
  quad_mj's; ``state->attitudeQuaternion`` rotates body to world like MuJoCo's ``qpos[3:7]``
  (its fields x, y, z, w; quad_mj's order is w, x, y, z), ``state->velocity`` is in the world
  frame, ``sensors->gyro`` is the body rate in deg/s;
* motors: the firmware's M1 front-right, M2 rear-right, M3 rear-left, M4 front-left (the sign
  pattern of its power distribution) are quad_mj's rotors 4, 3, 2, 1 (1 front-left, 2 rear-left,
  3 rear-right, 4 front-right), derived here from the rotor positions
  (:func:`motor_rotor_order`); M1 and M3 turn counter-clockwise seen from above, which is the
  ``Airframe.spin`` the export requires of the trained airframe;
* commands: ``controlModeForce``, ``normalizedForces[m] = ct w^2 / THRUST_MAX``, the trained
  mixer's per-rotor speed (kept in [rpm_min, rpm_max] by the run's saturation, clamp or torque
  priority, as in training) as the force the firmware's battery-compensated thrust curve then
  makes (docs/deploy-crazyflie.md says why this mode).
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from quad_mj.deploy import crazyflie_c
from quad_mj.deploy.export import ExportedPolicy, _c_float, c_header, c_mixer, c_network, layout_lines, load_exported
from quad_mj.rl.checkpoint import run_airframe, run_config, run_motor_model
from quad_mj.sim import airframe as airframes
from quad_mj.sim.model import CONTROL_PERIOD
from quad_mj.tasks.task import Task

TICK = 0.001
"""The stabilizer loop's period, RATE_MAIN_LOOP = 1 kHz [s]."""
THRUST_MAX = 0.12
"""The firmware's THRUST_MAX of a Crazyflie 2.1 / 2.1+ (legacy and 2.1+ propellers) [N per motor]:
what a normalized force of 1 means. The app uses the firmware's own constant; this is the value
the SIL build and the memory report assume."""
THRUST_MIN = 0.012817578393224994
"""The firmware's THRUST_MIN of the same curve [N]: a smaller force is sent as 0 (motor off)."""
FLASH_BYTES = 1024 * 1024
"""The STM32F405's flash (the firmware may use 1008 KB of it; the bootloader has the rest)."""
RAM_BYTES = 192 * 1024
"""The STM32F405's RAM: 128 KB SRAM and 64 KB core-coupled memory."""
MOTOR_QUADRANTS = ((1, -1), (-1, -1), (-1, 1), (1, 1))
"""The firmware's motors M1..M4 by the signs of their (x, y) in the body frame: front-right,
rear-right, rear-left, front-left (power_distribution_quadrotor.c's roll and pitch signs)."""
MOTOR_SPIN = (1.0, -1.0, 1.0, -1.0)
"""The Crazyflie's propellers on M1..M4: +1 counter-clockwise seen from above (M1, M3), -1
clockwise (M2, M4); the firmware's yaw mixing speeds M2 and M4 up for a positive yaw torque."""
OBSERVATION_FIELDS = ("position_error", "euler", "body_velocity", "body_rates", "previous_action", "rotor_speed",
                      "action_history", "error_integral")
"""The observation fields the controller can fill (every field quad_mj's tasks observe)."""
DEFAULT_GOAL = (0.0, 0.0, 0.0)


def crazyflie_airframe_names() -> tuple[str, ...]:
    """The airframe names that are a Crazyflie (``quad_mj.sim.airframe.CRAZYFLIE_AIRFRAMES``)."""
    return tuple(getattr(airframes, "CRAZYFLIE_AIRFRAMES", ("crazyflie",)))


def motor_rotor_order(airframe) -> tuple[int, int, int, int]:
    """The quad_mj rotor index (0-based) of each firmware motor M1..M4, from the rotor positions."""
    if airframe.layout != "x":
        raise ValueError(f"Airframe.layout {airframe.layout!r}: the Crazyflie's motors are in the x layout; "
                         "export a policy trained on an x-layout airframe")
    signs = [tuple(int(s) for s in np.sign(p[:2])) for p in np.asarray(airframe.rotor_positions)]
    return tuple(signs.index(q) for q in MOTOR_QUADRANTS)


@dataclasses.dataclass(frozen=True)
class CrazyflieExport:
    """What :func:`export_crazyflie` wrote: the app's folder, and its report (the JSON)."""

    folder: Path
    report: dict


def _airframe_name(checkpoint) -> str:
    env = run_config(checkpoint).get("env") or {}
    return env.get("airframe") or "table1"


def check_airframe(checkpoint) -> None:
    """Refuse a run whose airframe is not a Crazyflie's, or whose propellers spin otherwise."""
    name = _airframe_name(checkpoint)
    known = crazyflie_airframe_names()
    if name not in known:
        raise ValueError(f"format=crazyflie: run {checkpoint} was trained on airframe {name!r} (env.airframe), "
                         f"not a Crazyflie ({', '.join(known)}): its mass, inertia, thrust curve and rotor speeds "
                         f"are another drone's. Train with env.airframe={known[0]} (e.g. quad-mj train "
                         f"profile=crazyflie_robust seed=S out=DIR) and export that run")
    airframe = run_airframe(checkpoint)
    order = motor_rotor_order(airframe)
    spin = tuple(float(airframe.spin_directions[r]) for r in order)
    if spin != MOTOR_SPIN:
        raise ValueError(f"format=crazyflie: airframe {name!r} spins its rotors {tuple(airframe.spin_directions)} "
                         f"(quad_mj order; on M1..M4 {spin}), but a Crazyflie's propellers turn {MOTOR_SPIN} on "
                         "M1..M4 (M1 front-right counter-clockwise): the yaw torque would be reversed. Set "
                         "Airframe.spin to (-1, 1, -1, 1) and retrain")


def _goal(goal) -> tuple[float, float, float]:
    if goal is None:
        return DEFAULT_GOAL
    if isinstance(goal, str):
        try:
            values = tuple(float(v) for v in goal.strip("()[] ").split(","))
        except ValueError:
            values = ()
    else:
        values = tuple(float(v) for v in goal)
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise ValueError(f"goal={goal!r}: expected three numbers x,y,z [m], the goal relative to the position "
                         "where the policy is armed, e.g. goal=0,0,0.5")
    return values


def _define(name: str, value, comment: str = "") -> str:
    text = _c_float(value) if isinstance(value, float) else str(value)
    return f"#define {name} {text}" + (f"  /* {comment} */" if comment else "")


def policy_header(policy: ExportedPolicy, task: Task, airframe, motor_model: str, goal, order) -> str:
    """``quad_mj_policy.h``: sizes, the observation's offsets, the constants the controller needs."""
    layout = task.observation_layout
    unknown = [name for name in layout.names if name not in OBSERVATION_FIELDS]
    if unknown:
        raise ValueError(f"format=crazyflie: the observation has fields {unknown} the controller cannot fill; "
                         f"it fills {', '.join(OBSERVATION_FIELDS)}")
    slices = layout.slices
    down = airframe.motor_time_constant_down if getattr(airframe, "motor_time_constant_down", None) else None
    up_tc = airframe.motor_time_constant
    down_tc = down or up_tc
    lines = ["/* quad_mj_policy.h - the exported policy's sizes and constants (quad-mj export format=crazyflie). */",
             "#ifndef QUAD_MJ_POLICY_H", "#define QUAD_MJ_POLICY_H", "",
             _define("QUAD_MJ_OBS_DIM", task.observation_dim),
             _define("QUAD_MJ_ACTION_DIM", task.action_dim),
             "#define QUAD_MJ_CHANNELS {" + ", ".join(str(c) for c in task.channels) + "}"
             "  /* the full-action channel (a_T, a_tau_x, a_tau_y, a_tau_z) of each action entry */",
             "", "/* The observation (Task.observation_layout): the offset of each field. */"]
    for name, part in slices.items():
        lines.append(_define(f"QUAD_MJ_OBS_{name.upper()}", part.start, f"{part.stop - part.start} floats"))
    lines.append(_define("QUAD_MJ_ACTION_HISTORY", task.action_history, "earlier full actions observed"))
    if math.isfinite(task.position_error_clip):
        lines.append(_define("QUAD_MJ_POSITION_ERROR_CLIP", float(task.position_error_clip),
                             "the observed error is scaled down to this norm [m]"))
    if task.error_integral:
        lines.append(_define("QUAD_MJ_ERROR_INTEGRAL_CLIP", float(task.error_integral), "[m s], per axis"))
        if math.isfinite(task.error_integral_radius):
            lines.append(_define("QUAD_MJ_ERROR_INTEGRAL_RADIUS", float(task.error_integral_radius),
                                 "the integral grows only within this error norm [m]"))
    ticks = int(round(task.action_repeat * CONTROL_PERIOD / TICK))
    lines += ["", "/* Decisions: every action_repeat x 5 ms, counted in 1 kHz stabilizer ticks. */",
              _define("QUAD_MJ_DECISION_TICKS", f"{ticks}u"),
              _define("QUAD_MJ_DECISION_PERIOD", float(task.action_repeat * CONTROL_PERIOD), "[s]"),
              "", "/* The airframe the policy was trained on. */",
              _define("QUAD_MJ_CT", float(airframe.ct), "thrust per rotor F = ct w^2 [N/RPM^2]"),
              _define("QUAD_MJ_HOVER_RPM", float(airframe.hover_rpm), "[RPM]"),
              _define("QUAD_MJ_LAG_ON_THRUST", 1 if motor_model == "thrust" else 0,
                      "env.motor_model: the lag (30) acts on thrust (1) or on rotor speed (0)"),
              _define("QUAD_MJ_LAG_ON_COMMAND", 1 if motor_model == "command" else 0,
                      "env.motor_model=command: the lag acts on the normalized motor command u (1)"),
              *_curve_defines(airframe if motor_model == "command" else None),
              _define("QUAD_MJ_LAG_UP", float(1.0 - math.exp(-TICK / up_tc)),
                      f"1 - exp(-1 ms / {up_tc} s): one tick of the lag, speeding up"),
              _define("QUAD_MJ_LAG_DOWN", float(1.0 - math.exp(-TICK / down_tc)),
                      f"1 - exp(-1 ms / {down_tc} s): slowing down"),
              "", "/* The task's bounds: the guard disarms the policy outside them. */",
              _define("QUAD_MJ_MAX_POSITION_ERROR", float(task.bounds.max_position_error), "[m]"),
              _define("QUAD_MJ_MAX_TILT", float(task.bounds.max_tilt), "|roll|, |pitch| [rad]"),
              _define("QUAD_MJ_MAX_RATE", float(task.bounds.max_rate), "|P|, |Q|, |R| [rad/s]"),
              "", "/* The goal relative to where the policy is armed, world frame [m] (params quadmj.gx/gy/gz). */",
              "#define QUAD_MJ_GOAL_OFFSET {" + ", ".join(_c_float(v) for v in goal) + "}",
              "", "/* Firmware motor M1..M4 (front-right, rear-right, rear-left, front-left) -> quad_mj rotor "
                  "(0 front-left, 1 rear-left, 2 rear-right, 3 front-right). */",
              "#define QUAD_MJ_ROTOR_OF_MOTOR {" + ", ".join(str(r) for r in order) + "}",
              "", "void quad_mj_policy(const float obs[QUAD_MJ_OBS_DIM], float action[QUAD_MJ_ACTION_DIM]);",
              "void quad_mj_action_to_rpm(const float full_action[4], float rpm[4]);", "", "#endif", ""]
    return "\n".join(lines)


def policy_source(policy: ExportedPolicy, task: Task, airframe, source: str) -> str:
    """``quad_mj_policy.c``: the network (static layer buffers) and Action2RPM."""
    parts = c_header(policy, task, source)
    parts += ["", "#include <math.h>", "", '#include "quad_mj_policy.h"', ""]
    parts += c_network(policy, static_buffers=True)
    parts += c_mixer(task, airframe)
    return "\n".join(parts)


def memory_use(policy: ExportedPolicy, task: Task) -> dict:
    """Bytes the app adds: constants in flash (the weights, bounds, normalization, mixer), state in
    RAM (the layer buffers, the observation, the controller's memory), from the emitted arrays."""
    layers = list(policy.layers)
    weights = sum(layer.in_features * layer.out_features + layer.out_features for layer in layers[:-1])
    last = layers[-1]
    weights += policy.action_dim * (last.in_features + 1)
    const_floats = weights + 2 * policy.action_dim + 16 + (2 * task.observation_dim if policy.normalizes else 0)
    const_ints = task.action_dim + 4                                    # channelOf, rotorOf
    width = max(layer.out_features for layer in layers)
    ram_floats = {"layer buffers": 2 * width + (task.observation_dim if policy.normalizes else 0),
                  "observation": task.observation_dim,
                  "controller memory": 4 + 4 * task.action_history + (3 if task.error_integral else 0) + 4 + 4 + 3,
                  "logged and params": 4 + 4 + 3}
    ram_other = 4 + 4 + 1 + 1 + 1 + 1 + 1                              # counters and flags
    flash = 4 * const_floats + 4 * const_ints
    ram = 4 * sum(ram_floats.values()) + ram_other
    multiply_adds = sum(layer.in_features * layer.out_features for layer in layers[:-1]) + policy.action_dim * last.in_features
    return {"flash_const_bytes": flash, "ram_static_bytes": ram,
            "flash_fraction": flash / FLASH_BYTES, "ram_fraction": ram / RAM_BYTES,
            "flash_total_bytes": FLASH_BYTES, "ram_total_bytes": RAM_BYTES,
            "parameters": int(weights), "ram_floats": ram_floats, "multiply_adds": int(multiply_adds),
            # Cortex-M4F at 168 MHz: 3 to 8 cycles per multiply-add with its loads (-Os)
            "decision_us_estimate": [round(multiply_adds * c / 168.0) for c in (3, 8)]}


def host_size(folder: Path) -> dict | None:
    """``size`` of the app's two objects compiled on this host with ``-Os -DQUAD_MJ_SIL`` (a
    cross-check of :func:`memory_use`: x86-64 code, not Thumb-2), or None without gcc and size."""
    cc, size = shutil.which("gcc") or shutil.which("cc"), shutil.which("size")
    if cc is None or size is None:
        return None
    totals = {"text": 0, "data": 0, "bss": 0}
    frames: dict[str, int] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("quad_mj_policy", "quad_mj_controller"):
            obj = Path(tmp) / f"{name}.o"
            subprocess.run([cc, "-std=c99", "-Os", "-Wall", "-Wextra", "-Werror", "-DQUAD_MJ_SIL", "-fstack-usage",
                            f"-I{folder / 'src'}", "-c", str(folder / "src" / f"{name}.c"), "-o", str(obj)],
                           check=True, capture_output=True, text=True, cwd=tmp)
            out = subprocess.run([size, str(obj)], check=True, capture_output=True, text=True).stdout.splitlines()
            text, data, bss = (int(v) for v in out[-1].split()[:3])
            totals["text"] += text
            totals["data"] += data
            totals["bss"] += bss
            usage = obj.with_suffix(".su")
            if usage.is_file():          # "file:line:col:function<TAB>bytes<TAB>kind" per function
                for line in usage.read_text().splitlines():
                    where, size_text = line.split("\t")[:2]
                    frames[where.rsplit(":", 1)[-1]] = int(size_text)
    # the deepest call chain from the stabilizer: controllerOutOfTree -> (policy -> dense | mixer
    # -> prioritize -> largest_share, the last two with torque priority only)
    stack = None
    if "controllerOutOfTree" in frames:
        mixer = frames.get("quad_mj_action_to_rpm", 0) + frames.get("prioritize", 0) + frames.get("largest_share", 0)
        stack = frames["controllerOutOfTree"] + max(frames.get("quad_mj_policy", 0) + frames.get("dense", 0), mixer)
    return {"compiler": Path(cc).name, "flags": "-std=c99 -Os -DQUAD_MJ_SIL", **totals, "stack": stack}


def _curve_defines(airframe) -> list[str]:
    """The thrust curve T(u) = c0 + c1 u + c2 u^2 of the motor model ``command`` (zeros otherwise)."""
    c = airframe.thrust_curve.as_tuple() if airframe is not None else (0.0, 0.0, 0.0)
    return [_define(f"QUAD_MJ_THRUST_C{k}", float(v), f"thrust curve c{k} [N] of the normalized command")
            for k, v in enumerate(c)]


def _warnings(task: Task, airframe, motor_model: str) -> list[str]:
    notes = []
    rotor_max = airframe.ct * airframe.rpm_max ** 2
    if rotor_max > THRUST_MAX * (1 + 1e-6):
        notes.append(f"the trained rotors reach {rotor_max:.4f} N (ct rpm_max^2) but THRUST_MAX is {THRUST_MAX} N "
                     f"on a Crazyflie 2.1(+): commands above {THRUST_MAX} N are clipped by the firmware")
    if airframe.rpm_min < math.sqrt(THRUST_MIN / airframe.ct):
        notes.append(f"commands below THRUST_MIN = {THRUST_MIN:.4f} N per motor (rotor speed "
                     f"{math.sqrt(THRUST_MIN / airframe.ct):.0f} RPM) stop that motor (the firmware's thrust curve "
                     f"starts there); the policy was trained down to rpm_min = {airframe.rpm_min:.0f} RPM")
    if task.rotor_speed_observation:
        notes.append("the observed rotor speeds are the motor-lag model's estimate from the commands (the "
                     "Crazyflie measures none): exact on the nominal plant, open loop on the real motors")
    if task.sim2real.action_latency:
        notes.append(f"the policy was trained with an action latency of {task.sim2real.action_latency} control "
                     "periods; the controller adds none (the real latency is the firmware's own)")
    return notes


def readme(report: dict, task: Task) -> str:
    """The app's README.md: what is in the folder, how to build, flash, check and fly it."""
    mem = report["memory"]
    host = report.get("host_size")
    host_line = (f"- cross-check, this host's {host['compiler']} {host['flags']}: text {host['text']} B "
                 f"(code + constants), data {host['data']} B, bss {host['bss']} B\n") if host else ""
    notes = "".join(f"- {n}\n" for n in report["warnings"]) or "- none\n"
    stack_text = f": {host['stack']} B on this host (gcc -fstack-usage)" if host and host.get("stack") else \
        ": a few hundred bytes"
    layout = "\n".join(f"    {line}" for line in report["observation_layout"])
    return f"""# quad_mj policy: a Crazyflie out-of-tree controller

Written by `quad-mj export format=crazyflie` from run `{report['source']}` (task `{task.name}`,
airframe `{report['airframe']}`). The whole procedure (train, check, export, build, bench, fly) is
quad_mj's docs/deploy-crazyflie.md; this is the short form.

## Build and flash

    make CRAZYFLIE_BASE=/path/to/crazyflie-firmware          # the firmware checkout, with submodules
    make CRAZYFLIE_BASE=/path/to/crazyflie-firmware cload    # Crazyflie in bootloader mode, Crazyradio in
    make sil                                                 # host compile only (-DQUAD_MJ_SIL), no firmware

`app-config` enables the app layer, the out-of-tree controller (`CONFIG_CONTROLLER_OOT`) and the
battery-compensated thrust curve (`CONFIG_ENABLE_THRUST_BAT_COMPENSATED`; its `THRUST_MAX`
scales the commands: build with `EXTRA_CFLAGS=-DQUAD_MJ_THRUST_MAX=...` to override it).

## Fly

1. Select the controller: param `stabilizer.controller` = 6 (OutOfTree). With `quadmj.arm` = 0
   (the default) the firmware's PID flies, the policy runs alongside and is logged only.
2. Take off and hover with the PID (e.g. the high-level commander) using the Kalman estimator and
   a positioning system (Lighthouse, Loco, motion capture, Flow deck): the policy needs position
   and velocity.
3. Set `quadmj.arm` = 1: the policy flies from here. Its goal is the commander's absolute position
   on each axis that has one (`setpoint.mode == modeAbs`, e.g. the high-level commander's
   `go_to`), else the armed position plus `quadmj.gx/gy/gz` (exported: {tuple(report['goal_offset'])} m).
   The policy also turns to yaw 0 of the estimator's frame (its observation is the absolute yaw).
4. Set `quadmj.arm` = 0 to hand back to the PID. The guard does the same (and counts
   `quadmj.trips`) when the drone leaves the task's bounds: error > {task.bounds.max_position_error} m,
   tilt > {task.bounds.max_tilt} rad, rate > {task.bounds.max_rate} rad/s.

Log group `quadmj`: `f1`..`f4` the normalized force per motor M1..M4 (also while disarmed),
`ex`, `ey`, `ez` the observed position error, `aT`, `ax`, `ay`, `az` the action, `engaged`,
`trips`, `us` (microseconds the last decision took: check it is well under 1000).

## Bench check, propellers OFF

With `quadmj.arm` = 0, log `quadmj.f1`..`f4` and move the drone by hand: roll it right side down
and `f1`, `f2` (the right motors) rise; pitch it nose down and `f1`, `f4` (the front motors)
rise; yaw it counter-clockwise seen from above and `f1`, `f3` (the counter-clockwise propellers,
whose drag turns the body back clockwise) rise.

## Conventions

- frames: world z up; body x forward, y left, z up (the firmware's and quad_mj's);
  `state->attitudeQuaternion` (x, y, z, w) -> Z-Y-X Euler angles; `state->velocity` world frame;
  `sensors->gyro` deg/s -> rad/s. `state->attitude` is not read (legacy pitch sign).
- motors: M1 front-right, M2 rear-right, M3 rear-left, M4 front-left are quad_mj rotors
  {', '.join(str(r + 1) for r in report['rotor_of_motor'])}; spin on M1..M4 {tuple(report['spin_of_motor'])}
  (+1 counter-clockwise seen from above).
- decisions every {report['decision_ticks']} stabilizer ticks ({report['decision_period_s'] * 1000:.0f} ms), the rotor
  speeds held between them.
- commands: `controlModeForce`, `normalizedForces[m] = ct w^2 / THRUST_MAX`: the trained mixer's
  per-rotor speed, kept in [rpm_min, rpm_max] as in training ({'the torques kept before the thrust' if task.mixer_saturation == 'torque_priority' else 'each rotor clamped alone'}), as a force; the firmware's
  battery-compensated thrust curve makes that force. The force-torque mode would re-mix the wrench
  with the firmware's arm length and thrust-to-torque ratio and cap it its own way.

Observation ({task.observation_dim} floats):

{layout}

## Memory (STM32F405: 1 MB flash, 192 KB RAM)

- flash, constants (weights, bounds, mixer): {mem['flash_const_bytes']} B ({100 * mem['flash_fraction']:.2f} %)
- RAM, static state (layer buffers, observation, memory): {mem['ram_static_bytes']} B ({100 * mem['ram_fraction']:.2f} %);
  the stack the controller's calls take{stack_text} (the stabilizer task has 1.8 KB)
{host_line}- one decision: {mem['multiply_adds']} multiply-adds, about {mem['decision_us_estimate'][0]}-{mem['decision_us_estimate'][1]} us
  on the 168 MHz Cortex-M4F (an estimate: log `quadmj.us`)

## Notes

{notes}"""


def export_crazyflie(checkpoint: str | Path, out: str | Path, task_name: str | None = None,
                     goal=None) -> CrazyflieExport:
    """Write the Crazyflie app of the run's best policy into the folder ``out``; returns it with
    its report (also ``out/quad_mj_export.json``). ``goal``: x, y, z [m], the goal relative to the
    position where the policy is armed, used where the commander gives no absolute position."""
    checkpoint = Path(checkpoint)
    check_airframe(checkpoint)
    goal = _goal(goal)
    policy, task = load_exported(checkpoint, task_name)
    airframe = run_airframe(checkpoint)
    motor_model = run_motor_model(checkpoint)
    order = motor_rotor_order(airframe)
    folder = Path(out)
    (folder / "src").mkdir(parents=True, exist_ok=True)
    files = {"Makefile": crazyflie_c.MAKEFILE, "Kbuild": crazyflie_c.KBUILD, "app-config": crazyflie_c.APP_CONFIG,
             ".gitignore": crazyflie_c.GITIGNORE, "src/Kbuild": crazyflie_c.SRC_KBUILD,
             "src/quad_mj_policy.h": policy_header(policy, task, airframe, motor_model, goal, order),
             "src/quad_mj_policy.c": policy_source(policy, task, airframe, checkpoint.name),
             "src/quad_mj_controller.h": crazyflie_c.CONTROLLER_H,
             "src/quad_mj_controller.c": crazyflie_c.CONTROLLER_C,
             "src/quad_mj_firmware.h": crazyflie_c.FIRMWARE_H}
    for name, text in files.items():
        (folder / name).write_text(text)
    hover_force = airframe.hover_thrust / 4
    report = {"format": "crazyflie", "source": str(checkpoint), "task": task.name,
              "airframe": _airframe_name(checkpoint), "motor_model": motor_model,
              "observation_layout": layout_lines(task), "observation_dim": task.observation_dim,
              "channels": list(task.channels),
              "decision_ticks": int(round(task.action_repeat * CONTROL_PERIOD / TICK)),
              "decision_period_s": task.action_repeat * CONTROL_PERIOD,
              "rotor_of_motor": list(order), "spin_of_motor": [float(airframe.spin_directions[r]) for r in order],
              "thrust_max_n": THRUST_MAX, "rotor_thrust_max_n": airframe.ct * airframe.rpm_max ** 2,
              "hover_force_per_motor_n": hover_force, "hover_normalized_force": hover_force / THRUST_MAX,
              "goal_offset": list(goal), "memory": memory_use(policy, task), "host_size": host_size(folder),
              "warnings": _warnings(task, airframe, motor_model)}
    (folder / "quad_mj_export.json").write_text(json.dumps(report, indent=2) + "\n")
    (folder / "README.md").write_text(readme(report, task))
    return CrazyflieExport(folder, report)


def summary(report: dict) -> str:
    """Three lines for the terminal: where, memory, warnings."""
    mem = report["memory"]
    lines = [f"flash {mem['flash_const_bytes']} B constants ({100 * mem['flash_fraction']:.2f} % of 1 MB), "
             f"RAM {mem['ram_static_bytes']} B static ({100 * mem['ram_fraction']:.2f} % of 192 KB); "
             f"one decision {mem['multiply_adds']} multiply-adds, about {mem['decision_us_estimate'][0]}-"
             f"{mem['decision_us_estimate'][1]} us at 168 MHz"]
    host = report.get("host_size")
    if host:
        lines.append(f"host cross-check ({host['compiler']} -Os): text {host['text']} B, data {host['data']} B, "
                     f"bss {host['bss']} B, stack {host['stack']} B")
    lines += [f"note: {n}" for n in report["warnings"]]
    return "\n".join(lines)

