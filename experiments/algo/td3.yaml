# TD3 (Fujimoto et al. 2018): twin critics, target policy smoothing (5)-(6), delayed actor.
name: td3
policy_noise: 0.2      # sigma of the target smoothing noise (6)
noise_clip: 0.5        # c of (6)
policy_noise_relative: false  # true: sigma and c in units of each entry's half-range of the actor
                              # (network.action_limit), not of the env's [-1, 1] (docs/training.md)
policy_delay: 2        # actor and target updates every 2 critic updates
exploration_sigma: 0.1 # Gaussian exploration noise on the action during collection
