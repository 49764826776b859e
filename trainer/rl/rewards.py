"""The reward contract between the learner and whoever supplies R_H, R_D or a stand-in.

A reward function takes one batched ``StepBatch`` and returns one reward per environment (N,). It sees the
per-step features in table units and the step's state quantities, which is exactly what R_H (an MLP on
normalised features) and R_D (a discriminator on partial trajectories) need, so they plug in unchanged.
Rewards should be of order one per step; ``LagrangianPPOConfig.alive_bonus`` is added on top.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from trainer.features.extractor import d_pref
from trainer.features.tasks import Task
from trainer.sim.env import StepBatch

RewardFn = Callable[[StepBatch], np.ndarray]


class FeatureTargetReward:
    """The benchmark's stand-in for R_H: -d_pref of each step's measured features to the task's target f*."""

    def __init__(self, task: Task) -> None:
        self.task = task

    def __call__(self, batch: StepBatch) -> np.ndarray:
        return -d_pref(batch.features, self.task, unmeasured="ignore")
