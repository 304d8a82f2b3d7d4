"""``quad-mj export``: a trained policy out of the simulator, as ONNX, as one C99 file, or as a
Crazyflie firmware app (:mod:`quad_mj.deploy.crazyflie`, which builds on the C generators here:
:func:`c_network`, :func:`c_mixer`).

    quad-mj export checkpoint=RUN format=onnx out=policy.onnx
    quad-mj export checkpoint=RUN format=c out=policy.c [task=goal3d]
    quad-mj export checkpoint=RUN format=crazyflie out=DIR [goal=x,y,z]

What leaves is the deterministic actor of the run's best policy, observation -> action: the MLP,
then the squashing onto the action bounds, ``low + (high - low) (tanh(x) + 1) / 2`` (for SAC and
PPO ``x`` is the mean of the tanh-normal, for DDPG and TD3 the network's output). The C file
also carries Action2RPM (25)-(29) of the nominal airframe, ``quad_mj_action_to_rpm``: what a
firmware needs between the action and the motors. The observation layout, its units and the
scaling are written at the top of each file and in docs/sim2real.md ("Leaving the simulator").
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch
from torch import nn

from quad_mj.sim.mixer import CHANNEL_NAMES
from quad_mj.rl.checkpoint import load_actor, run_airframe, run_task
from quad_mj.rl.normalization import norms_of
from quad_mj.tasks.task import Task

FORMATS = ("onnx", "c", "crazyflie")
_ACTIVATIONS = {nn.ReLU: "relu", nn.Tanh: "tanh", nn.ELU: "elu", nn.SiLU: "silu"}


class ExportedPolicy(nn.Module):
    """The deterministic actor as plain layers: the observation normalization if the run used
    one (``network.observation_norm``: ``clamp((obs - loc) / scale, -clip, clip)``),
    ``Linear``/activation pairs, the output rows that are the action (the mean half for a
    stochastic actor), and the tanh squashing."""

    def __init__(self, layers: list[nn.Linear], activation: type, action_dim: int, low, high, norm=None):
        super().__init__()
        self.layers = nn.ModuleList(layers)
        self.activation = activation()
        self.action_dim = action_dim
        self.register_buffer("low", torch.as_tensor(low, dtype=torch.float32))
        self.register_buffer("high", torch.as_tensor(high, dtype=torch.float32))
        self.normalizes = norm is not None
        if norm is not None:
            loc, scale, self.clip = norm
            self.register_buffer("obs_loc", torch.as_tensor(loc, dtype=torch.float32).clone())
            self.register_buffer("obs_scale", torch.as_tensor(scale, dtype=torch.float32).clone())

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        x = observation
        if self.normalizes:
            x = ((x - self.obs_loc) / self.obs_scale).clamp(-self.clip, self.clip)
        for layer in self.layers[:-1]:
            x = self.activation(layer(x))
        x = self.layers[-1](x)[..., :self.action_dim]
        return self.low + (self.high - self.low) * (torch.tanh(x) + 1.0) / 2.0


def exported_policy(actor, action_dim: int) -> ExportedPolicy:
    """The :class:`ExportedPolicy` of a TorchRL actor from :mod:`quad_mj.rl.agents`."""
    linears = [m for m in actor.modules() if isinstance(m, nn.Linear)]
    activations = {type(m) for m in actor.modules() if type(m) in _ACTIVATIONS}
    if not linears or len(activations) != 1:
        raise ValueError("the actor is not a plain MLP with one activation type; it cannot be exported")
    bounds = _action_bounds(actor)
    layers = [nn.Linear(m.in_features, m.out_features) for m in linears]
    for new, old in zip(layers, linears):
        new.load_state_dict(old.state_dict())
    norm = norms_of(actor).get("observation")
    if norm is not None:
        norm = (norm.stat("loc").detach(), norm.stat("scale").detach(), norm.clip)
    return ExportedPolicy(layers, activations.pop(), action_dim, *bounds, norm=norm).eval()


def _action_bounds(actor) -> tuple[torch.Tensor, torch.Tensor]:
    """The actor's [low, high]: the tanh-normal's bounds, or the TanhModule's action spec."""
    for module in actor.modules():
        kwargs = getattr(module, "distribution_kwargs", None)
        if kwargs and "low" in kwargs:
            return torch.as_tensor(kwargs["low"]).clone(), torch.as_tensor(kwargs["high"]).clone()
        spec = getattr(module, "spec", None)
        if spec is not None and "action" in getattr(spec, "keys", lambda: [])():
            space = spec["action"].space
            return space.low.clone(), space.high.clone()
    raise ValueError("cannot find the actor's action bounds")


