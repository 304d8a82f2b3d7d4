# quad-mj train: the main config. Any key can be overridden on the command line, e.g.
#   quad-mj train algo=sac task=pitch profile=fast seed=1 optim.lr=1e-3 out=runs/sac_pitch
# Groups: algo/{ddpg,td3,sac,ppo}.yaml and profile/{paper,fast}.yaml (the profile overrides
# the shared defaults below; see docs/training.md for what each profile changes and why).
# The defaults live here and in algo/*.yaml only: the code reads every key without one of its
# own, and a config that lacks a key is an error naming it (quad_mj/rl/config_keys.py).
defaults:
  - _self_
  - algo: td3
  - profile: fast

task: hover            # hover | pitch | goal3d
seed: 0
out: null              # run directory; default runs/<algo>_<task>_<profile>_s<seed>
resume: false          # continue the run in `out` from its last checkpoint
init_from: null        # warm start from another run's networks as it ended, its checkpoint.pt (curriculum: pitch <- hover)
phases: null           # a schedule of runs, each warm-started from the last: [{name: NAME, overrides: [key=value, ...]}]
                       # (a profile's, e.g. profile=robust3d); each trains in OUT/NAME, OUT gets the last one's policy
phases_max_minutes: null   # the schedule's training time in all: each phase trains at most its own
                       # train.max_minutes and what the phases before it left (null: no total)
device: cpu

env:
  airframe: table1     # table1 (the paper's) | crazyflie (a Crazyflie 2.x-class nano quad; tasks scaled to it)
  num_envs: 8          # drones stepped together in the batched env
  motor_model: rpm     # rpm: the paper's lag (30) on rotor speed; thrust: lag on thrust; command: lag on the normalized motor command through the airframe's thrust curve (crazyflie)
  rotor_speed_observation: false
  horizon: null        # episode length [s]; null = the task's (10 s)
  dwell_time: null     # a training episode ends as a success after this long in the goal ball [s];
                       # null = the task's (1 s); inf = never (episodes run the horizon, as evaluations do)
  crash_penalty: 0.0   # reward on an out-of-bounds step; 0 = the paper's reward (docs/tasks.md)
  reward_weights: null # a reward variant: any of quad_mj.tasks.reward.RewardWeights' fields over the paper's,
                       # e.g. {beta: 10.0} (a narrower distance well, docs/tasks.md); null = the paper's weights
  action_repeat: 1     # control periods each action is held; 1 = the paper (docs/tasks.md)
  position_error_clip: null  # observed position error clipped to this norm [m]; null = the paper
  torque_scale: null   # multipliers (roll, pitch, yaw) of the task's full-scale torques of (26); null = the task's
  mixer_saturation: clamp  # a rotor command out of range: clamp (the paper's (29), each rotor alone) or
                       # torque_priority (the torques kept, thrust given up, as flight controllers do;
                       # docs/physics.md)
  alpha_thrust: null   # alpha_T of (25): the thrust channel spans hover x (1 +- alpha_T); null = the task's
                       # (the paper's 0.2); 0.5 leaves authority for a +-20 % mass error (docs/sim2real.md)
  action_history: 0    # observation option: the full actions before the previous one (L2F: 16-32)
  error_integral: 0.0  # observation option: the position-error integral [m s], clipped to +-this; 0 = off
  error_integral_radius: null  # the integral grows only while the error norm is within this [m]; null = always
  initial_state: null  # the starts drawn in training, over the task's (quad_mj.tasks.InitialStateSampler):
                       # any of position_std, euler_std, rate_std, velocity_std (x, y, z), rotation_max [rad],
                       # rotor_speed [low, high] x hover; e.g. L2F's starts (docs/crazyflie.md). The suites
                       # of quad-mj eval fly the task's own starts
  # Sim-to-real conditions (docs/sim2real.md), all off by default: the paper's exact plant.
  # env.sim2real=sim2real turns on the documented preset of every one; each can also be set alone.
  sim2real: null
  proportional_conditions: true  # the conditions' offsets, mismatch and forces scale from Table I to env.airframe
                       # (quad_mj.tasks.sim2real.Sim2Real.for_airframe); false: as given, in metres and newtons
  randomization:       # the plant of each drone, drawn at every reset: [low, high] multipliers of the
    preset: null       # nominal airframe (com_offset: [m]); env.randomization=sim2real: the documented ranges
    mass: null
    inertia: null
    arm_length: null
    ct: null
    cq: null
    motor_time_constant: null
    motor_time_constant_down: null   # slowing down, as a multiple of the speeding-up constant
    rpm_min: null
    rpm_max: null
    com_offset: null
    rotor_mismatch: null  # a further multiplier of each rotor's thrust and drag coefficients (per rotor)
  sensors:             # observation noise and bias: std of (position error, euler, body velocity, rates)
    noise: null
    bias: null
    latency: null      # control periods
  wind:                # F_dist of (17): constant [low, high] N per episode, gusts, pushes
    constant: null
    gust: null
    gust_time_constant: null
    push_force: null
    push_duration: null
    push_probability: null
  action_latency: null # control periods between a decision and the rotors' command (MuJoCo's actuator delay)
  motor_noise: null    # relative std of each commanded rotor speed
  motor_noise_hold: null  # how long each motor-noise draw lasts [s], whatever the decision rate; null = 0.05

