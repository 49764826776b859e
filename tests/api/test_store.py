"""The database on real SQLite files migrated by Alembic: leases, labels, undo, concurrency, the DB annotator."""

from __future__ import annotations

import sqlite3
import threading
from datetime import timedelta

import numpy as np
import pytest
from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import func, select

from trainer.annotators.base import Query
from trainer.features.tasks import FEATURE_NAMES
from trainer.store import Database, ExperimentRow, LabelRow, QueryRow
from trainer.store.annotator import DatabaseAnnotator
from trainer.store.choices import canonical_label
from trainer.store.db import alembic_config
from trainer.store.errors import Conflict, Forbidden, InvalidInput, NotFound, StoreError
from trainer.store.labels import lease_next_query, query_status, skip_query, submit_label, undo_label
from trainer.store.models import Base, LeaseRow, SkipRow, utcnow

T = 16


@pytest.fixture
def db(database_url):
    database = Database(database_url)
    yield database
    database.dispose()


def new_experiment(db: Database, **config) -> int:
    with db.session() as s:
        e = ExperimentRow(
            task="posture",
            method="dapper",
            annotator="human",
            threshold=0.3,
            preset="tiny",
            seed=0,
            max_queries=20,
            config=config,
        )
        s.add(e)
        s.flush()
        return e.id


def queries(n: int, start: int = 0) -> list[Query]:
    f = np.full((T, len(FEATURE_NAMES)), 0.5)
    return [Query(start + k, 1, f"seed-{k:02d}", 0, "it-0001", k, f, f + 1.0) for k in range(n)]


def test_migrations_build_the_schema_on_a_real_file(tmp_path):
    db = Database(f"sqlite:///{tmp_path / 'dapper.db'}")
    con = sqlite3.connect(tmp_path / "dapper.db")
    tables = {r[0] for r in con.execute("select name from sqlite_master where type='table'")}
    assert {"experiments", "iterations", "policies", "clips", "queries", "labels", "annotators", "leases"} <= tables
    assert con.execute("select version_num from alembic_version").fetchone() == ("0005",)
    assert con.execute("pragma journal_mode").fetchone() == ("wal",)
    Database(db.url).dispose()  # migrating again is a no-op
    # The migrations build what the models say: nothing for autogenerate to add, drop or change.
    with db.engine.connect() as conn:
        assert compare_metadata(MigrationContext.configure(conn), Base.metadata) == []
    db.dispose()


def test_a_database_of_the_first_schema_upgrades_with_its_experiments(tmp_path):
    url = f"sqlite:///{tmp_path / 'dapper.db'}"
    cfg = alembic_config(url)
    command.upgrade(cfg, "0001")
    con = sqlite3.connect(tmp_path / "dapper.db")
    con.execute(
        "insert into experiments (name, task, method, annotator, threshold, preset, seed, max_queries, config, status,"
        " phase, progress, iteration, created_at, updated_at) values ('old', 'posture', 'dapper', 'human', 0.3,"
        " 'fast', 0, 10, '{}', 'running', '', 0, 0, '2026-12-01 00:00:00', '2026-12-01 00:00:00')"
    )
    con.commit()
    con.close()
    db = Database(url)  # a worker or server of this version migrates on start
    with db.session() as s:
        row = s.scalar(select(ExperimentRow))
        assert (row.name, row.status, row.served_at, row.annotator_waiting_at) == ("old", "running", None, None)
    db.dispose()


