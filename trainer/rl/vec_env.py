"""rsl_rl's ``VecEnv`` contract over the numpy ``QuadrupedEnv``: torch tensors, rewards, costs, multipliers."""

from __future__ import annotations

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from trainer.features.tasks import N_FEATURES
from trainer.rl.config import TrainingConfig
from trainer.rl.constraints import CONSTRAINTS, LagrangeMultipliers, step_costs
from trainer.rl.rewards import RewardFn
from trainer.sim.env import QuadrupedEnv, StepBatch

OBS_GROUPS = {"actor": ["policy"], "critic": ["policy", "privileged"]}
"""The actor sees proprioception only; the critic also sees body height and the features (asymmetric critic)."""


class ConstrainedVecEnv(VecEnv):
    """Steps the quadrupeds, scores each step with the caller's reward and charges the constraint costs."""

    def __init__(self, env: QuadrupedEnv, reward_fn: RewardFn, cfg: TrainingConfig) -> None:
        self.env = env
        self.reward_fn = reward_fn
        self.train_cfg = cfg
        self.num_envs = env.num_envs
        self.num_actions = env.num_actions
        self.max_episode_length = env.episode_length
        self.device = "cpu"
        self.cfg = {}
        self.multipliers = LagrangeMultipliers(
            len(CONSTRAINTS), cfg.cost_limit, cfg.lambda_lr, cfg.lambda_init, cfg.lambda_max
        )
        self._obs = self._pack(env.reset(), env.privileged(np.full((env.num_envs, N_FEATURES), np.nan)))
        env.stagger_episodes()
        self._cost_sum = np.zeros(len(CONSTRAINTS))
        self._steps = 0
        self.last_batch: StepBatch | None = None
        self.last_task_reward = np.zeros(self.num_envs)
        """The caller's reward of the last step, before the alive bonus, fall penalty and multipliers."""

    @property
    def episode_length_buf(self) -> torch.Tensor:
        return torch.as_tensor(self.env.episode_step)

    @staticmethod
    def _pack(obs: np.ndarray, privileged: np.ndarray) -> TensorDict:
        return TensorDict(
            {
                "policy": torch.as_tensor(obs, dtype=torch.float32),
                "privileged": torch.as_tensor(privileged, dtype=torch.float32),
            },
            batch_size=[obs.shape[0]],
        )

    def get_observations(self) -> TensorDict:
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        batch = self.env.step(actions.numpy())
        self.last_batch = batch
        cfg = self.train_cfg
        self.last_task_reward = np.asarray(self.reward_fn(batch), dtype=np.float64)
        reward = self.last_task_reward + cfg.alive_bonus
        reward = np.where(batch.fell, reward - cfg.fall_penalty, reward)
        costs = step_costs(batch, self.env.episode_length)
        self._cost_sum += costs.sum(axis=0)
        self._steps += self.num_envs
        shaped = self.multipliers.penalise(reward, costs)
        self._obs = self._pack(batch.obs, batch.privileged)
        extras = {"time_outs": torch.as_tensor(batch.time_out, dtype=torch.float32)}
        return (
            self._obs,
            torch.as_tensor(shaped, dtype=torch.float32),
            torch.as_tensor(batch.done, dtype=torch.long),
            extras,
        )

    def update_multipliers(self) -> tuple[np.ndarray, np.ndarray]:
        """Dual step from the episode costs seen since the last call; returns (episode costs, multipliers)."""
        episode_costs = self._cost_sum / max(self._steps, 1) * self.env.episode_length
        self._cost_sum[:] = 0.0
        self._steps = 0
        return episode_costs, self.multipliers.update(episode_costs).copy()
