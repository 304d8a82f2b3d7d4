# @package _global_
# Stage 2 (pitch) recipe: the fast profile with a decision every 10 control periods.
# The pitch torque is limited to 0.001 N m, so one 5 ms action changes the pitch rate by
# 5e-4 rad/s: at 200 Hz the critic cannot resolve what a single action does (its effect on Q
# scales with Ts), and the 5 s manoeuvre is 1000 decisions long. Holding each action for
# 10 periods (env.action_repeat, docs/tasks.md) makes a decision's effect 10x larger and the
# manoeuvre 100 decisions long; the mixer, the motor lag, the reward and the episode ends still
# run every 5 ms. The reward of a decision is the sum over its 10 periods, hence reward_scale
# 0.001 (0.01 per period, as in `fast`); gamma 0.99 per 50 ms decision is a 5 s horizon.
# The crash penalty stays the fast profile's -1000 (named variant crash_penalty): -10000,
# sized for 50 ms decisions (see fast3d.yaml), made DDPG and TD3 slower here (docs/results.md).
# The first attempt, gamma 0.995 at 200 Hz, got to 0.17 m in 30 minutes (docs/results.md).
collector:
  frames_per_batch: 256
  init_random_frames: 16384
optim:
  lr: 1.0e-3
  gamma: 0.99
  batch_size: 256
  utd_ratio: 0.25      # 64 updates per 256 decisions (2560 control periods)
  reward_scale: 0.001
network:
  hidden_sizes: [64, 64]
env:
  num_envs: 32
  crash_penalty: -1000.0
  action_repeat: 10
train:
  episodes: 1000000
  max_minutes: 10      # the matrix budget of Stage 2 (docs/results.md)
  stop_on_success: true
  # The Stage 2 criterion in training: at each evaluation the Table II flight from (0, 0, 0)
  # (one 20 s flight, 400 decisions) must beat the paper's three numbers.
  criterion: table2
eval:
  every_episodes: 50
per_algo:
  ppo:
    algo: {steps_per_env: 64}   # as in `fast`: 2048 decisions per iteration at 50 ms decisions
