"""The worker process: claims running experiments one at a time and runs the loop of each against the database (a
study experiment's grid and queries instead, ``study``), taking turns with the others (``claims``)."""

from __future__ import annotations

import os
import socket
import time
import traceback
from dataclasses import replace

from trainer.loop.config import ExperimentConfig
from trainer.loop.experiment import Experiment
from trainer.loop.progress import Phase, ProgressFn
from trainer.store.db import Database
from trainer.store.media import ExperimentMedia, MediaLayout
from trainer.store.models import ExperimentRow
from trainer.store.settings import Settings
from trainer.worker.annotator import PlatformAnnotator
from trainer.worker.claims import Heartbeat, claim, release
from trainer.worker.mirror import LoopOutput, mirror_run
from trainer.worker.progress import Interrupted, ProgressReporter
from trainer.worker.reference import ensure_reference
from trainer.worker.study import run_study

MIRRORED_AT = (Phase.QUERY_COLLECTION, Phase.ITERATION_DONE)
"""Phases before which the loop's output is copied to the database: policies reach it with their features
before their clips are shown, and each iteration as soon as it is done."""


def loop_progress(db: Database, files: ExperimentMedia, loop: LoopOutput, reporter: ProgressReporter) -> ProgressFn:
    """The loop's progress callback: mirror its output where it has grown, then publish phase and ETA."""

    def on_event(event: dict) -> None:
        phase = Phase(event["phase"])
        progress, eta = reporter.estimate(phase, event.get("step"), event.get("steps"))
        if phase in MIRRORED_AT:
            mirror_run(db, files, loop)
        reporter.report(phase, progress, eta, event.get("iteration"), force=phase is Phase.ITERATION_DONE)

    return on_event


class Worker:
    """One worker process on the database and media folder of ``settings``."""

    def __init__(self, settings: Settings | None = None, worker_id: str | None = None) -> None:
        self.settings = settings or Settings()
        self.db = Database(self.settings.url)
        self.layout = MediaLayout(self.settings.media.resolve())
        self.id = worker_id or os.environ.get("DAPPER_WORKER_ID") or f"{socket.gethostname()}:{self.layout.root}"
        """Stable per host and media folder, so a restarted worker takes its own experiments back at once."""

    def claim(self) -> int | None:
        return claim(self.db, self.id)

    def run_experiment(self, experiment_id: int) -> str:
        """Work on one claimed experiment until it finishes, is paused or stopped, fails or its turn ends; returns
        its status, or ``TURN``."""
        files = self.layout.experiment(experiment_id)
        reporter = ProgressReporter(self.db, experiment_id, self.id)
        with self.db.session() as s:
            cfg = ExperimentConfig(**s.get(ExperimentRow, experiment_id).config)
        if self.settings.worker_threads is not None:
            cfg = replace(cfg, nthread=self.settings.worker_threads)
        with Heartbeat(self.db, experiment_id, self.id):
            try:
                if cfg.kind == "study":
                    run_study(self.db, files, cfg, reporter)
                else:
                    self.run_loop(files, cfg, reporter)
            except Interrupted as why:
                release(self.db, experiment_id, self.id)
                return str(why)
            except Exception as err:  # the experiment fails, the worker goes on with the next one
                traceback.print_exc()
                release(self.db, experiment_id, self.id, "failed", f"{type(err).__name__}: {err}")
                return "failed"
        reporter.finished()
        release(self.db, experiment_id, self.id, "finished")
        return "finished"

    def run_loop(self, files: ExperimentMedia, cfg: ExperimentConfig, reporter: ProgressReporter) -> None:
        """The DAPPER loop of the experiment, against the database, until it ends."""
        ensure_reference(self.db, files, cfg, reporter)
        loop = Experiment(cfg, files.run_dir)
        loop.annotator = PlatformAnnotator(self.db, files, loop.cfg, loop.archive.bank, reporter.report)
        loop.progress = loop_progress(self.db, files, loop, reporter)
        mirror_run(self.db, files, loop)
        loop.run()
        mirror_run(self.db, files, loop)

    def run_forever(self, poll_s: float = 1.0, once: bool = False) -> None:
        """Claim and run experiments; with ``once``, return when none is waiting."""
        while True:
            experiment_id = self.claim()
            if experiment_id is not None:
                self.run_experiment(experiment_id)
            elif once:
                return
            else:
                time.sleep(poll_s)
