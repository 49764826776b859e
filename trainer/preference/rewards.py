"""The policy reward of a DAPPER iteration, r = scale * ((1 - beta) R_H + beta R_D), as a ``RewardFn``.

R_D depends on the partial trajectory of each environment's running episode, so the reward objects keep one
running sum per environment and restart it when a step is the first of an episode (``StepBatch.episode_step``).
"""

from __future__ import annotations

import numpy as np
import torch

from trainer.features.tasks import Task
from trainer.preference.discriminator import Discriminator
from trainer.preference.features import task_inputs
from trainer.preference.reward_model import PreferenceRewardModel
from trainer.sim.env import StepBatch

BOX_POINTS = 4096
"""Uniform samples of the normalised feature box that R_D's spread is measured on (as R_H's)."""


class _RunningMean:
    """Per-environment mean over the valid steps of the running episode."""

    def __init__(self) -> None:
        self.total: torch.Tensor | None = None
        self.count: torch.Tensor | None = None

    def update(self, values: torch.Tensor, valid: torch.Tensor, first: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        if self.total is None:
            self.total, self.count = torch.zeros_like(values), torch.zeros(len(values))
        restart = torch.as_tensor(first)
        self.total[restart] = 0.0
        self.count[restart] = 0.0
        self.total += values * valid[:, None]
        self.count += valid.float()
        return self.total / self.count.clamp_min(1.0)[:, None], self.count > 0


class DiscriminabilityReward:
    """R_D(s_t, a_t) = mean over archived policies x of D((partial trajectory up to t), G(pi_x))."""

    def __init__(
        self, discriminator: Discriminator, archive_features: np.ndarray, mc_samples: int = 2, every: int = 1
    ) -> None:
        """``archive_features``: one trajectory (T, N_FEATURES) per archived policy, stacked (M, T, N_FEATURES).
        ``mc_samples`` is smaller than for query sampling: R_D is evaluated every step, and a return sums over many
        masks anyway.

        ``every``: D is scored against the archive on every ``every``-th step of an episode only, paying
        ``every`` times its value there and 0 between, so a return keeps its size; the partial trajectory's
        embedding still follows every step. D against M partners for E robots is most of a DAPPER
        iteration's reward cost (docs/benchmarks.md), and its value moves slowly along an episode.
        """
        self.d = discriminator
        self.archive = discriminator.embed(archive_features)[None]  # (1, M, e)
        self.mc_samples = mc_samples
        self.every = every
        self._mean = _RunningMean()

    def __call__(self, batch: StepBatch) -> np.ndarray:
        inputs, valid = task_inputs(batch.features, self.d.task)
        with torch.no_grad():
            h, seen = self._mean.update(self.d.net.embed(inputs), valid, batch.episode_step == 0)
        scored = np.flatnonzero(seen.numpy() & (batch.episode_step % self.every == 0))
        reward = np.zeros(len(inputs))
        if len(scored):
            reward[scored] = self.every * self._against_archive(h[scored])
        return reward

    def _against_archive(self, h: torch.Tensor) -> np.ndarray:
        return self.d.prob_from_embeddings(h[:, None], self.archive, self.mc_samples).mean(axis=1)

    def on_box(self, inputs: torch.Tensor) -> np.ndarray:
        """R_D of trajectories that hold each row of normalised task features (n, k) constant."""
        with torch.no_grad():
            return self._against_archive(self.d.net.embed(inputs))


class DistanceReward:
    """Ours-DM's R_D': the mean feature distance (d_pref's scaled L1) of the running episode to each archived
    policy's f(pi_x), maximised. The paper prints it with a minus sign while calling the variant distance
    *maximisation*; a minus would pull every new policy onto the archive, so we follow the name."""

    def __init__(self, task: Task, archive_policy_features: np.ndarray) -> None:
        """``archive_policy_features``: f(pi_x) (M, N_FEATURES) in table units."""
        self.task = task
        inputs, _ = task_inputs(archive_policy_features[:, None], task)
        self.archive = inputs[:, 0]  # (M, k), normalised
        self._mean = _RunningMean()

    def __call__(self, batch: StepBatch) -> np.ndarray:
        inputs, valid = task_inputs(batch.features, self.task)
        f, seen = self._mean.update(inputs, valid, batch.episode_step == 0)
        return np.where(seen.numpy(), self._distance(f), 0.0)

    def _distance(self, f: torch.Tensor) -> np.ndarray:
        return ((f[:, None] - self.archive[None]).abs().sum(-1) / np.sqrt(len(self.task.indices))).mean(1).numpy()

    def on_box(self, inputs: torch.Tensor) -> np.ndarray:
        """R_D' of trajectories that hold each row of normalised task features (n, k) constant."""
        return self._distance(inputs)


class CombinedReward:
    """r = scale * ((1 - beta) R_H + beta R_D), R_H standardised over the feature box, R_D in [0, 1] or, with
    ``standardise_diversity``, standardised over the box like R_H.

    ``scale`` brings r to the size of the stand-in reward -d_pref that the PPO presets were tuned on, so the
    Lagrange multipliers keep their meaning (docs/benchmarks.md, evidence behind the code's defaults). Left in
    [0, 1], R_D varies several times less over the box than the standardised R_H (docs/results/README.md, second
    extension), so beta = 0.6 weighs it far less than 60 %; standardising both makes beta the share it says.
    """

    def __init__(
        self,
        reward_model: PreferenceRewardModel,
        diversity: DiscriminabilityReward | DistanceReward | None,
        beta: float,
        scale: float = 0.15,
        standardise_diversity: bool = False,
    ) -> None:
        self.reward_model = reward_model
        self.diversity = diversity
        self.beta = beta if diversity is not None else 0.0
        self.scale = scale
        self.diversity_mean, self.diversity_std = 0.0, 1.0
        if diversity is not None and standardise_diversity:
            generator = torch.Generator().manual_seed(0)
            box = torch.rand(BOX_POINTS, len(reward_model.task.indices), generator=generator)
            values = diversity.on_box(box)
            self.diversity_mean, self.diversity_std = float(values.mean()), max(float(values.std()), 1e-6)

    def __call__(self, batch: StepBatch) -> np.ndarray:
        r = (1.0 - self.beta) * self.reward_model.step_reward(batch.features)
        if self.diversity is not None and self.beta > 0:
            r_d = (self.diversity(batch) - self.diversity_mean) / self.diversity_std
            r = r + self.beta * r_d
        return self.scale * r
