"""Reinforcement learning: PPO, the process-parallel vector environment and the mirror spec."""
