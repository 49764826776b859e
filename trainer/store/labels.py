"""Leasing queries to annotators and storing their answers: the two writes every annotator makes.

Both run inside one BEGIN IMMEDIATE transaction (``Database.session``), so concurrent annotators, server
processes and the worker see each other's leases and labels: a query is never served to two annotators at once,
and a label is either stored whole or not at all. A request that cannot be honoured raises one of
``trainer.store.errors``.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy import or_, select
from sqlalchemy.orm import Session

from trainer.store.choices import CHOICES, canonical_label
from trainer.store.errors import Conflict, Forbidden, InvalidInput, NotFound
from trainer.store.models import AnnotatorRow, ExperimentRow, LabelRow, QueryRow, SkipRow, utcnow


def get_annotator(session: Session, name: str) -> AnnotatorRow:
    name = name.strip()
    if not name or len(name) > 100:
        raise InvalidInput("annotator name must be 1 to 100 characters")
    annotator = session.scalar(select(AnnotatorRow).where(AnnotatorRow.name == name))
    if annotator is None:
        annotator = AnnotatorRow(name=name)
        session.add(annotator)
        session.flush()
    return annotator


def free_to_lease(now: datetime):
    """The queries anyone may take now: pending ones, and leased ones whose lease has expired."""
    return or_(
        QueryRow.status == "pending",
        (QueryRow.status == "leased") & (QueryRow.lease_expires_at <= now),
    )


def lease_next_query(
    session: Session, experiment_id: int, annotator_name: str, lease_seconds: float, now: datetime | None = None
) -> QueryRow | None:
    """The query this annotator should answer now: the one already leased to them (a reloaded page gets the
    same query), else the oldest pending one or one whose lease expired. Queries this annotator skipped come last:
    only when nothing else is free, the one skipped longest ago first (a batch is trained once every query in it is
    answered, so a query nobody else takes must come back). None when nothing is waiting."""
    now = now or utcnow()
    annotator = get_annotator(session, annotator_name)
    mine = session.scalar(
        select(QueryRow)
        .where(
            QueryRow.experiment_id == experiment_id,
            QueryRow.status == "leased",
            QueryRow.leased_to == annotator.id,
        )
        .order_by(QueryRow.id)
    )
    if mine is not None and mine.lease_expires_at > now:
        mine.lease_expires_at = now + timedelta(seconds=lease_seconds)
        return mine
    answered = select(LabelRow.id).where(LabelRow.query_id == QueryRow.id, LabelRow.annotator_id == annotator.id)
    free = select(QueryRow).where(QueryRow.experiment_id == experiment_id, free_to_lease(now), ~answered.exists())
    skipped = (SkipRow.query_id == QueryRow.id) & (SkipRow.annotator_id == annotator.id)
    query = session.scalar(
        free.where(~select(SkipRow.query_id).where(skipped).exists())
        .order_by(QueryRow.id)
        .limit(1)
        .with_for_update(skip_locked=True)
    )
    if query is None:
        query = session.scalar(
            free.join(SkipRow, skipped)
            .order_by(SkipRow.skipped_at, QueryRow.id)
            .limit(1)
            .with_for_update(skip_locked=True, of=QueryRow)
        )
    if query is None:
        return None
    return lease_query(query, annotator, lease_seconds, now)


def lease_query(
    query: QueryRow, annotator: AnnotatorRow, lease_seconds: float, now: datetime | None = None
) -> QueryRow:
    """Lease this query to the annotator (the caller has checked that it is free)."""
    now = now or utcnow()
    query.status, query.leased_to, query.leased_at = "leased", annotator.id, now
    query.lease_expires_at = now + timedelta(seconds=lease_seconds)
    return query


@dataclass
class LabelResult:
    label: LabelRow
    created: bool
    """False when the same answer had been stored before (an idempotent repeat)."""


def submit_label(
    session: Session, query_id: int, annotator_name: str, choice: str, now: datetime | None = None
) -> LabelResult:
    now = now or utcnow()
    if choice not in CHOICES:
        raise InvalidInput(f"choice must be one of: {', '.join(CHOICES)}; got {choice!r}")
    query = session.get(QueryRow, query_id)
    if query is None:
        raise NotFound(f"no query {query_id}")
    annotator = get_annotator(session, annotator_name)
    mine = own_label(query, annotator)
    if mine is not None:
        if mine.choice == choice:
            return LabelResult(mine, created=False)
        raise Conflict(f"query {query_id} already has a different answer from {annotator.name!r}")
    if query.status != "leased" or query.leased_to != annotator.id:
        raise Conflict(f"query {query_id} is not leased to {annotator.name!r}; ask for the next query first")
    leased_at = query.leased_at
    label = LabelRow(
        query_id=query.id,
        annotator_id=annotator.id,
        choice=choice,
        y=canonical_label(choice, query.left_is_x),
        left_is_x=query.left_is_x,
        response_ms=int((now - leased_at).total_seconds() * 1000) if leased_at else None,
        created_at=now,
    )
    query.labels.append(label)  # the relationship adds it to the session
    if len(query.labels) >= labels_needed(session, query):
        query.status, query.lease_expires_at = "labelled", None
    else:  # back to the pool, for someone who has not answered it
        query.status, query.leased_to, query.leased_at, query.lease_expires_at = "pending", None, None, None
    session.flush()
    return LabelResult(label, created=True)


def own_label(query: QueryRow, annotator: AnnotatorRow) -> LabelRow | None:
    return next((label for label in query.labels if label.annotator_id == annotator.id), None)


def labels_needed(session: Session, query: QueryRow) -> int:
    """The experiment's ``labels_per_query`` (1 for experiments older than the setting)."""
    return int(session.get(ExperimentRow, query.experiment_id).config.get("labels_per_query", 1))


