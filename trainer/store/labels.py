"""Leasing queries to annotators and storing their answers: the two writes every annotator makes.

A query needs its experiment's ``labels_per_query`` labels, each from a different person, and is leased to as many
people at once as it still lacks labels (a ``LeaseRow`` each): with two labels per query and a batch of one query,
two annotators answer it side by side and a third waits until one of their leases ends. A lease ends with its
holder's answer, release or skip; one that expired stays its holder's until someone else needs its place.

Everything runs inside one BEGIN IMMEDIATE transaction (``Database.session``) on SQLite and under the query's row
lock (``with_for_update``) elsewhere, so concurrent annotators, server processes and the worker see each other's
leases and labels: a query never has more labels and leases than it needs, and a label is either stored whole or
not at all. A request that cannot be honoured raises one of ``trainer.store.errors``.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy import Select, func, select
from sqlalchemy.orm import Session

from trainer.store.choices import CHOICES, canonical_label
from trainer.store.errors import Conflict, Forbidden, InvalidInput, NotFound
from trainer.store.models import AnnotatorRow, ExperimentRow, LabelRow, LeaseRow, QueryRow, SkipRow, utcnow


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


def labels_needed(session: Session, experiment_id: int) -> int:
    """The experiment's ``labels_per_query`` (1 for experiments older than the setting)."""
    return int(session.get(ExperimentRow, experiment_id).config.get("labels_per_query", 1))


def _held_now(now: datetime):
    """Whether someone holds the query (of the enclosing statement) on a lease that has not expired."""
    return select(LeaseRow.query_id).where(LeaseRow.query_id == QueryRow.id, LeaseRow.expires_at > now).exists()


def free_to_lease(needed: int, now: datetime):
    """The queries someone may take now: not labelled, and fewer labels and unexpired leases than ``needed``."""
    given = select(func.count(LabelRow.id)).where(LabelRow.query_id == QueryRow.id).scalar_subquery()
    held = (
        select(func.count(LeaseRow.query_id))
        .where(LeaseRow.query_id == QueryRow.id, LeaseRow.expires_at > now)
        .scalar_subquery()
    )
    return (QueryRow.status == "pending") & (given + held < needed)


def query_status(query: QueryRow, now: datetime | None = None) -> str:
    """What the API calls the query (``QUERY_STATUSES``): labelled, leased while someone holds it, else pending."""
    now = now or utcnow()
    if query.status == "labelled":
        return "labelled"
    return "leased" if any(lease.expires_at > now for lease in query.leases) else "pending"


def with_status(status: str, now: datetime | None = None):
    """The queries whose ``query_status`` is ``status``, as a clause."""
    if status == "labelled":
        return QueryRow.status == "labelled"
    held = _held_now(now or utcnow())
    return (QueryRow.status == "pending") & (held if status == "leased" else ~held)


def lease_next_query(
    session: Session, experiment_id: int, annotator_name: str, lease_seconds: float, now: datetime | None = None
) -> QueryRow | None:
    """The query this annotator should answer now: the one they hold already (a reloaded page gets the same
    query), else the oldest one with a place free that they have not answered. Queries this annotator skipped come
    last: only when nothing else is free, the one skipped longest ago first (a batch is trained once every query in
    it is answered, so a query nobody else takes must come back). None when nothing is waiting for them."""
    now = now or utcnow()
    annotator = get_annotator(session, annotator_name)
    held = session.scalar(_leases_held(experiment_id, annotator).order_by(LeaseRow.query_id).limit(1))
    if held is not None:
        return lease_query(held.query, annotator, lease_seconds, now)
    needed = labels_needed(session, experiment_id)
    answered = select(LabelRow.id).where(LabelRow.query_id == QueryRow.id, LabelRow.annotator_id == annotator.id)
    free = select(QueryRow).where(
        QueryRow.experiment_id == experiment_id, free_to_lease(needed, now), ~answered.exists()
    )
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
    if query is None or not _make_room(query, needed, now):
        return None
    return lease_query(query, annotator, lease_seconds, now)


def _leases_held(experiment_id: int, annotator: AnnotatorRow) -> Select[tuple[LeaseRow]]:
    """The annotator's leases on the experiment's queries, as a statement to refine."""
    return (
        select(LeaseRow)
        .join(QueryRow, QueryRow.id == LeaseRow.query_id)
        .where(QueryRow.experiment_id == experiment_id, LeaseRow.annotator_id == annotator.id)
    )


def _make_room(query: QueryRow, needed: int, now: datetime) -> bool:
    """Whether the query has a place for one more lease, ending as many expired leases as that takes (the longest
    expired first). Its labels and leases are read after its row was locked: on PostgreSQL another request may
    have taken the last place between the statement that chose the query and the lock."""
    expired = sorted((lease for lease in query.leases if lease.expires_at <= now), key=lambda lease: lease.expires_at)
    if len(query.labels) + len(query.leases) - len(expired) >= needed:
        return False
    for lease in expired[: len(query.labels) + len(query.leases) + 1 - needed]:
        query.leases.remove(lease)  # delete-orphan: the row goes with it
    return True


