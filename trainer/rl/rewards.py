"""The reward contract between the learner and whoever supplies R_H, R_D or a stand-in.

A reward function takes one batched ``StepBatch`` and returns one reward per environment (N,). It sees the
per-step features in table units and the step's state quantities, which is exactly what R_H (an MLP on
normalised features) and R_D (a discriminator on partial trajectories) need, so they plug in unchanged.
Rewards should be of order one per step; ``TrainingConfig.alive_bonus`` is added on top.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from trainer.features.extractor import d_pref, measured_mean
from trainer.features.tasks import N_FEATURES, Task
from trainer.rl.config import TARGET_REWARDS
from trainer.sim.env import StepBatch

RewardFn = Callable[[StepBatch], np.ndarray]


class FeatureTargetReward:
    """A dense stand-in for R_H: -d_pref of each step's measured features to the task's target f*.

    Its return is not the annotator's criterion: a sum of per-step distances is smallest where the typical step
    is on target, while d_pref judges the trajectory mean, which the first steps of an episode (the trunk coming
    down from the start pool's height) pull off target (docs/benchmarks.md, `fast` preset). PPO needs the dense
    signal; the command search takes ``EpisodeTargetReward``.
    """

    def __init__(self, task: Task) -> None:
        self.task = task

    def __call__(self, batch: StepBatch) -> np.ndarray:
        return -d_pref(batch.features, self.task, unmeasured="ignore")


class EpisodeTargetReward:
    """The perfect reward: -d_pref(f(tau)) of the episode so far, times its length, paid at the episode's end.

    An episode's return is then exactly -T d_pref of its trajectory mean, the simulated annotator's own criterion
    (Eq. d); every other step pays 0. The reward keeps per-environment running sums of the features, restarted
    at each episode's first step, so it works under any episode staggering.
    """

    def __init__(self, task: Task) -> None:
        self.task = task
        self._sum = np.zeros((0, N_FEATURES))
        self._count = np.zeros((0, N_FEATURES))

    def __call__(self, batch: StepBatch) -> np.ndarray:
        f = batch.features
        if self._sum.shape != f.shape:
            self._sum, self._count = np.zeros_like(f), np.zeros_like(f)
        first = batch.episode_step == 0
        self._sum[first] = 0.0
        self._count[first] = 0.0
        measured = ~np.isnan(f)
        self._sum += np.where(measured, f, 0.0)
        self._count += measured
        reward = np.zeros(len(f))
        done = np.flatnonzero(batch.done)
        if len(done):
            mean = measured_mean(self._sum[done], self._count[done])
            reward[done] = -(batch.episode_step[done] + 1) * d_pref(mean, self.task)
        return reward


def target_reward(task: Task, kind: str) -> RewardFn:
    """The stand-in called ``kind`` (one of ``TARGET_REWARDS``) for ``task``."""
    if kind == "episode":
        return EpisodeTargetReward(task)
    if kind == "step":
        return FeatureTargetReward(task)
    raise ValueError(f"unknown target reward {kind!r}; choose one of: {', '.join(TARGET_REWARDS)}")


def perfect_reward_kind(learner: str) -> str:
    """The stand-in a learner trains on when f* is known (benchmarks, the reference policy): the episode-level
    one for the command search, the dense one for PPO, which needs a signal every step."""
    return "episode" if learner == "command" else "step"