def layout_lines(task: Task) -> list[str]:
    """The observation layout as text: index range, name, units, each field read by name from
    :attr:`Task.observation_layout`."""
    units = {"position_error": "p - p_goal [m], inertial frame" + (
                f", scaled down to norm <= {task.position_error_clip} m" if math.isfinite(task.position_error_clip) else ""),
             "euler": "Z-Y-X Euler angles (phi, theta, psi) [rad]",
             "body_velocity": "(U, V, W) = R_ib^T v [m/s], body frame",
             "body_rates": "(P, Q, R) [rad/s], body frame",
             "previous_action": "the full 4-channel action of the last decision, clipped to [-1, 1] (locked channels 0)",
             "rotor_speed": "realized rotor speeds w_i / w_hover - 1",
             "action_history": f"the {task.action_history} full actions before the previous one, most recent first",
             "error_integral": f"integral of the observed position error over the episode [m s], clipped to "
                               f"+-{task.error_integral}" + (
                f", growing only while the error's norm is <= {task.error_integral_radius} m (held outside)"
                if math.isfinite(task.error_integral_radius) else "")}
    return [f"obs[{part.start}:{part.stop}]  {name}: {units[name]}"
            for name, part in task.observation_layout.slices.items()]


def _c_float(value: float) -> str:
    """A C float literal that parses back to the same float32 (always with a dot or exponent)."""
    text = f"{float(value):.9g}"
    return text + ("f" if any(c in text for c in ".en") else ".0f")


def _c_array(name: str, values: np.ndarray) -> str:
    """A C99 float array of ``values`` (1-D or 2-D), nested braces per row."""
    values = np.asarray(values, dtype=np.float32)

    def row(r):
        return "{" + ", ".join(_c_float(v) for v in r) + "}"
    body = row(values) if values.ndim == 1 else "{\n  " + ",\n  ".join(row(r) for r in values) + "}"
    dims = "".join(f"[{d}]" for d in values.shape)
    return f"static const float {name}{dims} = {body};"


def c_header(policy: ExportedPolicy, task: Task, source: str) -> list[str]:
    """The comment that opens an exported C file: what ``quad_mj_policy`` takes and returns (the
    observation layout with its units, the action's scales) and what ``quad_mj_action_to_rpm`` does."""
    obs_dim, action_dim = policy.layers[0].in_features, policy.action_dim
    parts = ["/* quad_mj policy, exported by `quad-mj export` from " + source + ".",
             " *",
             f" * quad_mj_policy(obs, action): observation ({obs_dim} floats) -> action ({action_dim} floats) of the",
             f" * task {task.name!r}, channels " + ", ".join(CHANNEL_NAMES[c] for c in task.channels) + ".",
             " * Observation layout:"]
    parts += [" *   " + line for line in layout_lines(task)]
    parts += [" * Action: each entry in [low, high] of the actor's bounds, a fraction of the channel's full scale:",
              f" *   thrust T = T_hover (1 + {task.alpha_thrust} a_T), torques tau = (tau_x, tau_y, tau_z) scale "
              f"{tuple(task.tau_scale)} N m x a.",
              f" * One decision every {task.action_repeat} x 5 ms; quad_mj_action_to_rpm maps the full action to rotor",
              " * speeds [RPM] as the simulator's mixer does (25)-(29), for the airframe the run was trained on.",
              " */"]
    return parts


