"""Lagrangian PPO on the quadruped: presets, constraints, the reward contract, training and evaluation.

No re-exports: importing a light module of this package (its config, say) must not import torch.
"""
