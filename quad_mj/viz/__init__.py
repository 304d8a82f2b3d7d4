"""Rerun recordings of flights, their offline replay and report, and matplotlib figures.

* :func:`record_flight` / :func:`safe_record_flight` write one flight to a ``.rrd`` file
  (:mod:`quad_mj.eval.recording`); :func:`collect_flight` flies one episode to record.
* :func:`read_flight` reads it back with Rerun's own reader, :func:`write_report` recomputes
  the Table II metrics and draws the paper's Fig. 4/5-style figures (:mod:`quad_mj.viz.replay`).
* :func:`plot_training` draws Fig. 2/3-style training curves of run directories
  (:mod:`quad_mj.viz.plots`).
* :func:`render_video` renders a flight with MuJoCo's renderer where an OpenGL backend
  works (:mod:`quad_mj.viz.video`).

The names are imported lazily, so ``import quad_mj.viz`` costs nothing until one is used.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "record_flight": "quad_mj.eval.recording",
    "safe_record_flight": "quad_mj.eval.recording",
    "collect_flight": "quad_mj.eval.recording",
    "default_blueprint": "quad_mj.eval.recording",
    "read_flight": "quad_mj.viz.replay",
    "write_report": "quad_mj.viz.replay",
    "plot_position": "quad_mj.viz.replay",
    "plot_trajectory": "quad_mj.viz.replay",
    "plot_states": "quad_mj.viz.replay",
    "plot_training": "quad_mj.viz.plots",
    "find_runs": "quad_mj.viz.plots",
    "load_run": "quad_mj.viz.plots",
    "render_video": "quad_mj.viz.video",
    "render_frames": "quad_mj.viz.video",
    "gl_backend": "quad_mj.viz.video",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'quad_mj.viz' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)