train:
  episodes: 5000       # budget in training episodes: a number, or a map task -> number
  max_minutes: null    # wall-clock cap (stops cleanly, with a checkpoint)
  threads: null        # torch threads: null = one per core the collector's workers leave free (1 in
                       # process: small networks run no faster on two), all = one per core, or a number
  stop_on_success: false   # stop at the first evaluation that meets the stage criterion
  init_rescale: false  # with init_from: scale the actor's mean outputs by source/this run's command per
                       # unit output (alpha_thrust, action_limit), so it starts commanding what the source did
  init_integral_gain: 0.0  # with init_from into a run that adds env.error_integral: the actor's integral
                       # input weights start as this [1/s] times its position-error ones (a PI prior), not 0
  success_final_error: 0.05  # stage criterion: every eval rollout ends within this [m], no crash ...
  success_rate: null   # ... or, when set, this fraction of the eval rollouts held the goal ball
                       # over their last dwell time, no crash (Stage 3: 0.9 with eval.rollouts 100)
  criterion: null      # final_error | held_goals | table2 (the Table II flight beats the paper's three
                       # numbers: Stage 2); null: held_goals when success_rate is set, else final_error
                       # (held_goals with success_rate null holds 0.9 of the goals)
  curriculum: null     # e.g. {goal_scale_from: 0.25, episodes: 3000}: goals start at 1/4 of
                       # their distance from the start, growing to the task's over 3000 episodes
  conditions_curriculum: null   # e.g. {scale_from: 0.0, env_steps: 5000000}: the env.sim2real conditions
                       # (plant draws toward nominal, noise, bias, wind, pushes) ramped from none to
                       # full over 5M decisions; evaluations fly them in full (docs/sim2real.md)
  starts_curriculum: null  # e.g. {share_from: 0.0, env_steps: 2000000}: the share of training starts drawn
                       # from env.initial_state ramped from none to all over 2M decisions, the rest from
                       # the task's own starts (a curriculum toward wide starts, docs/training.md)
  progress: true       # tqdm progress bar
  quiet: false         # true (or quad-mj train --quiet): no progress bar, no evaluation lines, the summary only
  checkpoint_minutes: 2    # also write RUN_DIR/checkpoint.pt on this wall-clock cadence (null: at evaluations only)

collector:
  frames_per_batch: 8  # env steps (summed over drones) between update phases
  init_random_frames: 10000   # uniform random actions before learning starts (off-policy)
  # Where the env steps run (docs/scaling.md). The trainer (updates, replay, evaluation) is
  # always this process; it sends the policy weights to the workers (weight_sync_every).
  #   inprocess    one batched env of env.num_envs drones in this process (TorchRL Collector);
  #                deterministic: the same seed gives the same run
  #   async        the same batched env in one worker process, collecting the next batch while
  #                the trainer learns from the last (AsyncCollector): both cores busy; not
  #                bit-reproducible (when the worker picks up new weights depends on timing)
  #   multisync    `workers` processes, env.num_envs // workers drones each; every batch holds
  #                all workers' frames (MultiSyncCollector)
  #   multiasync   the same, but each batch is whichever worker is ready (MultiAsyncCollector;
  #                workers step while the trainer updates, on weights one batch old)
  #   distributed  DistributedCollector over torch.distributed (gloo): worker processes on this
  #                machine (launcher: mp) or Slurm jobs (launcher: submitit)
  #   ray          RayCollector on a local or remote Ray cluster (ray_address)
  # distributed/submitit and ray need the optional extra: pip install -e ".[distributed]"
  backend: inprocess
  workers: 2           # worker processes (multisync, multiasync, distributed, ray; async has one); must divide env.num_envs
  weight_sync_every: 1 # push the trainer's weights to the workers before every Nth batch
  launcher: mp         # distributed: mp (local processes) | submitit (one Slurm job per worker)
  tcp_port: null       # distributed: trainer's rendezvous port; null = a free one (mp), 10003 (submitit)
  slurm:               # distributed + submitit: submitit executor parameters of the worker jobs
    timeout_min: 240
    slurm_partition: null
    slurm_cpus_per_task: 2
    slurm_mem: null    # e.g. 8G
  ray_address: null    # ray: null = start a local Ray; "auto" or ray://HEAD:10001 to join a cluster

