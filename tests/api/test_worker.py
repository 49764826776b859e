"""The worker's own behaviour on real SQLite files migrated by Alembic: claims, progress, mirroring, the annotator,
a study experiment.

Nothing here trains a policy: archives hold seed policies with short real rollouts, as the loop leaves them, and
a study's grid policies hold fixed gait commands.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from datetime import timedelta

import pytest
from rest_api import trot_features
from sqlalchemy import func, select

from trainer.annotators import LABELS, Query
from trainer.features.tasks import get_task
from trainer.loop.config import ExperimentConfig
from trainer.loop.progress import Phase
from trainer.preference.archive import ArchiveEntry, PolicyArchive, seed_policy
from trainer.preference.commands import seed_commands
from trainer.rl.evaluate import generate_trajectories
from trainer.store.annotator import DatabaseAnnotator
from trainer.store.choices import canonical_label, choice_for
from trainer.store.db import Database
from trainer.store.labels import get_annotator, lease_query, submit_label
from trainer.store.media import ExperimentMedia, MediaLayout
from trainer.store.models import (
    AnnotatorRow,
    ClipRow,
    ExperimentRow,
    IterationRow,
    LabelRow,
    PolicyRow,
    QueryRow,
    experiment_row,
    utcnow,
)
from trainer.store.settings import Settings
from trainer.study.stored import stored_pairs
from trainer.worker import Interrupted, Worker
from trainer.worker.annotator import PlatformAnnotator
from trainer.worker.claims import HEARTBEAT_TIMEOUT, Heartbeat, claim, others_need_a_worker, release
from trainer.worker.mirror import mirror_run
from trainer.worker.progress import TURN, ProgressReporter, eta_s
from trainer.worker.reference import ensure_reference
from trainer.worker.worker import loop_progress


@pytest.fixture
def db(database_url):
    database = Database(database_url)
    yield database
    database.dispose()


def new_experiment(db: Database, status: str = "running", **config: object) -> int:
    with db.session() as s:
        row = experiment_row(ExperimentConfig(preset="tiny", nthread=2, **config).validated(), status=status)
        s.add(row)
        s.flush()
        return row.id


def experiment(db: Database, experiment_id: int) -> ExperimentRow:
    with db.session() as s:
        return s.get(ExperimentRow, experiment_id)


def set_fields(db: Database, experiment_id: int, **fields: object) -> None:
    """Change the row as the API or another worker would, in a transaction of its own."""
    with db.session() as s:
        row = s.get(ExperimentRow, experiment_id)
        for name, value in fields.items():
            setattr(row, name, value)


@dataclass
class LoopRun:
    """What a loop run exposes to the worker: its finished iterations and its (real) policy archive."""

    archive: PolicyArchive
    iterations: list[dict] = field(default_factory=list)


def seeded_archive(files: ExperimentMedia, tiny_cfg, n: int = 2) -> PolicyArchive:
    """The run's archive with ``n`` seed policies, each with a bank of two short real episodes."""
    archive = PolicyArchive(files.policies_dir)
    task = get_task("posture")
    for k, command in enumerate(seed_commands(task, n, "stratified", lambda *_: 0)):
        policy = seed_policy(command)
        rollout = generate_trajectories(policy, tiny_cfg, 2, seed=k, episode_length=20)
        features = {"body_height": 0.4 + 0.05 * k}
        archive.add(ArchiveEntry(f"seed-{k:02d}", "seed", 0, features, d_pref=0.1 * k), policy, rollout)
    return archive


def test_workers_never_claim_the_same_running_experiment(database_url, tmp_path):
    first = Database(database_url)
    ids = [new_experiment(first) for _ in range(2)]
    new_experiment(first, status="paused")  # only running experiments are claimed
    settings = Settings(data_dir=tmp_path, database_url=database_url)
    workers = [Worker(settings, worker_id=f"w{k}") for k in range(6)]
    start = threading.Barrier(len(workers))
    claimed: dict[str, int | None] = {}

    def take(worker: Worker) -> None:
        start.wait()
        claimed[worker.id] = worker.claim()

    threads = [threading.Thread(target=take, args=(w,)) for w in workers]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    won = {wid: eid for wid, eid in claimed.items() if eid is not None}
    assert sorted(won.values()) == ids
    for wid, eid in won.items():
        assert experiment(first, eid).worker == wid
        assert claim(first, wid) == eid  # a worker takes its own claim back (a restart with the same id)
    for w in workers:
        w.db.dispose()
    first.dispose()


