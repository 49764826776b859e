"""What the REST API answers, as the client reads it.

Written against the API's JSON, not imported from ``server.schemas``: the client must install and run alone,
without torch or the trainer, against a server somewhere else. Unknown fields are ignored, so that a newer server
that answers more does not break an older client.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict

TERMINAL_STATUSES = frozenset({"finished", "failed", "stopped"})
"""Statuses an experiment leaves only when a researcher acts (resume, or nothing): following it ends there."""


class _Answer(BaseModel):
    model_config = ConfigDict(extra="ignore", frozen=True)


class Experiment(_Answer):
    """An experiment as ``GET /api/v1/experiments/{id}`` describes it."""

    id: int
    name: str
    status: str
    phase: str
    progress: float
    """Share of the current phase done, 0..1."""
    eta_s: float | None
    iteration: int
    message: str | None
    task: str
    method: str
    annotator: str
    threshold: float
    preset: str
    seed: int
    max_queries: int
    config: dict[str, Any]
    """Every setting of the run, defaults resolved."""
    instructions: str = ""
    created_at: datetime
    updated_at: datetime
    metrics: dict[str, Any] = {}
    """labels, discriminable_rate, pending, d_pref, min_d_pref, iterations."""

    @property
    def labels(self) -> int:
        """Labels stored so far (the server counts them; the progress fields do not carry them)."""
        return int(self.metrics.get("labels") or 0)


class Iteration(_Answer):
    """One finished iteration as the loop logged it; further keys (fit statistics, multipliers) stay as extras,
    readable with ``model_extra`` or ``getattr``."""

    model_config = ConfigDict(extra="allow", frozen=True)

    iteration: int
    policy_id: str | None = None
    queries_before: int | None = None
    queries: int | None = None
    d_pref: float | None = None
    min_d_pref: float | None = None
    discriminable_rate: float | None = None
    features: dict[str, float | None] | None = None
    constraint_satisfaction: float | None = None
    fall_rate: float | None = None
    wall_s: float | None = None


class Policy(_Answer):
    """An archived policy; ``id`` is the one ``export_policy`` takes, ``key`` the name queries and labels use."""

    id: int
    key: str
    kind: str
    iteration: int
    features: dict[str, float | None]
    d_pref: float | None
    checkpoint_url: str = ""


class Query(_Answer):
    """A pair of clips asked (or to be asked) of the annotator, with its label once answered."""

    id: int
    iteration: int
    status: str
    policy_x: str
    policy_i: str
    episode_x: int
    episode_i: int
    left_is_x: bool
    features_x: dict[str, float | None]
    features_i: dict[str, float | None]
    y: float | None = None
    choice: str | None = None
    annotator: str | None = None
    clip_x_url: str | None = None
    clip_i_url: str | None = None


@dataclass(frozen=True)
class Progress:
    """Where an experiment stands, as ``DapperClient.follow`` yields it: the server's progress fields and the
    label count, which the dashboard shows side by side."""

    id: int
    status: str
    phase: str
    progress: float
    eta_s: float | None
    iteration: int
    labels: int
    max_queries: int
    message: str | None

    @classmethod
    def of(cls, experiment: Experiment) -> Progress:
        return cls(
            id=experiment.id,
            status=experiment.status,
            phase=experiment.phase,
            progress=experiment.progress,
            eta_s=experiment.eta_s,
            iteration=experiment.iteration,
            labels=experiment.labels,
            max_queries=experiment.max_queries,
            message=experiment.message,
        )

    @property
    def done(self) -> bool:
        """Whether the experiment has stopped moving on its own (finished, failed or stopped)."""
        return self.status in TERMINAL_STATUSES

    def describe(self) -> str:
        """One line for a progress bar or a log: phase, share done, iteration and ETA."""
        parts = [self.status if self.done or not self.phase else f"{self.phase} {self.progress:.0%}"]
        parts.append(f"iteration {self.iteration}")
        if self.eta_s is not None and not self.done:
            parts.append(f"eta {self.eta_s:.0f} s")
        return ", ".join(parts)
