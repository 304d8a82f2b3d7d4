"""Checkpoints: atomic writes, clear errors, save and resume, warm starts, policy loading.

Run directory layout::

    RUN_DIR/config.yaml           the resolved config of the run
    RUN_DIR/checkpoint.pt         the last checkpoint (everything needed to resume)
    RUN_DIR/best_policy.pt        the actor of the best evaluation so far, with its metadata
    RUN_DIR/train.csv, eval.csv   progress logs; tb/ TensorBoard; flights/ eval recordings

Every file is written to a temporary name in the same directory, flushed to disk and then
renamed over the old one (``os.replace`` is atomic on POSIX), so a run killed at any moment
(SIGKILL included) leaves the previous complete checkpoint in place.

Loading never runs code. A ``.pt`` file holds tensors and plain Python values only, and is read
with ``torch.load(weights_only=True)``, whose unpickler builds nothing else; a checkpoint of
format 1 (quad_mj 0.1: the numpy RNG state and the replay buffer as a TensorDict) is read the same
way with exactly those types allowed. A file that asks for anything more (a tampered or foreign
pickle) is refused with a one-line error naming it, before any of it runs.
"""

from __future__ import annotations

import io
import os
import pickle
import random
import re
import tempfile
from pathlib import Path

import numpy as np
import torch
import yaml
from omegaconf import DictConfig, OmegaConf

from quad_mj.envs.core import privileged_layout
from quad_mj.rl.agents import (
    Agent,
    action_limit,
    make_deterministic_actor,
    make_stochastic_actor,
    numpy_policy,
)
from quad_mj.rl.config import airframe_of, train_task
from quad_mj.rl.config_keys import MissingConfigKey, missing_key_message, reads_config
from quad_mj.rl.torchrl_private import format1_checkpoint_types
from quad_mj.tasks.layout import Layout
from quad_mj.tasks.task import Task, get_task

FORMAT_VERSION = 2
"""2: tensors and plain Python values only; 1 (quad_mj 0.1): also numpy arrays (the RNG state)
and the replay buffer as a TensorDict, still read (:func:`safe_torch_load`)."""
READABLE_FORMATS = (1, 2)
CHECKPOINT = "checkpoint.pt"
BEST_POLICY = "best_policy.pt"
ACTOR_PREFIXES = ("actor_network_params", "target_actor_network_params")
"""Where a loss's state dict keeps the actor's parameters; every other parameter is a critic's."""
MUST_MATCH = ("algo.name", "task", "network.hidden_sizes", "network.activation",
              "env.rotor_speed_observation", "env.action_repeat", "network.action_limit",
              "env.position_error_clip", "env.action_history", "env.error_integral", "env.error_integral_radius",
              "network.asymmetric_critic", "network.critic_memory",
              "env.airframe", "env.torque_scale", "network.observation_norm", "network.critic_hidden_sizes", "network.critic_layer_norm",
              "optim.n_steps")
IMPLIED_BY_OLDER_CONFIGS = {
    "network.observation_norm": False, "network.critic_hidden_sizes": None,
    "network.critic_layer_norm": False, "optim.n_steps": 1, "env.action_repeat": 1, "network.action_limit": None,
    "env.position_error_clip": None, "env.action_history": 0, "env.error_integral": 0.0,
    "env.error_integral_radius": None, "network.asymmetric_critic": False, "network.critic_memory": False,
    "env.airframe": "table1", "network.observation_norm_clip": 10.0, "env.horizon": None, "env.dwell_time": None,
    "env.crash_penalty": 0.0, "env.alpha_thrust": None, "env.sim2real": None, "env.randomization": None,
    "env.sensors": None, "env.wind": None, "env.action_latency": None, "env.motor_noise": None,
    "env.motor_noise_hold": None, "env.proportional_conditions": False, "env.initial_state": None,
    "optim.lr_end": None, "env.torque_scale": None, "env.mixer_saturation": "clamp", "env.reward_weights": None,
    "train.starts_curriculum": None, "eval.background": False,
    "phases_max_minutes": None}
"""Migration table of saved configs: for each key added to ``experiments/`` after some runs were
saved, what a config written before the key existed implies (how that older version behaved,
which the key's value in config.yaml reproduces). It is read for saved configs only (a
checkpoint's, a run directory's config.yaml: :func:`saved_config`, and the checkpoint's side of
:func:`check_compatible`), never as a default of the config a run is started with:
``load_config`` composes that from experiments/, where every default lives, and a key it lacks
is an error (:mod:`quad_mj.rl.config_keys`)."""


