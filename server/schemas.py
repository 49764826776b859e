"""Request and response bodies of the REST API."""

from __future__ import annotations

from datetime import datetime
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, create_model

from trainer.loop.config import OPTIONS, ExperimentConfig
from trainer.loop.options import RECORDED, RUN, Option

ExperimentAction = Literal["start", "pause", "resume", "stop"]


PYTHON_TYPES: dict[str, object] = {
    "int": int,
    "float": float,
    "bool": bool,
    "str": str,
    "threshold": str | float,
    "targets": dict[str, float],
}

API_OPTIONS = tuple(opt for opt in OPTIONS if opt.group not in (RUN, RECORDED))
"""The settings the REST API and the form offer: all but how a run uses its machine, which the worker decides, and
what dapper records itself."""


def _option_field(opt: Option) -> tuple[object, object]:
    """A request field for an ``ExperimentConfig`` setting. Its range and choices are documented in the schema
    and checked by ``ExperimentConfig.validated``, so that the API refuses a value with the command line's words."""
    extra: dict[str, object] = {}
    if opt.choices:
        extra["examples" if opt.open_choices else "enum"] = list(opt.choices)
    if opt.minimum is not None:
        extra["minimum"] = opt.minimum
    if opt.maximum is not None:
        extra["maximum"] = opt.maximum
    description = opt.help + (f" (null: {opt.none_means})" if opt.nullable else "")
    kind = PYTHON_TYPES[opt.kind]
    annotation = kind | None if opt.nullable else kind
    return annotation, Field(opt.default, description=description, json_schema_extra=extra or None)


