"""Annotators behind one asynchronous interface (``Annotator``), and the scripted ones."""

from trainer.annotators.base import (
    AGGREGATIONS,
    LABELS,
    Annotator,
    InstantAnnotator,
    Query,
    aggregate,
    collect_answers,
)
from trainer.annotators.simulated import (
    THRESHOLDS,
    NoisyAnnotator,
    OverconfidentAnnotator,
    SimulatedAnnotator,
    parse_threshold,
)

ANNOTATOR_KINDS = ("simulated", "noisy", "overconfident")


def make_annotator(kind: str, task, threshold: float, seed: int = 0) -> Annotator:
    """A scripted annotator by name; unknown names raise a ValueError listing the choices."""
    if kind == "simulated":
        return SimulatedAnnotator(task, threshold)
    if kind == "noisy":
        return NoisyAnnotator(task, threshold, seed=seed)
    if kind == "overconfident":
        return OverconfidentAnnotator(task, seed=seed)
    raise ValueError(f"unknown annotator {kind!r}; choose one of: {', '.join(ANNOTATOR_KINDS)}")


__all__ = [
    "AGGREGATIONS",
    "ANNOTATOR_KINDS",
    "LABELS",
    "THRESHOLDS",
    "Annotator",
    "InstantAnnotator",
    "NoisyAnnotator",
    "OverconfidentAnnotator",
    "Query",
    "SimulatedAnnotator",
    "aggregate",
    "collect_answers",
    "make_annotator",
    "parse_threshold",
]
