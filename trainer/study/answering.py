"""Scripted answers to the study's pairs, by the same annotators the experiments use.

A pair's two policies are f(pi) vectors, not trajectories; each is handed to the annotator as a one-step
trajectory, whose mean f(pi) the annotator's ``policy_features`` gives back unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from trainer.annotators.base import InstantAnnotator, Query
from trainer.annotators.simulated import NoisyAnnotator, SimulatedAnnotator
from trainer.features.tasks import Task, unnamed
from trainer.study.records import Answer, StudyPair

ANNOTATORS = ("simulated", "noisy")
ANSWER_STREAM = 11
"""Keeps the noisy annotators' random numbers apart from the pair draw's under one --seed."""


def check_annotators(kind: str, mistake: float, participants: int) -> None:
    """A ValueError naming the option when the annotators cannot be made."""
    if kind not in ANNOTATORS:
        raise ValueError(f"--annotator must be one of: {', '.join(ANNOTATORS)}; got {kind!r}")
    if not 0.0 <= mistake <= 1.0:
        raise ValueError(f"--mistake must be a probability in [0, 1], got {mistake}")
    if participants < 1:
        raise ValueError(f"--participants must be at least 1, got {participants}")


def make_annotators(
    kind: str, task: Task, threshold: float, mistake: float, participants: int, seed: int
) -> dict[str, InstantAnnotator]:
    """``participants`` scripted annotators of one kind by name ("noisy", or "noisy-1", "noisy-2", ... for
    several), each noisy one with its own random numbers, as the paper's five people each answered every pair."""
    check_annotators(kind, mistake, participants)
    names = [kind] if participants == 1 else [f"{kind}-{k + 1}" for k in range(participants)]
    if kind == "simulated":
        return {name: SimulatedAnnotator(task, threshold) for name in names}
    seeds = np.random.SeedSequence([seed, ANSWER_STREAM]).generate_state(len(names))
    return {name: NoisyAnnotator(task, threshold, mistake, seed=int(s)) for name, s in zip(names, seeds, strict=True)}


def study_query(pair: StudyPair) -> Query:
    return Query(
        query_id=pair.pair_id,
        iteration=0,
        policy_x=pair.policy_x,
        episode_x=0,
        policy_i=pair.policy_i,
        episode_i=0,
        features_x=unnamed(pair.features_x)[None],
        features_i=unnamed(pair.features_i)[None],
    )


def answer_pairs(pairs: Sequence[StudyPair], annotators: dict[str, InstantAnnotator]) -> None:
    """Every annotator answers every pair; the answers are appended to the pairs (scripted: no response time)."""
    queries = [study_query(p) for p in pairs]
    for name, annotator in annotators.items():
        annotator.request(queries)
        labels = annotator.collect()
        for pair in pairs:
            pair.answers.append(Answer(name, labels[pair.pair_id]))