def atomic_write_bytes(path: Path, data: bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def plain(obj):
    """``obj`` with numpy arrays as tensors and numpy scalars as Python numbers, recursively: what
    ``torch.load(weights_only=True)`` reads back without allowing any other type."""
    if isinstance(obj, dict):
        return {k: plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(plain(v) for v in obj)
    if isinstance(obj, np.ndarray):
        return torch.from_numpy(np.array(obj))
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def atomic_torch_save(obj, path: Path) -> None:
    buffer = io.BytesIO()
    torch.save(plain(obj), buffer)
    atomic_write_bytes(path, buffer.getvalue())


class UnsafeCheckpoint(ValueError):
    """A checkpoint file that asks the unpickler for more than tensors and plain values."""


def safe_torch_load(path: Path) -> dict:
    """A quad_mj checkpoint, read with ``torch.load(weights_only=True)`` (format 1's numpy and
    TensorDict types allowed, nothing else): no code in the file runs. Errors a user can act on:
    FileNotFoundError, :class:`UnsafeCheckpoint` for a file that wants other types, ValueError for
    a corrupt or foreign one."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        try:
            obj = torch.load(path, map_location="cpu", weights_only=True)
        except pickle.UnpicklingError:
            with torch.serialization.safe_globals(format1_checkpoint_types()):
                obj = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        wanted = re.findall(r"GLOBAL ([\w.]+)", str(err))
        raise UnsafeCheckpoint(
            f"checkpoint {path} refused: it asks to load {', '.join(sorted(set(wanted))) or 'objects'}, which no "
            "quad_mj checkpoint holds (a tampered or foreign file); nothing in it was run") from None
    except Exception as err:  # truncated zip, random bytes
        raise ValueError(f"checkpoint {path} is corrupt or truncated ({type(err).__name__}: {err}); "
                         "delete it to start over, or restore it from a copy") from None
    if not isinstance(obj, dict) or obj.get("format") not in READABLE_FORMATS:
        raise ValueError(f"{path} is not a quad_mj checkpoint (formats {', '.join(map(str, READABLE_FORMATS))})")
    return obj


def rng_state() -> dict:
    name, keys, *rest = np.random.get_state()
    return {"torch": torch.get_rng_state(), "numpy": (name, torch.from_numpy(keys.astype(np.int64)), *rest),
            "python": random.getstate()}


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    name, keys, *rest = state["numpy"]        # the key array saved as a tensor (format 2) or an array (1)
    np.random.set_state((name, np.asarray(keys, dtype=np.uint32), *rest))
    random.setstate(state["python"])


_ABSENT = object()


def _get(cfg: dict, dotted: str):
    node = cfg
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return _ABSENT
        node = node[part]
    return node


def _saved_value(saved_cfg: dict, dotted: str):
    """``dotted`` of a saved config, or what :data:`IMPLIED_BY_OLDER_CONFIGS` says a config
    without it implies (None for a key it does not list)."""
    value = _get(saved_cfg, dotted)
    return IMPLIED_BY_OLDER_CONFIGS.get(dotted) if value is _ABSENT else value


def _run_value(cfg: dict, dotted: str):
    """``dotted`` of this run's config, which holds every key (MissingConfigKey if not)."""
    value = _get(cfg, dotted)
    if value is _ABSENT:
        raise MissingConfigKey(missing_key_message(dotted))
    return value


def saved_config(saved: dict) -> DictConfig:
    """A config saved by a run (its checkpoint's, its config.yaml) as a DictConfig, with each key
    of :data:`IMPLIED_BY_OLDER_CONFIGS` that it lacks (it was written before the key existed) set
    to what the table says."""
    cfg = OmegaConf.create(saved)
    for dotted, value in IMPLIED_BY_OLDER_CONFIGS.items():
        if _get(saved, dotted) is _ABSENT:
            OmegaConf.update(cfg, dotted, value, force_add=True)
    if _get(saved, "env.proportional_conditions") is _ABSENT and _get(saved, "env.airframe") == "crazyflie":
        cfg.env.airframe = "crazyflie_foerster"      # 0.2's crazyflie: cf2x (quad_mj 0.3 names L2F's so)
    return cfg


def check_compatible(saved_cfg: dict, cfg: dict, path: Path, keys=MUST_MATCH) -> None:
    """Raise ValueError naming every field where a checkpoint's config (``saved_cfg``, migrated
    by :data:`IMPLIED_BY_OLDER_CONFIGS`) differs from this run's ``cfg``."""
    diffs = [f"{k}: checkpoint has {_saved_value(saved_cfg, k)!r}, this run has {_run_value(cfg, k)!r}"
             for k in keys if _saved_value(saved_cfg, k) != _run_value(cfg, k)]
    if diffs:
        raise ValueError(f"checkpoint {path} does not match this run's config:\n  " + "\n  ".join(diffs)
                         + "\nresume with the run's own config, or start a new run (another out=)")


# ---- replay buffer ---------------------------------------------------------------------------

def buffer_state(buffer) -> dict | None:
    """The replay buffer's ``n`` transitions (copies: ``torch.save`` of a view writes the whole
    storage it views, which is the buffer's full capacity, ``replay.size``) and its writer."""
    if buffer is None or len(buffer) == 0:
        return None
    n = len(buffer)
    return {"data": buffer.storage[:n].clone().to_dict(), "size": n, "writer": buffer.writer.state_dict()}


def load_buffer_state(buffer, state: dict | None) -> None:
    if buffer is None or state is None:
        return
    data = state["data"]
    if isinstance(data, dict):                # format 2: the TensorDict's entries, as a dict of tensors
        from tensordict import TensorDict
        data = TensorDict(data, batch_size=[state["size"]])
    buffer.extend(data)
    buffer.writer.load_state_dict(state["writer"])


# ---- policies for evaluation -----------------------------------------------------------------

def run_config(run_dir: str | Path) -> dict:
    path = Path(run_dir) / "config.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} is not a quad_mj run directory (no config.yaml)")
    return yaml.safe_load(path.read_text())


def run_task(run_dir: str | Path, task_name: str | None = None) -> Task:
    """The task a run trained on, with its options (rotor-speed observation, action repeat,
    reward variants); ``task_name`` evaluates the run on another task with the same options."""
    cfg = saved_config(run_config(run_dir))
    if task_name:
        cfg.task = task_name
    return train_task(cfg)


def run_airframe(run_dir: str | Path):
    """The airframe a run trained on (``env.airframe``)."""
    return airframe_of(saved_config(run_config(run_dir)))


def run_motor_model(run_dir: str | Path) -> str:
    """The motor model a run trained on (``env.motor_model``; ``rpm`` for a run saved before the key)."""
    return str(saved_config(run_config(run_dir)).env.motor_model or "rpm")


def load_actor(run_dir: str | Path, task: Task | None = None):
    """(actor module, saved dict) of a run's best policy (or its last checkpoint)."""
    run_dir = Path(run_dir)
    path = run_dir / BEST_POLICY
    if not path.is_file():
        path = run_dir / CHECKPOINT
    saved = safe_torch_load(path)
    cfg = saved_config(saved["config"])
    obs_dim, action_dim = saved["obs_dim"], saved["action_dim"]
    if task is not None and (task.observation_dim != obs_dim or task.action_dim != action_dim):
        raise ValueError(f"run {run_dir} was trained with obs/action dims ({obs_dim}, {action_dim}); "
                         f"task {task.name!r} has ({task.observation_dim}, {task.action_dim})")
    if task is not None:     # the same size is not enough: the same fields, in the same order
        trained = list(train_task(cfg).observation_layout)
        if trained != list(task.observation_layout):
            show = lambda fields: ", ".join(f"{name} ({size})" for name, size in fields)
            raise ValueError(f"run {run_dir} observes [{show(trained)}]; task {task.name!r} observes "
                             f"[{show(task.observation_layout)}]: fly it with the run's own observation options "
                             "(env.rotor_speed_observation, env.action_history, env.error_integral)")
    make = make_stochastic_actor if cfg.algo.name in ("sac", "ppo") else make_deterministic_actor
    actor = make(obs_dim, action_dim, cfg)
    actor.load_state_dict(saved["actor"] if "actor" in saved else _actor_state(saved["loss"]))
    actor.eval()
    return actor, saved


def _actor_state(loss_state: dict) -> dict:
    """The actor's parameters inside a loss module's state dict (a checkpoint.pt)."""
    prefix = "actor_network_params."
    return {k[len(prefix):]: v for k, v in loss_state.items() if k.startswith(prefix)}


def load_policy(run_dir: str | Path, task: Task | None = None):
    """The best-eval actor of a run as a numpy policy (N, obs) -> (N, k), deterministic."""
    return numpy_policy(load_actor(run_dir, task)[0])


# ---- save and resume --------------------------------------------------------------------------

def save_checkpoint(run_dir: Path, agent: Agent, buffer, counters: dict, cfg: DictConfig, task) -> None:
    state = {
        "format": FORMAT_VERSION, "config": OmegaConf.to_container(cfg, resolve=True),
        "obs_dim": task.observation_dim, "action_dim": task.action_dim,
        "loss": agent.loss.state_dict(),
        "optimizers": {k: o.state_dict() for k, o in agent.optimizers.items()},
        "exploration": agent.exploration.state_dict() if agent.exploration is not None else None,
        "counters": dict(counters), "rng": rng_state(),
        "buffer": buffer_state(buffer),
    }
    atomic_torch_save(state, run_dir / CHECKPOINT)


def save_best_policy(run_dir: Path, agent: Agent, cfg: DictConfig, task, evaluation: dict, counters,
                     actor_state: dict | None = None) -> None:
    """RUN/best_policy.pt: the actor (or ``actor_state``, the weights a background evaluation
    flew) with its config, evaluation and counters."""
    atomic_torch_save({
        "format": FORMAT_VERSION, "config": OmegaConf.to_container(cfg, resolve=True),
        "obs_dim": task.observation_dim, "action_dim": task.action_dim,
        "actor": agent.actor.state_dict() if actor_state is None else actor_state,
        "evaluation": evaluation, "counters": dict(counters),
    }, run_dir / BEST_POLICY)


def restore(run_dir: Path, agent: Agent, buffer, cfg: DictConfig) -> dict:
    saved = safe_torch_load(run_dir / CHECKPOINT)
    check_compatible(saved["config"], OmegaConf.to_container(cfg, resolve=True), run_dir / CHECKPOINT)
    agent.loss.load_state_dict(saved["loss"])
    for k, o in agent.optimizers.items():
        o.load_state_dict(saved["optimizers"][k])
        for group in o.param_groups:    # resume=true optim.lr=X continues at the new rate
            group["lr"] = float(cfg.optim.lr)
    old_lr = saved["config"]["optim"]["lr"]
    if float(old_lr) != float(cfg.optim.lr):
        print(f"quad-mj train: learning rate {old_lr} -> {cfg.optim.lr} from here on")
        with open(run_dir / "resumes.txt", "a") as f:
            f.write(f"env_steps {saved['counters']['env_steps']}: optim.lr {old_lr} -> {cfg.optim.lr}\n")
    if agent.exploration is not None and saved["exploration"] is not None:
        agent.exploration.load_state_dict(saved["exploration"])
    load_buffer_state(buffer, saved["buffer"])
    set_rng_state(saved["rng"])
    return saved["counters"]


# ---- warm start (curriculum) -----------------------------------------------------------------

@reads_config
def warm_start(agent: Agent, source_dir: str | Path, task, cfg: DictConfig) -> list[str]:
    """Copy a finished run's networks into this agent, mapping action channels by name.

    The observation layout is the same for every task (it holds the full 4-channel previous
    action), so the hidden layers copy as they are. What depends on the unlocked channels is
    mapped channel by channel: the actor's output rows (loc and scale halves for a stochastic
    actor) and the critic's action input columns. A channel the source did not have starts at
    zero weight (its action starts at 0 = hover thrust / zero torque, and the critic ignores it
    until trained). A run that observes more than its source (``env.error_integral``,
    ``env.action_history``, ``env.rotor_speed_observation`` added) starts with zero weights on the
    new entries, so it flies as the source did until it learns to use them
    (:func:`observation_columns`). Optimizer states and SAC's temperature start fresh.

    ``train.init_rescale``: where this run's actor commands more per unit of output than the
    source's (a wider ``env.alpha_thrust`` or ``network.action_limit``), the actor's mean rows
    are scaled by source/this (:func:`channel_command_scale`), so that it starts by commanding
    the thrust and torques the source did (exactly where the tanh is linear, near hover) and not
    proportionally more.
    """
    saved = safe_torch_load(Path(source_dir) / CHECKPOINT)
    src_cfg = saved["config"]
    if src_cfg["algo"]["name"] != cfg.algo.name:
        raise ValueError(f"init_from: {source_dir} was trained with {src_cfg['algo']['name']}, "
                         f"this run uses {cfg.algo.name}")
    src_channels = tuple(get_task(src_cfg["task"]).channels)
    dst_channels = tuple(task.channels)
    obs_dim = task.observation_dim
    src_config = saved_config(src_cfg)          # migrated: a source saved by an older version reads as it did
    src_task = train_task(src_config)
    # what each network's first layer reads: (source layout, this run's layout)
    inputs = {"actor": (src_task.observation_layout, task.observation_layout)}
    asymmetric = bool(cfg.network.asymmetric_critic)
    if asymmetric != bool(src_config.network.asymmetric_critic):
        raise ValueError(f"init_from: {source_dir} was trained with network.asymmetric_critic="
                         f"{str(not asymmetric).lower()}, this run with {str(asymmetric).lower()}: its critics "
                         "read other inputs; set network.asymmetric_critic as the source had it")
    inputs["critic"] = ((privileged_layout(src_task, bool(src_config.network.critic_memory)),
                         privileged_layout(task, bool(cfg.network.critic_memory)))
                        if asymmetric else inputs["actor"])
    # per network: (source input size, this run's, the shared entries' columns where the input grew)
    reads = {net: (src.size, dst.size, shared_columns(src, dst) if src != dst else None)
             for net, (src, dst) in inputs.items()}
    if any(columns is not None for *_, columns in reads.values()) and src_channels != dst_channels:
        raise ValueError("init_from: a warm start either adds observation entries or maps action channels, "
                         f"not both (source {src_cfg['task']}, observation {saved['obs_dim']} values; this run "
                         f"{task.name}, {obs_dim})")
    src_state = saved["loss"]
    dst_state = agent.loss.state_dict()
    copied = []
    for key, dst in dst_state.items():
        if key not in src_state or "param" not in key:
            continue
        src = src_state[key]
        src_in, dst_in, columns = reads["actor" if key.startswith(ACTOR_PREFIXES) else "critic"]
        if src.shape == dst.shape:
            dst_state[key] = src.clone()
        elif columns is not None:
            dst_state[key] = _map_observation(src, dst.clone(), columns, src_in, dst_in, key)
        else:
            dst_state[key] = _map_channels(src, dst.clone(), src_channels, dst_channels, dst_in)
        copied.append(key)
    gain = float(cfg.train.init_integral_gain or 0.0)
    if gain:
        integral_prior(dst_state, src_task=src_task, task=task, cfg=cfg, gain=gain)
    if cfg.train.init_rescale:
        ratio = (channel_command_scale(src_task, action_limit(src_task.action_dim, src_config))
                 / channel_command_scale(task, action_limit(task.action_dim, cfg)))
        ratio = torch.tensor([float(ratio[src_channels.index(c)]) if c in src_channels else 1.0
                              for c in dst_channels], dtype=torch.float32)
        for prefix in ACTOR_PREFIXES:
            weights = [k for k in dst_state if k.startswith(prefix) and k.endswith("weight")]
            if weights:                  # the output layer: its first k rows are the mean (loc)
                out = weights[-1]
                k = len(dst_channels)
                dst_state[out][:k] *= ratio[:, None]
                dst_state[out[:-len("weight")] + "bias"][:k] *= ratio
    agent.loss.load_state_dict(dst_state)
    return copied


def integral_prior(state: dict, *, src_task: Task, task: Task, cfg: DictConfig, gain: float) -> None:
    """``train.init_integral_gain``: in a warm start that adds the error integral, the actor's
    first-layer columns for it start as ``gain`` [1/s] times its position-error columns, so the
    first layer sees e + gain * int(e) dt, a PI form with integral time 1/gain, where zero columns
    would leave the integral to be discovered. Critics keep zero columns."""
    spans = observation_spans(task)
    if "error_integral" not in spans or "error_integral" in observation_spans(src_task):
        raise ValueError("train.init_integral_gain applies to a warm start (init_from) into a run that adds "
                         "env.error_integral to the source's observation; set it to 0 otherwise")
    if cfg.network.observation_norm:
        raise ValueError("train.init_integral_gain scales raw observation columns; it cannot be combined with "
                         "network.observation_norm (the actor's inputs are normalized first)")
    for prefix in ACTOR_PREFIXES:
        weights = [k for k in state if k.startswith(prefix) and k.endswith("weight")]
        if weights:
            first = state[weights[0]]
            first[:, list(spans["error_integral"])] = gain * first[:, list(spans["position_error"])]


def channel_command_scale(task: Task, limit: torch.Tensor) -> np.ndarray:
    """What an actor output of 1 on each of ``task``'s unlocked channels commands, in the mixer's
    units (25)-(26): alpha_T of the hover thrust, or the channel's full-scale torque [N m], times
    the actor's ``network.action_limit`` bound."""
    full = np.array([task.alpha_thrust, *task.tau_scale])
    return full[list(task.channels)] * limit.numpy().astype(np.float64)


def spans(layout: Layout) -> dict[str, range]:
    """Each field of a :class:`~quad_mj.tasks.layout.Layout` (or of (name, size) pairs) by name ->
    its columns."""
    layout = layout if isinstance(layout, Layout) else Layout(*layout)
    return {name: range(part.start, part.stop) for name, part in layout.slices.items()}


def observation_spans(task: Task) -> dict[str, range]:
    """Each entry of ``task``'s observation by name -> its columns (:attr:`Task.observation_layout`)."""
    return spans(task.observation_layout)


def shared_columns(source_layout, target_layout) -> tuple[list[int], list[int]]:
    """(source columns, target columns) of every entry both (name, size) layouts hold, for a warm
    start into a network that reads more (an action history, an error integral, rotor speeds; the
    actor's memory in a critic's privileged state). The target must hold everything the source did."""
    src, dst = spans(source_layout), spans(target_layout)
    dropped = [name for name in src if name not in dst or len(src[name]) != len(dst[name])]
    if dropped:
        raise ValueError(f"init_from: this run does not observe {dropped} as the source run did; a warm start "
                         "can only add observation entries (source layout "
                         f"{list(src)}, this run's {list(dst)})")
    return ([c for name in src for c in src[name]], [c for name in src for c in dst[name]])


def observation_columns(source: Task, target: Task) -> tuple[list[int], list[int]]:
    """:func:`shared_columns` of two tasks' observations."""
    return shared_columns(source.observation_layout, target.observation_layout)


def _map_observation(src, dst, columns, src_obs_dim, dst_obs_dim, key):
    """A first layer fed by the observation: the shared entries' columns copied, the new entries'
    columns zero (the warm-started network starts as the source's and learns to use them); any
    columns after the observation (a Q critic's action input) copied as they are."""
    if src.ndim < 2 or src.shape[:-1] != dst.shape[:-1] \
            or dst.shape[-1] - src.shape[-1] != dst_obs_dim - src_obs_dim:
        raise ValueError(f"init_from: cannot map {key} {tuple(src.shape)} -> {tuple(dst.shape)}: the networks "
                         "differ in more than their observation input")
    src_cols, dst_cols = columns
    dst.zero_()
    dst[..., dst_cols] = src[..., src_cols]           # (stacked critics: a leading ensemble axis)
    dst[..., dst_obs_dim:] = src[..., src_obs_dim:]
    return dst


def _map_channels(src, dst, src_channels, dst_channels, obs_dim):
    """Copy ``src`` into ``dst`` along the one axis where they differ, channel by channel."""
    shared = [(src_channels.index(c), j) for j, c in enumerate(dst_channels) if c in src_channels]
    ks, kd = len(src_channels), len(dst_channels)
    axis = next(i for i, (a, b) in enumerate(zip(src.shape, dst.shape)) if a != b)
    src, dst = src.movedim(axis, 0), dst.movedim(axis, 0)
    if src.shape[0] == obs_dim + ks:                             # critic input columns
        dst[:obs_dim] = src[:obs_dim]
        dst[obs_dim:] = 0.0
        for i, j in shared:
            dst[obs_dim + j] = src[obs_dim + i]
    else:                                                        # actor output rows
        halves = 2 if src.shape[0] == 2 * ks and dst.shape[0] == 2 * kd else 1
        dst[:kd] = 0.0                                           # new channels' mean: 0
        for h in range(halves):
            for i, j in shared:
                dst[h * kd + j] = src[h * ks + i]
    return dst.movedim(0, axis)
