"""Front ends over the one physics core: gymnasium (single and vector) and TorchRL."""

from quad_mj.envs.core import QuadTaskCore
from quad_mj.envs.gym_env import GYM_IDS, QuadEnv, QuadVectorEnv, register_envs


def make_torchrl_env(task="hover", num_envs=1, **kwargs):
    """The batched TorchRL env (imports torchrl lazily)."""
    from quad_mj.envs.torchrl_env import make_torchrl_env as _make
    return _make(task, num_envs, **kwargs)


__all__ = ["QuadTaskCore", "QuadEnv", "QuadVectorEnv", "GYM_IDS", "register_envs", "make_torchrl_env"]
