"""Which worker holds which running experiment: the experiment row's ``worker`` and ``heartbeat_at``.

A claim is taken in one BEGIN IMMEDIATE transaction (SQLite; row locks elsewhere), so two workers that both see
a free experiment cannot both take it. A worker that stops reporting for ``HEARTBEAT_TIMEOUT`` (killed, its host
gone) loses its claim to the next worker that asks; a restarted worker with the same id takes its own back.
"""

from __future__ import annotations

from datetime import timedelta

from sqlalchemy import or_, select

from trainer.store.db import Database
from trainer.store.models import ExperimentRow, utcnow

HEARTBEAT_TIMEOUT = timedelta(seconds=30)
"""A claim whose worker has not reported for this long is free for another worker."""


def claim(db: Database, worker_id: str) -> int | None:
    """Claim the oldest running experiment that nobody holds, this worker holds already, or a silent worker
    held; its id, or None when there is none."""
    now = utcnow()
    with db.session() as s:
        row = s.scalar(
            select(ExperimentRow)
            .where(
                ExperimentRow.status == "running",
                or_(
                    ExperimentRow.worker.is_(None),
                    ExperimentRow.worker == worker_id,
                    ExperimentRow.heartbeat_at < now - HEARTBEAT_TIMEOUT,
                ),
            )
            .order_by(ExperimentRow.id)
            .limit(1)
            .with_for_update(skip_locked=True)
        )
        if row is None:
            return None
        row.worker, row.heartbeat_at, row.message = worker_id, now, None
        return row.id


def release(
    db: Database, experiment_id: int, worker_id: str, status: str | None = None, message: str | None = None
) -> None:
    """Give the experiment up (if this worker still holds it), setting its status and message when given."""
    with db.session() as s:
        row = s.get(ExperimentRow, experiment_id)
        if row.worker == worker_id:
            row.worker = None
        if status is not None:
            row.status = status
        if message is not None:
            row.message = message
