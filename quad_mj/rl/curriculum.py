"""``train.curriculum``, ``train.conditions_curriculum`` and ``train.starts_curriculum``: the
curricula a config asks for.

    train.curriculum: {goal_scale_from: 0.1, env_steps: 3000000}          # goal distance
    train.conditions_curriculum: {scale_from: 0.0, env_steps: 5000000}    # the env.sim2real conditions
    train.starts_curriculum: {share_from: 0.0, env_steps: 2000000}        # the share of env.initial_state's starts

The schedules themselves are :class:`quad_mj.envs.core.GoalCurriculum`,
:class:`~quad_mj.envs.core.ConditionsCurriculum` and :class:`~quad_mj.envs.core.StartsCurriculum`, which the training env applies at its resets;
this module checks the config and builds them. A ramp in env steps is the robust
choice where episodes can be short: early crashes end thousands of episodes in the first minute,
and a ramp in episodes would then be over before anything is learnt.
"""

from __future__ import annotations

from omegaconf import DictConfig, OmegaConf

from quad_mj.envs.core import ConditionsCurriculum, GoalCurriculum, StartsCurriculum
from quad_mj.rl.config import sim2real_of, train_task
from quad_mj.rl.config_keys import reads_config


@reads_config
def _ramp(cfg: DictConfig, field: str, scale_key: str, example: str, cls: type, share: int,
          offset: dict | None, **extra):
    """``cls(scale_from, length, unit, share, offset)`` from ``train.<field>`` (None when unset),
    its start under ``scale_key``; ValueError naming the field for a bad spec."""
    spec = cfg.train[field]
    if not spec:
        return None
    scale_from = spec.get(scale_key)
    given = [u for u in cls.UNITS if spec.get(u) is not None]
    if scale_from is None or len(given) != 1 or not (0 <= float(scale_from) <= 1) \
            or int(spec.get(given[0])) < 1 or set(spec) - {scale_key, *cls.UNITS}:
        raise ValueError(f"config: train.{field} needs {scale_key} in [0, 1] and exactly one "
                         f"of episodes >= 1 or env_steps >= 1, e.g. '{example}'; got "
                         f"{OmegaConf.to_container(spec)}")
    unit = given[0]
    return cls(float(scale_from), int(spec.get(unit)), unit, share, int((offset or {}).get(unit, 0)), **extra)


def curriculum_of(cfg: DictConfig, share: int = 1, offset: dict | None = None) -> GoalCurriculum | None:
    """The curriculum of ``cfg`` (None without one), for an env holding 1/``share`` of the
    training batch; ``offset``: the trainer's counters of a resumed run. Raises ValueError
    naming the field for a bad ``train.curriculum``."""
    return _ramp(cfg, "curriculum", "goal_scale_from", "{goal_scale_from: 0.1, env_steps: 500000}",
                 GoalCurriculum, share, offset)


def conditions_curriculum_of(cfg: DictConfig, share: int = 1,
                             offset: dict | None = None) -> ConditionsCurriculum | None:
    """``train.conditions_curriculum`` of ``cfg`` (None without one), as :func:`curriculum_of`.
    Raises ValueError naming the field for a bad spec, or for one without ``env.sim2real``
    conditions to ramp."""
    ramp = _ramp(cfg, "conditions_curriculum", "scale_from", "{scale_from: 0.0, env_steps: 5000000}",
                 ConditionsCurriculum, share, offset)
    if ramp is not None and not sim2real_of(cfg.env).active:
        raise ValueError("config: train.conditions_curriculum ramps the sim-to-real conditions, but none are "
                         "on; set env.sim2real=sim2real (or env.randomization / env.sensors / env.wind)")
    return ramp


def starts_curriculum_of(cfg: DictConfig, share: int = 1, offset: dict | None = None) -> StartsCurriculum | None:
    """``train.starts_curriculum`` of ``cfg`` (None without one), as :func:`curriculum_of`: the
    share of training starts drawn from ``env.initial_state`` ramps up from ``share_from``, the
    rest drawn from the task's own starts (the task of ``cfg`` without ``env.initial_state``).
    Raises ValueError naming the field for a bad spec, or for one without ``env.initial_state``."""
    if not cfg.train.starts_curriculum:
        return None
    if not cfg.env.initial_state:
        raise ValueError("config: train.starts_curriculum ramps in the starts of env.initial_state, but it is not "
                         "set; give the wide starts, e.g. env.initial_state={rotation_max: 1.0, rotor_speed: "
                         "[0.2, 0.7]}")
    own = OmegaConf.merge(cfg, {"env": {"initial_state": None}})
    return _ramp(cfg, "starts_curriculum", "share_from", "{share_from: 0.0, env_steps: 2000000}", StartsCurriculum,
                 share, offset, easy=train_task(own).initial_state)