def test_a_silent_claim_is_taken_over_and_a_fresh_one_is_not(db):
    eid = new_experiment(db)
    assert claim(db, "a") == eid
    set_fields(db, eid, heartbeat_at=experiment(db, eid).heartbeat_at - timedelta(seconds=5))
    assert claim(db, "b") is None
    set_fields(db, eid, heartbeat_at=experiment(db, eid).heartbeat_at - HEARTBEAT_TIMEOUT)
    assert claim(db, "b") == eid
    assert experiment(db, eid).worker == "b"


def test_workers_take_turns_and_serve_a_waiting_annotator_first(db):
    a, b, c = (new_experiment(db) for _ in range(3))
    assert (claim(db, "w1"), claim(db, "w2")) == (a, b)  # none served yet: the oldest first
    assert others_need_a_worker(db, a, "w1") and others_need_a_worker(db, b, "w2")  # c waits
    release(db, a, "w1")  # w1's turn with a is over
    assert claim(db, "w1") == c  # c was never served, a just was
    release(db, b, "w2")
    assert claim(db, "w2") == a  # a was served before b
    release(db, c, "w1")
    set_fields(db, b, annotator_waiting_at=utcnow())  # someone sits on b's label page with nothing to answer
    assert claim(db, "w1") == b  # served last, but first now

    # While c's batch is out with people, c needs no worker; with its last label in, it does.
    f = trot_features()
    DatabaseAnnotator(db, c, seed=0).request([Query(0, 1, "seed-00", 0, "it-0001", 0, f, f)])
    set_fields(db, c, phase=Phase.WAITING_FOR_LABELS)
    assert not others_need_a_worker(db, b, "w1") and claim(db, "w3") is None
    with db.session() as s:
        query = s.scalar(select(QueryRow).where(QueryRow.experiment_id == c))
        lease_query(query, get_annotator(s, "ann"), 60.0)
        submit_label(s, query.id, "ann", "left")
    assert others_need_a_worker(db, b, "w1") and claim(db, "w3") == c


def test_a_turn_ends_between_iterations_or_while_waiting_for_people_when_another_needs_the_worker(db):
    a = new_experiment(db)
    assert claim(db, "w1") == a
    reporter = ProgressReporter(db, a, "w1")
    reporter.report(Phase.ITERATION_DONE, force=True)  # alone: it goes on
    new_experiment(db)
    reporter.report(Phase.POLICY_LEARNING, force=True)  # mid-iteration: it goes on
    with pytest.raises(Interrupted, match=TURN):
        reporter.report(Phase.ITERATION_DONE, force=True)
    with pytest.raises(Interrupted, match=TURN):
        reporter.report(Phase.WAITING_FOR_LABELS, force=True)
    ProgressReporter(db, a).report(Phase.ITERATION_DONE, force=True)  # no worker id: never hands over


def test_the_heartbeat_keeps_a_working_claim_alive_between_progress_reports(db):
    eid = new_experiment(db)
    claim(db, "a")
    long_ago = experiment(db, eid).heartbeat_at - 2 * HEARTBEAT_TIMEOUT
    set_fields(db, eid, heartbeat_at=long_ago)  # as after a long phase that reported nothing
    with Heartbeat(db, eid, "a", interval_s=0.05):
        time.sleep(0.3)
    assert experiment(db, eid).heartbeat_at > long_ago + HEARTBEAT_TIMEOUT and claim(db, "b") is None
    set_fields(db, eid, worker="b", heartbeat_at=long_ago)
    with Heartbeat(db, eid, "a", interval_s=0.05):  # a claim that is no longer a's is not a's to keep alive
        time.sleep(0.3)
    assert experiment(db, eid).heartbeat_at == long_ago


