"""``quad-mj sweep``: a Hydra multirun of ``quad-mj train`` (:mod:`quad_mj.rl.sweep`)."""

from __future__ import annotations

from quad_mj.cli.args import Flag, Spec


def _check(extra: dict) -> None:
    """The sweep's config keys (not ``name`` or Hydra's own) are those of ``quad-mj train``."""
    from quad_mj.cli.train import check_keys

    check_keys([f"{k}={v}" for k, v in extra.items() if k != "name" and not k.startswith("hydra")])

SPEC = Spec(
    "sweep", "A Hydra multirun of quad-mj train over any config keys (comma-separated values), one run "
             "directory per job under sweeps/NAME/.",
    open_options="""options: name=NAME (the sweep's directory, sweeps/NAME), any config key of quad-mj train with
comma-separated values to sweep over (`quad-mj train --help` lists them), and Hydra's own:
  hydra/launcher=local|slurm   parallel local jobs or one Slurm job per run (pip install 'quad_mj[distributed]')
  --cfg job, --info            show the composed config or Hydra's information instead of running""",
    check_extra=_check,
    flags=(Flag("--cfg", "show the composed config (job, hydra or all) instead of running", "-c"),
           Flag("--info", "show Hydra's information instead of running", "-i"),
           Flag("--multirun", "the default: every combination of the comma-separated values is a job", "-m")),
    positionals="[job|hydra|all]",
    examples=("quad-mj sweep name=td3_vs_sac seed=0,1,2 algo=td3,sac task=hover profile=fast",
              "quad-mj sweep name=big hydra/launcher=slurm seed=0,1,2,3 algo=td3,sac,ppo"),
)


def main(args: list[str]) -> int:
    from quad_mj.rl.sweep import main as sweep_main

    return sweep_main(args)
