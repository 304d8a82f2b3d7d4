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

from quad_mj.cli.args import Spec, close_matches, parse_overrides  # noqa: F401  (parse_overrides: for scripts)

COMMANDS = {
    "demo": ("quad_mj.cli.demo", "main", "SPEC"),
    "train": ("quad_mj.cli.train", "main", "spec"),
    "eval": ("quad_mj.cli.evaluate", "main", "SPEC"),
    "replay": ("quad_mj.cli.replay", "main", "SPEC"),
    "plot": ("quad_mj.cli.plot", "main", "SPEC"),
    "sweep": ("quad_mj.cli.sweep", "main", "SPEC"),
    "export": ("quad_mj.cli.export", "main", "SPEC"),
    "export-mjcf": ("quad_mj.cli.export", "mjcf_main", "mjcf_spec"),
    "bench": ("quad_mj.cli.bench", "main", "SPEC"),
    "crosscheck": ("quad_mj.cli.crosscheck", "main", "SPEC"),
}
"""command -> (module, its entry point, its :class:`~quad_mj.cli.args.Spec` or a function returning it)."""

SUMMARIES = {
    "demo": "the main job: train PPO on Stage 3, evaluate it, .rrd records and figures",
    "train": "train ddpg|td3|sac|ppo with TorchRL",
    "eval": "evaluate a policy (pid or checkpoint=RUN_DIR), Table II metrics",
    "replay": "replay a .rrd recording, or write its report",
    "plot": "training curves of one or more runs as PNG",
    "sweep": "Hydra multirun of train over seeds/algos/tasks into sweeps/NAME",
    "export": "a trained policy as ONNX or one C99 file (checkpoint=RUN format=onnx|c)",
    "export-mjcf": "write the MJCF of an airframe to a file",
    "bench": "env, learner and training speed, each as a ratio to its baseline",
    "crosscheck": "fly a Crazyflie policy in an independent simulator (sim=l2f: L2F's Crazyflie)",
}


def usage() -> str:
    lines = ["usage: quad-mj COMMAND [key=value ...]", "       quad-mj COMMAND --help", "       quad-mj --version",
             "", "commands:"]
    lines += [f"  {name:<12} {SUMMARIES[name]}" for name in COMMANDS]
    return "\n".join(lines)


def command_spec(name: str) -> Spec:
    """The :class:`~quad_mj.cli.args.Spec` of command ``name``."""
    module_name, _, spec_name = COMMANDS[name]
    spec = getattr(importlib.import_module(module_name), spec_name)
    return spec if isinstance(spec, Spec) else spec()


def version() -> str:
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as installed

    try:
        return installed("quad_mj")
    except PackageNotFoundError:
        import quad_mj
        return quad_mj.__version__


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(usage())
        return 0
    if argv[0] in ("-V", "--version", "version"):
        print(f"quad-mj {version()}")
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"quad-mj: unknown command {name!r}{close_matches(name, COMMANDS)}\n\n{usage()}", file=sys.stderr)
        return 2
    if any(arg in ("-h", "--help") for arg in rest):
        spec = command_spec(name)
        try:                      # the other arguments are checked all the same: a wrong key is said
            spec.parse([a for a in rest if a not in ("-h", "--help")])
        except ValueError as err:
            print(f"quad-mj {name}: error: {err}", file=sys.stderr)
            return 2
        print(spec.help())
        return 0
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