def test_a_leased_query_survives_the_lease_table_migration_up_and_down(tmp_path):
    """0005 moves each query's one lease to its own row and back, and keeps every label and skip: SQLite rebuilds
    the queries table, whose old copy takes the rows that reference it along when it is dropped."""
    url = f"sqlite:///{tmp_path / 'dapper.db'}"
    cfg = alembic_config(url)
    command.upgrade(cfg, "0004")
    con = sqlite3.connect(tmp_path / "dapper.db")
    stamp = "'2026-12-01 00:00:00.000000'"
    con.execute(
        "insert into experiments (id, name, task, method, annotator, threshold, preset, seed, max_queries, config,"
        " status, phase, progress, iteration, created_at, updated_at) values (1, 'old', 'posture', 'dapper', 'human',"
        f" 0.3, 'fast', 0, 10, '{{}}', 'running', '', 0, 0, {stamp}, {stamp})"
    )
    con.execute(f"insert into annotators (id, name, created_at) values (1, 'ann', {stamp}), (2, 'bob', {stamp})")
    con.execute(
        "insert into policies (id, experiment_id, key, kind, iteration, checkpoint, features, created_at)"
        f" values (1, 1, 'seed-00', 'seed', 0, '', '{{}}', {stamp})"
    )
    for qid, status, holder, until in (
        (1, "leased", 1, "'2999-01-01 00:00:00.000000'"),
        (2, "pending", "null", "null"),
    ):
        con.execute(
            "insert into queries (id, experiment_id, iteration, loop_query_id, policy_x_id, episode_x, policy_i_id,"
            " episode_i, left_is_x, features_x, features_i, status, closed, leased_to, lease_expires_at, leased_at,"
            f" created_at) values ({qid}, 1, 1, {qid}, 1, 0, 1, 1, 1, '{{}}', '{{}}', '{status}', 0, {holder}, {until},"
            f" {stamp if holder != 'null' else 'null'}, {stamp})"
        )
    con.execute(
        "insert into labels (query_id, annotator_id, choice, y, left_is_x, response_ms, created_at)"
        f" values (2, 2, 'left', 1.0, 1, 1500, {stamp})"
    )
    con.execute(f"insert into skips (query_id, annotator_id, skipped_at) values (1, 2, {stamp})")
    con.commit()
    con.close()

    db = Database(url)
    with db.session() as s:
        (lease,) = s.scalars(select(LeaseRow))
        assert (lease.query_id, lease.annotator_id, lease.leased_at.year, lease.expires_at.year) == (1, 1, 2026, 2999)
        assert s.get(QueryRow, 1).status == "pending" and query_status(s.get(QueryRow, 1)) == "leased"
        assert lease_next_query(s, 1, "ann", 60).id == 1  # still hers: a reload gets the same query
        assert (s.scalar(select(func.count()).select_from(LabelRow)), len(s.scalars(select(SkipRow)).all())) == (1, 1)
    db.dispose()

    command.downgrade(cfg, "0004")
    con = sqlite3.connect(tmp_path / "dapper.db")
    assert con.execute("select status, leased_to from queries order by id").fetchall() == [
        ("leased", 1),
        ("pending", None),
    ]
    assert con.execute("select count(*) from labels").fetchone() == (1,)
    assert con.execute("select count(*) from skips").fetchone() == (1,)
    assert con.execute("select name from sqlite_master where name = 'leases'").fetchall() == []
    con.close()
    command.upgrade(cfg, "head")  # and up again


@pytest.mark.parametrize(
    ("choice", "left_is_x", "y"),
    [
        ("left", True, 1.0),
        ("left", False, 0.0),
        ("right", True, 0.0),
        ("right", False, 1.0),
        ("cant_decide", True, 0.5),
    ],
)
def test_canonical_label(choice, left_is_x, y):
    assert canonical_label(choice, left_is_x) == y


def test_lease_label_and_errors(db):
    exp = new_experiment(db)
    DatabaseAnnotator(db, exp, seed=0).request(queries(3))
    with db.session() as s:
        first = lease_next_query(s, exp, "ann", 60).id
        assert lease_next_query(s, exp, "ann", 60).id == first  # a reload gets the same query
        second = lease_next_query(s, exp, "bob", 60).id
        assert second != first
    with db.session() as s:
        left_is_x = s.get(QueryRow, first).left_is_x
        result = submit_label(s, first, "ann", "left")
        assert result.created and result.label.y == (1.0 if left_is_x else 0.0)
        assert result.label.response_ms is not None and result.label.response_ms >= 0
    with db.session() as s:
        assert not submit_label(s, first, "ann", "left").created  # idempotent repeat
    for qid, who, choice, refusal in (
        (first, "ann", "right", Conflict),
        (second, "ann", "left", Conflict),
        (999, "ann", "left", NotFound),
        (second, "bob", "up", InvalidInput),
    ):
        with pytest.raises(refusal), db.session() as s:
            submit_label(s, qid, who, choice)


def test_an_expired_lease_frees_the_query(db):
    exp = new_experiment(db)
    DatabaseAnnotator(db, exp, seed=0).request(queries(1))
    with db.session() as s:
        qid = lease_next_query(s, exp, "ann", 60, now=utcnow() - timedelta(seconds=120)).id
    with db.session() as s:
        assert lease_next_query(s, exp, "bob", 60).id == qid
    with pytest.raises(StoreError), db.session() as s:
        submit_label(s, qid, "ann", "left")


