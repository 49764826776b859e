"""Policy learners: how each iteration's policy pi_i comes to be.

A method's learner is one of three parts: a fresh PPO policy after every reward update (DAPPER), one PPO policy
whose training goes on across updates (the PbRL baseline, SURF), or SAC on a replay buffer relabelled with each
new R_H after an unsupervised pre-training (PEBBLE). Each learner keeps its own state between iterations.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
import torch

from trainer.features.tasks import Task
from trainer.preference.commands import feature_commands, random_command
from trainer.preference.reward_model import PreferenceRewardModel
from trainer.rl.config import TrainingConfig
from trainer.rl.constraints import CONSTRAINTS
from trainer.rl.policy import Policy
from trainer.rl.result import ProgressFn, TrainResult
from trainer.rl.rewards import RewardFn
from trainer.rl.runner import train_policy
from trainer.rl.sac import SAC_PRESETS, SACAgent

SeedFn = Callable[..., int]
"""The run's seed for a tuple of keys (``Experiment._seed``)."""


@dataclass(frozen=True)
class LearnerContext:
    """What every learner is built from: the run's learner configuration, task, seeds and archive folder."""

    training: TrainingConfig
    task: Task
    seed: SeedFn
    root: Path
    init_spread: float
    reward_scale: float
    preset: str


class PolicyLearner(Protocol):
    def learn(
        self, i: int, reward: RewardFn, reward_model: PreferenceRewardModel, on_step: ProgressFn
    ) -> tuple[Policy, dict]:
        """pi_i trained on ``reward`` (``reward_model`` alone for learners that relabel), and its log fields."""
        ...


@dataclass(frozen=True)
class Checkpoints:
    """``it-0007.state.pt`` (iteration 7) beside the archive: the learner state that the next iteration goes on
    from. Only the newest two are kept, so a run interrupted while writing one still has the one before."""

    root: Path

    def path(self, i: int) -> Path:
        return self.root / f"it-{i:04d}.state.pt"

    def load(self, i: int) -> dict:
        return torch.load(self.path(i), weights_only=False)

    def save(self, i: int, state: dict) -> None:
        torch.save(state, self.path(i))
        self.path(i - 2).unlink(missing_ok=True)


def _ppo_info(result: TrainResult) -> dict:
    last = result.history[-1]
    return {"env_steps": result.env_steps, "episode_costs": last["episode_costs"], "lambdas": last["lambdas"]}


class FreshPPO:
    """A new policy from fresh weights every iteration, started at a random command within ``init_spread`` of
    the neutral gait on the task's features (so that from-scratch policies do not all start at one point)."""

    def __init__(self, ctx: LearnerContext) -> None:
        self.ctx = ctx

    def _start(self, i: int) -> np.ndarray | None:
        c = self.ctx
        if c.init_spread > 0 and c.training.action_space == "gait":
            return random_command(c.task, np.random.default_rng(c.seed("init", i)), c.init_spread)
        return None

    def _train(self, i: int, reward: RewardFn, on_step: ProgressFn, resume: dict | None) -> TrainResult:
        start = self._start(i) if resume is None else None
        c = self.ctx
        return train_policy(c.training, reward, c.seed("train", i), on_step, resume, start, feature_commands(c.task))

    def learn(
        self, i: int, reward: RewardFn, reward_model: PreferenceRewardModel, on_step: ProgressFn
    ) -> tuple[Policy, dict]:
        result = self._train(i, reward, on_step, None)
        return result.policy, _ppo_info(result)


class ContinuedPPO(FreshPPO):
    """One policy whose training goes on after each reward update; only iteration 1 starts from scratch."""

    def __init__(self, ctx: LearnerContext) -> None:
        super().__init__(ctx)
        self.checkpoints = Checkpoints(ctx.root)

    def learn(
        self, i: int, reward: RewardFn, reward_model: PreferenceRewardModel, on_step: ProgressFn
    ) -> tuple[Policy, dict]:
        result = self._train(i, reward, on_step, self.checkpoints.load(i - 1) if i > 1 else None)
        self.checkpoints.save(i, result.state)
        return result.policy, _ppo_info(result)


class OffPolicySAC:
    """PEBBLE: iteration 1 is the unsupervised (state-entropy) pre-training, whose policy gives the first
    queries; every later iteration relabels the replay buffer with the new R_H and goes on learning with SAC."""

    def __init__(self, ctx: LearnerContext) -> None:
        self.ctx = ctx
        self.checkpoints = Checkpoints(ctx.root)

    def learn(
        self, i: int, reward: RewardFn, reward_model: PreferenceRewardModel, on_step: ProgressFn
    ) -> tuple[Policy, dict]:
        c = self.ctx
        agent = SACAgent(c.training, SAC_PRESETS[c.preset], c.seed("sac", i))
        try:
            if i == 1:
                agent.pretrain(on_step)
            else:
                agent.load_state_dict(self.checkpoints.load(i - 1))
                agent.relabel_and_train(reward_model.step_reward, c.reward_scale, on_step)
            self.checkpoints.save(i, agent.state_dict())
            lambdas = agent.multipliers.values.round(4).tolist()
            info = {
                "env_steps": agent.batch_steps * agent.env.num_envs,
                "lambdas": dict(zip([k.name for k in CONSTRAINTS], lambdas, strict=True)),
            }
            return agent.policy(), info
        finally:
            agent.close()


LEARNERS: dict[str, type[FreshPPO] | type[OffPolicySAC]] = {
    "fresh-ppo": FreshPPO,
    "continued-ppo": ContinuedPPO,
    "sac": OffPolicySAC,
}
"""The learners a method can name (``Method.learner``)."""
