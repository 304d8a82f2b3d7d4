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


@dataclasses.dataclass(frozen=True)
class Variant:
    name: str
    overrides: tuple[str, ...]
    """``key=value`` overrides on top of the profile's per_algo block."""
    changes: dict
    """What the variant changes, key -> value it sets (what a test holds the composed config to)."""


def _variant(name: str, **changes) -> Variant:
    def text(value) -> str:
        if value is None:
            return "null"
        if isinstance(value, bool):
            return str(value).lower()
        if isinstance(value, (list, tuple)):
            return "[" + ",".join(text(v) for v in value) + "]"
        return str(value)
    keys = {key.replace("__", "."): value for key, value in changes.items()}
    return Variant(name, tuple(f"{key}={text(value)}" for key, value in keys.items()), keys)


VARIANTS: tuple[Variant, ...] = (
    _variant("full"),
    _variant("no_asymmetric_critic", network__asymmetric_critic=False),
    _variant("no_observation_norm", network__observation_norm=False),
    _variant("no_layer_norm_wide_critic", network__critic_layer_norm=False, network__critic_hidden_sizes=None),
    _variant("one_step_returns", optim__n_steps=1),
    _variant("action_history_8", env__action_history=8),
    _variant("batch_1024_utd_1_16", optim__batch_size=1024, optim__utd_ratio=0.0625),
)


def main() -> int:
    for variant in VARIANTS:
        print(" ".join((variant.name,) + variant.overrides))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
