"""Query makers: which trajectory pairs a method asks about.

Policy-to-policy (DAPPER and its ablations) pairs the new policy's trajectory with an archived policy's, the
partner drawn by D; its archive starts with seed policies, and pairs of seeds are asked before iteration 1.
Within-policy (the PbRL baseline, SURF, PEBBLE) pairs two episodes of the current policy's own experience.
Both decide the policy's query bank (the episodes stored for queries and clips) and what to ask; the loop decides
when. ``WithChecks`` mixes check queries into either's batches: pairs of archived trajectories whose better side
is known from the task's targets, asked to measure the annotators and never trained on.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from trainer.annotators import Query
from trainer.features.extractor import d_pref, policy_features
from trainer.features.tasks import Task, named
from trainer.loop.learners import SeedFn
from trainer.loop.progress import Phase, ProgressFn
from trainer.preference.archive import ArchiveEntry, PolicyArchive, seed_policy
from trainer.preference.commands import seed_commands
from trainer.preference.discriminator import Discriminator
from trainer.preference.sampler import QuerySampler
from trainer.rl.config import TrainingConfig
from trainer.rl.evaluate import Rollout, generate_trajectories
from trainer.rl.policy import Policy


class QueryMaker(Protocol):
    needs_discriminator: bool
    """Partner sampling needs D; queries within one policy do not, so D is neither fitted nor used."""

    def seed_archive(self, archive: PolicyArchive, progress: ProgressFn) -> None: ...

    def seed_queries(
        self, archive: PolicyArchive, total: int, first: int, count: int, rng: np.random.Generator
    ) -> list[Query]: ...

    def bank(self, i: int, policy: Policy, evaluation: Rollout) -> Rollout: ...

    def make(
        self,
        archive: PolicyArchive,
        iteration: int,
        current: str,
        n: int,
        first_id: int,
        rng: np.random.Generator,
        discriminator: Discriminator,
        asked: set[frozenset[str]],
        labels: Sequence[dict],
    ) -> tuple[list[Query], dict]:
        """Up to ``n`` queries of iteration ``iteration`` with ``current`` (the new policy) on the i side, numbered
        from ``first_id``, none of a pair in ``asked``; ``labels`` are the rows of every query labelled so far."""
        ...


class PolicyToPolicy:
    """Queries between policies: the new policy (i side) against an archived partner (x side) per query."""

    needs_discriminator = True

    def __init__(
        self,
        sampler: QuerySampler,
        training: TrainingConfig,
        task: Task,
        seed: SeedFn,
        seed_policies: int,
        seed_design: str,
    ) -> None:
        self.sampler, self.training, self.task, self.seed = sampler, training, task, seed
        self.seed_policies, self.seed_design = seed_policies, seed_design

    def seed_archive(self, archive: PolicyArchive, progress: ProgressFn) -> None:
        """Fixed gait commands spread over the controller's range on the task's features: iteration 1's
        partners. Only their rollouts are stored; nothing is trained."""
        have = len(archive.ids("seed"))
        if have >= self.seed_policies:
            return
        commands = seed_commands(self.task, self.seed_policies, self.seed_design, self.seed)
        for k in range(have, self.seed_policies):
            progress({"phase": Phase.SEEDING_ARCHIVE, "iteration": 0, "step": k, "steps": self.seed_policies})
            policy = seed_policy(commands[k])
            rollout = generate_trajectories(
                policy, self.training, self.training.eval_episodes, self.seed("seed-rollout", k)
            )
            f_pi = np.nanmean(rollout.episode_features, axis=0)
            entry = ArchiveEntry(f"seed-{k:02d}", "seed", 0, named(f_pi), float(d_pref(f_pi, self.task)))
            archive.add(entry, policy, rollout)

    def bank(self, i: int, policy: Policy, evaluation: Rollout) -> Rollout:
        return evaluation

    def seed_queries(
        self, archive: PolicyArchive, total: int, first: int, count: int, rng: np.random.Generator
    ) -> list[Query]:
        """Queries ``first`` .. ``first + count - 1`` of one draw of ``total`` distinct seed pairs (iteration
        0): pairs uniform (D knows nothing yet), sides and episodes at random. The whole draw is made every
        time, so a run that stopped inside it asks the rest of the same queries."""
        seeds = archive.ids("seed")
        pairs = [(a, b) for k, a in enumerate(seeds) for b in seeds[k + 1 :]]
        picks = rng.choice(len(pairs), size=total, replace=False)
        flips, draws = rng.random(total) < 0.5, rng.random((total, 2))
        queries = []
        for k in range(first, first + count):
            x, i = pairs[picks[k]][::-1] if flips[k] else pairs[picks[k]]
            bank_x, bank_i = archive.features(x), archive.features(i)
            ex, ei = int(draws[k, 0] * len(bank_x)), int(draws[k, 1] * len(bank_i))
            queries.append(Query(k, 0, x, ex, i, ei, bank_x[ex], bank_i[ei]))
        return queries

    def make(
        self,
        archive: PolicyArchive,
        iteration: int,
        current: str,
        n: int,
        first_id: int,
        rng: np.random.Generator,
        discriminator: Discriminator,
        asked: set[frozenset[str]],
        labels: Sequence[dict],
    ) -> tuple[list[Query], dict]:
        """Up to ``n`` queries, each against a partner that the sampler draws by D's verdict on it."""
        bank_i = archive.features(current)
        candidates = [k for k in archive.ids() if k != current]
        if discriminator.trained:
            probs = np.array([discriminator.prob(archive.features(k)[0], bank_i[0]) for k in candidates])
        else:
            probs = np.full(len(candidates), 0.5)
        chosen = self.sampler.sample(candidates, probs, n, rng, current, asked)
        info = {"partner_d_mean": float(probs.mean()) if len(probs) else None}
        pairs = [(x, int(rng.integers(len(archive.features(x)))), int(rng.integers(len(bank_i)))) for x in chosen]
        return pair_queries(archive, iteration, current, first_id, pairs), info


