"""HTML pages. They carry no experiment data themselves: the scripts fetch it from the REST API, with the
researcher's token (kept in the browser) for the dashboard, with only a name for the labeling page."""

from __future__ import annotations

from dataclasses import asdict

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse, RedirectResponse
from fastapi.templating import Jinja2Templates

from labeling_ui import TEMPLATES
from server.deps import ExperimentId, SessionDep
from server.schemas import API_OPTIONS
from trainer.annotators.simulated import THRESHOLDS
from trainer.features.tasks import FEATURES, TASKS
from trainer.loop.config import ExperimentConfig
from trainer.store.models import ExperimentRow

router = APIRouter(include_in_schema=False)
templates = Jinja2Templates(directory=TEMPLATES)


def catalogue() -> dict:
    """Tasks, features and the choices of the experiment form, for the scripts to draw feature planes with."""
    return {
        "features": {f.name: asdict(f) for f in FEATURES},
        "tasks": {name: task.targets for name, task in TASKS.items()},
        "convergence": ExperimentConfig.convergence,
    }


@router.get("/")
def root() -> RedirectResponse:
    return RedirectResponse("/experiments")


@router.get("/label/{experiment_id}", response_class=HTMLResponse)
def label_page(request: Request, experiment_id: ExperimentId, session: SessionDep) -> HTMLResponse:
    if session.get(ExperimentRow, experiment_id) is None:
        return templates.TemplateResponse(
            request,
            "message.html",
            {"title": "Unknown experiment", "text": f"There is no experiment {experiment_id}. Check the link."},
            status_code=404,
        )
    return templates.TemplateResponse(request, "label.html", {"experiment_id": experiment_id})


@router.get("/experiments", response_class=HTMLResponse)
def experiments_page(request: Request) -> HTMLResponse:
    return templates.TemplateResponse(request, "experiments.html", {})


@router.get("/experiments/new", response_class=HTMLResponse)
def new_experiment_page(request: Request) -> HTMLResponse:
    return templates.TemplateResponse(
        request,
        "new_experiment.html",
        {"options": API_OPTIONS, "thresholds": THRESHOLDS},
    )


@router.get("/experiments/{experiment_id}", response_class=HTMLResponse)
def dashboard_page(request: Request, experiment_id: ExperimentId) -> HTMLResponse:
    return templates.TemplateResponse(
        request, "dashboard.html", {"experiment_id": experiment_id, "catalogue": catalogue()}
    )
