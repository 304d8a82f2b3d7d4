# @package _global_
# An earlier off-policy attempt at Stage 3 (goal3d), kept to reproduce docs/results-log.md; it does
# not meet the Stage 3 criterion (SAC: 0 of 100 goals held after 25 minutes). The recipe that does,
# for every algorithm, is profile/fast3d.yaml (its per_algo block for DDPG, TD3, SAC). What this one uses:
# * a decision every 10 control periods (env.action_repeat, docs/tasks.md), as in Stage 2;
# * the rotor speeds in the observation (the motor-lag state; without it the state is not
#   Markov);
# * the named reward variant crash_penalty, sized for 50 ms decisions: the worst in-bounds
#   decision costs about 10 x 9 = 90, about -9000 summed over a 100-decision horizon, so a
#   crash must cost more than that. With -1000 DDPG learnt to leave the bounds (every
#   evaluation crashed for 8 minutes);
# * [128, 128] networks for four channels.
# Runs of 64 drones, 512 decisions per batch, 1/8 update per decision and lr 5e-4 learnt more
# slowly.
env:
  num_envs: 32
  crash_penalty: -10000.0
  rotor_speed_observation: true
  action_repeat: 10
collector:
  frames_per_batch: 256
  init_random_frames: 16384
optim:
  lr: 1.0e-3
  gamma: 0.99
  batch_size: 256
  utd_ratio: 0.25      # 64 updates per 256 decisions
  reward_scale: 0.001
network:
  hidden_sizes: [128, 128]
train:
  episodes: 1000000
  max_minutes: 60
  stop_on_success: false
  success_final_error: 0.10