class WithinPolicy:
    """Queries between two distinct episodes of the current policy, drawn from its stochastic experience, as
    PbRL queries come from the data the policy collects."""

    needs_discriminator = False

    def __init__(self, training: TrainingConfig, seed: SeedFn) -> None:
        self.training, self.seed = training, seed

    def seed_archive(self, archive: PolicyArchive, progress: ProgressFn) -> None:
        """No seeds: the first queries are between episodes of the first policy."""

    def seed_queries(
        self, archive: PolicyArchive, total: int, first: int, count: int, rng: np.random.Generator
    ) -> list[Query]:
        return []

    def bank(self, i: int, policy: Policy, evaluation: Rollout) -> Rollout:
        std = np.asarray(policy.meta["action_std"])
        return generate_trajectories(
            policy, self.training, self.training.eval_episodes, self.seed("bank", i), action_std=std
        )

    def make(
        self,
        archive: PolicyArchive,
        iteration: int,
        current: str,
        n: int,
        first_id: int,
        rng: np.random.Generator,
        discriminator: Discriminator,
        asked: set[frozenset[str]],
        labels: Sequence[dict],
    ) -> tuple[list[Query], dict]:
        size = len(archive.features(current))
        first = rng.choice(size, size=n, replace=size < 2 * n)
        second = (first + rng.integers(1, size, size=n)) % size
        pairs = [(current, int(a), int(b)) for a, b in zip(first, second, strict=True)]
        return pair_queries(archive, iteration, current, first_id, pairs), {}


def pair_queries(
    archive: PolicyArchive, iteration: int, current: str, first_id: int, pairs: list[tuple[str, int, int]]
) -> list[Query]:
    """Queries from (x policy, x episode, i episode) triples, the current policy's episodes on the i side."""
    bank_i = archive.features(current)
    return [
        Query(first_id + k, iteration, x, ex, current, ei, archive.features(x)[ex], bank_i[ei])
        for k, (x, ex, ei) in enumerate(pairs)
    ]


CHECK_MARGIN = 0.5
"""How far apart in d_pref a check query's trajectories are (at least): wider than the largest of the paper's
thresholds (0.4), so that Eq. d decides it and the better side is plain on video."""


@dataclass
class CheckQuery(Query):
    """A query whose answer is known: the trajectory with the smaller d_pref is the better one. It measures the
    annotator and is never given to R_H or D."""

    known_y: float = 0.5
    """y of the better side: 1 when x's d_pref is the smaller."""