def lease_query(
    query: QueryRow, annotator: AnnotatorRow, lease_seconds: float, now: datetime | None = None
) -> QueryRow:
    """Lease the query to the annotator (the caller has checked that it has a place), or renew their lease. A
    renewed lease keeps the time the clips were first served unless it had expired: then they are served anew."""
    now = now or utcnow()
    lease = own_lease(query, annotator)
    if lease is None:
        lease = LeaseRow(annotator_id=annotator.id, leased_at=now)
        query.leases.append(lease)  # the relationship adds it to the session
    elif lease.expires_at <= now:
        lease.leased_at = now
    lease.expires_at = now + timedelta(seconds=lease_seconds)
    return query


def own_lease(query: QueryRow, annotator: AnnotatorRow) -> LeaseRow | None:
    return next((lease for lease in query.leases if lease.annotator_id == annotator.id), None)


def own_label(query: QueryRow, annotator: AnnotatorRow) -> LabelRow | None:
    return next((label for label in query.labels if label.annotator_id == annotator.id), None)


def _locked_query(session: Session, query_id: int) -> QueryRow:
    """The query, its row locked until the transaction ends (BEGIN IMMEDIATE holds all of SQLite already): two
    people's answers to one query then count each other's labels, and the last one marks it labelled."""
    query = session.get(QueryRow, query_id, with_for_update=True)
    if query is None:
        raise NotFound(f"no query {query_id}")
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
    query = _locked_query(session, query_id)
    annotator = get_annotator(session, annotator_name)
    mine = own_label(query, annotator)
    if mine is not None:
        if mine.choice == choice:
            return LabelResult(mine, created=False)
        raise Conflict(f"query {query_id} already has a different answer from {annotator.name!r}")
    lease = own_lease(query, annotator)
    if lease is None:
        raise Conflict(f"query {query_id} is not leased to {annotator.name!r}; ask for the next query first")
    label = LabelRow(
        query_id=query.id,
        annotator_id=annotator.id,
        choice=choice,
        y=canonical_label(choice, query.left_is_x),
        left_is_x=query.left_is_x,
        response_ms=int((now - lease.leased_at).total_seconds() * 1000),
        created_at=now,
    )
    query.leases.remove(lease)
    query.labels.append(label)  # the relationship adds it to the session
    if len(query.labels) >= labels_needed(session, query.experiment_id):
        query.status = "labelled"
    session.flush()
    return LabelResult(label, created=True)


def undo_label(session: Session, query_id: int, annotator_name: str, lease_seconds: float = 300.0) -> QueryRow:
    """Delete one's own label while its batch is still open (the worker has not taken it); the query goes back
    to being leased to them, in the place their label held. The query they were shown after that answer is handed
    back: ``lease_next_query`` returns a held lease first, so with two held it could return the other one and the
    annotator would not see the answer they undid."""
    query = _locked_query(session, query_id)
    if not query.labels:
        raise NotFound(f"query {query_id} has no answer to undo")
    annotator = get_annotator(session, annotator_name)
    mine = own_label(query, annotator)
    if mine is None:
        raise Forbidden(f"query {query_id} was answered by someone else")
    if query.closed:
        raise Conflict(f"the batch of query {query_id} is closed: its labels are in use")
    query.labels.remove(mine)
    session.delete(mine)
    query.status = "pending"
    for lease in session.scalars(_leases_held(query.experiment_id, annotator).where(LeaseRow.query_id != query.id)):
        lease.query.leases.remove(lease)  # delete-orphan: the row goes with it
    return lease_query(query, annotator, lease_seconds)


def release_lease(session: Session, query_id: int, annotator_name: str) -> bool:
    """Give a leased query back at once (the annotator closed the tab) instead of when its lease expires.
    Releasing a query one does not hold changes nothing, so a repeated or late release is harmless."""
    query = _locked_query(session, query_id)
    lease = own_lease(query, get_annotator(session, annotator_name))
    if lease is None:
        return False
    query.leases.remove(lease)
    return True


def skip_query(session: Session, query_id: int, annotator_name: str, now: datetime | None = None) -> bool:
    """Hand a leased query back unanswered and remember that this annotator skipped it, so that ``lease_next_query``
    offers them everything else first; anyone else may take it at once. A skip is not a label: nothing the loop
    or the export reads changes. False for a repeat (the query was skipped by them and is no longer theirs)."""
    now = now or utcnow()
    query = _locked_query(session, query_id)
    annotator = get_annotator(session, annotator_name)
    if own_label(query, annotator) is not None:
        raise Conflict(f"query {query_id} is answered already; undo the answer first")
    skip = session.get(SkipRow, (query.id, annotator.id))
    lease = own_lease(query, annotator)
    if lease is None:
        if skip is not None:
            return False
        raise Conflict(f"query {query_id} is not leased to {annotator.name!r}; ask for the next query first")
    query.leases.remove(lease)
    if skip is None:
        session.add(SkipRow(query_id=query.id, annotator_id=annotator.id, skipped_at=now))
    else:
        skip.skipped_at = now
    session.flush()
    return True