@pytest.mark.parametrize("needed", [1, 2])
def test_concurrent_annotators_never_overfill_a_query_and_lose_no_label(database_url, needed):
    """Eight annotators at once: each query gets exactly its ``labels_per_query`` labels, from different people."""
    url = database_url
    first = Database(url)
    exp = new_experiment(first, labels_per_query=needed)
    DatabaseAnnotator(first, exp, seed=0).request(queries(60))
    conflicts: list[str] = []
    answered: list[int] = []

    def annotator(name: str) -> None:
        db = Database(url, apply_migrations=False)  # its own engine, like another server process
        while True:
            with db.session() as s:
                q = lease_next_query(s, exp, name, 60)
                qid = q.id if q else None
            if qid is None:
                break
            try:
                with db.session() as s:
                    submit_label(s, qid, name, "left")
                answered.append(qid)
            except StoreError as err:
                conflicts.append(err.message)
        db.dispose()

    threads = [threading.Thread(target=annotator, args=(f"a{k}",)) for k in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert conflicts == []
    assert sorted(answered) == sorted(q for q in set(answered) for _ in range(needed))
    with first.session() as s:
        assert s.scalar(select(func.count()).select_from(LabelRow)) == 60 * needed
        per_query = s.execute(
            select(func.count(LabelRow.id), func.count(LabelRow.annotator_id.distinct())).group_by(LabelRow.query_id)
        ).all()
        assert set(per_query) == {(needed, needed)}
        assert s.scalar(select(func.count()).select_from(LeaseRow)) == 0
        assert {q.status for q in s.scalars(select(QueryRow))} == {"labelled"}
    first.dispose()


def test_collect_waits_for_the_whole_batch_then_closes_it(db):
    exp = new_experiment(db)
    ann = DatabaseAnnotator(db, exp, seed=0, undo_grace_s=0.0)
    ann.request(queries(2, start=10))
    ids = []
    for _ in range(2):
        with db.session() as s:
            q = lease_next_query(s, exp, "ann", 60)
            ids.append(q.id)
            submit_label(s, q.id, "ann", "cant_decide")
        if len(ids) == 1:
            assert ann.collect() == {}  # half a batch is not a batch
    with db.session() as s:  # undo while the batch is open, answer again
        undo_label(s, ids[1], "ann")
        assert query_status(s.get(QueryRow, ids[1])) == "leased"
    assert ann.collect() == {}
    with db.session() as s:
        submit_label(s, ids[1], "ann", "left")
        left_is_x = s.get(QueryRow, ids[1]).left_is_x
    assert ann.collect() == {10: 0.5, 11: 1.0 if left_is_x else 0.0}
    with pytest.raises(Conflict), db.session() as s:
        undo_label(s, ids[1], "ann")


def test_after_an_undo_the_next_query_is_the_undone_one(db):
    """The page asks for its next query after an undo: it must get the answer it undid back, even when the query
    it was shown in between has a lower id (a skipped query that came back because nothing else was free)."""
    exp = new_experiment(db)
    DatabaseAnnotator(db, exp, seed=0).request(queries(2))
    with db.session() as s:
        skipped = lease_next_query(s, exp, "ann", 60).id
        skip_query(s, skipped, "ann")
    with db.session() as s:
        answered = lease_next_query(s, exp, "ann", 60).id
        submit_label(s, answered, "ann", "left")
    with db.session() as s:
        assert lease_next_query(s, exp, "ann", 60).id == skipped < answered
    with db.session() as s:
        undo_label(s, answered, "ann")
    with db.session() as s:
        assert lease_next_query(s, exp, "ann", 60).id == answered
        assert query_status(s.get(QueryRow, skipped)) == "pending"


def test_undo_only_ones_own_answer(db):
    exp = new_experiment(db)
    DatabaseAnnotator(db, exp, seed=0).request(queries(1))
    with db.session() as s:
        qid = lease_next_query(s, exp, "ann", 60).id
        submit_label(s, qid, "ann", "right")
    with pytest.raises(Forbidden), db.session() as s:
        undo_label(s, qid, "bob")


def test_the_loop_runs_on_answers_that_arrive_through_the_database(db, tmp_path):
    """A tiny DAPPER run whose annotator is a thread answering through the database, as a human would."""
    from trainer.features import d_pref, get_task
    from trainer.loop.config import ExperimentConfig
    from trainer.loop.experiment import Experiment

    exp = new_experiment(db)
    task = get_task("posture")
    stop = threading.Event()
    answered: list[float] = []

    def human() -> None:
        while not stop.is_set():
            with db.session() as s:
                q = lease_next_query(s, exp, "sim", 60)
                if q is not None:
                    e = {
                        side: float(d_pref(np.array(list(f.values()), dtype=float), task))
                        for side, f in (("x", q.features_x), ("i", q.features_i))
                    }
                    better_x = e["x"] < e["i"]
                    choice = "left" if better_x == q.left_is_x else "right"
                    if abs(e["x"] - e["i"]) <= 0.3:
                        choice = "cant_decide"
                    answered.append(submit_label(s, q.id, "sim", choice).label.y)
            stop.wait(0.02 if q is not None else 0.1)  # outside the transaction: never sit on the write lock

    thread = threading.Thread(target=human)
    thread.start()
    try:
        cfg = ExperimentConfig(
            method="dapper",
            preset="tiny",
            max_queries=12,  # 4 between seeds first, then 4 per iteration
            queries_per_iteration=4,
            seed_policies=4,
            nthread=2,
            annotator="human",
            poll_interval=0.05,
        )
        run = Experiment(cfg, tmp_path / "run", annotator=DatabaseAnnotator(db, exp, seed=1, undo_grace_s=0.0))
        summary = run.run()
    finally:
        stop.set()
        thread.join()
    assert summary["iterations"] == 2 and summary["queries"] == 12
    assert [q["iteration"] for q in run.queries] == [0] * 4 + [1] * 4 + [2] * 4
    assert sorted(q["y"] for q in run.queries) == sorted(answered)
    with db.session() as s:
        assert s.scalar(select(func.count()).select_from(QueryRow).where(QueryRow.closed)) == 12
