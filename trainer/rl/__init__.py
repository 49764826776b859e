"""Lagrangian PPO on the quadruped: presets, constraints, the reward contract, training and evaluation."""

from trainer.rl.config import PRESETS, LagrangianPPOConfig, get_preset
from trainer.rl.constraints import CONSTRAINTS, LagrangeMultipliers
from trainer.rl.evaluate import evaluate_policy, generate_trajectories
from trainer.rl.policy import Policy
from trainer.rl.rewards import FeatureTargetReward, RewardFn
from trainer.rl.runner import TrainResult, train_policy

__all__ = [
    "CONSTRAINTS",
    "PRESETS",
    "FeatureTargetReward",
    "LagrangeMultipliers",
    "LagrangianPPOConfig",
    "Policy",
    "RewardFn",
    "TrainResult",
    "evaluate_policy",
    "generate_trajectories",
    "get_preset",
    "train_policy",
]
