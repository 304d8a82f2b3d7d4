# quad-mj sweep hydra/launcher=slurm ...: one Slurm job per run, submitted by
# hydra-submitit-launcher (pip install -e ".[distributed]"). Override any key on the command
# line, e.g. hydra.launcher.partition=cpu hydra.launcher.timeout_min=600. All keys:
# hydra_plugins/hydra_submitit_launcher/config.py (SlurmQueueConf).
defaults:
  - submitit_slurm

partition: null        # Slurm partition (null = the cluster's default)
account: null
qos: null
timeout_min: 240       # wall-clock limit per run [min]; pair with train.max_minutes below it
cpus_per_task: 2       # one run = one trainer process + its torch/MuJoCo threads
mem_gb: 8
gpus_per_node: null
nodes: 1
tasks_per_node: 1
array_parallelism: 64  # runs of the sweep in flight at once
# Requeue on timeout/preemption: set max_num_timeout > 0 and pass resume=true to the sweep, so
# that a requeued run continues from its checkpoint instead of refusing its own directory.
max_num_timeout: 0
setup: []              # shell lines run before the job, e.g. ["source .venv/bin/activate"]
