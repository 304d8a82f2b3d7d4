"""The rotor model as a MuJoCo engine plugin (``quad_mj.rotor``, source in ``rotor.c``).

The plugin puts the paper's rotor inside ``mj_step``: the motor lag (30) on rotor speed (the
actuator's ``filterexact`` activation), the thrust ct w^2 (16) and drag reaction through the
rotor site's gear, and the gyroscopic torque (18) as a passive force. ``pip install -e .``
compiles it against the pinned MuJoCo's headers (``setup.py``); :func:`load` registers it in this
process, once, after checking that those headers match the running MuJoCo. Every process must
call it before it compiles or unpickles a model that uses the plugin; :mod:`quad_mj.sim.model` does
so whenever it builds one, collector workers included.
"""

from __future__ import annotations

import ctypes
import importlib.machinery
import os
import threading
from pathlib import Path

import mujoco

PLUGIN_NAME = "quad_mj.rotor"
LIBRARY_ENV = "QUAD_MJ_ROTOR_LIBRARY"
"""Environment variable: the path of a plugin library built by hand (instead of the package's)."""

_lock = threading.Lock()
_loaded: Path | None = None
_library: ctypes.CDLL | None = None


class PluginError(ImportError):
    """The rotor plugin is missing, or was built for another MuJoCo."""


def _version_string(version: int) -> str:
    return f"{version // 1000000}.{version // 1000 % 1000}.{version % 1000}"


def library_path() -> Path:
    """The compiled plugin next to this file (``_rotor<suffix>``), or ``QUAD_MJ_ROTOR_LIBRARY``."""
    override = os.environ.get(LIBRARY_ENV)
    if override:
        path = Path(override)
        if not path.is_file():
            raise PluginError(f"{LIBRARY_ENV}={override} is not a file")
        return path
    here = Path(__file__).resolve().parent
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = here / f"_rotor{suffix}"
        if path.is_file():
            return path
    raise PluginError(
        f"the quad_mj rotor plugin is not built (no _rotor*.so in {here}). It is compiled from "
        "rotor.c by the package install: run `pip install -e .` in the quad_mj source tree "
        "(a C compiler such as gcc is needed).")


def load() -> Path:
    """Register the plugin in this process (idempotent); returns the library's path.

    Raises :class:`PluginError` when the library is missing or its MuJoCo headers differ from
    the running MuJoCo (an ABI mismatch would corrupt memory, so nothing is registered then).
    """
    global _loaded, _library
    with _lock:
        if _loaded is not None:
            return _loaded
        path = library_path()
        try:
            lib = ctypes.CDLL(str(path))
        except OSError as err:
            raise PluginError(f"cannot load the quad_mj rotor plugin {path}: {err}; reinstall with "
                              "`pip install -e .`") from err
        built, running = int(lib.quad_mj_rotor_abi()), int(mujoco.mj_version())
        if built != running:
            raise PluginError(
                f"the quad_mj rotor plugin {path} was built against MuJoCo {_version_string(built)} "
                f"headers, but MuJoCo {_version_string(running)} is running. Install the pinned "
                f"mujoco=={_version_string(built)}, or rebuild the plugin for this MuJoCo "
                "(`pip install -e .` after changing the mujoco pins in pyproject.toml).")
        if lib.quad_mj_rotor_register() < 0:
            raise PluginError(f"MuJoCo refused to register the plugin {PLUGIN_NAME!r} from {path}")
        lib.quad_mj_rotor_last_error.restype = ctypes.c_char_p
        _loaded, _library = path, lib
        return path


def last_error() -> str:
    """Why the plugin last refused a model ('' if it never did)."""
    return _library.quad_mj_rotor_last_error().decode() if _library is not None else ""


def compile_spec(spec):
    """``spec.compile()``, with the plugin's reason in the error when it refuses the model."""
    load()
    try:
        return spec.compile()
    except ValueError as err:
        if "plugin->init failed" in str(err) and last_error():
            raise ValueError(f"{PLUGIN_NAME} refused the model: {last_error()} ({err})") from err
        raise
