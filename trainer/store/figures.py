"""Per-annotator figures of an experiment: how much each person answered, how fast, how often they could not
decide, how often they agreed with the others and how often they got the check queries right (``check_share``:
queries whose answer is known), so that a researcher can spot a careless or a struggling annotator while the study
runs; and the agreement of all of them (Krippendorff's alpha) where queries have several labels
(``labels_per_query``)."""

from __future__ import annotations

import statistics
from dataclasses import dataclass
from datetime import datetime

import krippendorff
import numpy as np
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from trainer.annotators.base import aggregate
from trainer.store.models import AnnotatorRow, LabelRow, QueryRow, SkipRow


@dataclass(frozen=True)
class AnnotatorFigures:
    name: str
    labels: int
    cant_decide_share: float
    """Share of this annotator's answers that were "can't decide"."""
    median_response_ms: float | None
    """From the clips being served (the lease) to the answer; None when no answer has a response time."""
    skips: int
    agreement: float | None
    """Share of this annotator's labels on queries others answered too that match the others' majority (a tie
    among the others counts as "can't decide"); None when no query of theirs has another label."""
    checks: int
    """Check queries this annotator answered."""
    check_accuracy: float | None
    """Share of those answered on the known side; "can't decide" counts as wrong, since the sides of a check query
    are far apart in d_pref. None without any."""
    first_label_at: datetime
    last_label_at: datetime


@dataclass(frozen=True)
class Agreement:
    krippendorff_alpha: float | None
    """Nominal alpha over the answers (left / right / can't decide as y); None with fewer than two labels on any
    query, or when every answer is the same (alpha is undefined without disagreement to expect)."""
    queries_with_several_labels: int
    annotators: list[AnnotatorFigures]


def annotator_figures(session: Session, experiment_id: int) -> Agreement:
    """The experiment's agreement and one entry per annotator who answered in it, the most answers first."""
    rows = session.execute(
        select(
            AnnotatorRow.name,
            LabelRow.query_id,
            LabelRow.y,
            LabelRow.choice,
            LabelRow.response_ms,
            LabelRow.created_at,
            QueryRow.known_y,
        )
        .join(LabelRow, LabelRow.annotator_id == AnnotatorRow.id)
        .join(QueryRow, QueryRow.id == LabelRow.query_id)
        .where(QueryRow.experiment_id == experiment_id)
        .order_by(LabelRow.created_at)
    ).all()
    skips = dict(
        session.execute(
            select(AnnotatorRow.name, func.count())
            .join(SkipRow, SkipRow.annotator_id == AnnotatorRow.id)
            .join(QueryRow, QueryRow.id == SkipRow.query_id)
            .where(QueryRow.experiment_id == experiment_id)
            .group_by(AnnotatorRow.name)
        ).all()
    )
    by_name: dict[str, list] = {}
    by_query: dict[int, dict[str, float]] = {}
    for row in rows:
        by_name.setdefault(row.name, []).append(row)
        by_query.setdefault(row.query_id, {})[row.name] = row.y
    figures = []
    for name, answers in by_name.items():
        times = [a.response_ms for a in answers if a.response_ms is not None]
        checks = [a.y == a.known_y for a in answers if a.known_y is not None]
        figures.append(
            AnnotatorFigures(
                name=name,
                labels=len(answers),
                cant_decide_share=sum(a.choice == "cant_decide" for a in answers) / len(answers),
                median_response_ms=float(statistics.median(times)) if times else None,
                skips=skips.get(name, 0),
                agreement=_agreement_with_others(name, answers, by_query),
                checks=len(checks),
                check_accuracy=sum(checks) / len(checks) if checks else None,
                first_label_at=answers[0].created_at,
                last_label_at=answers[-1].created_at,
            )
        )
    shared = {q: ys for q, ys in by_query.items() if len(ys) > 1}
    return Agreement(_alpha(list(by_name), shared), len(shared), sorted(figures, key=lambda f: (-f.labels, f.name)))


def _agreement_with_others(name: str, answers: list, by_query: dict[int, dict[str, float]]) -> float | None:
    agreed = [
        a.y == aggregate([y for other, y in by_query[a.query_id].items() if other != name])
        for a in answers
        if len(by_query[a.query_id]) > 1
    ]
    return sum(agreed) / len(agreed) if agreed else None


def _alpha(names: list[str], shared: dict[int, dict[str, float]]) -> float | None:
    if not shared:
        return None
    data = np.array([[ys.get(name, np.nan) for ys in shared.values()] for name in names], dtype=float)
    if len(np.unique(data[~np.isnan(data)])) < 2:
        return None
    return float(krippendorff.alpha(reliability_data=data, level_of_measurement="nominal"))
