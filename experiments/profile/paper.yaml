# @package _global_
# The paper's protocol (Sec. VI-E): identical networks and optimizer for all four algorithms,
# replay 1e6, batch 256, gamma 0.99, Polyak 0.005, lr 3e-4, one update per env step,
# 8 parallel workers, 5k episodes for Stage 1 and 18k for Stage 2.
env:
  num_envs: 8
collector:
  frames_per_batch: 8
  init_random_frames: 10000
optim:
  lr: 3.0e-4
  batch_size: 256
  utd_ratio: 1.0
  reward_scale: 1.0
network:
  hidden_sizes: [256, 256]
train:
  episodes: {hover: 5000, pitch: 18000, goal3d: 18000}
