"""The labels as a dataset: one record per label, as JSON lines or CSV."""

from __future__ import annotations

import csv
import io
from collections.abc import Iterator
from datetime import datetime, timedelta
from typing import Literal

from fastapi import APIRouter, Query
from fastapi.responses import StreamingResponse
from sqlalchemy import select

from server.deps import ExperimentId, Researcher, SessionDep, get_experiment
from server.schemas import LabelRecord
from trainer.features.tasks import FEATURE_NAMES
from trainer.store.models import AnnotatorRow, LabelRow, PolicyRow, QueryRow

router = APIRouter(prefix="/api/v1/experiments", tags=["export"], dependencies=[Researcher])


def label_records(session, experiment_id: int) -> Iterator[LabelRecord]:
    keys = dict(
        session.execute(select(PolicyRow.id, PolicyRow.key).where(PolicyRow.experiment_id == experiment_id)).all()
    )
    names = dict(session.execute(select(AnnotatorRow.id, AnnotatorRow.name)).all())
    rows = session.execute(
        select(QueryRow, LabelRow)
        .join(LabelRow, LabelRow.query_id == QueryRow.id)
        .where(QueryRow.experiment_id == experiment_id)
        .order_by(LabelRow.created_at, LabelRow.id)
    )
    for q, label in rows:
        yield LabelRecord(
            experiment_id=experiment_id,
            query_id=q.id,
            iteration=q.iteration,
            policy_x=keys[q.policy_x_id],
            episode_x=q.episode_x,
            policy_i=keys[q.policy_i_id],
            episode_i=q.episode_i,
            left_is_x=label.left_is_x,
            features_x=q.features_x,
            features_i=q.features_i,
            y=label.y,
            choice=label.choice,
            annotator=names[label.annotator_id],
            shown_at=shown_at(label),
            answered_at=label.created_at,
            response_ms=label.response_ms,
            known_y=q.known_y,
        )


def shown_at(label: LabelRow) -> datetime | None:
    """When this label's annotator was shown the clips: their own lease's start, which the response time counts
    from (the lease itself ends with the answer). None for a label stored without a response time."""
    if label.response_ms is None:
        return None
    return label.created_at - timedelta(milliseconds=label.response_ms)


CSV_COLUMNS = [
    *(name for name in LabelRecord.model_fields if name not in ("features_x", "features_i")),
    *(f"{side}_{feature}" for side in ("x", "i") for feature in FEATURE_NAMES),
]
"""The CSV's columns: the record's fields, with each side's features spread over one column per feature."""


def _csv_row(record: LabelRecord) -> dict:
    row = record.model_dump(mode="json", exclude={"features_x", "features_i"})
    for side, features in (("x", record.features_x), ("i", record.features_i)):
        row.update({f"{side}_{name}": features.get(name) for name in FEATURE_NAMES})
    return row


def _csv(records: list[LabelRecord]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, CSV_COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(_csv_row(r) for r in records)
    return buffer.getvalue()


@router.get(
    "/{experiment_id}/export",
    response_class=StreamingResponse,
    responses={200: {"content": {"application/x-ndjson": {}, "text/csv": {}}, "description": "one record per label"}},
)
def export(
    experiment_id: ExperimentId, session: SessionDep, format: Literal["jsonl", "csv"] = Query("jsonl")
) -> StreamingResponse:
    """Every label, oldest first: one JSON object per line (``jsonl``) or a CSV table with a header."""
    get_experiment(session, experiment_id)
    records = list(label_records(session, experiment_id))
    if format == "csv":
        body, media = iter([_csv(records)]), "text/csv"
    else:
        body, media = (r.model_dump_json() + "\n" for r in records), "application/x-ndjson"
    return StreamingResponse(
        body,
        media_type=media,
        headers={"Content-Disposition": f'attachment; filename="experiment_{experiment_id}_labels.{format}"'},
    )
