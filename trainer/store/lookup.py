"""An experiment's policy by the ids the REST API lists, for the command-line tools that open the database
themselves (``dapper view``, ``dapper export``, ``dapper study report ID``); their bad ids are ValueErrors that
list what exists."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import select

from trainer.store.db import Database
from trainer.store.media import MediaLayout
from trainer.store.models import ExperimentRow, PolicyRow
from trainer.store.settings import Settings


@dataclass(frozen=True)
class PolicyRecord:
    """What the database says of one policy, with its checkpoint's path in the media folder (maybe absent)."""

    experiment_id: int
    experiment_name: str
    key: str
    kind: str
    iteration: int
    features: dict
    d_pref: float | None
    checkpoint: Path


def existing_database(settings: Settings) -> Database:
    """The database of ``settings``, for a command that reads what is there; a ValueError for a SQLite file that
    does not exist (opening it would create and migrate an empty one where the user mistyped the folder)."""
    if settings.url.startswith("sqlite:///") and not Path(settings.url.removeprefix("sqlite:///")).exists():
        raise ValueError(f"no database at {settings.url} (set DAPPER_DATA_DIR or DAPPER_DATABASE_URL)")
    return Database(settings.url)


def find_policy(settings: Settings, experiment_id: int, policy_id: int) -> PolicyRecord:
    """The policy ``policy_id`` of experiment ``experiment_id``; a ValueError for a missing database, an unknown
    experiment or a policy that is not the experiment's (listing its policies)."""
    db = existing_database(settings)
    try:
        with db.session() as s:
            experiment = s.get(ExperimentRow, experiment_id)
            if experiment is None:
                raise ValueError(f"no experiment {experiment_id} in the database")
            row = s.get(PolicyRow, policy_id)
            if row is None or row.experiment_id != experiment_id:
                known = s.execute(
                    select(PolicyRow.id, PolicyRow.key)
                    .where(PolicyRow.experiment_id == experiment_id)
                    .order_by(PolicyRow.id)
                ).all()
                listing = ", ".join(f"{i} ({k})" for i, k in known) or "none yet"
                raise ValueError(f"experiment {experiment_id} has no policy {policy_id}; its policies: {listing}")
            return PolicyRecord(
                experiment_id,
                experiment.name,
                row.key,
                row.kind,
                row.iteration,
                dict(row.features or {}),
                row.d_pref,
                MediaLayout(settings.media).path(row.checkpoint),
            )
    finally:
        db.dispose()
