"""Reinforcement learning on the batched env with TorchRL (DDPG, TD3, SAC, PPO)."""
