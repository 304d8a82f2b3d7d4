# SAC (Haarnoja et al. 2018): twin critics, tanh-Gaussian actor, entropy target -dim(A).
name: sac
alpha_init: 1.0
target_entropy: auto   # auto = -dim(A), plus sum(log network.action_limit) where the actor is narrowed (agents.sac_target_entropy)
