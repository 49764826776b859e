"""A method's parts, built from the names its ``Method`` lists and the run's configuration."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial

from trainer.features.tasks import Task
from trainer.loop.config import ExperimentConfig
from trainer.loop.diversity import DiscriminatorDiversity, DistanceDiversity, DiversityTerm, NoDiversity
from trainer.loop.learners import LEARNERS, LearnerContext, PolicyLearner, SeedFn
from trainer.loop.methods import Method
from trainer.loop.probes import FittedMargin, Staircase, WithProbes
from trainer.loop.queries import PolicyToPolicy, QueryMaker, WithinPolicy
from trainer.loop.reward_update import RewardUpdate
from trainer.preference.archive import PolicyArchive
from trainer.preference.sampler import QuerySampler
from trainer.rl.config import TrainingConfig


@dataclass(frozen=True)
class MethodParts:
    learner: PolicyLearner
    query_maker: QueryMaker
    diversity: DiversityTerm
    update: RewardUpdate


def build_parts(
    method: Method, cfg: ExperimentConfig, training: TrainingConfig, task: Task, archive: PolicyArchive, seed: SeedFn
) -> MethodParts:
    context = LearnerContext(training, task, seed, archive.root, cfg.init_spread, cfg.reward_scale, cfg.preset)
    learner = LEARNERS[method.learner](context)
    if method.queries == "policy-to-policy":
        query_maker: QueryMaker = PolicyToPolicy(
            QuerySampler(cfg.alpha), training, task, seed, cfg.seed_policies, cfg.seed_design
        )
    else:
        query_maker = WithinPolicy(training, seed)
    diversity: DiversityTerm = NoDiversity()
    if method.diversity == "discriminator":
        diversity = DiscriminatorDiversity(task, cfg.rd_partners, cfg.rd_every, cfg.deadlock_breaker, seed)
    elif method.diversity == "distance":
        diversity = DistanceDiversity(task)
    update = RewardUpdate(
        task,
        method,
        archive,
        seed,
        cfg.ties,
        query_maker.needs_discriminator,
        training.episode_length,
        cfg.queries_per_iteration,
    )
    if method.probes == "staircase":
        query_maker = WithProbes(query_maker, training, task, seed, Staircase(task))
    elif method.probes == "margin":
        query_maker = WithProbes(query_maker, training, task, seed, FittedMargin(task, partial(fitted_margin, update)))
    return MethodParts(learner, query_maker, diversity, update)


def fitted_margin(update: RewardUpdate, labels: Sequence[dict], upto: int) -> float | None:
    """R_H's indifference margin fitted on the labels of iterations 0..upto (the loop's latest fit, cached), None
    for an R_H without one."""
    return update.models(list(labels), upto)[2].get("reward_model", {}).get("indifference")
