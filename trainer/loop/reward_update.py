"""The reward update: R_H and D refitted from their initial weights on every label so far.

Refitting from the same initial weights each time, rather than going on from the last fit, makes a run's models a
function of its labels alone, so an interrupted run that is started again fits exactly the same ones; before any
label R_H stays one fixed random function, rather than a new one each iteration that a continued policy chases.
"""

from __future__ import annotations

import numpy as np

from trainer.features.tasks import N_FEATURES, Task
from trainer.loop.config import is_check
from trainer.loop.learners import SeedFn
from trainer.loop.methods import Method
from trainer.preference.archive import PolicyArchive
from trainer.preference.discriminator import Discriminator
from trainer.preference.reward_model import PreferencePairs, PreferenceRewardConfig, PreferenceRewardModel


class RewardUpdate:
    """Fits R_H (with SURF's pseudo-labels and cropping where the method has them) and, for methods whose query
    maker samples partners with it, D; the latest fit is kept, since each iteration asks for it twice."""

    def __init__(
        self,
        task: Task,
        method: Method,
        archive: PolicyArchive,
        seed: SeedFn,
        ties: bool,
        fit_discriminator: bool,
        episode_length: int,
        queries_per_iteration: int,
    ) -> None:
        self.task, self.method, self.archive, self.seed = task, method, archive, seed
        self.ties, self.fit_discriminator = ties, fit_discriminator
        self.episode_length, self.queries_per_iteration = episode_length, queries_per_iteration
        self._latest: tuple[int, PreferenceRewardModel, Discriminator, dict] | None = None

    def labelled_pairs(self, queries: list[dict], upto: int) -> PreferencePairs:
        """The labels of iterations 0..upto, check queries' aside: they measure the annotator, not the task."""
        rows = [q for q in queries if q["iteration"] <= upto and not is_check(q)]
        if not rows:
            empty = np.zeros((0, self.episode_length, N_FEATURES))
            return PreferencePairs(empty, empty, np.zeros(0))
        fx = np.stack([self.archive.features(q["policy_x"])[q["episode_x"]] for q in rows])
        fi = np.stack([self.archive.features(q["policy_i"])[q["episode_i"]] for q in rows])
        return PreferencePairs(fx, fi, np.array([q["y"] for q in rows], dtype=np.float64))

    def _unlabelled_pairs(self, upto: int) -> PreferencePairs:
        """SURF's unlabelled pool: 10 x N random episode pairs from each iteration's policy."""
        fx, fi = [], []
        for it in range(1, upto + 1):
            bank = self.archive.features(f"it-{it:04d}")
            rng = np.random.default_rng(self.seed("unlabelled", it))
            a = rng.integers(len(bank), size=10 * self.queries_per_iteration)
            b = (a + rng.integers(1, len(bank), size=len(a))) % len(bank)
            fx.append(bank[a])
            fi.append(bank[b])
        return PreferencePairs(np.concatenate(fx), np.concatenate(fi), np.full(sum(len(f) for f in fx), np.nan))

    def reward_model(self, pairs: PreferencePairs, upto: int) -> tuple[PreferenceRewardModel, dict]:
        """R_H fitted on ``pairs`` (the labels of iterations 0..upto), and its fit statistics."""
        reward_model = PreferenceRewardModel(
            self.task, self.seed("reward-model"), PreferenceRewardConfig(ties=self.ties, form=self.method.reward_form)
        )
        if not len(pairs.y):
            return reward_model, {}
        unlabelled = self._unlabelled_pairs(upto) if self.method.pseudo_labels else None
        return reward_model, reward_model.fit(pairs, unlabelled, crop=self.method.crop)

    def models(self, queries: list[dict], upto: int) -> tuple[PreferenceRewardModel, Discriminator, dict]:
        """R_H and D fitted on the labels of iterations 0..upto, and their fit statistics for the log."""
        if self._latest is not None and self._latest[0] == upto:
            return self._latest[1:]
        pairs = self.labelled_pairs(queries, upto)
        reward_model, fit = self.reward_model(pairs, upto)
        discriminator = Discriminator(self.task, self.seed("discriminator"))
        stats: dict = {"reward_model": fit} if fit else {}
        # Every policy-to-policy method samples partners with D; only DAPPER also rewards with it (w/o R_D and
        # Ours-DM remove R_D from the reward, not D from the query sampling).
        if fit and self.fit_discriminator:
            stats["discriminator"] = discriminator.fit(pairs.features_x, pairs.features_i, pairs.y)
        self._latest = (upto, reward_model, discriminator, stats)
        return reward_model, discriminator, stats
