"""The off-policy options on Stage 3, one at a time (``experiments/recipes/offpolicy3d_ablation.sh``).

fast3d's ``per_algo`` block turns four options on together for DDPG, TD3 and SAC (SAC with
[128, 128] critics without LayerNorm). Each variant here is that recipe with one option taken
out, or with one option the block leaves off put in, as command-line overrides of
``quad-mj train algo=A task=goal3d profile=fast3d``:

    python -m quad_mj.rl.ablation [ALGO]     # one "name override..." line per variant of ALGO (ddpg)

Larger batches at a lower update-to-data ratio keep the samples per collected decision that
the recipe's gradient steps read (256 x 0.25 = 1024 x 0.0625 = 64) and take a quarter of the
updates.
"""

from __future__ import annotations

import dataclasses
import sys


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
    algos: tuple[str, ...] = ("ddpg", "td3", "sac")
    """The algorithms whose block the variant changes (the critic variants differ by algorithm)."""

    @property
    def overrides(self) -> tuple[str, ...]:
        """:attr:`changes` as ``key=value`` command-line overrides."""
        return tuple(f"{key}={_hydra(value)}" for key, value in self.changes.items())


VARIANTS: tuple[Variant, ...] = (
    Variant("full"),
    Variant("no_asymmetric_critic", {"network.asymmetric_critic": False}),
    Variant("no_observation_norm", {"network.observation_norm": False}),
    Variant("no_layer_norm_wide_critic", {"network.critic_layer_norm": False, "network.critic_hidden_sizes": None},
            algos=("ddpg", "td3")),
    Variant("layer_norm_wide_critic", {"network.critic_layer_norm": True, "network.critic_hidden_sizes": [256, 256]},
            algos=("sac",)),
    Variant("one_step_returns", {"optim.n_steps": 1}),
    Variant("action_history_8", {"env.action_history": 8}),
    Variant("batch_1024_utd_1_16", {"optim.batch_size": 1024, "optim.utd_ratio": 0.0625}),
)


def variants(algo: str) -> tuple[Variant, ...]:
    """The variants of ``algo``'s recipe, ``full`` first."""
    known = sorted({a for v in VARIANTS for a in v.algos})
    if algo not in known:
        raise ValueError(f"ablation: no variants for algo {algo!r}; the off-policy recipe is for {', '.join(known)}")
    return tuple(v for v in VARIANTS if algo in v.algos)


def main(argv: list[str]) -> int:
    try:
        chosen = variants(argv[0] if argv else "ddpg")
    except ValueError as error:
        print(error, file=sys.stderr)
        return 2
    for variant in chosen:
        print(" ".join((variant.name,) + variant.overrides))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