class _Create(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field("", max_length=200)
    access_code: str | None = Field(None, max_length=100)
    instructions: str = Field(
        "",
        max_length=5000,
        description="What the annotators read before their first query and on demand; plain text (line breaks kept)",
    )

    def config(self, **resolved: object) -> ExperimentConfig:
        """The validated configuration this request asks for, with ``resolved`` values instead of the given ones
        (a study's threshold); a ValueError naming a bad setting."""
        given = {opt.name: getattr(self, opt.name) for opt in API_OPTIONS}
        return ExperimentConfig(**(given | resolved)).validated()


ExperimentCreate = create_model(
    "ExperimentCreate",
    __base__=_Create,
    __doc__="A new experiment: a name, an optional access code for its annotators, and its settings.",
    **{opt.name: _option_field(opt) for opt in API_OPTIONS},
)


class HealthOut(BaseModel):
    status: str


class ProgressOut(BaseModel):
    """Where the worker is with an experiment: what the dashboard's progress bar and the events stream show."""

    id: int
    status: str
    phase: str
    progress: float
    """Share of the current phase done, 0..1."""
    eta_s: float | None
    iteration: int
    message: str | None


class ExperimentOut(ProgressOut):
    model_config = ConfigDict(from_attributes=True)

    name: str
    task: str
    method: str
    annotator: str
    threshold: float
    preset: str
    seed: int
    max_queries: int
    config: dict
    """Every setting of the run, defaults resolved (``ExperimentConfig``)."""
    instructions: str = ""
    """What the annotators are told, as plain text."""
    created_at: datetime
    updated_at: datetime
    metrics: dict = {}


class AnnotationState(ProgressOut):
    """What an annotator's page shows around the clips; nothing in it tells one side from the other."""

    name: str
    task: str
    status_text: str | None
    """Why nothing can be answered now (paused, stopped, finished), or None."""
    human: bool
    scripted_text: str | None
    available: int
    """Queries free to take now (for the annotator the request names: not those they answered)."""
    answered_total: int
    """Everyone's labels so far."""
    max_queries: int
    max_labels: int
    """The labels the experiment asks for: ``max_queries`` times ``labels_per_query``."""
    instructions: str = ""
    """The researcher's instructions to the annotators, plain text: the page shows them as text, never as HTML."""
    kind: str = "loop"
    """The experiment's kind: what the waiting screen says is being prepared (a policy, or a study's clips)."""


class IterationOut(BaseModel):
    """One finished iteration as the loop logged it (``iterations.jsonl``): the fields every method writes, and
    whatever else its parts logged (fit statistics, multipliers) as further keys."""

    model_config = ConfigDict(extra="allow")

    iteration: int
    policy_id: str | None = None
    queries_before: int | None = None
    queries: int | None = None
    d_pref: float | None = None
    min_d_pref: float | None = None
    discriminable_rate: float | None = None
    features: dict[str, float | None] | None = None
    constraint_satisfaction: float | None = None
    fall_rate: float | None = None
    wall_s: float | None = None


class AnnotatorOut(BaseModel):
    """How one annotator answered in an experiment (``trainer.store.figures``)."""

    model_config = ConfigDict(from_attributes=True)

    name: str
    labels: int
    cant_decide_share: float
    median_response_ms: float | None
    skips: int
    agreement: float | None
    """Share of their labels that match the others' majority on the queries others answered too."""
    checks: int
    """Check queries they answered (queries whose answer is known: ``check_share``)."""
    check_accuracy: float | None
    """Share of those answered on the known side ("can't decide" counts as wrong); None without any."""
    first_label_at: datetime
    last_label_at: datetime


class AnnotatorsOut(BaseModel):
    """How the annotators of an experiment answered, and how much they agree (several labels per query)."""

    model_config = ConfigDict(from_attributes=True)

    krippendorff_alpha: float | None
    queries_with_several_labels: int
    annotators: list[AnnotatorOut]


class UndoOut(BaseModel):
    query_id: int
    undone: bool


class ReleaseOut(BaseModel):
    query_id: int
    released: bool
    """False when the lease had already ended or was someone else's."""


class SkipOut(BaseModel):
    query_id: int
    skipped: bool
    """False for a repeat: this annotator had skipped the query already and no longer held it."""


class ReferenceOut(BaseModel):
    reference_url: str


class PolicyOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    key: str
    kind: str
    iteration: int
    features: dict
    d_pref: float | None
    checkpoint_url: str = ""


class QueryOut(BaseModel):
    id: int
    iteration: int
    status: str
    policy_x: str
    policy_i: str
    episode_x: int
    episode_i: int
    left_is_x: bool
    features_x: dict
    features_i: dict
    y: float | None = None
    """The loop's label once the query has all its labels (several people's aggregated)."""
    choice: str | None = None
    """The button pressed; with several labels, the one they agree on (None when they differ)."""
    annotator: str | None = None
    """Who answered (several: comma-separated, in the order they answered)."""
    labels: int = 0
    known_y: float | None = None
    """A check query's known answer (the side with the smaller d_pref); None for the loop's own queries."""
    clip_x_url: str | None = None
    clip_i_url: str | None = None


class LabelRecord(BaseModel):
    """One label as a dataset row: what was shown (both sides, which one on the left), what was answered, by whom
    and when. The experiment's configuration is at ``GET /api/v1/experiments/{id}``."""

    experiment_id: int
    query_id: int
    iteration: int
    policy_x: str
    episode_x: int
    policy_i: str
    episode_i: int
    left_is_x: bool
    """Whether x (the partner) was the left clip."""
    features_x: dict[str, float | None]
    features_i: dict[str, float | None]
    y: float
    """P(x preferred over i): 1 x, 0 i, 0.5 can't decide."""
    choice: str
    annotator: str
    shown_at: datetime | None
    """When the clips were handed to the annotator for this answer (UTC): their own lease's start."""
    answered_at: datetime
    response_ms: int | None
    known_y: float | None = None
    """The known answer when the query was a check query (``check_share``): the loop never trains on those."""


class NextQuery(BaseModel):
    """A query leased to the annotator who asked. Check queries are served as these too: nothing here, nor in
    the clips' names, tells them from the others."""

    query_id: int
    batch: str
    """An opaque name of the query's batch: the same for the queries of one iteration, and nothing more."""
    left_url: str | None
    right_url: str | None
    reference_url: str | None
    batch_answered: int
    """This annotator's labels in the batch."""
    batch_total: int
    """Those plus the batch's queries left for them (not answered by them, not finished by others, or still being
    rendered): with several labels per query a person answers each query once."""
    answered_total: int
    """Everyone's labels so far."""
    max_queries: int
    max_labels: int
    """The labels the experiment asks for: ``max_queries`` times ``labels_per_query``."""
    lease_expires_at: datetime
    """When this annotator's lease ends unless they ask again or answer."""


class AnnotatorIn(BaseModel):
    """Who sends a request about a query (release, skip): the annotator's name and the experiment's access code."""

    model_config = ConfigDict(extra="forbid")

    annotator: str = Field(min_length=1, max_length=100)
    code: str | None = None


class LabelIn(AnnotatorIn):
    choice: Literal["left", "right", "cant_decide"]


class LabelOut(BaseModel):
    query_id: int
    choice: str
    y: float
    left_is_x: bool
    response_ms: int | None
    created: bool


class StudyFitOut(BaseModel):
    """The logistic curve P(decided | d_disc) fitted to a study's answers (docs/study.md, "What the fit means")."""

    threshold: float | None
    """The d_disc at which half the answers are decided (None: see ``unfitted``)."""
    scale: float | None = None
    interval: list[float] | None = None
    """The threshold's 95 % bootstrap interval (pairs resampled)."""
    wrong_share: float | None = None
    """Among decided answers to pairs above the threshold, the share that chose the policy farther from f*."""
    pairs: int | None = None
    """Pairs with an answer."""
    answers: int
    decided: int


class AnnotatorFitOut(StudyFitOut):
    """One annotator's own fit, or why their answers place none."""

    unfitted: str | None
    """Why this annotator's answers place no curve of their own (all of one kind); None when they do."""


class StudyOut(StudyFitOut):
    """A study experiment's fit to every answer so far, and one per annotator (by name)."""

    annotators: dict[str, AnnotatorFitOut]
    pairs_asked: int
    answers_asked: int
    """The pairs times ``labels_per_query``: the answers the study is done with."""
    figure_url: str
