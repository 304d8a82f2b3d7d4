# @package _global_
# What reaches the same evaluation quality in the least wall time on 2 CPU cores
# (docs/training.md: what differs from `paper` and why). Shared by all algorithms.
collector:
  frames_per_batch: 256
  init_random_frames: 32768
optim:
  lr: 1.0e-3
  batch_size: 256
  utd_ratio: 0.0625    # 16 updates per 256 frames
  reward_scale: 0.01
network:
  hidden_sizes: [64, 64]
env:
  num_envs: 32
  crash_penalty: -1000.0   # the named reward variant `crash_penalty` (docs/tasks.md)
train:
  episodes: 2000
  max_minutes: 10
  stop_on_success: true