def known_answer(query: Query) -> dict:
    """The fields a check query adds to its ``queries.jsonl`` row."""
    return {"known_y": query.known_y} if isinstance(query, CheckQuery) else {}


def check_queries(
    archive: PolicyArchive,
    task: Task,
    iteration: int,
    count: int,
    rng: np.random.Generator,
    margin: float = CHECK_MARGIN,
) -> list[CheckQuery]:
    """``count`` distinct pairs of archived trajectories more than ``margin`` apart in d_pref, drawn uniformly
    among all such pairs (the widest pairs when fewer are that far apart), each side x or i at random. Their
    ``query_id`` is the caller's to set."""
    keys = archive.ids()
    errors = np.concatenate([d_pref(policy_features(archive.features(k)), task) for k in keys])
    refs = [(k, e) for k in keys for e in range(len(archive.features(k)))]
    order = np.argsort(errors, kind="stable")
    e = errors[order]
    # In ascending order, the trajectories wide enough above the k-th one are the suffix from first[k] on.
    first = np.searchsorted(e, e + margin, side="right")
    wide = len(e) - first
    ends = np.cumsum(wide)
    if ends[-1] >= count:
        flat = rng.choice(int(ends[-1]), size=count, replace=False)
        low = np.searchsorted(ends, flat, side="right")
        high = first[low] + flat - (ends[low] - wide[low])
    else:  # the widest pairs: each joins one of the `count` smallest errors with one of the `count` largest
        k = min(count, len(e))
        low, high = (a.ravel() for a in np.meshgrid(np.arange(k), np.arange(len(e) - k, len(e)), indexing="ij"))
        gap = np.where(low < high, e[high] - e[low], 0.0)
        best = [b for b in np.argsort(-gap, kind="stable")[:count] if gap[b] > 0]
        low, high = low[best], high[best]
    flips = rng.random(len(low)) < 0.5
    queries = []
    for a, b, flip in zip(order[low], order[high], flips, strict=True):
        (x, ex), (i, ei) = (refs[b], refs[a]) if flip else (refs[a], refs[b])
        fx, fi = archive.features(x)[ex], archive.features(i)[ei]
        queries.append(CheckQuery(-1, iteration, x, ex, i, ei, fx, fi, known_y=0.0 if flip else 1.0))
    return queries


class AroundMaker:
    """A query maker around another that seeds the archive, asks the seed queries and keeps the banks as the inner
    one does; what a subclass changes is ``make``."""

    def __init__(self, inner: QueryMaker) -> None:
        self.inner = inner
        self.needs_discriminator = inner.needs_discriminator

    def seed_archive(self, archive: PolicyArchive, progress: ProgressFn) -> None:
        self.inner.seed_archive(archive, progress)

    def seed_queries(
        self, archive: PolicyArchive, total: int, first: int, count: int, rng: np.random.Generator
    ) -> list[Query]:
        return self.inner.seed_queries(archive, total, first, count, rng)

    def bank(self, i: int, policy: Policy, evaluation: Rollout) -> Rollout:
        return self.inner.bank(i, policy, evaluation)


class WithChecks(AroundMaker):
    """A query maker whose every batch of N holds floor(share x N) check queries in place of as many of its own,
    in a random order and numbered in that order, so that neither a query's place nor its id tells a check from
    the others. Seed queries (iteration 0) stay the method's own: they are the labels R_H and D start from."""

    def __init__(self, inner: QueryMaker, task: Task, share: float) -> None:
        super().__init__(inner)
        self.task, self.share = task, share

    def make(
        self,
        archive: PolicyArchive,
        iteration: int,
        current: str,
        n: int,
        first_id: int,
        rng: np.random.Generator,
        discriminator: Discriminator,
        asked: set[frozenset[str]],
        labels: Sequence[dict],
    ) -> tuple[list[Query], dict]:
        checks = int(round(self.share * n, 9))  # rounded down, past a float's error: 0.29 of 100 is 29
        own, info = self.inner.make(
            archive, iteration, current, n - checks, first_id, rng, discriminator, asked, labels
        )
        if not checks:
            return own, info
        batch = own + check_queries(archive, self.task, iteration, checks, rng)
        order = rng.permutation(len(batch))
        return [replace(batch[k], query_id=first_id + pos) for pos, k in enumerate(order)], info | {"checks": checks}
