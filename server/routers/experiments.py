"""Researcher endpoints: experiments, their iterations, policies, queries, export and progress."""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Literal

from fastapi import APIRouter, HTTPException, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse, StreamingResponse
from sqlalchemy import case, func, select
from sqlalchemy.orm import selectinload
from starlette.background import BackgroundTask

from server.deps import DatabaseDep, ExperimentId, PolicyId, Researcher, SessionDep, SettingsDep, get_experiment
from server.live import EVENT_STREAM, event_stream, progress_payload
from server.routers import study
from server.routers.media import media_url
from server.schemas import (
    AnnotatorsOut,
    ExperimentAction,
    ExperimentCreate,
    ExperimentOut,
    IterationOut,
    PolicyOut,
    ProgressOut,
    QueryOut,
    ReferenceOut,
)
from trainer.annotators import aggregate
from trainer.store.figures import annotator_figures
from trainer.store.labels import query_status, with_status
from trainer.store.media import MediaLayout
from trainer.store.models import (
    QUERY_STATUSES,
    AnnotatorRow,
    ClipRow,
    ExperimentRow,
    LabelRow,
    PolicyRow,
    QueryRow,
    experiment_row,
)
from trainer.study.analysis import NoFit
from trainer.study.threshold import resolve_threshold

router = APIRouter(prefix="/api/v1/experiments", tags=["experiments"], dependencies=[Researcher])

TRANSITIONS: dict[str, tuple[tuple[str, ...], str]] = {
    "start": (("created",), "running"),
    "pause": (("running",), "paused"),
    "resume": (("paused", "failed"), "running"),
    "stop": (("created", "running", "paused"), "stopped"),
}


def metrics(session, experiment: ExperimentRow) -> dict:
    count, decided = session.execute(
        select(func.count(LabelRow.id), func.sum(case((LabelRow.y != 0.5, 1), else_=0)))
        .join(QueryRow, QueryRow.id == LabelRow.query_id)
        .where(QueryRow.experiment_id == experiment.id)
    ).one()
    last = experiment.iterations[-1].metrics if experiment.iterations else {}
    return {
        "labels": count,
        "discriminable_rate": decided / count if count else None,
        "pending": session.scalar(
            select(func.count(QueryRow.id)).where(
                QueryRow.experiment_id == experiment.id, QueryRow.status != "labelled"
            )
        ),
        "d_pref": last.get("d_pref"),
        "min_d_pref": last.get("min_d_pref"),
        "iterations": len(experiment.iterations),
    }


def _out(session, experiment: ExperimentRow) -> ExperimentOut:
    out = ExperimentOut.model_validate(experiment)
    out.metrics = metrics(session, experiment)
    return out


@router.post("", status_code=201, response_model=ExperimentOut)
def create_experiment(body: ExperimentCreate, session: SessionDep) -> ExperimentOut:
    """A new experiment; a threshold ``study:ID`` takes that study experiment's fitted threshold (409 while it has
    no fit yet), and the config records it as ``threshold_source``."""
    try:
        threshold, source = resolve_threshold(body.threshold, session=session, folders=False)
        cfg = body.config(threshold=threshold, threshold_source=source)
    except NoFit as err:
        raise HTTPException(409, str(err)) from None
    except ValueError as err:
        raise HTTPException(422, str(err)) from None
    experiment = experiment_row(cfg, name=body.name, access_code=body.access_code, instructions=body.instructions)
    session.add(experiment)
    session.flush()
    return _out(session, experiment)


@router.get("", response_model=list[ExperimentOut])
def list_experiments(session: SessionDep) -> list[ExperimentOut]:
    return [_out(session, e) for e in session.scalars(select(ExperimentRow).order_by(ExperimentRow.id))]


@router.get("/{experiment_id}", response_model=ExperimentOut)
def read_experiment(experiment_id: ExperimentId, session: SessionDep) -> ExperimentOut:
    return _out(session, get_experiment(session, experiment_id))


@router.post("/{experiment_id}/{action}", response_model=ExperimentOut)
def control_experiment(experiment_id: ExperimentId, action: ExperimentAction, session: SessionDep) -> ExperimentOut:
    experiment = get_experiment(session, experiment_id)
    allowed, target = TRANSITIONS[action]
    if experiment.status not in allowed:
        raise HTTPException(409, f"cannot {action} an experiment that is {experiment.status}")
    experiment.status = target
    session.flush()
    return _out(session, experiment)


@router.get("/{experiment_id}/iterations", response_model=list[IterationOut], response_model_exclude_unset=True)
def list_iterations(experiment_id: ExperimentId, session: SessionDep) -> list[dict]:
    return [it.metrics for it in get_experiment(session, experiment_id).iterations]


