"""The ``quad-mj`` command: one sub-command per job, each in its own module of this package.

This is the top layer: a command turns its arguments into calls of the layers below
(:mod:`quad_mj.rl`, :mod:`quad_mj.eval`, :mod:`quad_mj.viz`, :mod:`quad_mj.deploy`, ...), which
never parse a command line themselves.

Arguments after the sub-command are ``key=value`` pairs (Hydra style, e.g.
``quad-mj eval policy=pid task=pitch episodes=5``), plus ``--flags`` where a command has them.
"""

from __future__ import annotations

import importlib
import sys

from quad_mj.cli.args import parse_overrides  # noqa: F401  (re-exported for scripts)

COMMANDS = {
    "demo": ("quad_mj.cli.demo", "main", "the main job: train PPO on Stage 3, evaluate it, .rrd records and figures"),
    "train": ("quad_mj.cli.train", "main", "train ddpg|td3|sac|ppo with TorchRL"),
    "eval": ("quad_mj.cli.evaluate", "main", "evaluate a policy (pid or checkpoint=RUN_DIR), Table II metrics"),
    "replay": ("quad_mj.cli.replay", "main", "replay a .rrd recording, or write its report"),
    "plot": ("quad_mj.cli.plot", "main", "training curves of one or more runs as PNG"),
    "sweep": ("quad_mj.rl.sweep", "main", "Hydra multirun of train over seeds/algos/tasks into sweeps/NAME"),
    "export": ("quad_mj.cli.export", "main", "a trained policy as ONNX or one C99 file (checkpoint=RUN format=onnx|c)"),
    "export-mjcf": ("quad_mj.cli.export", "mjcf_main", "write the MJCF of an airframe to a file"),
    "bench": ("quad_mj.cli.bench", "main", "env, learner and training speed, each as a ratio to its baseline"),
}


def usage() -> str:
    lines = ["usage: quad-mj COMMAND [key=value ...]", "", "commands:"]
    lines += [f"  {name:<12} {help_}" for name, (_, _, help_) in COMMANDS.items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(usage())
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"quad-mj: unknown command {name!r}\n\n{usage()}", file=sys.stderr)
        return 2
    module_name, func_name, _ = COMMANDS[name]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        if err.name and err.name.startswith("quad_mj"):
            print(f"quad-mj {name}: not available in this version ({err.name} missing)", file=sys.stderr)
            return 2
        raise
    try:
        return int(getattr(module, func_name)(rest) or 0)
    except (ValueError, FileNotFoundError) as err:
        print(f"quad-mj {name}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
