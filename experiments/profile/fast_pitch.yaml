# @package _global_
# Stage 2 (pitch) recipe: the fast profile with a longer discount horizon. The pitch torque is
# limited to 0.001 N m, so reaching the goal takes a tilt held for seconds; every step of tilt
# costs kappa |theta| (114.6 per rad) while the distance pays off only later. gamma 0.995
# (1 s at 200 Hz instead of 0.5 s) lets the critic see that trade.
collector:
  frames_per_batch: 256
  init_random_frames: 32768
optim:
  lr: 1.0e-3
  gamma: 0.995
  batch_size: 256
  utd_ratio: 0.0625
  reward_scale: 0.01
network:
  hidden_sizes: [64, 64]
env:
  num_envs: 32
  crash_penalty: -1000.0
train:
  episodes: 1000000
  max_minutes: 30
  stop_on_success: false
