"""Curriculum on goal distance (``train.curriculum``)."""

from __future__ import annotations

from omegaconf import DictConfig, OmegaConf


class GoalCurriculum:
    """Curriculum on goal distance (``train.curriculum``): training goals are pulled towards
    their starts, ``goal = start + s (goal - start)``, with ``s`` ramped linearly from
    ``goal_scale_from`` to 1 over ``episodes`` training episodes or over ``env_steps`` env steps
    (decisions; give one of the two). Evaluations always use the task's own goals. Needs the
    in-process collector (it sets the env's
    :attr:`~quad_mj.envs.core.QuadTaskCore.goal_scale` between batches).

    A ramp in env steps is the robust choice where episodes can be short: early crashes end
    thousands of episodes in the first minute, and a ramp in episodes would then be over before
    anything is learnt."""

    UNITS = ("episodes", "env_steps")

    def __init__(self, core, scale_from: float, length: int, unit: str = "episodes"):
        if unit not in self.UNITS:
            raise ValueError(f"GoalCurriculum unit must be one of {self.UNITS}, got {unit!r}")
        self.core, self.scale_from, self.length, self.unit = core, float(scale_from), int(length), unit

    @classmethod
    def check(cls, cfg: DictConfig) -> None:
        """Raise for a bad ``train.curriculum`` before any worker is started."""
        spec = cfg.train.get("curriculum")
        if not spec:
            return
        scale_from = spec.get("goal_scale_from")
        given = [u for u in cls.UNITS if spec.get(u) is not None]
        if scale_from is None or len(given) != 1 or not (0 <= float(scale_from) <= 1) \
                or int(spec.get(given[0])) < 1 or set(spec) - {"goal_scale_from", *cls.UNITS}:
            raise ValueError("config: train.curriculum needs goal_scale_from in [0, 1] and exactly one "
                             "of episodes >= 1 or env_steps >= 1, e.g. "
                             "'{goal_scale_from: 0.1, env_steps: 500000}'; got "
                             f"{OmegaConf.to_container(spec)}")
        if str(cfg.collector.get("backend", "inprocess")) != "inprocess":
            raise ValueError("config: train.curriculum needs collector.backend=inprocess "
                             "(it changes the env's goal distance between batches)")

    @classmethod
    def from_config(cls, cfg: DictConfig, collector) -> "GoalCurriculum | None":
        """The curriculum of a config that passed :meth:`check`, on the collector's env."""
        spec = cfg.train.get("curriculum")
        if not spec:
            return None
        unit = next(u for u in cls.UNITS if spec.get(u) is not None)
        return cls(collector.env.base_env.core, spec.goal_scale_from, spec.get(unit), unit)

    def scale(self, progress: int) -> float:
        """``s`` after ``progress`` episodes or env steps (the curriculum's unit)."""
        return min(1.0, self.scale_from + (1.0 - self.scale_from) * progress / self.length)

    def update(self, counters: dict) -> None:
        self.core.goal_scale = self.scale(counters[self.unit])