def test_release_frees_only_ones_own_claim_and_records_the_outcome(db):
    eid = new_experiment(db)
    claim(db, "a")
    release(db, eid, "b", "failed", "RuntimeError: boom")
    row = experiment(db, eid)
    assert (row.worker, row.status, row.message) == ("a", "failed", "RuntimeError: boom")
    release(db, eid, "a")
    row = experiment(db, eid)
    assert (row.worker, row.status) == (None, "failed")


def test_progress_is_published_at_most_once_an_interval_and_a_pause_interrupts(db):
    eid = new_experiment(db)
    reporter = ProgressReporter(db, eid, interval_s=60.0)
    reporter.report(Phase.POLICY_LEARNING, 0.5, 12.0, iteration=1)
    row = experiment(db, eid)
    assert (row.phase, row.progress, row.eta_s, row.iteration) == ("policy learning", 0.5, 12.0, 1)
    assert row.heartbeat_at is not None
    set_fields(db, eid, status="paused")
    reporter.report(Phase.POLICY_LEARNING, 0.75)  # within the interval: neither written nor checked
    assert experiment(db, eid).progress == 0.5
    with pytest.raises(Interrupted, match="paused"):
        reporter.report(Phase.EVALUATION)  # a new phase goes out at once
    row = experiment(db, eid)
    assert (row.phase, row.progress, row.eta_s) == ("evaluation", 0.5, None)  # None keeps the stored share
    set_fields(db, eid, status="stopped")
    with pytest.raises(Interrupted, match="stopped"):
        reporter.report(Phase.EVALUATION, force=True)


def test_eta_from_step_of_steps(db):
    assert eta_s(10.0, 0.25) == 30.0
    assert eta_s(4.0, 1.0) == 0.0
    assert eta_s(0.0, 0.0) == 0.0
    reporter = ProgressReporter(db, new_experiment(db))
    assert reporter.estimate(Phase.POLICY_LEARNING, 1, 4) == (0.25, None)  # its clock has not started
    reporter.report(Phase.POLICY_LEARNING, 0.0)
    time.sleep(0.05)
    progress, eta = reporter.estimate(Phase.POLICY_LEARNING, 1, 4)
    assert progress == 0.25 and eta >= 3 * 0.05
    assert reporter.estimate(Phase.EVALUATION, 1, 4) == (0.25, None)
    assert reporter.estimate(Phase.POLICY_LEARNING, None, None) == (None, None)


def test_the_mirror_copies_iterations_and_policies_once(db, tmp_path, tiny_cfg):
    eid = new_experiment(db)
    files = MediaLayout(tmp_path / "media").experiment(eid)
    run = LoopRun(seeded_archive(files, tiny_cfg), [{"iteration": 1, "d_pref": 0.3}])

    def stored() -> tuple[list[tuple], list[tuple]]:
        with db.session() as s:
            its = s.execute(select(IterationRow.index, IterationRow.metrics).where(IterationRow.experiment_id == eid))
            policies = s.execute(
                select(PolicyRow.key, PolicyRow.kind, PolicyRow.checkpoint, PolicyRow.features, PolicyRow.d_pref)
                .where(PolicyRow.experiment_id == eid)
                .order_by(PolicyRow.key)
            )
            return sorted(its.all()), [tuple(p) for p in policies]

    mirror_run(db, files, run)
    first = stored()
    assert first[0] == [(1, {"iteration": 1, "d_pref": 0.3})]
    assert [p[:2] for p in first[1]] == [("seed-00", "seed"), ("seed-01", "seed")]
    for key, _, checkpoint, features, d_pref in first[1]:
        assert checkpoint == f"experiments/{eid}/run/policies/{key}.pt"
        assert MediaLayout(tmp_path / "media").path(checkpoint).is_file()
        assert features == run.archive.entries[key].features and d_pref == run.archive.entries[key].d_pref
    mirror_run(db, files, run)
    assert stored() == first
    run.iterations.append({"iteration": 2, "d_pref": 0.2})
    mirror_run(db, files, run)
    assert [i for i, _ in stored()[0]] == [1, 2]


