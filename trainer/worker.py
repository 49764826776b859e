"""`dapper worker`: runs the DAPPER loop of every running experiment in the database, one at a time.

The worker is a thin adapter between ``trainer.loop.Experiment`` and the database: it claims an experiment
(BEGIN IMMEDIATE), gives the loop an annotator whose queries and answers go through the database (rendering the
two clips of each query first), publishes phase, progress and ETA, and copies each finished iteration and the
archive's policies into their tables. Its run directory lives in the media folder, so after ``kill -9`` the next
worker resumes the run where the loop's own files say it stopped (redone iterations reproduce the same queries,
whose stored rows and labels are kept). A pause or stop is seen at the next progress report; the interrupted
iteration is redone on resume.
"""

from __future__ import annotations

import os
import socket
import time
import traceback
from datetime import timedelta
from pathlib import Path

import numpy as np
from sqlalchemy import or_, select

from trainer.annotators import make_annotator
from trainer.annotators.base import Query
from trainer.features.extractor import policy_features
from trainer.features.tasks import get_task, named
from trainer.loop.config import ExperimentConfig
from trainer.loop.experiment import Experiment as LoopExperiment
from trainer.preference.archive import save_bank
from trainer.preference.commands import feature_commands
from trainer.render.video import render_clip
from trainer.rl.config import get_preset
from trainer.rl.evaluate import generate_trajectories
from trainer.rl.rewards import perfect_reward_kind, target_reward
from trainer.rl.runner import train_policy
from trainer.store.annotator import DatabaseAnnotator
from trainer.store.db import Database
from trainer.store.labels import get_annotator, lease_query, submit_label
from trainer.store.models import Clip, Experiment, Iteration, PolicyRecord, QueryRecord, utcnow
from trainer.store.settings import Settings

HEARTBEAT_TIMEOUT = timedelta(seconds=30)
"""A claim whose worker has not reported for this long is free for another worker."""
CLIP_SIZE = (480, 270)


class Interrupted(Exception):
    """The experiment was paused or stopped while the loop was working."""


def choice_for(y: float, left_is_x: bool) -> str:
    """The button a scripted annotator presses to give label y on a query shown with this side mapping."""
    if y == 0.5:
        return "cant_decide"
    return "left" if (y == 1.0) == left_is_x else "right"


class PlatformAnnotator(DatabaseAnnotator):
    """Queries through the database, clips rendered first; scripted experiments answer through it too, so every
    experiment's labels live in the same tables. ``collect`` doubles as the worker's heartbeat while waiting."""

    def __init__(self, worker: Worker, experiment_id: int, cfg: ExperimentConfig, loop: LoopExperiment) -> None:
        run_dir = worker.run_dir(experiment_id)
        super().__init__(
            worker.db,
            experiment_id,
            seed=cfg.seed,
            checkpoint_dir=(run_dir / "policies").relative_to(worker.media).as_posix(),
            render=self._render,
            undo_grace_s=0.0 if cfg.annotator != "human" else 5.0,
        )
        self.worker, self.loop = worker, loop
        self.clips = worker.media / "experiments" / str(experiment_id) / "clips"
        self.scripted = None
        if cfg.annotator != "human":
            self.scripted = make_annotator(cfg.annotator, get_task(cfg.task), cfg.threshold, seed=cfg.seed)
        self._queries: list[Query] = []

    def _render(self, policy: str, episode: int) -> str:
        path = self.clips / f"{policy}_ep{episode:03d}.webm"
        if not path.exists():
            bank = self.loop.archive.bank(policy)
            qpos = bank["qpos"][episode][: int(bank["length"][episode])]
            tmp = path.with_name(path.stem + ".tmp.webm")
            render_clip(qpos.astype(np.float64), tmp, width=CLIP_SIZE[0], height=CLIP_SIZE[1])
            os.replace(tmp, path)
        return path.relative_to(self.worker.media).as_posix()

    def request(self, queries) -> None:
        self.worker.report(self.experiment_id, "rendering clips", 0.0, None)
        super().request(queries)
        self._queries = list(queries)
        if self.scripted is not None:
            self.scripted.request(queries)
            self._answer(self.scripted.collect())

    def _answer(self, answers: dict[int, float]) -> None:
        """Store a scripted annotator's answers as labels, each through a lease like any annotator's."""
        name = f"{self.loop.cfg.annotator}-{self.loop.cfg.threshold:g}"
        for loop_id, y in answers.items():
            with self.db.session() as s:
                q = s.scalar(
                    select(QueryRecord).where(
                        QueryRecord.experiment_id == self.experiment_id, QueryRecord.loop_query_id == loop_id
                    )
                )
                if q.label is None:
                    lease_query(q, get_annotator(s, name), 60.0)
                    submit_label(s, q.id, name, choice_for(y, q.left_is_x))

    def collect(self) -> dict[int, float]:
        answers = super().collect()
        if not answers:
            self.worker.report(self.experiment_id, "waiting for labels", None, None)
        return answers


