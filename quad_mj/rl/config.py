"""Training configs: compose ``experiments/`` with overrides, validate, and the task a config builds.

    cfg = load_config(["algo=td3", "task=pitch", "profile=fast_pitch", "seed=1"])
    task = train_task(cfg)

The configs are Hydra configs (``experiments/config.yaml``, ``algo/*.yaml``,
``profile/*.yaml``). Every error a user can make in an override names the field and the fix.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.hydra_config import HydraConfig
from hydra.errors import HydraException
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import DictConfig, OmegaConf, open_dict
from omegaconf.errors import OmegaConfBaseException

from quad_mj.sim.airframe import Airframe, get_airframe
from quad_mj.sim.model import check_motor_model
from quad_mj.sim.mixer import SATURATIONS
from quad_mj.rl.agents import ALGOS
from quad_mj.rl.config_keys import EXPERIMENTS, check_complete, reads_config
from quad_mj.tasks.reward import RewardWeights
from quad_mj.tasks.sim2real import Sim2Real
from quad_mj.tasks.sim2real import from_config as sim2real_from_config
from quad_mj.tasks.task import InitialStateSampler, Task, get_task

GROUPS = ("algo", "profile")
"""Config groups whose choice is a file name under ``experiments/<group>/``."""


def config_dir() -> Path:
    """The configs: ``QUAD_MJ_EXPERIMENTS``, else :data:`~quad_mj.rl.config_keys.EXPERIMENTS` (the
    installed package's ``quad_mj/data/experiments``, or ``experiments/`` of a source checkout)."""
    path = Path(os.environ.get("QUAD_MJ_EXPERIMENTS", EXPERIMENTS))
    if not (path / "config.yaml").is_file():
        raise FileNotFoundError(f"no config.yaml at {path}: the installed quad_mj lacks its configs; reinstall "
                                "it (pip install quad_mj, or pip install -e . in a checkout) or set "
                                "QUAD_MJ_EXPERIMENTS to a folder with config.yaml, algo/ and profile/")
    return path


def group_choices(group: str, directory: Path | None = None) -> list[str]:
    """The options of a config group: the YAML files of ``experiments/<group>/`` (algorithms in
    the paper's order)."""
    names = [p.stem for p in ((directory or config_dir()) / group).glob("*.yaml")]
    return sorted(names, key=lambda n: (ALGOS.index(n) if n in ALGOS else len(ALGOS), n))


PRESET_SECTIONS = ("env.randomization",)
"""Config sections a preset name may replace on the command line (``env.randomization=sim2real``
is ``env.randomization.preset=sim2real``)."""


def expand_presets(overrides: list[str]) -> list[str]:
    out = []
    for override in overrides:
        key, sep, value = override.partition("=")
        if sep and key in PRESET_SECTIONS and not value.startswith(("{", "[")) and value not in ("null", ""):
            override = f"{key}.preset={value}"
        out.append(override)
    return out


def check_group_overrides(overrides: list[str], directory: Path) -> None:
    """``algo=foo`` or ``profile=bar`` that names no file: say what the options are."""
    for override in overrides:
        key, _, value = override.partition("=")
        key = key.lstrip("+~")
        if key in GROUPS and value not in group_choices(key, directory):
            raise ValueError(f"unknown {key} {value!r}; known: {', '.join(group_choices(key, directory))}")


def usable_cores() -> int:
    """The CPU cores this process may run on (its affinity mask where the OS has one: a Slurm
    job or a container may hold fewer than the machine's ``os.cpu_count()``)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def load_config(overrides: list[str], directory: str | Path | None = None) -> DictConfig:
    """Compose ``experiments/config.yaml`` with Hydra overrides (``key=value`` strings)."""
    directory = Path(directory) if directory is not None else config_dir()
    overrides = expand_presets(list(overrides))
    check_group_overrides(overrides, directory)
    try:
        with initialize_config_dir(config_dir=str(directory.resolve()), version_base="1.3"):
            cfg = compose(config_name="config", overrides=overrides)
        cfg = apply_per_algo(cfg, overrides)
    except (HydraException, OmegaConfBaseException) as err:
        raise ValueError(f"bad config override: {err}") from err
    validate(cfg)
    return cfg


def apply_per_algo(cfg: DictConfig, overrides: list[str]) -> DictConfig:
    """Merge the profile's block for this algorithm, ``per_algo.<algo.name>`` (a profile keeps one
    recipe per stage, and each algorithm's own settings inside it, keyed by algorithm), then the
    command line's ``key=value`` overrides again, so that they still have the last word.
    ``per_algo`` is a section of some profiles only (config.yaml has none), and no setting."""
    if "per_algo" not in cfg or cfg.per_algo is None:
        return cfg
    blocks = cfg.per_algo
    unknown = set(blocks) - set(ALGOS)
    if unknown:
        raise ValueError(f"config: per_algo has blocks for unknown algorithms {sorted(unknown)}; known: {ALGOS}")
    block = blocks.get(cfg.algo.name)
    with open_dict(cfg):
        del cfg["per_algo"]
        if block is not None:
            cfg.merge_with(block)
        for override in OverridesParser.create().parse_overrides(overrides):
            if override.is_delete() or override.key_or_group in GROUPS or override.package:
                continue
            OmegaConf.update(cfg, override.key_or_group, override.value(), merge=False)
    return cfg


@reads_config
def validate(cfg: DictConfig) -> None:
    """Raise ValueError naming the first field that is missing (every key of experiments/ is
    required: :func:`quad_mj.rl.config_keys.check_complete`) or out of range."""
    check_complete(cfg)
    train_task(cfg)
    criterion_of(cfg)
    checks = [("env.num_envs", cfg.env.num_envs >= 1), ("optim.lr", cfg.optim.lr > 0),
              ("optim.lr_end", cfg.optim.lr_end is None or cfg.optim.lr_end >= 0),
              ("optim.batch_size", cfg.optim.batch_size >= 1), ("optim.utd_ratio", cfg.optim.utd_ratio > 0),
              ("optim.gamma", 0 < cfg.optim.gamma <= 1), ("optim.polyak", 0 < cfg.optim.polyak <= 1),
              ("collector.frames_per_batch", cfg.collector.frames_per_batch >= cfg.env.num_envs),
              ("eval.every_episodes", cfg.eval.every_episodes >= 1), ("eval.rollouts", cfg.eval.rollouts >= 1),
              ("replay.size", cfg.replay.size >= cfg.optim.batch_size)]
    for name, ok in checks:
        if not ok:
            raise ValueError(f"config: {name} = {OmegaConf.select(cfg, name)!r} is out of range")
    if cfg.collector.frames_per_batch % cfg.env.num_envs:
        raise ValueError(f"config: collector.frames_per_batch ({cfg.collector.frames_per_batch}) must be a "
                         f"multiple of env.num_envs ({cfg.env.num_envs})")
    n_steps = cfg.optim.n_steps
    if not isinstance(n_steps, int) or isinstance(n_steps, bool) or n_steps < 1:
        raise ValueError(f"config: optim.n_steps must be an integer >= 1 (1 = one-step targets), got {n_steps!r}")
    if n_steps > 1 and cfg.algo.name == "ppo":
        raise ValueError("config: optim.n_steps is for ddpg, td3 and sac (PPO's returns are GAE: algo.gae_lambda); "
                         "set optim.n_steps=1")
    if cfg.network.critic_memory:
        if not cfg.network.asymmetric_critic:
            raise ValueError("config: network.critic_memory adds the actor's memory to the privileged state the "
                             "critics see; it needs network.asymmetric_critic=true")
        if not (cfg.env.error_integral or cfg.env.action_history):
            raise ValueError("config: network.critic_memory shows the critics the actor's memory, and this actor has "
                             "none: set env.error_integral or env.action_history, or network.critic_memory=false")
    try:
        check_motor_model(airframe_of(cfg), cfg.env.motor_model)
    except ValueError as err:
        raise ValueError(f"config: env.motor_model: {err}") from None
    clip = cfg.network.observation_norm_clip
    if not (isinstance(clip, (int, float)) and clip > 0):
        raise ValueError(f"config: network.observation_norm_clip must be a positive number, got {clip!r}")


CRITERIA = ("final_error", "held_goals", "table2")


@reads_config
def criterion_of(cfg: DictConfig) -> str:
    """``train.criterion``, or (null) ``held_goals`` when ``train.success_rate`` is set, else
    ``final_error``."""
    name = cfg.train.criterion or ("held_goals" if cfg.train.success_rate is not None else "final_error")
    if name not in CRITERIA:
        raise ValueError(f"config: train.criterion must be one of {', '.join(CRITERIA)} (or null), got {name!r}")
    return name


def episode_budget(cfg: DictConfig) -> int:
    """``train.episodes``: a number, or a map task -> number."""
    budget = cfg.train.episodes
    if isinstance(budget, (int, float)):
        return int(budget)
    if cfg.task not in budget:
        raise ValueError(f"config: train.episodes has no entry for task {cfg.task!r}")
    return int(budget[cfg.task])


def run_dir_of(cfg: DictConfig) -> Path:
    """``out``, or ``runs/<algo>_<task>_<profile>_s<seed>``."""
    if cfg.out:
        return Path(cfg.out)
    profile = HydraConfig.get().runtime.choices.get("profile", "custom") if HydraConfig.initialized() else "custom"
    return Path("runs") / f"{cfg.algo.name}_{cfg.task}_{profile}_s{cfg.seed}"


@reads_config
def airframe_of(cfg: DictConfig) -> Airframe:
    """The airframe a config flies: ``env.airframe`` (table1, the paper's; crazyflie)."""
    try:
        return get_airframe(cfg.env.airframe or "table1")
    except ValueError as err:
        raise ValueError(f"config: env.airframe: {err}") from err


@reads_config
def train_task(cfg: DictConfig) -> Task:
    """The task a config trains on: ``cfg.task`` with the ``env.*`` variants it names, scaled to
    ``env.airframe`` (:meth:`~quad_mj.tasks.Task.for_airframe`)."""
    task = get_task(cfg.task)
    if (cfg.env.airframe or "table1") != "table1":
        task = task.for_airframe(airframe_of(cfg))
    env = cfg.env
    if env.rotor_speed_observation:
        task = task.with_options(rotor_speed_observation=True)
    if env.crash_penalty:
        task = task.with_options(crash_penalty=float(env.crash_penalty))
    if env.reward_weights:
        task = task.with_options(reward_weights=reward_weights_of(env.reward_weights, task.reward_weights))
    if env.horizon:
        task = task.with_options(horizon=float(env.horizon))
    if env.dwell_time is not None:
        task = task.with_options(dwell_time=float(env.dwell_time))
    if env.action_repeat != 1:
        task = task.with_options(action_repeat=int(env.action_repeat))
    if env.position_error_clip is not None:
        task = task.with_options(position_error_clip=float(env.position_error_clip))
    if env.alpha_thrust is not None:
        task = task.with_options(alpha_thrust=float(env.alpha_thrust))
    if env.mixer_saturation != "clamp":
        if env.mixer_saturation not in SATURATIONS:
            raise ValueError(f"config: env.mixer_saturation must be one of {', '.join(SATURATIONS)} (clamp: the "
                             f"paper's per-rotor clamp; torque_priority: thrust given up before torques), "
                             f"got {env.mixer_saturation!r}")
        task = task.with_options(mixer_saturation=str(env.mixer_saturation))
    if env.torque_scale is not None:
        scale = list(env.torque_scale) if OmegaConf.is_list(env.torque_scale) else None
        if scale is None or len(scale) != 3 or not all(isinstance(v, (int, float)) and v > 0 for v in scale):
            raise ValueError(f"config: env.torque_scale is three positive multipliers (roll, pitch, yaw) of the "
                             f"task's full-scale torques, e.g. [4, 4, 2], got {env.torque_scale!r}")
        task = task.with_options(tau_scale=tuple(float(t) * float(m) for t, m in zip(task.tau_scale, scale)))
    if env.action_history:
        task = task.with_options(action_history=int(env.action_history))
    if env.error_integral:
        task = task.with_options(error_integral=float(env.error_integral))
    if env.error_integral_radius is not None:
        if not env.error_integral:
            raise ValueError("env.error_integral_radius bounds the error integral's growth: it needs "
                             "env.error_integral (the integral's clip [m s]) set too")
        task = task.with_options(error_integral_radius=float(env.error_integral_radius))
    if env.initial_state:
        task = task.with_options(initial_state=initial_state_of(env.initial_state, task.initial_state))
    conditions = sim2real_of(env)
    if conditions.active:
        task = task.with_options(sim2real=conditions)
    return task


def fields_over(section, base, key: str, allowed: tuple[str, ...] | None = None):
    """``base`` (a frozen dataclass) with the fields a config map ``key`` gives (lists as tuples,
    nulls left as they are); unknown fields, or values the dataclass refuses, raise a ValueError
    naming ``key``. ``allowed``: the fields the key may set (default: all)."""
    known = allowed or tuple(f.name for f in dataclasses.fields(base))
    if not isinstance(section, (dict, DictConfig)):
        raise ValueError(f"config: {key} is a map of {', '.join(known)}, got {section!r}")
    given = {k: (tuple(v) if OmegaConf.is_list(v) else v) for k, v in section.items() if v is not None}
    unknown = sorted(set(given) - set(known))
    if unknown:
        raise ValueError(f"config: {key} has unknown keys {unknown}; known: {', '.join(known)}")
    try:
        return dataclasses.replace(base, **given)
    except (TypeError, ValueError) as err:
        raise ValueError(f"config: {key}: {err}") from err


def reward_weights_of(section, base: RewardWeights) -> RewardWeights:
    """``base`` with the fields an ``env.reward_weights`` section gives."""
    return fields_over(section, base, "env.reward_weights")


INITIAL_STATE_KEYS = ("position_std", "euler_std", "rate_std", "velocity_std", "rotation_max", "rotor_speed")
"""The fields of the task's :class:`~quad_mj.tasks.InitialStateSampler` that ``env.initial_state`` sets."""


def initial_state_of(section, base: InitialStateSampler) -> InitialStateSampler:
    """``base`` with the fields an ``env.initial_state`` section gives (:data:`INITIAL_STATE_KEYS`);
    a ``rotation_max`` replaces the task's Euler draw unless ``euler_std`` is given too."""
    if isinstance(section, (dict, DictConfig)) and section.get("rotation_max") and section.get("euler_std") is None:
        base = dataclasses.replace(base, euler_std=(0.0, 0.0, 0.0))
    return fields_over(section, base, "env.initial_state", INITIAL_STATE_KEYS)


@reads_config
def sim2real_of(env: DictConfig) -> Sim2Real:
    """The sim-to-real conditions of an ``env`` config section: ``env.sim2real`` (a preset, or
    null), with ``env.randomization`` (a preset and/or [low, high] per parameter), ``env.sensors``,
    ``env.wind``, ``env.action_latency`` and ``env.motor_noise`` overriding its parts."""
    def given(section) -> dict:
        if section is None:
            return {}
        if isinstance(section, str):
            return {"preset": section}
        return {k: (tuple(v) if OmegaConf.is_list(v) else v) for k, v in section.items() if v is not None}

    spec: dict = {}
    if env.sim2real:
        spec["preset"] = str(env.sim2real)
    plant = given(env.randomization)
    if plant.get("preset"):
        preset = plant.pop("preset")
        base = sim2real_from_config(preset).plant
        plant = {**{f.name: getattr(base, f.name) for f in dataclasses.fields(base)}, **plant}
    for key, part in (("plant", plant), ("sensors", given(env.sensors)), ("wind", given(env.wind))):
        if part:
            spec[key] = part
    for key in ("action_latency", "motor_noise", "motor_noise_hold"):
        if env[key] is not None:
            spec[key] = env[key]
    if spec and not env.proportional_conditions:
        spec["proportional"] = False
    try:
        return sim2real_from_config(spec or None)
    except ValueError as err:
        raise ValueError(f"config: env: {err}") from err