def test_the_progress_callback_mirrors_before_it_publishes(db, tmp_path, tiny_cfg):
    eid = new_experiment(db)
    files = MediaLayout(tmp_path / "media").experiment(eid)
    run = LoopRun(seeded_archive(files, tiny_cfg, n=1))
    on_event = loop_progress(db, files, run, ProgressReporter(db, eid))
    on_event({"phase": "policy learning", "iteration": 1, "step": 1, "steps": 4})
    with db.session() as s:
        assert s.scalar(select(func.count()).select_from(PolicyRow)) == 0  # not mirrored while learning
    on_event({"phase": Phase.QUERY_COLLECTION, "iteration": 1, "queries": 5})
    with db.session() as s:
        assert s.scalars(select(PolicyRow.key)).all() == ["seed-00"]
    run.iterations.append({"iteration": 1, "d_pref": 0.3})
    on_event({"phase": Phase.ITERATION_DONE, "iteration": 1})
    row = experiment(db, eid)
    assert (row.phase, row.iteration) == ("iteration done", 1)
    with db.session() as s:
        assert s.scalars(select(IterationRow.index)).all() == [1]


@pytest.mark.parametrize("left_is_x", [True, False])
@pytest.mark.parametrize("y", LABELS)
def test_a_scripted_answer_is_the_press_that_means_it(y, left_is_x):
    assert canonical_label(choice_for(y, left_is_x), left_is_x) == y


def test_the_platform_annotator_renders_clips_and_stores_scripted_answers(db, tmp_path, tiny_cfg):
    cfg = ExperimentConfig(preset="tiny", nthread=2, annotator="simulated", threshold="small").validated()
    eid = new_experiment(db, annotator="simulated", threshold="small")
    files = MediaLayout(tmp_path / "media").experiment(eid)
    archive = seeded_archive(files, tiny_cfg)
    reports: list[tuple[Phase, float | None]] = []
    annotator = PlatformAnnotator(db, files, cfg, archive.bank, lambda phase, share: reports.append((phase, share)))
    query = Query(0, 0, "seed-00", 1, "seed-01", 0, archive.features("seed-00")[1], archive.features("seed-01")[0])
    annotator.request([query])
    assert reports == [(Phase.RENDERING_CLIPS, 0.0)]
    clips = sorted(p.name for p in (files.folder / "clips").iterdir())
    # Opaque names (no temporary file left behind), the same for the next worker on this folder.
    assert len(clips) == 2 and all(re.fullmatch(r"[0-9a-f]{32}\.webm", c) for c in clips)
    again = MediaLayout(tmp_path / "media").experiment(eid)
    assert sorted(again.clip(k, ep).name for k, ep in (("seed-00", 1), ("seed-01", 0))) == clips
    with db.session() as s:
        q = s.scalar(select(QueryRow).where(QueryRow.experiment_id == eid))
        paths = {s.get(ClipRow, q.clip_x_id).path, s.get(ClipRow, q.clip_i_id).path}
        (label,) = s.scalars(select(LabelRow)).all()
        assert label.query_id == q.id and label.choice == choice_for(label.y, q.left_is_x)
        assert s.get(AnnotatorRow, label.annotator_id).name == "simulated-0.2"
        keys = dict(s.execute(select(PolicyRow.key, PolicyRow.checkpoint)).all())
    assert paths == {f"experiments/{eid}/clips/{clip}" for clip in clips}
    assert keys == {k: f"experiments/{eid}/run/policies/{k}.pt" for k in ("seed-00", "seed-01")}
    assert annotator.collect() == {0: label.y}  # a scripted batch has no undo grace
    assert annotator.collect() == {}
    assert reports[-1] == (Phase.WAITING_FOR_LABELS, None)


