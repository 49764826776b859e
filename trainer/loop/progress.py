"""The phases a run goes through, as the loop reports them and the platform shows them.

One enum for the loop, the worker, the CLI's progress bar and the database's ``phase`` column, so that no module
matches another's free strings. Values are the words the dashboard and the label page show.
"""

from __future__ import annotations

from collections.abc import Callable
from enum import StrEnum


class Phase(StrEnum):
    SEEDING_ARCHIVE = "seeding archive"
    POLICY_LEARNING = "policy learning"
    EVALUATION = "evaluation"
    QUERY_COLLECTION = "query collection"
    ITERATION_DONE = "iteration done"
    TRAINING_REFERENCE = "training the reference policy"
    RENDERING_CLIPS = "rendering clips"
    WAITING_FOR_LABELS = "waiting for labels"
    FINISHED = "finished"


ProgressFn = Callable[[dict], None]
"""Called with {"phase": Phase, "iteration", "queries", ...} as the run moves on (the CLI's bar, the worker's
ETA and heartbeat)."""
