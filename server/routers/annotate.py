"""Annotator endpoints: the next query (leased), an answer, undo, a skip. They need a name, and the experiment's access
code when it has one; never the researcher's token."""

from __future__ import annotations

from datetime import datetime
from functools import partial
from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, Request, Response
from fastapi.responses import StreamingResponse
from sqlalchemy import func, select

from server.deps import DatabaseDep, ExperimentId, QueryId, SessionDep, SettingsDep, get_experiment
from server.live import EVENT_STREAM, event_stream, progress_payload
from server.routers.media import media_url
from server.schemas import (
    AnnotationState,
    AnnotatorIn,
    LabelIn,
    LabelOut,
    NextQuery,
    ReleaseOut,
    SkipOut,
    UndoOut,
)
from trainer.store.labels import (
    free_to_lease,
    get_annotator,
    labels_needed,
    lease_next_query,
    own_lease,
    release_lease,
    skip_query,
    submit_label,
    undo_label,
)
from trainer.store.media import MediaLayout
from trainer.store.models import AnnotatorRow, ClipRow, ExperimentRow, LabelRow, QueryRow, utcnow

router = APIRouter(prefix="/api/v1", tags=["annotation"])

UNAVAILABLE = {
    "created": "the experiment has not started yet",
    "paused": "the experiment is paused",
    "stopped": "the experiment was stopped",
    "finished": "the experiment is finished: thank you",
    "failed": "the experiment stopped with an error",
}


def scripted_text(experiment: ExperimentRow) -> str:
    return f"this experiment is answered by the scripted {experiment.annotator!r} annotator, not by people"


def visible_experiment(session, experiment_id: int, code: str | None) -> ExperimentRow:
    """The experiment, if this annotator may see it: its access code, when it has one, must match."""
    experiment = get_experiment(session, experiment_id)
    if experiment.access_code and code != experiment.access_code:
        raise HTTPException(403, "this experiment needs its access code")
    return experiment


def open_experiment(session, experiment_id: int, code: str | None) -> ExperimentRow:
    experiment = visible_experiment(session, experiment_id, code)
    if experiment.annotator != "human":
        raise HTTPException(409, scripted_text(experiment))
    if experiment.status != "running":
        raise HTTPException(409, UNAVAILABLE[experiment.status])
    return experiment


def _clip_url(session, clip_id: int | None) -> str | None:
    clip = session.get(ClipRow, clip_id) if clip_id else None
    return media_url(clip.path) if clip else None


def reference_url(session, experiment_id: int) -> str | None:
    clip = session.scalar(select(ClipRow).where(ClipRow.experiment_id == experiment_id, ClipRow.kind == "reference"))
    return media_url(clip.path) if clip else None


def answered(session, experiment_id: int) -> int:
    """Labels of the experiment, everyone's."""
    return session.scalar(
        select(func.count(LabelRow.id))
        .join(QueryRow, QueryRow.id == LabelRow.query_id)
        .where(QueryRow.experiment_id == experiment_id)
    )


def _answered_by(annotator_id: int):
    """Whether this annotator has labelled the query (of the enclosing statement)."""
    return select(LabelRow.id).where(LabelRow.query_id == QueryRow.id, LabelRow.annotator_id == annotator_id).exists()


def max_labels(experiment: ExperimentRow) -> int:
    """The labels the experiment asks for: ``max_queries`` queries of ``labels_per_query`` labels each."""
    return experiment.max_queries * int(experiment.config.get("labels_per_query", 1))


def batch_progress(session, experiment: ExperimentRow, annotator: AnnotatorRow, iteration: int) -> tuple[int, int]:
    """(this annotator's labels in the batch, those plus what is left for them): with several labels per query a
    person answers each query once, and not those that others have finished. Queries still being rendered count
    as planned (the worker inserts a batch's queries as their clips are ready)."""
    queries = select(func.count(QueryRow.id)).where(QueryRow.experiment_id == experiment.id)
    batch = queries.where(QueryRow.iteration == iteration)
    given = session.scalar(batch.where(_answered_by(annotator.id)))
    open_to_them = session.scalar(batch.where(~_answered_by(annotator.id), QueryRow.status != "labelled"))
    in_batch = session.scalar(batch)
    earlier = session.scalar(queries.where(QueryRow.iteration < iteration))
    size = "seed_queries" if iteration == 0 else "queries_per_iteration"  # iteration 0: between seeds
    planned = min(experiment.config.get(size, in_batch), experiment.max_queries - earlier)
    return given, given + open_to_them + max(0, planned - in_batch)


@router.get(
    "/experiments/{experiment_id}/queries/next",
    response_model=NextQuery,
    responses={204: {"description": "nothing is waiting for an answer now"}},
)
def next_query(
    experiment_id: ExperimentId,
    session: SessionDep,
    settings: SettingsDep,
    annotator: str = Query(min_length=1, max_length=100),
    code: str | None = None,
):
    experiment = open_experiment(session, experiment_id, code)
    query = lease_next_query(session, experiment_id, annotator, settings.lease_seconds)
    if query is None:
        if experiment.status == "running":  # someone waits for the worker: the workers serve this one first
            experiment.annotator_waiting_at = utcnow()
        return Response(status_code=204)
    person = get_annotator(session, annotator)
    mine, theirs = batch_progress(session, experiment, person, query.iteration)
    x_url, i_url = _clip_url(session, query.clip_x_id), _clip_url(session, query.clip_i_id)
    return NextQuery(
        query_id=query.id,
        batch=MediaLayout(settings.media).experiment(experiment_id).batch(query.iteration),
        left_url=x_url if query.left_is_x else i_url,
        right_url=i_url if query.left_is_x else x_url,
        reference_url=reference_url(session, experiment_id),
        batch_answered=mine,
        batch_total=theirs,
        answered_total=answered(session, experiment_id),
        max_queries=experiment.max_queries,
        max_labels=max_labels(experiment),
        lease_expires_at=own_lease(query, person).expires_at,
    )