def test_an_existing_reference_clip_is_kept(db, tmp_path):
    eid = new_experiment(db)
    files = MediaLayout(tmp_path / "media").experiment(eid)
    with db.session() as s:
        s.add(ClipRow(experiment_id=eid, kind="reference", path=files.relative(files.reference_upload)))
    cfg = ExperimentConfig(preset="tiny", nthread=2).validated()
    ensure_reference(db, files, cfg, ProgressReporter(db, eid))
    assert experiment(db, eid).phase == ""  # nothing trained, nothing reported
    assert not files.folder.exists()


def test_a_study_is_measured_rendered_and_asked_and_resumes_after_a_kill_during_its_grid(db, database_url, tmp_path):
    """A study experiment (tiny preset, 3x2 grid, scripted answers) by real workers: the first is killed (SIGKILL)
    while it measures the grid; the next, with the same id, measures only the cells left, renders one clip per
    grid policy and the reference at f*, asks every pair and is done when every pair has its label."""
    eid = new_experiment(db, kind="study", annotator="simulated", threshold=0.15, study_grid="3x2", study_pairs=6)
    settings = Settings(data_dir=tmp_path, database_url=database_url)
    files = MediaLayout(settings.media.resolve()).experiment(eid)
    grid_file = files.run_dir / "grid.json"

    def measured() -> list[dict]:
        return json.loads(grid_file.read_text())["policies"] if grid_file.exists() else []

    env = {**os.environ, "DAPPER_DATA_DIR": str(tmp_path), "DAPPER_DATABASE_URL": database_url}
    first = subprocess.Popen(
        [sys.executable, "-m", "trainer.cli", "worker"],
        env=env | {"DAPPER_WORKER_ID": "w", "DAPPER_WORKER_THREADS": "1"},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 180
        while not measured() and time.monotonic() < deadline and first.poll() is None:
            time.sleep(0.02)
    finally:
        first.kill()  # SIGKILL: nothing of the worker runs after it, as when its host goes
        first.wait()
    before = measured()
    assert 1 <= len(before) < 6, f"the kill came at {len(before)} of 6 cells"
    assert experiment(db, eid).phase == Phase.EVALUATION
    # Stamp the measured cells: a worker that resumes keeps them, one that started over would measure them again.
    stored = json.loads(grid_file.read_text())
    grid_file.write_text(json.dumps(stored | {"policies": [p | {"constraint_satisfaction": -1.0} for p in before]}))

    Worker(settings, worker_id="w").run_forever(once=True)
    row = experiment(db, eid)
    assert (row.status, row.phase, row.message) == ("finished", Phase.FINISHED, None)
    after = measured()
    assert [p["policy_id"] for p in after] == ["r0c0", "r0c1", "r1c0", "r1c1", "r2c0", "r2c1"]
    assert [p["constraint_satisfaction"] == -1.0 for p in after] == [k < len(before) for k in range(6)]
    with db.session() as s:
        policies = {p.key: p for p in s.scalars(select(PolicyRow).where(PolicyRow.experiment_id == eid))}
        assert {k: (p.kind, p.d_pref) for k, p in policies.items() if k != "reference"} == {
            p["policy_id"]: ("grid", p["d_pref"]) for p in after
        }
        assert policies["reference"].features["body_height"] == pytest.approx(45.0, abs=2.0)  # f* of posture
        clips = s.execute(select(ClipRow.kind, ClipRow.policy_id, ClipRow.episode, ClipRow.path)).all()
        pairs = stored_pairs(s, eid)
    assert sorted(c.kind for c in clips) == ["candidate"] * 6 + ["reference"]  # one clip per grid policy
    assert {c.policy_id for c in clips if c.kind == "candidate"} == {
        p.id for k, p in policies.items() if k != "reference"
    }
    assert all(settings.media.joinpath(c.path).stat().st_size > 0 for c in clips)
    assert len(pairs) == 6 and len({frozenset((p.policy_x, p.policy_i)) for p in pairs}) == 6
    for pair in pairs:  # answered through leases and labels, by Eq. d at 0.15
        (answer,) = pair.answers
        assert answer.annotator == "simulated-0.15"
        assert answer.y == (0.5 if pair.d_disc <= 0.15 else 1.0 if pair.d_pref_x < pair.d_pref_i else 0.0)
