# @package _global_
# Stage 3 (goal3d) recipe, beyond the paper: the fast profile plus what the field knows helps
# full 3D control under motor lag (docs/results.md reports what it did and did not achieve):
# rotor speeds in the observation (the lag state; the state is not Markov without it), a
# longer discount horizon (gamma 0.995: 1 s at 200 Hz instead of 0.5 s, so that the
# attitude cost of tilting now is weighed against the distance gained later), more drones
# and wider networks.
env:
  num_envs: 64
  crash_penalty: -1000.0
  rotor_speed_observation: true
collector:
  frames_per_batch: 512
  init_random_frames: 32768
optim:
  lr: 3.0e-4
  gamma: 0.995
  batch_size: 256
  utd_ratio: 0.03125
  reward_scale: 0.01
network:
  hidden_sizes: [128, 128]
train:
  episodes: 1000000
  max_minutes: 60
  stop_on_success: false
  success_final_error: 0.10
