"""``quad-mj plot RUN_DIR...``: training curves (:mod:`quad_mj.viz.plots`)."""

from __future__ import annotations

from quad_mj.cli.args import parse_overrides
from quad_mj.viz.plots import USAGE, plot_training


def main(args: list[str]) -> int:
    pairs, rest = parse_overrides(list(args))
    if any(a in ("-h", "--help") for a in rest):
        print(USAGE)
        return 0
    flags = [a for a in rest if a.startswith("-")]
    if flags:
        raise ValueError(f"unknown flag(s) {flags}; {USAGE}")
    unknown = set(pairs) - {"out", "labels", "smooth", "x", "y", "title"}
    if unknown:
        raise ValueError(f"unknown option(s) {sorted(unknown)}; {USAGE}")
    if not rest:
        raise ValueError(f"no run directory given; {USAGE}")
    labels = [s.strip() for s in pairs["labels"].split(",")] if pairs.get("labels") else None
    smooth = None
    if "smooth" in pairs:
        try:
            smooth = int(pairs["smooth"])
        except ValueError:
            raise ValueError(f"smooth must be an integer number of rows, got {pairs['smooth']!r}") from None
        if smooth < 1:
            raise ValueError("smooth must be >= 1")
    out = plot_training(rest, pairs.get("out"), labels=labels, smooth=smooth,
                        x=pairs.get("x", "episodes"), title=pairs.get("title"),
                        y=pairs.get("y", "return"))
    print(f"wrote {out}")
    return 0
