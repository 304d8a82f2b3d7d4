"""``quad-mj sweep``: Hydra multirun over seeds, algorithms, tasks (any config keys).

    quad-mj sweep name=td3_vs_sac seed=0,1,2 algo=td3,sac task=hover profile=fast
    quad-mj sweep name=big hydra/launcher=slurm hydra.launcher.partition=cpu seed=0,1,2,3 algo=td3,sac,ppo
    quad-mj plot sweeps/td3_vs_sac

Every job is one :func:`quad_mj.rl.train.train` run whose ``out`` is the job's directory
``sweeps/NAME/<job number>_<algo>_<task>_s<seed>/`` (``hydra.sweep.dir`` and
``hydra.sweep.subdir`` in ``experiments/config.yaml``; ``name=NAME`` is short for
``hydra.sweep.dir=sweeps/NAME``), so ``quad-mj plot sweeps/NAME`` finds them all. Launchers
(``hydra/launcher=...``): Hydra's ``basic`` (the default: the jobs one after another in this
process), ``local`` (submitit, jobs in parallel on this machine) and ``slurm`` (submitit, one
Slurm job per run), the last two from ``experiments/hydra/launcher/`` and the extra
``pip install -e ".[distributed]"``. Rerunning the same sweep with ``resume=true`` continues
each run from its checkpoint.

The same entry point is Hydra's own command line (``--multirun``, ``--cfg job``, ``--info``)::

    python -m quad_mj.rl.sweep --multirun seed=0,1 algo=td3,sac
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig, open_dict

from quad_mj.rl.config import EXPERIMENTS, validate
from quad_mj.rl.train import train

CONFIG_DIR = str(Path(os.environ.get("QUAD_MJ_EXPERIMENTS", EXPERIMENTS)).resolve())


@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="config")
def hydra_main(cfg: DictConfig):
    """One Hydra job: train in the job's output directory; returns the run's summary."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    hc = HydraConfig.get()
    job_dir = hc.runtime.output_dir
    with open_dict(cfg):
        if hc.mode == RunMode.MULTIRUN:
            if cfg.out and str(cfg.out) != job_dir:
                print(f"quad-mj sweep: ignoring out={cfg.out}; job {hc.job.num} runs in {job_dir}")
            cfg.out = job_dir
        elif not cfg.out:
            cfg.out = job_dir
    validate(cfg)
    return train(cfg)


def hydra_args(args: list[str]) -> list[str]:
    """``quad-mj sweep`` arguments as Hydra's: ``--multirun`` first (unless the arguments ask
    Hydra for ``--cfg``/``--info`` instead), ``name=X`` expanded."""
    inspect = any(a in ("-c", "--cfg", "-i", "--info") or a.startswith(("--cfg=", "--info=")) for a in args)
    out = [] if inspect else ["--multirun"]
    for arg in args:
        if arg.startswith("name="):
            name = arg.split("=", 1)[1]
            if not name or "," in name or "/" in name:
                raise ValueError(f"name={name!r}: give one plain directory name (sweeps/NAME)")
            out.append(f"hydra.sweep.dir=sweeps/{name}")
        elif arg in ("-m", "--multirun"):
            continue
        else:
            out.append(arg)
    return out


SUBMITIT_LAUNCHERS = ("slurm", "local", "submitit_slurm", "submitit_local")


def check_launcher(args: list[str]) -> None:
    """A clear error when a submitit launcher is asked for and the plugin is not installed."""
    import importlib.util

    for arg in args:
        if arg.startswith("hydra/launcher=") and arg.split("=", 1)[1] in SUBMITIT_LAUNCHERS:
            try:
                found = importlib.util.find_spec("hydra_plugins.hydra_submitit_launcher") is not None
            except ModuleNotFoundError:       # no hydra_plugins namespace at all
                found = False
            if not found:
                raise ValueError(f"{arg} needs hydra-submitit-launcher (and submitit): "
                                 "pip install 'quad_mj[distributed]'  (or: pip install -e '.[distributed]')")


def main(args: list[str]) -> int:
    check_launcher(args)
    argv = sys.argv
    sys.argv = ["quad-mj sweep", *hydra_args(args)]
    try:
        hydra_main()
    finally:
        sys.argv = argv
    return 0


if __name__ == "__main__":
    hydra_main()
