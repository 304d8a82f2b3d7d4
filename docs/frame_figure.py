"""Draws docs/img/frame.png: top view of the airframe, rotor numbering and spin directions.

    .venv/bin/python docs/frame_figure.py

Positions and spins are read from quad_mj.sim.airframe.Airframe, so the picture is the model.
Page layout: body x (forward) points up the page, body y (left) to the left, z out of the page
(towards the viewer, i.e. we look down from above); this is a rotation of the xy plane, so a
counter-clockwise arrow on the page is counter-clockwise seen from +z.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, FancyArrowPatch  # noqa: E402

from quad_mj.sim.airframe import Airframe  # noqa: E402

OUT = Path(__file__).resolve().parent / "img" / "frame.png"


def page(xy: np.ndarray) -> np.ndarray:
    """Body (x, y) -> page (horizontal, vertical): x up, y left."""
    return np.stack([-xy[..., 1], xy[..., 0]], -1)


def draw(ax, af: Airframe, title: str) -> None:
    pos = af.rotor_positions[:, :2]
    spins = af.spin_directions
    r = 0.35 * af.arm_length
    for i, (p, s) in enumerate(zip(page(pos), spins)):
        ax.plot([0, p[0]], [0, p[1]], color="0.25", lw=4, solid_capstyle="round", zorder=1)
        color = "tab:blue" if s > 0 else "tab:orange"
        ax.add_patch(Circle(p, r, facecolor=color, alpha=0.18, edgecolor=color, lw=1.5, zorder=2))
        # spin arrow: an arc of 270 deg around the hub, counter-clockwise if s > 0
        a0 = np.pi / 4
        ang = np.linspace(a0, a0 + 1.5 * np.pi, 60) * (1 if s > 0 else -1)
        arc = p + 0.72 * r * np.stack([np.cos(ang), np.sin(ang)], -1)
        ax.plot(arc[:-3, 0], arc[:-3, 1], color=color, lw=2, zorder=3)
        ax.add_patch(FancyArrowPatch(arc[-4], arc[-1], arrowstyle="-|>", mutation_scale=14,
                                     color=color, lw=2, zorder=3))
        ax.text(p[0], p[1], str(i + 1), ha="center", va="center", fontsize=15, weight="bold",
                zorder=4)
        sense = "CCW" if s > 0 else "CW"
        ax.text(p[0], p[1] - 1.25 * r, f"rotor {i + 1}: s = {int(s):+d} ({sense})", ha="center",
                va="top", fontsize=8, color=color)
    # body axes: a triad in the lower-left corner (x up the page, y to the left)
    lim = 1.55 * af.arm_length
    origin = np.array([-1.05 * lim, -1.0 * lim])
    L = 0.45 * af.arm_length
    for vec, name in [((1.0, 0.0), "x (forward)"), ((0.0, 1.0), "y (left)")]:
        tip = origin + page(np.array(vec)) * L
        ax.add_patch(FancyArrowPatch(origin, tip, arrowstyle="-|>", mutation_scale=16, color="k",
                                     lw=1.6, zorder=5))
        ax.text(tip[0], tip[1] + 0.06 * lim, name, ha="center", va="bottom", fontsize=9)
    ax.plot(*origin, "o", ms=9, mfc="white", mec="k", zorder=6)
    ax.plot(*origin, ".", ms=4, color="k", zorder=7)
    ax.text(origin[0] + 0.06 * lim, origin[1] - 0.04 * lim, "z up (out of page)", fontsize=8,
            ha="left", va="top")
    ax.plot(0, 0, "s", ms=10, color="0.15", zorder=6)                   # the hub / CoM
    ax.set_xlim(-1.4 * lim, lim)
    ax.set_ylim(-1.12 * lim, lim)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(title, fontsize=11)


def main() -> None:
    fig, axes = plt.subplots(1, 2, figsize=(11, 6.2))
    draw(axes[0], Airframe(layout="x"), "layout='x' (default, Table I)")
    draw(axes[1], Airframe(layout="+"), "layout='+'")
    fig.suptitle("Top view (looking down -z). Rotors 1, 3 spin counter-clockwise seen from above, "
                 "2, 4 clockwise; s = (+1, -1, +1, -1)\nyaw reaction on the body -s_i cq w_i^2: "
                 "spinning 1, 3 faster yaws the body clockwise (R < 0)", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    OUT.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT, dpi=110)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
