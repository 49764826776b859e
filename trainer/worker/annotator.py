"""The loop's annotator on the platform: queries go through the database with their clips rendered first.

Scripted experiments answer through it too (each answer leased and stored like a person's), so every
experiment's labels live in the same tables. Its status reports go through a callback: while it waits for
labels, ``collect`` doubles as the worker's heartbeat.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence

import numpy as np
from sqlalchemy import select

from trainer.annotators import make_annotator
from trainer.annotators.base import Query
from trainer.loop.config import ExperimentConfig
from trainer.loop.progress import Phase
from trainer.render.video import render_clip
from trainer.store.annotator import DatabaseAnnotator
from trainer.store.choices import choice_for
from trainer.store.db import Database
from trainer.store.labels import get_annotator, lease_query, submit_label
from trainer.store.media import CLIP_SIZE, ExperimentMedia
from trainer.store.models import QueryRow

ReportFn = Callable[[Phase, float | None], None]
"""Publishes (phase, share done; None keeps the stored share); raises when the experiment no longer runs."""
BankFn = Callable[[str], dict[str, np.ndarray]]
"""The trajectory bank of an archived policy, by key (``PolicyArchive.bank``)."""


class PlatformAnnotator(DatabaseAnnotator):
    """``DatabaseAnnotator`` that renders each query's clips from the archive's banks, and answers its own
    queries when the experiment's annotator is scripted."""

    def __init__(
        self, db: Database, files: ExperimentMedia, cfg: ExperimentConfig, bank: BankFn, report: ReportFn
    ) -> None:
        super().__init__(
            db,
            files.experiment_id,
            seed=cfg.seed,
            media=files,
            render=self._render,
            undo_grace_s=0.0 if cfg.annotator != "human" else 5.0,
        )
        self.files, self.cfg, self.bank, self.report = files, cfg, bank, report
        self.scripted = None
        if cfg.annotator != "human":
            self.scripted = make_annotator(cfg.annotator, cfg.task_spec, cfg.threshold, seed=cfg.seed)

    def _render(self, policy: str, episode: int) -> str:
        """The episode's clip (rendered once, written atomically), as its media-relative path."""
        path = self.files.clip(policy, episode)
        if not path.exists():
            bank = self.bank(policy)
            qpos = bank["qpos"][episode][: int(bank["length"][episode])]
            tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.webm")
            render_clip(qpos.astype(np.float64), tmp, width=CLIP_SIZE[0], height=CLIP_SIZE[1])
            os.replace(tmp, path)
        return self.files.relative(path)

    def request(self, queries: Sequence[Query]) -> None:
        self.report(Phase.RENDERING_CLIPS, 0.0)
        super().request(queries)
        if self.scripted is not None:
            self.scripted.request(queries)
            self._answer(self.scripted.collect())

    def _answer(self, answers: dict[int, float]) -> None:
        """Store a scripted annotator's answers as labels, each through a lease like any annotator's."""
        name = f"{self.cfg.annotator}-{self.cfg.threshold:g}"
        for loop_id, y in answers.items():
            with self.db.session() as s:
                q = s.scalar(
                    select(QueryRow).where(
                        QueryRow.experiment_id == self.experiment_id, QueryRow.loop_query_id == loop_id
                    )
                )
                if not q.labels:
                    lease_query(q, get_annotator(s, name), 60.0)
                    submit_label(s, q.id, name, choice_for(y, q.left_is_x))

    def collect(self) -> dict[int, float]:
        answers = super().collect()
        if not answers:
            self.report(Phase.WAITING_FOR_LABELS, None)
        return answers
