"""Copies what the loop has produced into the database: each finished iteration's metrics and the archive's
policies with their features, so that the API can list them while the run goes on.

The loop's run directory stays the source of truth; mirroring again is harmless (iterations are added once,
policy rows are brought up to date), so the worker can call it whenever the loop reaches a new stage.
"""

from __future__ import annotations

from typing import Protocol

from sqlalchemy import select

from trainer.preference.archive import PolicyArchive
from trainer.store.db import Database
from trainer.store.media import ExperimentMedia
from trainer.store.models import IterationRow, PolicyRow


class LoopOutput(Protocol):
    """What the mirror reads of a loop run."""

    @property
    def iterations(self) -> list[dict]:
        """One line per finished iteration, as in ``iterations.jsonl``."""

    @property
    def archive(self) -> PolicyArchive: ...


def mirror_run(db: Database, files: ExperimentMedia, run: LoopOutput) -> None:
    """Add the iterations not stored yet and store every archived policy, checkpoint path included."""
    experiment_id = files.experiment_id
    with db.session() as s:
        have = set(s.scalars(select(IterationRow.index).where(IterationRow.experiment_id == experiment_id)))
        for line in run.iterations:
            if line["iteration"] not in have:
                s.add(IterationRow(experiment_id=experiment_id, index=line["iteration"], metrics=line))
        rows = {p.key: p for p in s.scalars(select(PolicyRow).where(PolicyRow.experiment_id == experiment_id))}
        for key, entry in run.archive.entries.items():
            row = rows.get(key) or PolicyRow(experiment_id=experiment_id, key=key)
            row.kind, row.iteration = entry.kind, entry.iteration
            row.features, row.d_pref = entry.features, entry.d_pref
            row.checkpoint = files.relative(files.checkpoint(key))
            s.add(row)
