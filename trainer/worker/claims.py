"""Which worker holds which running experiment, and whose turn it is: the experiment row's ``worker``,
``heartbeat_at``, ``served_at`` and ``annotator_waiting_at``.

A claim is taken in one BEGIN IMMEDIATE transaction (SQLite; row locks elsewhere), so two workers that both see
a free experiment cannot both take it. A worker that stops reporting for ``HEARTBEAT_TIMEOUT`` (killed, its host
gone) loses its claim to the next worker that asks; a restarted worker with the same id takes its own back.

With more running experiments than workers, they take turns: a worker gives its experiment up after each
iteration, and while it would only wait for people's labels, when another experiment needs a worker
(``others_need_a_worker``), and claims the one that needs it most: first one whose annotator sits on its label
page with nothing to answer, then the one served longest ago. An experiment whose batch is out with its
annotators needs no worker until the last label of it is in.
"""

from __future__ import annotations

import threading
from datetime import datetime, timedelta

from sqlalchemy import and_, case, exists, not_, or_, select, update
from sqlalchemy.exc import OperationalError

from trainer.loop.progress import Phase
from trainer.store.db import Database
from trainer.store.models import ExperimentRow, QueryRow, utcnow

HEARTBEAT_TIMEOUT = timedelta(seconds=30)
"""A claim whose worker has not reported for this long is free for another worker."""
HEARTBEAT_INTERVAL_S = 5.0
ANNOTATOR_WAIT = timedelta(seconds=45)
"""An annotator found nothing to answer this recently is still waiting (the label page asks again every 15 s)."""


def _needs_a_worker(worker_id: str, now: datetime):
    """Running, not held by another live worker, and not just waiting for labels that people are giving."""
    labels_out = and_(
        ExperimentRow.phase == Phase.WAITING_FOR_LABELS,
        exists().where(QueryRow.experiment_id == ExperimentRow.id, QueryRow.status != "labelled"),
    )
    return and_(
        ExperimentRow.status == "running",
        or_(
            ExperimentRow.worker.is_(None),
            ExperimentRow.worker == worker_id,
            ExperimentRow.heartbeat_at < now - HEARTBEAT_TIMEOUT,
        ),
        not_(labels_out),
    )


def claim(db: Database, worker_id: str) -> int | None:
    """Claim the running experiment that needs a worker most (see the module's docstring); its id, or None
    when none needs one."""
    now = utcnow()
    waiting = ExperimentRow.annotator_waiting_at >= now - ANNOTATOR_WAIT
    with db.session() as s:
        row = s.scalar(
            select(ExperimentRow)
            .where(_needs_a_worker(worker_id, now))
            .order_by(
                case((ExperimentRow.worker == worker_id, 0), else_=1),
                case((waiting, 0), else_=1),
                ExperimentRow.served_at.asc().nulls_first(),
                ExperimentRow.id,
            )
            .limit(1)
            .with_for_update(skip_locked=True)
        )
        if row is None:
            return None
        row.worker, row.heartbeat_at, row.served_at, row.message = worker_id, now, now, None
        return row.id


def others_need_a_worker(db: Database, experiment_id: int, worker_id: str) -> bool:
    """Whether a running experiment other than this one waits for a worker."""
    with db.session() as s:
        other = s.scalar(
            select(ExperimentRow.id)
            .where(ExperimentRow.id != experiment_id, _needs_a_worker(worker_id, utcnow()))
            .limit(1)
        )
    return other is not None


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


class Heartbeat:
    """Keeps a claim alive from a thread of its own while the worker works on it. Progress reports beat too, but
    a phase can report nothing for longer than ``HEARTBEAT_TIMEOUT`` (a batch of clips rendered on one busy
    core), and a second worker would then take a live claim over and run the same experiment at once."""

    def __init__(
        self, db: Database, experiment_id: int, worker_id: str, interval_s: float = HEARTBEAT_INTERVAL_S
    ) -> None:
        self.db, self.experiment_id, self.worker_id, self.interval_s = db, experiment_id, worker_id, interval_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, name=f"heartbeat-{experiment_id}", daemon=True)

    def __enter__(self) -> Heartbeat:
        self._thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        self._stop.set()
        self._thread.join()

    def _beat(self) -> None:
        while not self._stop.wait(self.interval_s):
            try:
                with self.db.session() as s:
                    s.execute(
                        update(ExperimentRow)
                        .where(ExperimentRow.id == self.experiment_id, ExperimentRow.worker == self.worker_id)
                        .values(heartbeat_at=utcnow())
                    )
            except OperationalError:  # the database was locked for longer than its busy timeout: beat next time
                continue
