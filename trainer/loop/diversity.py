"""The diversity term R_D of a method's policy reward: D's discriminability against archived policies (DAPPER),
the mean feature distance to them (Ours-DM), or none (beta = 0: the baselines, Ours w/o R_D)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np

from trainer.features.tasks import Task
from trainer.preference.archive import PolicyArchive
from trainer.preference.discriminator import Discriminator
from trainer.preference.rewards import DiscriminabilityReward, DistanceReward

Diversity = DiscriminabilityReward | DistanceReward


class DiversityTerm(Protocol):
    def term(self, i: int, archive: PolicyArchive, discriminator: Discriminator) -> tuple[Diversity | None, str]:
        """R_D for iteration ``i`` (None: no diversity term) and its name for the iteration's log."""
        ...


class NoDiversity:
    def term(self, i: int, archive: PolicyArchive, discriminator: Discriminator) -> tuple[Diversity | None, str]:
        return None, "none"


class DistanceDiversity:
    """Ours-DM: R_D is the mean normalised feature distance to the archived policies, maximised."""

    def __init__(self, task: Task) -> None:
        self.task = task

    def term(self, i: int, archive: PolicyArchive, discriminator: Discriminator) -> tuple[Diversity | None, str]:
        return DistanceReward(self.task, archive.policy_features()), "distance"


class DiscriminatorDiversity:
    """DAPPER: R_D is D's probability that a trajectory is discriminable from the archived policies', averaged
    over at most ``partners`` of them (a seeded subset per iteration) and scored every ``every`` steps.

    While D is untrained (no label of both kinds yet) the ``deadlock_breaker`` falls back to Ours-DM's distance
    term, the label-free push away from the archive; without it R_D is left out until D can say something.
    """

    def __init__(self, task: Task, partners: int, every: int, deadlock_breaker: bool, seed: Callable[..., int]) -> None:
        self.partners, self.every, self.seed = partners, every, seed
        self.fallback = DistanceDiversity(task) if deadlock_breaker else NoDiversity()

    def term(self, i: int, archive: PolicyArchive, discriminator: Discriminator) -> tuple[Diversity | None, str]:
        if discriminator.trained:
            ids = archive.ids()
            if len(ids) > self.partners:
                rng = np.random.default_rng(self.seed("rd-partners", i))
                ids = [ids[k] for k in sorted(rng.choice(len(ids), self.partners, replace=False))]
            trajectories = np.stack([archive.features(k)[0] for k in ids])
            return DiscriminabilityReward(discriminator, trajectories, every=self.every), "discriminator"
        diversity, kind = self.fallback.term(i, archive, discriminator)
        return diversity, f"{kind} (fallback)" if diversity is not None else kind