optim:
  lr: 3.0e-4
  batch_size: 256
  gamma: 0.99
  polyak: 0.005        # target networks: theta' <- (1 - polyak) theta' + polyak theta
  utd_ratio: 1.0       # gradient updates per collected env step
  n_steps: 1           # DDPG/TD3/SAC: n-step returns (1 = one-step TD targets; cut at episode and batch ends)
  reward_scale: 1.0    # the learner sees reward * reward_scale (logs show the true reward)
  max_grad_norm: null
  weight_decay: 0.0
  actor_preactivation_l2: 0.0  # DDPG/TD3: penalty on the actor's pre-tanh output (0 = none)
  learner: auto        # auto | native | torchrl: the losses as plain tensor code on the TorchRL loss
                       # module's own parameters (native), or the module called as it is (docs/training.md)
  compile: false       # torch.compile of the loss computation: false | true | a mode | a backend name;
                       # 7-13 s of warm-up, worth it for PPO runs beyond ~2 minutes
  lr_end: null         # the learning rate goes linearly from lr to this over the run's budget (train.episodes
                       # or train.max_minutes, whichever ends first); null = lr throughout
  fused_adam: true     # the fused CPU Adam kernel (same algorithm)
  autocast: null       # null | bf16: the native learners' hidden layers multiply in bfloat16 (torch.autocast),
                       # their output layers, losses, weights and optimizer states stay float32 (docs/training.md)

network:
  hidden_sizes: [256, 256]
  activation: relu
  asymmetric_critic: false   # the critics see the privileged state (true kinematics, rotor speeds,
                             # plant draw, wind) instead of the observation; the actor does not
  critic_memory: false       # with asymmetric_critic: the privileged state also holds the actor's memory
                             # (env.action_history, env.error_integral), which the true state lacks
  action_limit: null   # actor output bound per action entry in (0, 1], e.g. [1, 0.2, 0.2, 0.2]:
                       # the policy commands at most that fraction of a channel's full scale
  observation_norm: false    # actor and critics normalize their inputs by the running mean/std of
                             # the collected observations (inside the networks: checkpoints, eval
                             # and export carry the statistics)
  observation_norm_clip: 10.0  # normalized inputs are clipped to +-this
  critic_hidden_sizes: null  # the critics' hidden sizes (null: hidden_sizes), e.g. [512, 512]
  critic_layer_norm: false   # a LayerNorm after every hidden layer of the critics (BRO/SimBa style);
                             # no target networks: optim.polyak=1.0

replay:
  size: 1000000

eval:
  every_episodes: 100  # the paper's protocol: every 100 training episodes ...
  rollouts: 5          # ... five noise-free rollouts
  seed: 12345
  record: true         # write the first eval rollout of each evaluation as an .rrd
  threads: null        # MuJoCo threads of the in-training evaluation (null: one per core)
  background: false    # fly the evaluations in a worker process on its own core while training goes
                       # on (quad_mj.rl.eval_worker); a point that finds it still flying is skipped

logger:
  tensorboard: true
  csv: true

# Sweeps (quad-mj sweep, docs/scaling.md): Hydra multirun over any keys, e.g.
#   quad-mj sweep name=td3_vs_sac seed=0,1,2 algo=td3,sac task=hover,pitch
# puts one run directory per job under sweeps/NAME/ (quad-mj plot sweeps/NAME plots them all).
# Launchers: Hydra's basic one (jobs one after another, here) by default;
# hydra/launcher=local (parallel local jobs) or hydra/launcher=slurm (one Slurm job per run)
# from experiments/hydra/launcher/ need the extra: pip install -e ".[distributed]".
# `quad-mj train` ignores this section.
hydra:
  run:                 # python -m quad_mj.rl.sweep without --multirun: one run, as quad-mj train
    dir: runs/${algo.name}_${task}_${hydra:runtime.choices.profile}_s${seed}
  sweep:
    dir: sweeps/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${algo.name}_${task}_s${seed}
  job:
    chdir: false
