"""Training in phases: a schedule of runs, each warm-started from the one before (``phases``).

    quad-mj train profile=robust3d seed=0 out=runs/robust3d/s0

A profile (or the command line) sets ``phases`` to a list of ``{name: NAME, overrides: [key=value,
...]}``. Phase *i* is one :func:`quad_mj.rl.train.train` run in ``OUT/NAME`` of the command's config
with the phase's overrides, then the command line's again (so the command line has the last word
in every phase, as it has over a profile), ``init_from`` the previous phase's directory (phase 0:
the command's own ``init_from``, if any). Every phase's config is composed and validated before
anything trains, so a bad key in the last phase fails at once, naming the phase and the key.

Safe to kill at any point: the same command again skips each phase that ended for good (its
``summary.json`` has a final stop reason: solved, budget, max_minutes), resumes the one that was
stopped (its ``checkpoint.pt``, ``resume=true`` inside it) and goes on. ``OUT/phases.json`` says
which phase is where; when the last one ends, ``OUT/config.yaml`` and ``OUT/best_policy.pt`` are
copies of its own, so ``OUT`` is what ``quad-mj eval checkpoint=OUT`` and ``quad-mj export
checkpoint=OUT`` fly, like any run directory.

``phases_max_minutes`` bounds the schedule's training time in all: each phase trains at most its own
``train.max_minutes`` and at most what the phases before it left of the total (their
``summary.json`` wall times, so a resumed schedule gives a phase the same bound). A phase that
stops early, on its criterion, leaves its minutes to the later ones, so the last phase's own cap
may be the whole total.
"""

from __future__ import annotations

import json
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from quad_mj.rl.checkpoint import BEST_POLICY, CHECKPOINT, atomic_write_bytes
from quad_mj.rl.config import GROUPS, load_config, run_dir_of
from quad_mj.rl.config_keys import reads_config
from quad_mj.rl.train import train

PHASES_FILE = "phases.json"
FINAL_STOPS = ("solved", "budget", "max_minutes")
"""Stop reasons of a phase that ended for good (``terminated``, ``interrupted``: it was stopped,
and resumes)."""
SET_BY_THE_SCHEDULE = ("out", "resume", "init_from", "phases", *GROUPS)
"""Keys a phase may not override: its directory, resumption and warm start are the schedule's,
and its algorithm and profile the command's."""


def _key(override: str) -> str:
    return override.partition("=")[0].lstrip("+~")


def _flatten(entries, where: str) -> list[str]:
    out = []
    for entry in entries:
        if isinstance(entry, (list, tuple)):
            out += _flatten(entry, where)
        elif isinstance(entry, str) and "=" in entry:
            out.append(entry)
        else:
            raise ValueError(f"config: {where}: each override is a key=value string (or a list of them), "
                             f"got {entry!r}")
    return out


@reads_config
def phase_list(cfg: DictConfig) -> list[tuple[str, list[str]]]:
    """(name, overrides) of each phase of ``cfg.phases``; ValueError naming what is malformed."""
    phases = OmegaConf.to_container(cfg.phases, resolve=True) if OmegaConf.is_config(cfg.phases) else cfg.phases
    if not isinstance(phases, list) or not phases:
        raise ValueError(f"config: phases must be a list of {{name: NAME, overrides: [key=value, ...]}}, got {phases!r}")
    out, names = [], set()
    for i, phase in enumerate(phases):
        if not isinstance(phase, dict) or set(phase) - {"name", "overrides"} or "name" not in phase:
            raise ValueError(f"config: phases[{i}] must be {{name: NAME, overrides: [key=value, ...]}}, got {phase!r}")
        name = str(phase["name"])
        if not name or name in (".", "..") or "/" in name or "\\" in name or name in names:
            raise ValueError(f"config: phases[{i}]: name {name!r} must be a unique directory name")
        names.add(name)
        overrides = _flatten(phase["overrides"] if "overrides" in phase and phase["overrides"] else [],
                             f"phase {name!r}")
        reserved = [o for o in overrides if _key(o) in SET_BY_THE_SCHEDULE]
        if reserved:
            raise ValueError(f"config: phase {name!r} overrides {_key(reserved[0])}, which the schedule sets "
                             f"({', '.join(SET_BY_THE_SCHEDULE)} are the command's or the schedule's)")
        out.append((name, overrides))
    return out


def phase_overrides(overrides: list[str], phase: list[str]) -> list[str]:
    """A phase's overrides for :func:`~quad_mj.rl.config.load_config`: the command's group choices
    (``algo=``, ``profile=``), the phase's, then the rest of the command's (the last word)."""
    groups = [o for o in overrides if _key(o) in GROUPS]
    rest = [o for o in overrides if _key(o) not in GROUPS]
    return [*groups, *phase, *rest]