@router.get("/{experiment_id}/policies", response_model=list[PolicyOut])
def list_policies(experiment_id: ExperimentId, session: SessionDep) -> list[PolicyOut]:
    get_experiment(session, experiment_id)
    rows = session.scalars(select(PolicyRow).where(PolicyRow.experiment_id == experiment_id).order_by(PolicyRow.id))
    out = []
    for p in rows:
        item = PolicyOut.model_validate(p)
        item.checkpoint_url = f"/api/v1/experiments/{experiment_id}/policies/{p.id}/checkpoint"
        out.append(item)
    return out


@router.get(
    "/{experiment_id}/policies/{policy_id}/checkpoint",
    response_class=FileResponse,
    responses={200: {"content": {"application/octet-stream": {}}, "description": "the TorchScript policy"}},
)
def download_checkpoint(experiment_id: ExperimentId, policy_id: PolicyId, session: SessionDep, settings: SettingsDep):
    policy = session.get(PolicyRow, policy_id)
    if policy is None or policy.experiment_id != experiment_id:
        raise HTTPException(404, f"no policy {policy_id} in experiment {experiment_id}")
    path = MediaLayout(settings.media).path(policy.checkpoint)
    if not path.is_file():
        raise HTTPException(404, f"the checkpoint of policy {policy_id} is not on disk")
    return FileResponse(path, media_type="application/octet-stream", filename=f"{policy.key}.pt")


PolicyFormat = Literal["onnx", "torchscript"]
"""What ``trainer.export`` writes: ONNX, or the TorchScript checkpoint as is."""


@router.get(
    "/{experiment_id}/policies/{policy_id}/export",
    response_class=FileResponse,
    responses={
        200: {
            "content": {"application/octet-stream": {}},
            "description": "the policy as ONNX (input `obs`, output `action`, a dynamic batch axis, the policy's "
            "meta as metadata `meta.json`) or as its TorchScript file",
        }
    },
)
def download_policy_export(
    experiment_id: ExperimentId,
    policy_id: PolicyId,
    db: DatabaseDep,
    settings: SettingsDep,
    format: PolicyFormat = "onnx",
):
    """Download a policy for deployment; the export runs outside any database session (torch, a second or so)."""
    from trainer.export import StoredPolicy, export_policy

    with db.session() as s:
        get_experiment(s, experiment_id)
        policy = s.get(PolicyRow, policy_id)
        if policy is None or policy.experiment_id != experiment_id:
            raise HTTPException(404, f"no policy {policy_id} in experiment {experiment_id}")
        stored = StoredPolicy(experiment_id, policy.key, MediaLayout(settings.media).path(policy.checkpoint))
    if not stored.checkpoint.is_file():
        raise HTTPException(404, f"the checkpoint of policy {policy_id} is not on disk")
    if format == "torchscript":
        return FileResponse(stored.checkpoint, media_type="application/octet-stream", filename=stored.filename(format))
    folder = Path(tempfile.mkdtemp(prefix="dapper-export-"))
    try:
        out = export_policy(stored.checkpoint, format, folder / stored.filename(format))
    except ValueError as err:
        shutil.rmtree(folder)
        raise HTTPException(422, f"policy {policy_id} cannot be exported: {err}") from None
    cleanup = BackgroundTask(shutil.rmtree, folder, ignore_errors=True)
    return FileResponse(out, media_type="application/octet-stream", filename=out.name, background=cleanup)


def query_out(
    q: QueryRow, keys: dict[int, str], names: dict[int, str], clips: dict[int, str], aggregation: str
) -> QueryOut:
    choices = {label.choice for label in q.labels}
    return QueryOut(
        id=q.id,
        iteration=q.iteration,
        status=query_status(q),
        policy_x=keys[q.policy_x_id],
        policy_i=keys[q.policy_i_id],
        episode_x=q.episode_x,
        episode_i=q.episode_i,
        left_is_x=q.left_is_x,
        features_x=q.features_x,
        features_i=q.features_i,
        y=aggregate([label.y for label in q.labels], aggregation) if q.status == "labelled" else None,
        choice=choices.pop() if len(choices) == 1 else None,
        annotator=", ".join(names[label.annotator_id] for label in q.labels) or None,
        labels=len(q.labels),
        known_y=q.known_y,
        clip_x_url=media_url(clips[q.clip_x_id]) if q.clip_x_id in clips else None,
        clip_i_url=media_url(clips[q.clip_i_id]) if q.clip_i_id in clips else None,
    )


