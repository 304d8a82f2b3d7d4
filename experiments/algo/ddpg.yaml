# DDPG (Lillicrap et al. 2015): one critic, deterministic actor, target networks.
# Exploration noise: Gaussian N(0, exploration_sigma^2) on the action (noise: gaussian), or an
# Ornstein-Uhlenbeck process (noise: ou, theta 0.15, sigma exploration_sigma) as in the
# original paper. The quadcopter paper does not say which it used; Gaussian is the default
# here, the same as TD3's, so that the two differ only in the algorithm.
name: ddpg
noise: gaussian        # gaussian | ou
exploration_sigma: 0.1
