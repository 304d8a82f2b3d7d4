# PPO (Schulman et al. 2017): clipped surrogate (7)-(8) with GAE advantages.
name: ppo
steps_per_env: 256     # rollout length per drone per iteration (frames = steps_per_env * num_envs)
epochs: 10
minibatch_size: 256
clip_epsilon: 0.2
gae_lambda: 0.95
entropy_coeff: 0.0
critic_coeff: 0.5
