"""``quad-mj train``: one training run from ``experiments/config.yaml`` and ``key=value`` overrides.

The options are the config's own keys: ``--help`` lists them from ``config.yaml`` (its values are
the defaults, its comments the help), and an unknown key gets the close ones from the same file.
"""

from __future__ import annotations

import re
from pathlib import Path

from quad_mj.cli.args import Flag, Spec, UsageError, close_matches

GROUP_HELP = {"algo": "the algorithm (experiments/algo/NAME.yaml)",
              "profile": "a recipe of settings (experiments/profile/NAME.yaml)"}


def _config_lines(path: Path) -> list[tuple[str, str, str]]:
    """(dotted key, value as written, comment) of each key of a YAML config file, in order: a
    line-by-line read of the simple block style the project's configs use."""
    out, stack = [], []
    for line in path.read_text().splitlines():
        m = re.match(r"^(\s*)([A-Za-z_][A-Za-z0-9_]*):(.*)$", line)
        if not m or line.lstrip().startswith("#"):
            continue
        indent, key, rest = len(m.group(1)), m.group(2), m.group(3)
        while stack and stack[-1][0] >= indent:
            stack.pop()
        value, _, comment = rest.partition("#")
        dotted = ".".join([k for _, k in stack] + [key])
        if not value.strip():
            stack.append((indent, key))
        out.append((dotted, value.strip(), comment.strip()))
    return out


def config_keys(directory: Path | None = None) -> tuple[list[tuple[str, str, str]], set[str]]:
    """The documented keys of ``config.yaml`` (for ``--help``) and every key an override may name:
    config.yaml's, the algorithms' (``algo.*``) and the profiles' (their ``per_algo`` blocks)."""
    from quad_mj.rl.config import config_dir, group_choices

    directory = directory or config_dir()
    main = [row for row in _config_lines(directory / "config.yaml")
            if not row[0].startswith(("hydra", "defaults"))]
    known = {k for k, _, _ in main} | set(GROUP_HELP)
    for group in ("algo", "profile"):
        for name in group_choices(group, directory):
            for key, _, _ in _config_lines(directory / group / f"{name}.yaml"):
                if group == "profile" and (key == "defaults" or key.startswith("phases.")):
                    continue                   # Hydra's list, and the entries of a schedule: not settings
                known.add(f"algo.{key}" if group == "algo" else key)
    return main, known


def spec() -> Spec:
    """The ``quad-mj train`` command, its options read from the config files."""
    from quad_mj.rl.config import group_choices

    rows, _ = config_keys()
    lines = ["options (key=value): any config key; the defaults are experiments/config.yaml's, then the profile's."]
    for group, help_ in GROUP_HELP.items():
        lines.append(f"  {group:<34}{help_} [{'|'.join(group_choices(group))}]")
    for key, value, comment in rows:
        if not value:                          # a section
            lines.append(f"  {key + '.*':<34}{comment}")
        else:
            lines.append(f"  {key + ' = ' + value:<34}{comment}")
    return Spec("train", "Train DDPG, TD3, SAC or PPO with TorchRL; resumable, safe to kill.",
                flags=(Flag("--quiet", "no progress bar and no evaluation lines: the summary only (train.quiet=true)",
                            "-q"),),
                open_options="\n".join(lines),
                check_extra=lambda extra: check_keys([f"{k}={v}" for k, v in extra.items()]),
                examples=("quad-mj train algo=td3 task=hover profile=fast seed=0 out=runs/td3_hover",
                          "quad-mj train algo=ppo task=goal3d profile=fast3d seed=1",
                          "quad-mj train algo=td3 task=hover profile=fast seed=0 out=runs/td3_hover resume=true"))


def check_keys(overrides: list[str]) -> None:
    """An override whose key no config file has: UsageError with the close matches."""
    _, known = config_keys()
    for override in overrides:
        key = override.partition("=")[0].lstrip("+~")
        if key in known or any(key.startswith(k + ".") for k in known if k.endswith(("randomization", "curriculum"))):
            continue
        top = key.split(".")[0]
        if key.startswith("per_algo.") or top in ("hydra",):
            continue
        raise UsageError(f"unknown config key {key!r}{close_matches(key, known)}; `quad-mj train --help` lists "
                         "the keys of experiments/config.yaml")


def main(args: list[str]) -> int:
    """``quad-mj train [--quiet] key=value ...`` (``--quiet``: ``train.quiet=true``); a config with
    ``phases`` (a profile's schedule) trains them one after another (:mod:`quad_mj.rl.phases`)."""
    from quad_mj.rl.config import load_config
    from quad_mj.rl.phases import phase_list, train_phases
    from quad_mj.rl.train import train

    p = spec().parse(args)                  # unknown config keys are refused here, with the close ones
    overrides = [f"{k}={v}" for k, v in p.extra.items()]
    if "--quiet" in p.flags:
        overrides.append("train.quiet=true")
    cfg = load_config(overrides)
    if not cfg.phases:
        train(cfg)
        return 0
    for name, phase in phase_list(cfg):     # each phase's keys, before any phase trains
        try:
            check_keys(phase)
        except UsageError as err:
            raise UsageError(f"phase {name!r} of phases: {err}") from None
    train_phases(cfg, overrides)
    return 0
