"""One interface for every annotator: queries go out, labels come back, possibly later and in any order.

Label convention, fixed everywhere: y = P(pi_x preferred over pi_i). y = 1 says the partner x (an archived
policy, or the first of two episodes in the baseline) is better, y = 0 says the current policy i is better,
y = 0.5 says "can't decide". A human's answers arrive through the database by the same two calls.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

LABELS = (0.0, 0.5, 1.0)
AGGREGATIONS = ("majority", "mean")


def aggregate(labels: Sequence[float], how: str = "majority") -> float:
    """The loop's one label from several people's: "majority", the most given answer ("can't decide", 0.5, when
    two answers are given equally often), or "mean", the mean y (the share preferring x, ties counting half)."""
    if not labels:
        raise ValueError("no label to aggregate")
    if how == "mean":
        return float(np.mean(labels))
    counts = {y: list(labels).count(y) for y in LABELS}
    top = max(counts.values())
    winners = [y for y, n in counts.items() if n == top]
    return winners[0] if len(winners) == 1 else 0.5


@dataclass
class Query:
    """Two trajectories to compare: x (the partner) and i (the current policy)."""

    query_id: int
    iteration: int
    policy_x: str
    episode_x: int
    policy_i: str
    episode_i: int
    features_x: np.ndarray
    """(T, N_FEATURES) per-step features of x's trajectory in table units."""
    features_i: np.ndarray


class Annotator(Protocol):
    def request(self, queries: Sequence[Query]) -> None:
        """Hand queries to the annotator; returns at once."""

    def collect(self) -> dict[int, float]:
        """Labels that arrived since the last call, by query id; may be empty while answers are pending."""


def collect_answers(annotator: Annotator, queries: Sequence[Query], poll_interval: float) -> dict[int, float]:
    """Every query's label by query id: hand them over, then poll until all are in (a person takes a while)."""
    annotator.request(queries)
    answers: dict[int, float] = {}
    while len(answers) < len(queries):
        answers.update(annotator.collect())
        if len(answers) < len(queries):
            time.sleep(poll_interval)
    return answers


class InstantAnnotator(ABC):
    """Base for annotators that answer every query as soon as it is requested."""

    def __init__(self) -> None:
        self._answers: dict[int, float] = {}

    @abstractmethod
    def label(self, query: Query) -> float:
        """y for one query."""

    def request(self, queries: Sequence[Query]) -> None:
        for q in queries:
            self._answers[q.query_id] = float(self.label(q))

    def collect(self) -> dict[int, float]:
        out, self._answers = self._answers, {}
        return out