def undo_label(session: Session, query_id: int, annotator_name: str, lease_seconds: float = 300.0) -> QueryRow:
    """Delete one's own label while its batch is still open (the worker has not taken it); the query goes back
    to being leased to them."""
    query = session.get(QueryRow, query_id)
    if query is None or not query.labels:
        raise NotFound(f"query {query_id} has no answer to undo")
    annotator = get_annotator(session, annotator_name)
    mine = own_label(query, annotator)
    if mine is None:
        raise Forbidden(f"query {query_id} was answered by someone else")
    if query.closed:
        raise Conflict(f"the batch of query {query_id} is closed: its labels are in use")
    query.labels.remove(mine)
    session.delete(mine)
    now = utcnow()
    query.status, query.leased_to, query.leased_at = "leased", annotator.id, now
    query.lease_expires_at = now + timedelta(seconds=lease_seconds)
    return query


def release_lease(session: Session, query_id: int, annotator_name: str) -> bool:
    """Give a leased query back at once (the annotator closed the tab) instead of when its lease expires.
    Releasing a query one does not hold changes nothing, so a repeated or late release is harmless."""
    query = session.get(QueryRow, query_id)
    if query is None:
        raise NotFound(f"no query {query_id}")
    annotator = get_annotator(session, annotator_name)
    if query.status != "leased" or query.leased_to != annotator.id:
        return False
    query.status, query.leased_to, query.leased_at, query.lease_expires_at = "pending", None, None, None
    return True


def skip_query(session: Session, query_id: int, annotator_name: str, now: datetime | None = None) -> bool:
    """Hand a leased query back unanswered and remember that this annotator skipped it, so that ``lease_next_query``
    offers them everything else first; anyone else may take it at once. A skip is not a label: nothing the loop
    or the export reads changes. False for a repeat (the query was skipped by them and is no longer theirs)."""
    now = now or utcnow()
    query = session.get(QueryRow, query_id)
    if query is None:
        raise NotFound(f"no query {query_id}")
    annotator = get_annotator(session, annotator_name)
    if own_label(query, annotator) is not None:
        raise Conflict(f"query {query_id} is answered already; undo the answer first")
    skip = session.get(SkipRow, (query.id, annotator.id))
    if query.status != "leased" or query.leased_to != annotator.id:
        if skip is not None:
            return False
        raise Conflict(f"query {query_id} is not leased to {annotator.name!r}; ask for the next query first")
    query.status, query.leased_to, query.leased_at, query.lease_expires_at = "pending", None, None, None
    if skip is None:
        session.add(SkipRow(query_id=query.id, annotator_id=annotator.id, skipped_at=now))
    else:
        skip.skipped_at = now
    session.flush()
    return True
