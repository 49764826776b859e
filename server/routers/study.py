"""A study experiment's report from its stored labels: the fit to every answer and to each annotator's, and its
figure (``trainer.study.stored``). Mounted under the experiments router, behind the researcher's token."""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter, HTTPException
from fastapi.responses import FileResponse

from server.deps import DatabaseDep, ExperimentId, SettingsDep, get_experiment
from server.schemas import StudyOut
from trainer.store.db import Database
from trainer.store.media import MediaLayout
from trainer.store.settings import Settings
from trainer.study.stored import study_report

router = APIRouter()


def _report(db: Database, settings: Settings, experiment_id: int) -> tuple[dict, Path]:
    """The report, fitted outside any database transaction (a fit takes seconds; the write lock must not wait)."""
    with db.session() as s:
        get_experiment(s, experiment_id)
    try:
        return study_report(db, MediaLayout(settings.media).experiment(experiment_id))
    except ValueError as err:  # not a study, or too few answers to fit yet
        raise HTTPException(409, str(err)) from None


@router.get("/{experiment_id}/study", response_model=StudyOut)
def read_study(experiment_id: ExperimentId, db: DatabaseDep, settings: SettingsDep) -> dict:
    """The study's threshold, its interval, the wrong share and the counts, overall and per annotator; 409 while
    too few answers are in to fit (none, or all of one kind)."""
    report, _ = _report(db, settings, experiment_id)
    return report | {"figure_url": f"/api/v1/experiments/{experiment_id}/study.png"}


@router.get(
    "/{experiment_id}/study.png",
    response_class=FileResponse,
    responses={200: {"content": {"image/png": {}}, "description": "the decided and wrong shares against d_disc"}},
)
def study_figure(experiment_id: ExperimentId, db: DatabaseDep, settings: SettingsDep) -> FileResponse:
    """The study's figure (docs/study.md): the decided share per d_disc bin with the fitted curve, its band and
    the threshold, and the wrong share; 409 while too few answers are in to fit."""
    _, figure = _report(db, settings, experiment_id)
    return FileResponse(figure, media_type="image/png")