@reads_config
def phase_configs(cfg: DictConfig, overrides: list[str], directory: str | Path | None = None
                  ) -> list[tuple[str, DictConfig]]:
    """(name, config) of each phase of ``cfg`` (composed from the command's ``overrides``), each
    validated, its ``out`` ``OUT/NAME`` and its ``init_from`` the previous phase's directory."""
    out = run_dir_of(cfg)
    configs = []
    total = cfg.phases_max_minutes
    if total is not None and not (isinstance(total, (int, float)) and not isinstance(total, bool) and total > 0):
        raise ValueError(f"config: phases_max_minutes is the schedule's training time in all [minutes], a number > 0 "
                         f"(or null: no total), got {total!r}")
    for i, (name, phase) in enumerate(phase_list(cfg)):
        try:
            phase_cfg = load_config(phase_overrides(list(overrides), phase), directory)
        except ValueError as err:
            raise ValueError(f"phase {name!r} of phases: {err}") from None
        phase_cfg.phases = None
        phase_cfg.phases_max_minutes = None
        phase_cfg.out = str(out / name)
        phase_cfg.resume = False
        if i:
            phase_cfg.init_from = str(out / configs[-1][0])
        configs.append((name, phase_cfg))
    if total is not None:
        before = 0.0
        for name, phase_cfg in configs[:-1]:
            if phase_cfg.train.max_minutes is None:
                raise ValueError(f"config: phase {name!r} has no train.max_minutes, so under phases_max_minutes="
                                 f"{total} it could leave nothing to the phases after it; give it one")
            before += float(phase_cfg.train.max_minutes)
        if before >= total:
            raise ValueError(f"config: phases_max_minutes={total} leaves nothing to the last phase "
                             f"({configs[-1][0]!r}): the phases before it may train {before:g} minutes; "
                             "raise the total or lower their train.max_minutes")
    return configs


def finished(run_dir: Path) -> dict | None:
    """The summary of a run that ended for good (a final stop reason), else None."""
    path = Path(run_dir) / "summary.json"
    if not path.is_file():
        return None
    summary = json.loads(path.read_text())
    return summary if summary["stop_reason"] in FINAL_STOPS else None


def _write_json(path: Path, obj: dict) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=2) + "\n").encode())


@reads_config
def train_phases(cfg: DictConfig, overrides: list[str], directory: str | Path | None = None) -> dict:
    """Train the schedule ``cfg.phases`` (``cfg`` composed from ``overrides``) into ``OUT`` (its
    ``out``), skipping finished phases and resuming a stopped one; returns ``OUT/phases.json``'s
    contents (``stop_reason``: the last phase's, or the stopped one's)."""
    out = run_dir_of(cfg)
    configs = phase_configs(cfg, overrides, directory)           # every phase checked before any trains
    schedule = [{"name": name, "dir": str(out / name), "overrides": phase} for name, phase in phase_list(cfg)]
    path = out / PHASES_FILE
    if path.is_file():
        before = [{k: p[k] for k in ("name", "overrides")} for p in json.loads(path.read_text())["phases"]]
        if before != [{k: p[k] for k in ("name", "overrides")} for p in schedule]:
            raise ValueError(f"{out} holds another schedule of phases ({path}: "
                             f"{', '.join(p['name'] for p in before)}); continue it with its own, or use another out=")
    out.mkdir(parents=True, exist_ok=True)
    state = {"run_dir": str(out), "phases": [dict(p, status="pending", stop_reason=None) for p in schedule],
             "current": None, "policy": None, "stop_reason": None}

    def record(**changes):
        state.update(changes)
        _write_json(path, state)

    total, used_s = cfg.phases_max_minutes, 0.0
    for i, (name, phase_cfg) in enumerate(configs):
        entry = state["phases"][i]
        done = finished(Path(phase_cfg.out))
        if done is not None:
            entry.update(status="done", stop_reason=done["stop_reason"])
            used_s += float(done["wall_time"])
            continue
        if total is not None:               # its own cap, at most what the phases before it left of the total
            left, own = float(total) - used_s / 60.0, phase_cfg.train.max_minutes
            if left <= 0:                   # the phases before it overran the total (by their last iteration)
                raise ValueError(f"phases_max_minutes={total}: the phases before {name!r} trained "
                                 f"{used_s / 60:.2f} minutes, leaving it nothing")
            phase_cfg.train.max_minutes = round(left if own is None else min(float(own), left), 4)
            entry["max_minutes"] = phase_cfg.train.max_minutes
        phase_cfg.resume = (Path(phase_cfg.out) / CHECKPOINT).is_file()
        entry["status"] = "running"
        record(current=name)
        how = "resuming" if phase_cfg.resume else ("from " + str(phase_cfg.init_from) if phase_cfg.init_from else "fresh")
        if total is not None:
            how += f", at most {phase_cfg.train.max_minutes:.1f} of the schedule's {total:g} minutes"
        print(f"quad-mj train: phase {i + 1}/{len(configs)} {name} in {phase_cfg.out} ({how})")
        summary = train(phase_cfg)
        entry["stop_reason"] = summary["stop_reason"]
        if summary["stop_reason"] not in FINAL_STOPS:
            entry["status"] = "stopped"
            record(stop_reason=summary["stop_reason"])
            print(f"quad-mj train: the schedule stopped in phase {name}; the same command resumes it")
            return state
        entry["status"] = "done"
        used_s += float(summary["wall_time"])
        record()
    last = Path(configs[-1][1].out)
    for file in ("config.yaml", BEST_POLICY):                 # OUT flies as the last phase's run directory
        atomic_write_bytes(out / file, (last / file).read_bytes())
    record(current=None, policy=str(last), stop_reason=state["phases"][-1]["stop_reason"])
    print(f"quad-mj train: all {len(configs)} phases done; {out} holds the best policy of {last}")
    return state
