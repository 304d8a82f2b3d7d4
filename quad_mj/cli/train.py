"""``quad-mj train``: one training run from ``experiments/config.yaml`` and key=value overrides."""

from __future__ import annotations

from quad_mj.rl.config import load_config
from quad_mj.rl.train import train


def main(args: list[str]) -> int:
    """``quad-mj train [--quiet] key=value ...`` (``--quiet``: ``train.quiet=true``)."""
    overrides = [a for a in args if "=" in a and not a.startswith("-")]
    flags = [a for a in args if a not in overrides]
    unknown = [f for f in flags if f not in ("--quiet", "-q")]
    if unknown:
        raise ValueError(f"unexpected argument(s) {unknown}; use key=value overrides (e.g. algo=sac task=pitch) "
                         "or --quiet")
    if flags:
        overrides.append("train.quiet=true")
    train(load_config(overrides))
    return 0