def c_network(policy: ExportedPolicy, static_buffers: bool = False) -> list[str]:
    """C99 lines of the network: the weights (``static const float``, flash on a microcontroller),
    the activation, ``dense`` and ``void quad_mj_policy(const float obs[QUAD_MJ_OBS_DIM], float
    action[QUAD_MJ_ACTION_DIM])`` (the two sizes are macros the including file defines).

    ``static_buffers``: the layer outputs live in static arrays rather than on the stack (a
    firmware task's stack is small: the Crazyflie's stabilizer task has 1.8 KB), at the cost of
    that RAM for good and of re-entrancy."""
    layers = list(policy.layers)
    act = _ACTIVATIONS[type(policy.activation)]
    action_dim = policy.action_dim
    width = max(layer.out_features for layer in layers)
    parts = []
    for i, layer in enumerate(layers):
        w = layer.weight.detach().numpy()
        b = layer.bias.detach().numpy()
        if i == len(layers) - 1:
            w, b = w[:action_dim], b[:action_dim]
        parts += [_c_array(f"W{i}", w), _c_array(f"B{i}", b)]
    parts += [_c_array("LOW", policy.low.numpy()), _c_array("HIGH", policy.high.numpy()), ""]
    if policy.normalizes:
        parts += ["/* network.observation_norm: x = clamp((obs - OBS_LOC) / OBS_SCALE, -OBS_CLIP, OBS_CLIP). */",
                  _c_array("OBS_LOC", policy.obs_loc.numpy()), _c_array("OBS_SCALE", policy.obs_scale.numpy()),
                  f"#define OBS_CLIP {_c_float(policy.clip)}", ""]
    activation = {"relu": "return x > 0.0f ? x : 0.0f;", "tanh": "return tanhf(x);",
                  "elu": "return x > 0.0f ? x : expf(x) - 1.0f;", "silu": "return x / (1.0f + expf(-x));"}[act]
    parts += [f"static float activation(float x) {{ {activation} }}", "",
              "static void dense(const float *w, const float *b, int in, int out, const float *x, float *y, int act) {",
              "  for (int o = 0; o < out; o++) {",
              "    float s = b[o];",
              "    for (int i = 0; i < in; i++) s += w[o * in + i] * x[i];",
              "    y[o] = act ? activation(s) : s;",
              "  }",
              "}", ""]
    if static_buffers:
        parts += ["/* The layer outputs, static: no stack beyond a few words. */",
                  f"static float layer_a[{width}], layer_b[{width}];"]
        if policy.normalizes:
            parts.append("static float normalized[QUAD_MJ_OBS_DIM];")
        parts += ["", "void quad_mj_policy(const float obs[QUAD_MJ_OBS_DIM], float action[QUAD_MJ_ACTION_DIM]) {",
                  "  float *a = layer_a, *b = layer_b;"]
    else:
        parts += ["void quad_mj_policy(const float obs[QUAD_MJ_OBS_DIM], float action[QUAD_MJ_ACTION_DIM]) {",
                  f"  float a[{width}], b[{width}];"]
    src = "obs"
    if policy.normalizes:
        parts += ["  float *x = normalized;" if static_buffers else "  float x[QUAD_MJ_OBS_DIM];",
                  "  for (int i = 0; i < QUAD_MJ_OBS_DIM; i++) {",
                  "    float v = (obs[i] - OBS_LOC[i]) / OBS_SCALE[i];",
                  "    x[i] = v < -OBS_CLIP ? -OBS_CLIP : (v > OBS_CLIP ? OBS_CLIP : v);",
                  "  }"]
        src = "x"
    for i, layer in enumerate(layers):
        out = layer.out_features if i < len(layers) - 1 else action_dim
        dst = "a" if i % 2 == 0 else "b"
        last = i == len(layers) - 1
        parts.append(f"  dense(&W{i}[0][0], B{i}, {layer.in_features}, {out}, {src}, {dst}, {0 if last else 1});")
        src = dst
    parts += ["  for (int k = 0; k < QUAD_MJ_ACTION_DIM; k++)",
              f"    action[k] = LOW[k] + (HIGH[k] - LOW[k]) * (tanhf({src}[k]) + 1.0f) * 0.5f;",
              "}", ""]
    return parts