def _query_experiment(session, query_id: int, code: str | None) -> QueryRow:
    query = session.get(QueryRow, query_id)
    if query is None:
        raise HTTPException(404, f"no query {query_id}")
    open_experiment(session, query.experiment_id, code)
    return query


@router.post("/queries/{query_id}/label", response_model=LabelOut, status_code=201)
def label(query_id: QueryId, body: LabelIn, session: SessionDep, response: Response) -> LabelOut:
    _query_experiment(session, query_id, body.code)
    result = submit_label(session, query_id, body.annotator, body.choice)
    if not result.created:
        response.status_code = 200
    lab = result.label
    return LabelOut(
        query_id=query_id,
        choice=lab.choice,
        y=lab.y,
        left_is_x=lab.left_is_x,
        response_ms=lab.response_ms,
        created=result.created,
    )


@router.delete("/queries/{query_id}/label")
def undo(
    query_id: QueryId,
    session: SessionDep,
    settings: SettingsDep,
    annotator: str = Query(min_length=1, max_length=100),
    code: str | None = None,
) -> UndoOut:
    _query_experiment(session, query_id, code)
    undo_label(session, query_id, annotator, settings.lease_seconds)
    return UndoOut(query_id=query_id, undone=True)


@router.post("/queries/{query_id}/release")
def release(query_id: QueryId, body: AnnotatorIn, session: SessionDep) -> ReleaseOut:
    """Hand a leased query back now; the label page sends this when its tab is closed or left."""
    query = session.get(QueryRow, query_id)
    if query is None:
        raise HTTPException(404, f"no query {query_id}")
    visible_experiment(session, query.experiment_id, body.code)
    released = release_lease(session, query_id, body.annotator)
    return ReleaseOut(query_id=query_id, released=released)


@router.post("/queries/{query_id}/skip")
def skip(query_id: QueryId, body: AnnotatorIn, session: SessionDep) -> SkipOut:
    """Hand the query back without answering it (unlike *Can't decide*, which is an answer). The same annotator
    gets every other free query first and this one again only when nothing else is left; anyone else may take it
    at once. The loop and the export never see a skip."""
    _query_experiment(session, query_id, body.code)
    return SkipOut(query_id=query_id, skipped=skip_query(session, query_id, body.annotator))


def annotation_state(
    session, experiment: ExperimentRow, annotator: str | None = None, now: datetime | None = None
) -> dict:
    """What an annotator's page shows around the clips: the trainer's phase and ETA while nothing is waiting,
    why nothing can be answered, and how many queries are free to take (for ``annotator``, when named: not those
    they answered, which others may still need)."""
    now = now or utcnow()
    free = select(func.count(QueryRow.id)).where(
        QueryRow.experiment_id == experiment.id, free_to_lease(labels_needed(session, experiment.id), now)
    )
    person = (
        session.scalar(select(AnnotatorRow.id).where(AnnotatorRow.name == annotator.strip())) if annotator else None
    )
    if person is not None:
        free = free.where(~_answered_by(person))
    return {
        **progress_payload(experiment),
        "name": experiment.name,
        "task": experiment.task,
        "status_text": UNAVAILABLE.get(experiment.status),
        "human": experiment.annotator == "human",
        "scripted_text": None if experiment.annotator == "human" else scripted_text(experiment),
        "available": session.scalar(free),
        "answered_total": answered(session, experiment.id),
        "max_queries": experiment.max_queries,
        "max_labels": max_labels(experiment),
        "instructions": experiment.instructions or "",
        "kind": experiment.config.get("kind", "loop"),
    }


AnnotatorName = Annotated[
    str | None, Query(max_length=100, description="the annotator whose page asks: what is free counts for them")
]


@router.get("/experiments/{experiment_id}/annotation", response_model=AnnotationState)
def annotation(
    experiment_id: ExperimentId, session: SessionDep, code: str | None = None, annotator: AnnotatorName = None
) -> dict:
    """The state an annotator's page needs; answers in every experiment status, unlike queries/next."""
    return annotation_state(session, visible_experiment(session, experiment_id, code), annotator)


@router.get(
    "/experiments/{experiment_id}/annotation/events",
    response_class=StreamingResponse,
    responses=EVENT_STREAM,
)
def annotation_events(
    experiment_id: ExperimentId,
    request: Request,
    db: DatabaseDep,
    code: str | None = None,
    annotator: AnnotatorName = None,
) -> StreamingResponse:
    """Server-sent events of the annotation state whenever it changes: the waiting screen's live feed."""
    with db.session() as s:
        visible_experiment(s, experiment_id, code)
    return event_stream(request, db, experiment_id, partial(annotation_state, annotator=annotator))
