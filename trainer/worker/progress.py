"""Phase, progress and ETA of the experiment a worker runs, written to its row; the writes double as heartbeat.

Reports go out at most once a second (a new phase at once), so a fast loop does not hold the database's write
lock. Each one reads the status back: a researcher's pause or stop surfaces as ``Interrupted`` in the loop, and so
does the end of a worker's turn (``claims``).
"""

from __future__ import annotations

import time

from trainer.loop.progress import Phase
from trainer.store.db import Database
from trainer.store.models import ExperimentRow, utcnow
from trainer.worker.claims import others_need_a_worker

REPORT_INTERVAL_S = 1.0
TURN_ENDS = (Phase.ITERATION_DONE, Phase.WAITING_FOR_LABELS)
"""Where a worker may hand its experiment over: between iterations, and while it only waits for people."""
TURN = "turn"


class Interrupted(Exception):
    """The experiment was paused or stopped while the loop was working, or another needs the worker more; the
    argument is its status, or ``TURN``."""


def eta_s(elapsed_s: float, done: float) -> float:
    """Seconds left in a phase that has taken ``elapsed_s`` for its share ``done`` (0..1), at the same pace."""
    return elapsed_s / max(done, 1e-6) * (1 - done)


class ProgressReporter:
    """Publishes one experiment's progress and tells the loop to stop when the experiment no longer runs."""

    def __init__(
        self, db: Database, experiment_id: int, worker_id: str | None = None, interval_s: float = REPORT_INTERVAL_S
    ) -> None:
        """With a ``worker_id``, the worker takes turns with others (``TURN_ENDS``); without, it never hands over."""
        self.db = db
        self.experiment_id = experiment_id
        self.worker_id = worker_id
        self.interval_s = interval_s
        self._phase = ""
        self._phase_since = time.monotonic()
        self._last_report = 0.0

    def estimate(self, phase: Phase, step: int | None, steps: int | None) -> tuple[float | None, float | None]:
        """(progress, ETA) of step of steps in ``phase``; no ETA for a phase that has not been reported yet (its
        clock has not started), neither without a step count."""
        if not steps:
            return None, None
        progress = step / steps
        eta = eta_s(time.monotonic() - self._phase_since, progress) if phase == self._phase else None
        return progress, eta

    def report(
        self,
        phase: Phase,
        progress: float | None = None,
        eta: float | None = None,
        iteration: int | None = None,
        force: bool = False,
    ) -> None:
        """Publish progress (None keeps the stored share) and raise ``Interrupted`` if the experiment was paused
        or stopped, or if its turn is over."""
        if phase != self._phase:
            self._phase, self._phase_since = phase, time.monotonic()
            force = True
        if not force and time.monotonic() - self._last_report < self.interval_s:
            return
        self._last_report = time.monotonic()
        with self.db.session() as s:
            row = s.get(ExperimentRow, self.experiment_id)
            row.phase, row.heartbeat_at = phase, utcnow()
            if progress is not None:
                row.progress = progress
            row.eta_s = eta
            if iteration is not None:
                row.iteration = iteration
            status = row.status
        if status != "running":
            raise Interrupted(status)
        if self.worker_id and phase in TURN_ENDS and others_need_a_worker(self.db, self.experiment_id, self.worker_id):
            raise Interrupted(TURN)

    def finished(self) -> None:
        """The run is complete: the last phase, all of it done."""
        with self.db.session() as s:
            row = s.get(ExperimentRow, self.experiment_id)
            row.phase, row.progress, row.eta_s = Phase.FINISHED, 1.0, None
