# quad-mj sweep hydra/launcher=local ...: the runs as parallel local processes through
# submitit (pip install -e ".[distributed]"); the same job layout as slurm, no cluster. Keep
# the number of runs in flight to the cores: each run is one trainer process. Without this
# (the default, Hydra's basic launcher) the runs go one after another in one process.
defaults:
  - submitit_local

timeout_min: 240
cpus_per_task: 1