def c_mixer(task: Task, airframe) -> list[str]:
    """C99 lines of ``void quad_mj_action_to_rpm(const float full_action[4], float rpm[4])``:
    Action2RPM (25)-(29) of ``airframe`` with the task's thrust and torque scales and its
    saturation (:data:`quad_mj.sim.mixer.SATURATIONS`), rotors in quad_mj's order (1 front-left,
    2 rear-left, 3 rear-right, 4 front-right for the x layout)."""
    pinv = np.asarray(airframe.allocation_pinv)
    lo, hi = _c_float(airframe.rpm_min), _c_float(airframe.rpm_max)
    lines = ["/* (25)-(29): full action (a_T, a_tau_x, a_tau_y, a_tau_z), locked channels 0, -> rotor speeds [RPM]. */",
             _c_array("PINV", pinv), ""]
    priority = task.mixer_saturation == "torque_priority"
    if priority:
        lines += [
            "/* Torque priority (quad_mj.sim.mixer): a command some rotor cannot make keeps its torques and gives",
            " * up thrust; the largest share k in [0, 1] of the torque part t with some thrust in every rotor's range. */",
            "static float largest_share(const float lo[4], const float hi[4], const float base[4], const float t[4]) {",
            "  float k = 1.0f;",
            "  for (int r = 0; r < 4; r++)",
            "    for (int s = 0; s < 4; s++) {",
            "      float dt = t[s] - t[r];",
            "      if (dt > 1e-6f * (fabsf(t[s]) + fabsf(t[r]))) {   /* equal to rounding: no bound */",
            "        float bound = (hi[s] - base[s] - lo[r] + base[r]) / dt;",
            "        bound = bound > 0.0f ? bound : 0.0f;",
            "        k = bound < k ? bound : k;",
            "      }",
            "    }",
            "  return k;",
            "}",
            "",
            "static void prioritize(const float u[4], float w2[4]) {",
            f"  const float lo2 = {lo} * {lo}, hi2 = {hi} * {hi};",
            "  float lo[4], hi[4], zero[4] = {0.0f, 0.0f, 0.0f, 0.0f}, t_rp[4], t_y[4], base[4];",
            "  for (int r = 0; r < 4; r++) {",
            "    lo[r] = lo2 / PINV[r][0];",
            "    hi[r] = hi2 / PINV[r][0];",
            "    t_rp[r] = (PINV[r][1] * u[1] + PINV[r][2] * u[2]) / PINV[r][0];",
            "    t_y[r] = PINV[r][3] * u[3] / PINV[r][0];",
            "  }",
            "  float k_rp = largest_share(lo, hi, zero, t_rp);",
            "  for (int r = 0; r < 4; r++) base[r] = k_rp * t_rp[r];",
            "  float k_y = largest_share(lo, hi, base, t_y);",
            "  float t_lo = -INFINITY, t_hi = INFINITY;",
            "  for (int r = 0; r < 4; r++) {",
            "    base[r] += k_y * t_y[r];",
            "    t_lo = fmaxf(t_lo, lo[r] - base[r]);",
            "    t_hi = fminf(t_hi, hi[r] - base[r]);",
            "  }",
            "  float thrust = u[0] < t_lo ? t_lo : (u[0] > t_hi ? t_hi : u[0]);",
            "  for (int r = 0; r < 4; r++) w2[r] = PINV[r][0] * (thrust + base[r]);",
            "}",
            ""]
    body = ["void quad_mj_action_to_rpm(const float full_action[4], float rpm[4]) {",
            "  float a[4], u[4], w2[4];",
            "  for (int k = 0; k < 4; k++) a[k] = full_action[k] < -1.0f ? -1.0f : (full_action[k] > 1.0f ? 1.0f : full_action[k]);",
            f"  u[0] = {_c_float(airframe.hover_thrust)} * (1.0f + {_c_float(task.alpha_thrust)} * a[0]);",
            f"  u[1] = {_c_float(task.tau_scale[0])} * a[1];",
            f"  u[2] = {_c_float(task.tau_scale[1])} * a[2];",
            f"  u[3] = {_c_float(task.tau_scale[2])} * a[3];",
            *(["  int inside = 1;"] if priority else []),
            "  for (int r = 0; r < 4; r++) {",
            "    w2[r] = PINV[r][0] * u[0] + PINV[r][1] * u[1] + PINV[r][2] * u[2] + PINV[r][3] * u[3];",
            *([f"    inside &= w2[r] >= {lo} * {lo} && w2[r] <= {hi} * {hi};"] if priority else []),
            "  }",
            *(["  if (!inside) prioritize(u, w2);"] if priority else []),
            "  for (int r = 0; r < 4; r++) {",
            "    float w = sqrtf(w2[r] > 0.0f ? w2[r] : 0.0f);",
            f"    rpm[r] = w < {lo} ? {lo} : (w > {hi} ? {hi} : w);",
            "  }",
            "}", ""]
    return lines + body


