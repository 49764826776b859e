"""The database schema (SQLAlchemy 2 typed models). Worker and server meet here and in the media folder.

Structured values that are read whole and never queried by field (configs, metrics, features) are JSON
columns; everything the API filters or joins on is a real column. Every model is a ``...Row``, so that none
shares a name with the loop's concepts (its ``Experiment``, the ``Annotator`` protocol, ``Query``).
"""

from __future__ import annotations

from datetime import UTC, datetime

from sqlalchemy import JSON, Boolean, DateTime, Dialect, Float, ForeignKey, Integer, String, Text, UniqueConstraint
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship
from sqlalchemy.types import TypeDecorator


def utcnow() -> datetime:
    return datetime.now(UTC)


class UTCDateTime(TypeDecorator):
    """A timestamp stored in UTC and read back in UTC with its zone on every database: SQLite keeps no zone, so
    its rows came back naive and the API printed them without their ``Z``."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is not None and value.tzinfo is None:
            raise ValueError(f"a naive timestamp {value} would be stored without its zone; use utcnow()")
        return None if value is None else value.astimezone(UTC)

    def process_result_value(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


class Base(DeclarativeBase):
    pass


EXPERIMENT_STATUSES = ("created", "running", "paused", "stopped", "finished", "failed")
QUERY_STATUSES = ("pending", "leased", "labelled")


class ExperimentRow(Base):
    __tablename__ = "experiments"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200), default="")
    task: Mapped[str] = mapped_column(String(40))
    method: Mapped[str] = mapped_column(String(40))
    annotator: Mapped[str] = mapped_column(String(40))
    """human, simulated, noisy or overconfident."""
    threshold: Mapped[float] = mapped_column(Float)
    preset: Mapped[str] = mapped_column(String(40))
    seed: Mapped[int] = mapped_column(Integer)
    max_queries: Mapped[int] = mapped_column(Integer)
    config: Mapped[dict] = mapped_column(JSON)
    """The full ``ExperimentConfig`` the worker runs."""
    access_code: Mapped[str | None] = mapped_column(String(100), nullable=True)
    instructions: Mapped[str] = mapped_column(Text, default="", server_default="")
    """What the researcher tells the annotators, as plain text: their page shows it before the first query."""
    status: Mapped[str] = mapped_column(String(20), default="created", index=True)
    phase: Mapped[str] = mapped_column(String(40), default="")
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    """Share of the current phase done, 0..1."""
    eta_s: Mapped[float | None] = mapped_column(Float, nullable=True)
    iteration: Mapped[int] = mapped_column(Integer, default=0)
    message: Mapped[str | None] = mapped_column(String(2000), nullable=True)
    worker: Mapped[str | None] = mapped_column(String(200), nullable=True)
    """Id of the worker process that holds the experiment; None when no worker does."""
    heartbeat_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), nullable=True)
    served_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), nullable=True)
    """When a worker last took the experiment up: workers take turns, the longest unserved first."""
    annotator_waiting_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), nullable=True)
    """When an annotator on its label page last found nothing to answer: such an experiment is served first."""
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow, onupdate=utcnow)

    iterations: Mapped[list[IterationRow]] = relationship(back_populates="experiment", order_by="IterationRow.index")


class IterationRow(Base):
    __tablename__ = "iterations"
    __table_args__ = (UniqueConstraint("experiment_id", "index"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    experiment_id: Mapped[int] = mapped_column(ForeignKey("experiments.id", ondelete="CASCADE"), index=True)
    index: Mapped[int] = mapped_column(Integer)
    metrics: Mapped[dict] = mapped_column(JSON)
    """The iteration's line of ``iterations.jsonl``."""
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)

    experiment: Mapped[ExperimentRow] = relationship(back_populates="iterations")


class PolicyRow(Base):
    __tablename__ = "policies"
    __table_args__ = (UniqueConstraint("experiment_id", "key"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    experiment_id: Mapped[int] = mapped_column(ForeignKey("experiments.id", ondelete="CASCADE"), index=True)
    key: Mapped[str] = mapped_column(String(40))
    """The archive's policy id: ``it-0003``, ``seed-07``, ``reference``."""
    kind: Mapped[str] = mapped_column(String(20))
    iteration: Mapped[int] = mapped_column(Integer)
    checkpoint: Mapped[str] = mapped_column(String(500))
    """Path relative to the media folder."""
    features: Mapped[dict] = mapped_column(JSON)
    d_pref: Mapped[float | None] = mapped_column(Float, nullable=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)


class ClipRow(Base):
    __tablename__ = "clips"

    id: Mapped[int] = mapped_column(primary_key=True)
    experiment_id: Mapped[int] = mapped_column(ForeignKey("experiments.id", ondelete="CASCADE"), index=True)
    policy_id: Mapped[int | None] = mapped_column(ForeignKey("policies.id"), nullable=True)
    episode: Mapped[int | None] = mapped_column(Integer, nullable=True)
    kind: Mapped[str] = mapped_column(String(20), default="candidate")
    """candidate, or reference (one per experiment)."""
    path: Mapped[str] = mapped_column(String(500))
    """Relative to the media folder."""
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)


class AnnotatorRow(Base):
    __tablename__ = "annotators"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(100), unique=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)


