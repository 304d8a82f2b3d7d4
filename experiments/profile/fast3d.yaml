# @package _global_
# Stage 3 (goal3d) recipe, beyond the paper: all four channels, random goals in a +-2 m box.
# Meant for PPO (`quad-mj train algo=ppo task=goal3d profile=fast3d`); docs/results.md has what
# it reaches, with seeds and wall times, and what did not work (SAC, TD3, DDPG: profile
# fast3d_sac.yaml). What it uses, and why:
# * a decision every 10 control periods (env.action_repeat, docs/tasks.md);
# * the rotor speeds in the observation (the motor-lag state);
# * the named reward variant crash_penalty, sized for 50 ms decisions (fast3d_sac.yaml says how);
# * network.action_limit: the policy commands at most 20 % of the full torque scale (the task
#   is unchanged; the baseline controller uses under 5 % of it 90 % of the time). Exploration
#   at full torque tumbles the drone;
# * env.position_error_clip 1 m (a named observation variant, docs/tasks.md): a far goal looks
#   like one 1 m away in its direction, so what is learnt near goals carries to far ones;
# * train.curriculum on goal distance, over env steps: goals start at 1/10 of their distance
#   from the start and reach the task's own after 3M decisions (about a quarter of the hour);
# * PPO with 128 drones, 64 decisions each per iteration (8192 per batch), minibatches of 1024,
#   lr 3e-4.
env:
  num_envs: 128
  crash_penalty: -10000.0
  rotor_speed_observation: true
  action_repeat: 10
  position_error_clip: 1.0
algo:
  steps_per_env: 64
  minibatch_size: 1024
collector:
  frames_per_batch: 256
  init_random_frames: 16384
optim:
  lr: 3.0e-4
  gamma: 0.99
  batch_size: 256
  utd_ratio: 0.25
  reward_scale: 0.001
network:
  hidden_sizes: [128, 128]
  action_limit: [1.0, 0.2, 0.2, 0.2]
train:
  episodes: 1000000
  max_minutes: 30
  stop_on_success: false
  success_final_error: 0.10
  curriculum: {goal_scale_from: 0.1, env_steps: 3000000}
eval:
  every_episodes: 2000
