"""The keys a training config holds, and the error for one it lacks.

Defaults live in ``experiments/`` only: ``config.yaml`` states every shared key with its
default, ``algo/<name>.yaml`` every key of that algorithm. The code reads keys by attribute
(``cfg.network.asymmetric_critic``), never with a default of its own (``cfg.network.get(key,
default)``), so a key that a config lacks is an error, not a silent second default:

* :func:`check_complete` (run by :func:`quad_mj.rl.config.validate`, so by ``load_config`` and
  ``quad-mj sweep``) names every key of those files that a composed config lacks (a user's
  ``config.yaml`` that dropped it, a ``~key`` override);
* :func:`reads_config` turns OmegaConf's error for a missing key, in a function that reads a
  config built some other way (by hand, ``OmegaConf.create``), into :class:`MissingConfigKey`
  naming the key, the file that sets it, and the fix.

Configs saved by older versions of this code lack the keys added since; those are migrated by
:data:`quad_mj.rl.checkpoint.IMPLIED_BY_OLDER_CONFIGS`, never by a default here.

This module imports nothing of ``quad_mj``, so every layer of ``quad_mj.rl`` can use it.
"""

from __future__ import annotations

import functools
import os
import re
from pathlib import Path

import yaml
from omegaconf import OmegaConf
from omegaconf.errors import ConfigAttributeError, ConfigKeyError

_PACKAGE = Path(__file__).resolve().parents[1]
EXPERIMENTS = (_PACKAGE / "data" / "experiments" if (_PACKAGE / "data" / "experiments" / "config.yaml").is_file()
               else _PACKAGE.parent / "experiments")
"""The configs: ``quad_mj/data/experiments`` in an installed wheel (setup.py puts them there),
``experiments/`` of a source checkout."""
NOT_SETTINGS = ("defaults", "hydra")
"""Sections of ``config.yaml`` that are Hydra's, not settings the code reads."""


class MissingConfigKey(ValueError):
    """A config lacks a key the code reads (every key is set in ``experiments/``)."""


def reference_dir() -> Path:
    """The ``experiments/`` whose files state every key the code reads: the package's own
    (:data:`EXPERIMENTS`), or ``QUAD_MJ_EXPERIMENTS`` where the package has none."""
    if (EXPERIMENTS / "config.yaml").is_file():
        return EXPERIMENTS
    return Path(os.environ.get("QUAD_MJ_EXPERIMENTS", EXPERIMENTS))


def _load(path: Path) -> dict:
    data = yaml.safe_load(path.read_text()) if path.is_file() else None
    return data if isinstance(data, dict) else {}


def reference_files(directory: Path | None = None) -> dict[str, dict]:
    """{file relative to ``experiments/``: the settings it holds, as nested dicts under their
    config path}: ``config.yaml`` (less :data:`NOT_SETTINGS`) and each ``algo/<name>.yaml``
    (under ``algo``)."""
    directory = reference_dir() if directory is None else Path(directory)
    files = {"config.yaml": {k: v for k, v in _load(directory / "config.yaml").items() if k not in NOT_SETTINGS}}
    for path in sorted((directory / "algo").glob("*.yaml")):
        files[f"algo/{path.name}"] = {"algo": _load(path)}
    return files


def _lookup(tree: dict, dotted: str):
    node = tree
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            raise KeyError(dotted)
        node = node[part]
    return node


def where_set(key: str, directory: Path | None = None, algo: str | None = None) -> tuple[str, object] | None:
    """(file, value) of the ``experiments/`` file that sets dotted ``key`` (for an algorithm's
    key ``algo/<algo>.yaml``, else the first ``algo/*.yaml`` that has it), or None where none does."""
    files = reference_files(directory)
    if algo is not None and f"algo/{algo}.yaml" in files:
        files = {f"algo/{algo}.yaml": files.pop(f"algo/{algo}.yaml"), **files}
    for name, tree in files.items():
        try:
            return name, _lookup(tree, key)
        except KeyError:
            continue
    return None


def _yaml(value) -> str:
    return yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()


def missing_key_message(key: str, directory: Path | None = None, algo: str | None = None) -> str:
    """What to say about dotted ``key`` missing from a config (of algorithm ``algo``): where it
    is set, and the fix."""
    found = where_set(key, directory, algo)
    if found is None:
        where = "no file of experiments/ sets it either (every key the code reads is set there: add it)"
    else:
        name, value = found
        shown = "" if isinstance(value, dict) else f" ({key.rsplit('.', 1)[-1]}: {_yaml(value)})"
        where = f"it is set in experiments/{name}{shown}"
    return (f"config key {key} is missing: {where}, and quad_mj.rl.config.load_config composes every key of "
            f"experiments/ into a config; restore it where it was dropped (a config.yaml or algo/*.yaml of "
            f"your own, a ~{key} override, a config built by hand)")


def required_keys(algo: str | None, directory: Path | None = None) -> list[str]:
    """The dotted keys every config holds: the top-level keys of ``config.yaml`` and the keys
    of its sections, and ``algo.*`` of ``algo/<algo>.yaml``. Deeper entries (``env.wind.gust``,
    ``collector.slurm.*``) are maps the code reads entry by entry, each optional."""
    files = reference_files(directory)
    keys = ["algo"]
    for top, value in files["config.yaml"].items():
        keys.append(top)
        if isinstance(value, dict):
            keys += [f"{top}.{k}" for k in value]
    if algo is not None and f"algo/{algo}.yaml" in files:
        keys += [f"algo.{k}" for k in files[f"algo/{algo}.yaml"]["algo"]]
    return keys


def check_complete(cfg, directory: Path | None = None) -> None:
    """Raise :class:`MissingConfigKey` naming the first of :func:`required_keys` that ``cfg``
    (a DictConfig) lacks, and every other one."""
    name = _algo_name(cfg)
    missing = []
    for key in required_keys(name, directory):
        parent, _, leaf = key.rpartition(".")
        node = cfg[parent] if parent and parent in cfg else (cfg if not parent else None)
        if not OmegaConf.is_dict(node) or leaf not in node:
            if not parent or parent not in missing:
                missing.append(key)
    if missing:
        more = f" (missing too: {', '.join(missing[1:])})" if len(missing) > 1 else ""
        raise MissingConfigKey(missing_key_message(missing[0], directory, name) + more)


def _algo_name(cfg) -> str | None:
    """``algo.name`` of a config (None where it has none)."""
    if not OmegaConf.is_dict(cfg) or "algo" not in cfg or not OmegaConf.is_dict(cfg["algo"]):
        return None
    name = cfg["algo"]["name"] if "name" in cfg["algo"] else None
    return name if isinstance(name, str) else None


_MISSING_KEY = re.compile(r"(Missing key |Key '.*' is not in struct)")


def reads_config(fn):
    """Decorator of a function that reads config keys by attribute: a key its config lacks
    raises :class:`MissingConfigKey` (a ValueError) naming the key and the fix, where OmegaConf
    raises ConfigAttributeError / ConfigKeyError."""
    @functools.wraps(fn)
    def reader(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except (ConfigAttributeError, ConfigKeyError) as err:
            if not getattr(err, "full_key", None) or not _MISSING_KEY.match(str(getattr(err, "msg", ""))):
                raise
            configs = [a for a in (*args, *kwargs.values()) if OmegaConf.is_dict(a)]
            algo = next((n for n in map(_algo_name, configs) if n is not None), None)
            raise MissingConfigKey(missing_key_message(str(err.full_key), algo=algo)) from None
    return reader