class QueryRow(Base):
    __tablename__ = "queries"

    id: Mapped[int] = mapped_column(primary_key=True)
    experiment_id: Mapped[int] = mapped_column(ForeignKey("experiments.id", ondelete="CASCADE"), index=True)
    iteration: Mapped[int] = mapped_column(Integer, index=True)
    loop_query_id: Mapped[int] = mapped_column(Integer)
    """The loop's ``Query.query_id`` (its position in ``queries.jsonl``)."""
    policy_x_id: Mapped[int] = mapped_column(ForeignKey("policies.id"))
    episode_x: Mapped[int] = mapped_column(Integer)
    policy_i_id: Mapped[int] = mapped_column(ForeignKey("policies.id"))
    episode_i: Mapped[int] = mapped_column(Integer)
    clip_x_id: Mapped[int | None] = mapped_column(ForeignKey("clips.id"), nullable=True)
    clip_i_id: Mapped[int | None] = mapped_column(ForeignKey("clips.id"), nullable=True)
    left_is_x: Mapped[bool] = mapped_column(Boolean)
    """Which side the annotator sees x on, drawn once per query."""
    features_x: Mapped[dict] = mapped_column(JSON)
    features_i: Mapped[dict] = mapped_column(JSON)
    status: Mapped[str] = mapped_column(String(20), default="pending", index=True)
    """pending until the query has its experiment's ``labels_per_query`` labels, then labelled. Whether someone
    holds it now is its leases' to say (``trainer.store.labels.query_status``), not a third value here."""
    closed: Mapped[bool] = mapped_column(Boolean, default=False)
    """Set when the worker has taken the batch's labels; from then on they cannot be undone."""
    known_y: Mapped[float | None] = mapped_column(Float, nullable=True)
    """A check query's known answer (y of the side with the smaller d_pref); None for the loop's own queries.
    Researchers see it; nothing an annotator is sent does."""
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)

    labels: Mapped[list[LabelRow]] = relationship(back_populates="query", order_by="LabelRow.id")
    """One per annotator who answered; the query is labelled when it has its experiment's ``labels_per_query``."""
    leases: Mapped[list[LeaseRow]] = relationship(
        back_populates="query", order_by="LeaseRow.leased_at", cascade="all, delete-orphan"
    )
    """One per annotator who holds the query now: as many as it still needs labels (``trainer.store.labels``)."""


class LabelRow(Base):
    __tablename__ = "labels"
    __table_args__ = (UniqueConstraint("query_id", "annotator_id", name="uq_labels_query_annotator"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    query_id: Mapped[int] = mapped_column(ForeignKey("queries.id", ondelete="CASCADE"), index=True)
    annotator_id: Mapped[int] = mapped_column(ForeignKey("annotators.id"))
    choice: Mapped[str] = mapped_column(String(20))
    """What was pressed: left, right or cant_decide."""
    y: Mapped[float] = mapped_column(Float)
    """Canonical label: P(pi_x preferred over pi_i), from the choice and the query's side mapping."""
    left_is_x: Mapped[bool] = mapped_column(Boolean)
    response_ms: Mapped[int | None] = mapped_column(Integer, nullable=True)
    """From the lease (the clips being served) to the answer."""
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)

    query: Mapped[QueryRow] = relationship(back_populates="labels")


class LeaseRow(Base):
    """The clips of a query were served to this annotator at ``leased_at``; their place among the query's missing
    labels is theirs until ``expires_at``, and after that until someone else needs it. Unique per (query,
    annotator): a person holds a query once, and never one they answered."""

    __tablename__ = "leases"

    query_id: Mapped[int] = mapped_column(ForeignKey("queries.id", ondelete="CASCADE"), primary_key=True)
    annotator_id: Mapped[int] = mapped_column(ForeignKey("annotators.id"), primary_key=True, index=True)
    leased_at: Mapped[datetime] = mapped_column(UTCDateTime())
    """When the clips were served: the answer's response time counts from here."""
    expires_at: Mapped[datetime] = mapped_column(UTCDateTime())

    query: Mapped[QueryRow] = relationship(back_populates="leases")


class SkipRow(Base):
    """An annotator handed this query back unanswered. ``queries/next`` offers it to them again only when nothing
    else is free; anyone else may take it at once. Not a label: the loop and the export never see it."""

    __tablename__ = "skips"

    query_id: Mapped[int] = mapped_column(ForeignKey("queries.id", ondelete="CASCADE"), primary_key=True)
    annotator_id: Mapped[int] = mapped_column(ForeignKey("annotators.id"), primary_key=True, index=True)
    skipped_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
    """The latest skip: of several skipped queries, the one skipped longest ago comes back first."""


def experiment_row(cfg, **fields: object) -> ExperimentRow:
    """The row of a validated ``ExperimentConfig`` (kept whole as JSON), plus name, status or access code."""
    return ExperimentRow(
        task=cfg.task,
        method=cfg.method,
        annotator=cfg.annotator,
        threshold=cfg.threshold,
        preset=cfg.preset,
        seed=cfg.seed,
        max_queries=cfg.max_queries,
        config=cfg.to_dict(),
        **fields,
    )