def _queries(session, experiment_id: int, status: str | None) -> Iterator[QueryOut]:
    keys = dict(
        session.execute(select(PolicyRow.id, PolicyRow.key).where(PolicyRow.experiment_id == experiment_id)).all()
    )
    names = dict(session.execute(select(AnnotatorRow.id, AnnotatorRow.name)).all())
    clips = dict(session.execute(select(ClipRow.id, ClipRow.path).where(ClipRow.experiment_id == experiment_id)).all())
    stmt = (
        select(QueryRow)
        .where(QueryRow.experiment_id == experiment_id)
        .options(selectinload(QueryRow.labels), selectinload(QueryRow.leases))
        .order_by(QueryRow.id)
    )
    if status is not None:
        stmt = stmt.where(with_status(status))
    aggregation = session.get(ExperimentRow, experiment_id).config.get("aggregation", "majority")
    for q in session.scalars(stmt):
        yield query_out(q, keys, names, clips, aggregation)


@router.get("/{experiment_id}/annotators", response_model=AnnotatorsOut)
def list_annotators(experiment_id: ExperimentId, session: SessionDep) -> AnnotatorsOut:
    """Each annotator's answers, "can't decide" share, median response time, skips, agreement with the others
    and accuracy on the check queries, the most answers first; Krippendorff's alpha over the queries with several
    labels."""
    get_experiment(session, experiment_id)
    return AnnotatorsOut.model_validate(annotator_figures(session, experiment_id))


@router.get("/{experiment_id}/queries", response_model=list[QueryOut])
def list_queries(experiment_id: ExperimentId, session: SessionDep, status: str | None = Query(None)) -> list[QueryOut]:
    get_experiment(session, experiment_id)
    if status is not None and status not in QUERY_STATUSES:
        raise HTTPException(422, f"status must be one of: {', '.join(QUERY_STATUSES)}; got {status!r}")
    return list(_queries(session, experiment_id, status))


@router.get("/{experiment_id}/progress", response_model=ProgressOut)
def progress(experiment_id: ExperimentId, session: SessionDep) -> dict:
    return progress_payload(get_experiment(session, experiment_id))


@router.get("/{experiment_id}/events", response_class=StreamingResponse, responses=EVENT_STREAM)
def events(experiment_id: ExperimentId, request: Request, db: DatabaseDep) -> StreamingResponse:
    """Server-sent events: the progress object whenever it changes (checked every second)."""
    with db.session() as s:
        get_experiment(s, experiment_id)
    return event_stream(request, db, experiment_id, lambda _s, e: progress_payload(e))


REFERENCE_LIMIT = 50 * 1024 * 1024


def _check_experiment(db, experiment_id: int) -> None:
    with db.session() as s:
        get_experiment(s, experiment_id)


def _set_reference(session, experiment_id: int, path: str, policy_id: int | None) -> ReferenceOut:
    for old in session.scalars(
        select(ClipRow).where(ClipRow.experiment_id == experiment_id, ClipRow.kind == "reference")
    ):
        session.delete(old)
    session.add(ClipRow(experiment_id=experiment_id, policy_id=policy_id, kind="reference", path=path))
    return ReferenceOut(reference_url=media_url(path))


@router.put(
    "/{experiment_id}/reference",
    openapi_extra={
        "requestBody": {"content": {"video/webm": {"schema": {"type": "string", "format": "binary"}}}, "required": True}
    },
)
async def upload_reference(
    experiment_id: ExperimentId, request: Request, db: DatabaseDep, settings: SettingsDep
) -> ReferenceOut:
    """Upload the reference clip shown above the candidates (a WebM file as the request body)."""
    await run_in_threadpool(_check_experiment, db, experiment_id)  # never the DB lock on the event loop
    if request.headers.get("content-type", "").split(";")[0].strip() != "video/webm":
        raise HTTPException(415, "send the clip as the body with Content-Type: video/webm")
    body = await request.body()
    if not body.startswith(b"\x1a\x45\xdf\xa3") or len(body) > REFERENCE_LIMIT:
        raise HTTPException(422, "the body is not a WebM file (or is larger than 50 MB)")
    files = MediaLayout(settings.media).experiment(experiment_id)
    target = files.reference_upload
    relative = files.relative(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_bytes(body)

    def store() -> ReferenceOut:
        with db.session() as s:
            return _set_reference(s, experiment_id, relative, None)

    return await run_in_threadpool(store)


@router.post("/{experiment_id}/reference/{policy_id}")
def pick_reference(experiment_id: ExperimentId, policy_id: PolicyId, session: SessionDep) -> ReferenceOut:
    """Use an archived policy as the reference: one of its clips that the worker has rendered."""
    get_experiment(session, experiment_id)
    policy = session.get(PolicyRow, policy_id)
    if policy is None or policy.experiment_id != experiment_id:
        raise HTTPException(404, f"no policy {policy_id} in experiment {experiment_id}")
    clip = session.scalar(select(ClipRow).where(ClipRow.policy_id == policy_id, ClipRow.kind == "candidate").limit(1))
    if clip is None:
        raise HTTPException(409, f"policy {policy.key} has no rendered clip yet; pick one that was in a query")
    return _set_reference(session, experiment_id, clip.path, policy_id)


router.include_router(study.router)
