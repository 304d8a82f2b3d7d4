"""The off-policy options on Stage 3, one at a time (``experiments/recipes/offpolicy3d_ablation.sh``).

fast3d's ``per_algo`` block turns four options on together for DDPG, TD3 and SAC. Each variant
here is that recipe with one option taken out, or with one option the block leaves off put in,
as command-line overrides of ``quad-mj train algo=A task=goal3d profile=fast3d``:

    python -m quad_mj.rl.ablation     # prints one "name override..." line per variant

Larger batches at a lower update-to-data ratio keep the samples per collected decision that
the recipe's gradient steps read (256 x 0.25 = 1024 x 0.0625 = 64) and take a quarter of the
updates.
"""

from __future__ import annotations

import dataclasses


def _hydra(value) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_hydra(v) for v in value) + "]"
    return str(value)


@dataclasses.dataclass(frozen=True)
class Variant:
    name: str
    changes: dict = dataclasses.field(default_factory=dict)
    """What the variant sets on top of the profile's per_algo block: config key -> value."""

    @property
    def overrides(self) -> tuple[str, ...]:
        """:attr:`changes` as ``key=value`` command-line overrides."""
        return tuple(f"{key}={_hydra(value)}" for key, value in self.changes.items())


VARIANTS: tuple[Variant, ...] = (
    Variant("full"),
    Variant("no_asymmetric_critic", {"network.asymmetric_critic": False}),
    Variant("no_observation_norm", {"network.observation_norm": False}),
    Variant("no_layer_norm_wide_critic", {"network.critic_layer_norm": False, "network.critic_hidden_sizes": None}),
    Variant("one_step_returns", {"optim.n_steps": 1}),
    Variant("action_history_8", {"env.action_history": 8}),
    Variant("batch_1024_utd_1_16", {"optim.batch_size": 1024, "optim.utd_ratio": 0.0625}),
)


def main() -> int:
    for variant in VARIANTS:
        print(" ".join((variant.name,) + variant.overrides))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