def to_c(policy: ExportedPolicy, task: Task, airframe, source: str) -> str:
    """One dependency-free C99 file: the weights, ``quad_mj_policy`` and ``quad_mj_action_to_rpm``."""
    parts = c_header(policy, task, source)
    parts += ["", "#include <math.h>", "",
              f"#define QUAD_MJ_OBS_DIM {policy.layers[0].in_features}", f"#define QUAD_MJ_ACTION_DIM {policy.action_dim}", ""]
    parts += c_network(policy)
    parts += c_mixer(task, airframe)
    return "\n".join(parts)


def load_exported(checkpoint: str | Path, task_name: str | None = None) -> tuple[ExportedPolicy, Task]:
    """The run's best policy as an :class:`ExportedPolicy`, with the task it flies; refuses a
    checkpoint whose observation or action size is not the task's (naming both layouts)."""
    task = run_task(checkpoint, task_name)
    actor, saved = load_actor(checkpoint, None)
    if saved["obs_dim"] != task.observation_dim or saved["action_dim"] != task.action_dim:
        raise ValueError(f"checkpoint {checkpoint} holds an actor of observation size {saved['obs_dim']} and action size "
                         f"{saved['action_dim']}, but task {task.name!r} with this run's observation options has the "
                         f"layout {list(task.observation_layout.names)} ({task.observation_dim} values) and "
                         f"{task.action_dim} actions; export with the task the run was trained on")
    return exported_policy(actor, task.action_dim), task


def export(checkpoint: str | Path, fmt: str, out: str | Path, task_name: str | None = None, **options) -> Path:
    """Write the run's best policy to ``out`` as ``fmt`` (onnx | c | crazyflie); returns the path.
    ``crazyflie`` writes a firmware app into the folder ``out`` (:func:`quad_mj.deploy.crazyflie.export_crazyflie`,
    which takes the ``options``)."""
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    if fmt == "crazyflie":
        from quad_mj.deploy.crazyflie import export_crazyflie
        return export_crazyflie(checkpoint, out, task_name, **options).folder
    if options:
        raise ValueError(f"format={fmt} takes no options {sorted(options)} (they are format=crazyflie's)")
    policy, task = load_exported(checkpoint, task_name)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "onnx":
        dummy = torch.zeros(1, task.observation_dim)
        torch.onnx.export(policy, (dummy,), str(out), input_names=["observation"], output_names=["action"],
                          dynamic_axes={"observation": {0: "batch"}, "action": {0: "batch"}}, dynamo=False)
        import onnx
        model = onnx.load(str(out))
        model.doc_string = "quad_mj policy; observation layout: " + "; ".join(layout_lines(task))
        onnx.save(model, str(out))
    else:
        out.write_text(to_c(policy, task, run_airframe(checkpoint), str(Path(checkpoint).name)))
    return out