class Worker:
    def __init__(self, settings: Settings | None = None, worker_id: str | None = None) -> None:
        self.settings = settings or Settings()
        self.db = Database(self.settings.url)
        self.media = self.settings.media.resolve()
        self.id = worker_id or os.environ.get("DAPPER_WORKER_ID") or f"{socket.gethostname()}:{self.media}"
        """Stable per host and media folder, so a restarted worker takes its own experiments back at once."""
        self._last_report = 0.0
        self._phase_started: tuple[str, float] = ("", time.monotonic())

    def run_dir(self, experiment_id: int) -> Path:
        return self.media / "experiments" / str(experiment_id) / "run"

    # -- claiming and reporting ----------------------------------------------------------------------------
    def claim(self) -> int | None:
        now = utcnow()
        with self.db.session() as s:
            row = s.scalar(
                select(Experiment)
                .where(
                    Experiment.status == "running",
                    or_(
                        Experiment.worker.is_(None),
                        Experiment.worker == self.id,
                        Experiment.heartbeat_at < now - HEARTBEAT_TIMEOUT,
                    ),
                )
                .order_by(Experiment.id)
                .limit(1)
                .with_for_update(skip_locked=True)
            )
            if row is None:
                return None
            row.worker, row.heartbeat_at, row.message = self.id, now, None
            return row.id

    def release(self, experiment_id: int, status: str | None = None, message: str | None = None) -> None:
        with self.db.session() as s:
            row = s.get(Experiment, experiment_id)
            if row.worker == self.id:
                row.worker = None
            if status is not None:
                row.status = status
            if message is not None:
                row.message = message

    def report(
        self,
        experiment_id: int,
        phase: str,
        progress: float | None,
        eta_s: float | None,
        iteration: int | None = None,
        force: bool = False,
    ) -> None:
        """Publish progress (at most once a second) and stop the loop if the experiment was paused or stopped."""
        if phase != self._phase_started[0]:
            self._phase_started = (phase, time.monotonic())
            force = True
        if not force and time.monotonic() - self._last_report < 1.0:
            return
        self._last_report = time.monotonic()
        with self.db.session() as s:
            row = s.get(Experiment, experiment_id)
            row.phase, row.heartbeat_at = phase, utcnow()
            if progress is not None:
                row.progress = progress
            row.eta_s = eta_s
            if iteration is not None:
                row.iteration = iteration
            status = row.status
        if status != "running":
            raise Interrupted(status)

    def _progress(self, experiment_id: int, loop: LoopExperiment):
        def on_event(event: dict) -> None:
            phase = event["phase"]
            progress, eta = None, None
            if event.get("steps"):
                progress = event["step"] / event["steps"]
                elapsed = time.monotonic() - self._phase_started[1]
                eta = elapsed / max(progress, 1e-6) * (1 - progress) if phase == self._phase_started[0] else None
            if phase in ("query collection", "iteration done"):
                # Policies reach the database with their features before their clips are shown, not after.
                self.sync(experiment_id, loop)
            self.report(experiment_id, phase, progress, eta, event.get("iteration"), force=phase == "iteration done")

        return on_event

    # -- what the loop produced ----------------------------------------------------------------------------
    def sync(self, experiment_id: int, loop: LoopExperiment) -> None:
        """Copy finished iterations and the archive's policies into the database."""
        policies_dir = (self.run_dir(experiment_id) / "policies").relative_to(self.media).as_posix()
        with self.db.session() as s:
            have = set(s.scalars(select(Iteration.index).where(Iteration.experiment_id == experiment_id)))
            for line in loop.iterations:
                if line["iteration"] not in have:
                    s.add(Iteration(experiment_id=experiment_id, index=line["iteration"], metrics=line))
            rows = {
                p.key: p for p in s.scalars(select(PolicyRecord).where(PolicyRecord.experiment_id == experiment_id))
            }
            for key, entry in loop.archive.entries.items():
                row = rows.get(key) or PolicyRecord(
                    experiment_id=experiment_id,
                    key=key,
                    kind=entry.kind,
                    iteration=entry.iteration,
                    checkpoint="",
                    features={},
                )
                row.kind, row.iteration, row.features, row.d_pref = (
                    entry.kind,
                    entry.iteration,
                    entry.features,
                    entry.d_pref,
                )
                row.checkpoint = f"{policies_dir}/{key}.pt"
                s.add(row)

    def ensure_reference(self, experiment_id: int, cfg: ExperimentConfig) -> None:
        """A reference clip for the label page: the researcher's, or a policy trained toward the task's f*."""
        with self.db.session() as s:
            if s.scalar(select(Clip).where(Clip.experiment_id == experiment_id, Clip.kind == "reference")):
                return
        self.report(experiment_id, "training the reference policy", 0.0, None, force=True)
        ppo = get_preset(cfg.preset, nthread=cfg.nthread)

        def on_step(j: int, total: int, _stats: dict) -> None:
            self.report(experiment_id, "training the reference policy", j / total, None)

        task = get_task(cfg.task)
        reward = target_reward(task, perfect_reward_kind(ppo.learner))
        result = train_policy(ppo, reward, cfg.seed + 7919, on_step, searched=feature_commands(task))
        rollout = generate_trajectories(result.policy, ppo, 1, seed=cfg.seed + 7919)
        folder = self.media / "experiments" / str(experiment_id)
        result.policy.save(folder / "reference.pt")
        save_bank(folder / "reference.npz", rollout)
        render_clip(
            rollout.qpos[0, : int(rollout.length[0])],
            folder / "reference.webm",
            width=CLIP_SIZE[0],
            height=CLIP_SIZE[1],
        )
        with self.db.session() as s:
            policy = PolicyRecord(
                experiment_id=experiment_id,
                key="reference",
                kind="reference",
                iteration=0,
                checkpoint=f"experiments/{experiment_id}/reference.pt",
                features=named(policy_features(rollout.features[0])),
            )
            s.add(policy)
            s.flush()
            s.add(
                Clip(
                    experiment_id=experiment_id,
                    policy_id=policy.id,
                    kind="reference",
                    path=f"experiments/{experiment_id}/reference.webm",
                )
            )

    # -- running -------------------------------------------------------------------------------------------
    def run_experiment(self, experiment_id: int) -> str:
        """Work on one claimed experiment until it finishes, is paused or stopped, or fails; returns its status."""
        with self.db.session() as s:
            cfg = ExperimentConfig(**s.get(Experiment, experiment_id).config)
        try:
            self.ensure_reference(experiment_id, cfg)
            loop = LoopExperiment(cfg, self.run_dir(experiment_id))
            loop.annotator = PlatformAnnotator(self, experiment_id, loop.cfg, loop)
            loop.progress = self._progress(experiment_id, loop)
            self.sync(experiment_id, loop)
            loop.run()
            self.sync(experiment_id, loop)
        except Interrupted as why:
            self.release(experiment_id)
            return str(why)
        except Exception as err:  # the experiment fails, the worker goes on with the next one
            traceback.print_exc()
            self.release(experiment_id, "failed", f"{type(err).__name__}: {err}")
            return "failed"
        with self.db.session() as s:
            row = s.get(Experiment, experiment_id)
            row.phase, row.progress, row.eta_s = "finished", 1.0, None
        self.release(experiment_id, "finished")
        return "finished"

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
