"""The study as plain data: grid policies, pairs and answers, to and from JSON.

Everything here is what a server stores and reads back (a person's answers arrive later, one ``Answer`` at a
time, with a response time), so it holds numbers and names only, never arrays or live objects. Features are
keyed by name so that a record stays readable when the feature table grows.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from trainer.features.extractor import d_pref
from trainer.features.tasks import Task, unnamed

DECIDED = (0.0, 1.0)


@dataclass(frozen=True)
class GridPolicy:
    """One policy of the study's grid: a fixed gait command and what it measured."""

    policy_id: str
    command: dict[str, float]
    """The commanded value of each task feature, table units."""
    features: dict[str, float | None]
    """f(pi) measured by rollouts, table units; None where a feature was never measured."""
    d_pref: float
    constraint_satisfaction: float | None = None
    """Share of its measuring episodes within every constraint budget without a fall."""


@dataclass(frozen=True)
class Answer:
    """One annotator's label for one pair, y = P(x preferred over i) as everywhere in dapper."""

    annotator: str
    y: float
    response_time_s: float | None = None

    @property
    def decided(self) -> bool:
        return self.y in DECIDED


@dataclass
class StudyPair:
    """Two grid policies shown side by side against the reference f*, with the answers they got."""

    pair_id: int
    policy_x: str
    policy_i: str
    features_x: dict[str, float | None]
    features_i: dict[str, float | None]
    d_pref_x: float
    d_pref_i: float
    d_disc: float
    """|d_pref_x - d_pref_i|, the paper's preference discriminability of the pair."""
    answers: list[Answer] = field(default_factory=list)

    @property
    def correct(self) -> float | None:
        """Eq. d's label: 1 when x is nearer f*, 0 when i is, None for a tie (no side is right)."""
        if self.d_pref_x == self.d_pref_i:
            return None
        return 1.0 if self.d_pref_x < self.d_pref_i else 0.0

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, row: dict) -> StudyPair:
        return cls(**(row | {"answers": [Answer(**a) for a in row.get("answers", [])]}))


def policy_error(features: dict[str, float | None], task: Task) -> float:
    """d_pref of named features to the task's f*."""
    return float(d_pref(unnamed(features), task))


def make_pair(pair_id: int, x: GridPolicy, i: GridPolicy) -> StudyPair:
    return StudyPair(
        pair_id=pair_id,
        policy_x=x.policy_id,
        policy_i=i.policy_id,
        features_x=dict(x.features),
        features_i=dict(i.features),
        d_pref_x=x.d_pref,
        d_pref_i=i.d_pref,
        d_disc=abs(x.d_pref - i.d_pref),
    )
