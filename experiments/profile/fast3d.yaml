# @package _global_
# Stage 3 (goal3d) recipe, beyond the paper: all four channels, random goals. What it uses
# (docs/results.md reports what it did and did not achieve):
# * a decision every 10 control periods (env.action_repeat, docs/tasks.md), as in Stage 2;
# * the rotor speeds in the observation (the motor-lag state; without it the state is not
#   Markov);
# * the named reward variant crash_penalty, sized for 50 ms decisions: the worst in-bounds
#   decision costs about 10 x 9 = 90, summed over a 100-decision horizon about -9000, so a
#   crash must cost more than that (-1000, the 5 ms profiles' value, makes crashing pay);
# * wider networks and more drones than the Stage 1-2 recipes.
env:
  num_envs: 64
  crash_penalty: -10000.0
  rotor_speed_observation: true
  action_repeat: 10
collector:
  frames_per_batch: 512
  init_random_frames: 16384
optim:
  lr: 5.0e-4
  gamma: 0.99
  batch_size: 256
  utd_ratio: 0.125     # 64 updates per 512 decisions
  reward_scale: 0.001
network:
  hidden_sizes: [128, 128]
train:
  episodes: 1000000
  max_minutes: 60
  stop_on_success: false
  success_final_error: 0.10
