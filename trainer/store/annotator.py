"""The human annotator as the loop sees it: queries go into the database, answers come back from it."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from datetime import timedelta

import numpy as np
from sqlalchemy import select

from trainer.annotators.base import Query, aggregate
from trainer.features.extractor import policy_features
from trainer.features.tasks import named
from trainer.loop.runs import policy_kind
from trainer.store.db import Database
from trainer.store.media import ExperimentMedia
from trainer.store.models import ClipRow, ExperimentRow, PolicyRow, QueryRow, utcnow


class DatabaseAnnotator:
    """``Annotator`` whose answers arrive through the database.

    ``request`` stores each query with a random side mapping (x on the left or the right), its clips when a
    renderer is given, and a check query's known answer (``trainer.loop.queries.CheckQuery``: the store does not
    import the loop, so it reads ``known_y`` off any query that has one); ``collect`` hands
    the loop a batch only when every query of it has its labels (``labels_per_query``, aggregated into one by the
    experiment's ``aggregation``) and the newest answer is ``undo_grace_s`` old, and
    closes the batch in the same transaction, so an annotator can still undo their last answer for a moment and
    an undo never races the worker.
    """

    def __init__(
        self,
        db: Database,
        experiment_id: int,
        seed: int,
        undo_grace_s: float = 5.0,
        media: ExperimentMedia | None = None,
        render: Callable[[str, int], str] | None = None,
    ) -> None:
        """``media``: the experiment's files, where the archive's checkpoints are (None: no checkpoints on disk).
        ``render(policy, episode)`` writes that archived episode's clip and returns its media-relative path (None:
        no clips)."""
        self.db = db
        self.experiment_id = experiment_id
        self.media = media
        self.render = render
        self.rng = np.random.default_rng(seed)
        self.undo_grace_s = undo_grace_s
        self._outstanding: list[int] = []

    def _policy_id(self, session, key: str, iteration: int) -> int:
        row = session.scalar(
            select(PolicyRow).where(PolicyRow.experiment_id == self.experiment_id, PolicyRow.key == key)
        )
        if row is None:
            row = PolicyRow(
                experiment_id=self.experiment_id,
                key=key,
                kind=policy_kind(key),
                iteration=iteration,
                checkpoint=self.media.relative(self.media.checkpoint(key)) if self.media else "",
                features={},
            )
            session.add(row)
            session.flush()
        return row.id

    def _clip_path(self, key: str, episode: int) -> str | None:
        """Render outside any transaction: a clip takes seconds and the write lock must not wait for it."""
        return self.render(key, episode) if self.render is not None else None

    def _clip_id(self, session, policy_id: int, episode: int, path: str | None) -> int | None:
        if path is None:
            return None
        clip = session.scalar(
            select(ClipRow).where(
                ClipRow.experiment_id == self.experiment_id, ClipRow.policy_id == policy_id, ClipRow.episode == episode
            )
        )
        if clip is None:
            clip = ClipRow(experiment_id=self.experiment_id, policy_id=policy_id, episode=episode, path=path)
            session.add(clip)
            session.flush()
        return clip.id

    def request(self, queries: Sequence[Query]) -> None:
        """Store the queries with their clips, each as soon as its clips are rendered, so that an annotator
        can start on the first query while the others render."""
        for q in queries:
            with self.db.session() as s:
                stored = s.scalar(
                    select(QueryRow.id).where(
                        QueryRow.experiment_id == self.experiment_id, QueryRow.loop_query_id == q.query_id
                    )
                )
            if stored is not None:  # a resumed worker asks again for queries it stored before the crash
                continue
            path_x, path_i = self._clip_path(q.policy_x, q.episode_x), self._clip_path(q.policy_i, q.episode_i)
            with self.db.session() as s:
                px, pi = self._policy_id(s, q.policy_x, q.iteration), self._policy_id(s, q.policy_i, q.iteration)
                s.add(
                    QueryRow(
                        experiment_id=self.experiment_id,
                        iteration=q.iteration,
                        loop_query_id=q.query_id,
                        policy_x_id=px,
                        episode_x=q.episode_x,
                        policy_i_id=pi,
                        episode_i=q.episode_i,
                        clip_x_id=self._clip_id(s, px, q.episode_x, path_x),
                        clip_i_id=self._clip_id(s, pi, q.episode_i, path_i),
                        left_is_x=bool(self.rng.random() < 0.5),
                        features_x=named(policy_features(q.features_x)),
                        features_i=named(policy_features(q.features_i)),
                        known_y=getattr(q, "known_y", None),
                    )
                )
        self._outstanding = [q.query_id for q in queries]

    def collect(self) -> dict[int, float]:
        if not self._outstanding:
            return {}
        with self.db.session() as s:
            experiment = s.get(ExperimentRow, self.experiment_id)
            how = experiment.config.get("aggregation", "majority")
            queries = s.scalars(
                select(QueryRow).where(
                    QueryRow.experiment_id == self.experiment_id, QueryRow.loop_query_id.in_(self._outstanding)
                )
            ).all()
            if len(queries) < len(self._outstanding) or any(q.status != "labelled" for q in queries):
                return {}
            newest = max(label.created_at for q in queries for label in q.labels)
            if utcnow() - newest < timedelta(seconds=self.undo_grace_s):
                return {}
            for query in queries:
                query.closed = True
            answers = {q.loop_query_id: aggregate([label.y for label in q.labels], how) for q in queries}
        self._outstanding = []
        return answers
