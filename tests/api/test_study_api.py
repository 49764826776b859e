"""A study experiment's report from its stored labels alone, and a study's threshold taken by a new experiment,
on a real SQLite database migrated by Alembic (the REST API in process, the command line on the same files).

The grid is made up (features over the table's whole posture range, as in tests/unit/test_study.py), so nothing
here rolls out a policy; its policies reach the database through the worker's mirror, its pairs through the
store's annotator, and its answers through leases and labels as a person's do."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from rest_api import AUTH, create

from trainer.cli import experiment_config, main
from trainer.features.tasks import get_task
from trainer.preference.archive import ArchiveEntry, PolicyArchive
from trainer.store.annotator import DatabaseAnnotator
from trainer.store.choices import choice_for
from trainer.store.labels import lease_next_query, submit_label
from trainer.store.media import MediaLayout
from trainer.study.analysis import analyse
from trainer.study.answering import answer_pairs, make_annotators, study_query
from trainer.study.design import choose_pairs
from trainer.study.records import Answer, GridPolicy, StudyPair, policy_error
from trainer.study.stored import stored_pairs
from trainer.worker.mirror import mirror_run
from trainer.worker.study import GridRun

POSTURE = get_task("posture")
ANNOTATORS = ("noisy-1", "noisy-2")


def made_up_grid(n: int = 30) -> list[GridPolicy]:
    rng = np.random.default_rng(7)
    grid = []
    for k in range(n):
        features = {"body_height": float(rng.uniform(25.0, 65.0)), "body_incline": float(rng.uniform(-10.0, 10.0))}
        grid.append(GridPolicy(f"r{k}c0", features, features, round(policy_error(features, POSTURE), 6)))
    return grid


def stored_study(client, tmp_path, pairs: int = 24, **body) -> tuple[int, list[StudyPair]]:
    """A running study experiment whose grid and pairs are stored as the worker stores them; its pairs, unanswered."""
    e = create(client, kind="study", study_pairs=pairs, labels_per_query=2, **body)
    grid = made_up_grid()
    archive = PolicyArchive(tmp_path / "archive")  # the mirror reads the entries only
    archive.entries = {g.policy_id: ArchiveEntry(g.policy_id, "grid", 0, g.features, g.d_pref) for g in grid}
    db = client.app.state.db
    mirror_run(db, MediaLayout(tmp_path / "media").experiment(e["id"]), GridRun(archive))
    chosen = choose_pairs(grid, pairs, seed=0)
    DatabaseAnnotator(db, e["id"], seed=0).request([study_query(p) for p in chosen])
    assert client.post(f"/api/v1/experiments/{e['id']}/start", headers=AUTH).status_code == 200
    return e["id"], chosen


def answer(client, experiment_id: int, pairs: list[StudyPair], names: tuple[str, ...] = ANNOTATORS) -> None:
    """Each named annotator answers every pair they are served, as the pairs' answers (by that name) say."""
    by_id = {p.pair_id: {a.annotator: a.y for a in p.answers} for p in pairs}
    with client.app.state.db.session() as s:
        for name in names:
            while (q := lease_next_query(s, experiment_id, name, 60.0)) is not None:
                submit_label(s, q.id, name, choice_for(by_id[q.loop_query_id][name], q.left_is_x))


def test_the_report_from_stored_labels_is_the_headless_analysis_of_the_same_answers(client, tmp_path, capsys):
    eid, pairs = stored_study(client, tmp_path)
    r = client.get(f"/api/v1/experiments/{eid}/study", headers=AUTH)
    assert r.status_code == 409
    assert (
        r.json()["detail"]
        == f"study {eid} has no fit yet (0 answers to 0 of 24 pairs): the study has no answers to fit"
    )

    # Two noisy annotators (Eq. d at 0.3, a decided answer in ten flipped) answer every pair, one after the other.
    answer_pairs(pairs, make_annotators("noisy", POSTURE, 0.3, 0.1, participants=2, seed=0))
    answer(client, eid, pairs)
    with client.app.state.db.session() as s:
        stored = stored_pairs(s, eid)
    assert [(p.pair_id, p.d_disc, [(a.annotator, a.y) for a in p.answers]) for p in stored] == [
        (p.pair_id, p.d_disc, [(a.annotator, a.y) for a in p.answers]) for p in pairs
    ]
    assert all(a.response_time_s is not None and a.response_time_s >= 0 for p in stored for a in p.answers)

    report = client.get(f"/api/v1/experiments/{eid}/study", headers=AUTH).json()
    pooled, per_annotator = analyse(pairs, resamples=1000, seed=0)
    assert {k: report[k] for k in pooled.summary()} == pooled.summary()
    assert report["annotators"] == {name: fit.summary() | {"unfitted": None} for name, fit in per_annotator.items()}
    assert list(report["annotators"]) == list(ANNOTATORS)
    assert (report["pairs"], report["answers"], report["pairs_asked"], report["answers_asked"]) == (24, 48, 24, 48)
    assert report["wrong_share"] > 0.0  # the flipped answers

    figure = client.get(report["figure_url"], headers=AUTH)
    assert figure.status_code == 200 and figure.content[:8] == b"\x89PNG\r\n\x1a\n"
    assert client.get(report["figure_url"]).status_code == 401  # the researcher's, like every report

    # `dapper study report ID` on the same database prints the same fit.
    env = {"DAPPER_DATABASE_URL": client.app.state.db.url, "DAPPER_DATA_DIR": str(tmp_path)}
    with pytest.MonkeyPatch.context() as mp:
        for name, value in env.items():
            mp.setenv(name, value)
        assert main(["study", "report", str(eid)]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert Path(printed.pop("figure")).read_bytes() == figure.content
    assert printed == {k: v for k, v in report.items() if k != "figure_url"}


def test_one_annotators_answers_of_one_kind_leave_them_without_a_fit_of_their_own(client, tmp_path):
    eid, pairs = stored_study(client, tmp_path, pairs=6)
    for p in pairs:  # "a" tells every pair apart, "b" none
        p.answers = [Answer("a", 1.0 if p.d_pref_x < p.d_pref_i else 0.0), Answer("b", 0.5)]
    answer(client, eid, pairs, ("a",))
    r = client.get(f"/api/v1/experiments/{eid}/study", headers=AUTH)
    assert r.status_code == 409 and "every answer was decided" in r.json()["detail"]
    answer(client, eid, pairs, ("b",))
    report = client.get(f"/api/v1/experiments/{eid}/study", headers=AUTH).json()
    assert report["annotators"]["b"] == {
        "threshold": None, "scale": None, "interval": None, "wrong_share": None, "pairs": None, "answers": 6,
        "decided": 0, "unfitted": "no answer was decided, so the answers place no threshold; the pairs' d_disc "
        f"({min(p.d_disc for p in pairs):.3f}-{max(p.d_disc for p in pairs):.3f}) must reach on both sides of it",
    }  # fmt: skip
    assert (
        report["annotators"]["a"]["threshold"] is None
        and "every answer was decided" in (report["annotators"]["a"]["unfitted"])
    )
    assert (report["answers"], report["decided"]) == (12, 6)
    loop = create(client)
    r = client.get(f"/api/v1/experiments/{loop['id']}/study", headers=AUTH)
    assert r.status_code == 409 and r.json()["detail"] == f"experiment {loop['id']} is not a study (its kind is 'loop')"
    assert client.get("/api/v1/experiments/999/study", headers=AUTH).status_code == 404


def test_a_new_experiment_takes_a_studys_fitted_threshold(client, tmp_path):
    eid, pairs = stored_study(client, tmp_path)
    body = {"annotator": "simulated", "threshold": f"study:{eid}"}
    r = client.post("/api/v1/experiments", json={"preset": "tiny", **body}, headers=AUTH)
    assert r.status_code == 409 and r.json()["detail"].startswith(f"threshold study:{eid}: study {eid} has no fit yet")

    answer_pairs(pairs, make_annotators("simulated", POSTURE, 0.25, 0.0, participants=2, seed=0))
    answer(client, eid, pairs, ("simulated-1",))  # one person's answers are enough for a fit
    fitted = client.get(f"/api/v1/experiments/{eid}/study", headers=AUTH).json()["threshold"]
    undecided = max(p.d_disc for p in pairs if p.answers[0].y == 0.5)
    decided = min(p.d_disc for p in pairs if p.answers[0].y != 0.5)
    assert undecided <= 0.25 < decided and undecided < fitted < decided  # Eq. d's step, placed between the pairs
    made = create(client, **body)
    assert (made["threshold"], made["config"]["threshold"]) == (fitted, fitted)
    assert made["config"]["threshold_source"] == f"study:{eid}"

    # `dapper run` against the same database resolves it the same way.
    from server.cli import parser

    args = parser().parse_args(["run", "--out", str(tmp_path / "run"), "--threshold", f"study:{eid}"])
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("DAPPER_DATABASE_URL", client.app.state.db.url)
        cfg = experiment_config(args)
    assert (cfg.threshold, cfg.threshold_source) == (fitted, f"study:{eid}")

    loop = create(client)
    for threshold, message in (
        (f"study:{loop['id']}", f"threshold study:{loop['id']}: experiment {loop['id']} is not a study"),
        ("study:999", "threshold study:999: no experiment 999 in the database"),
        (f"study:{tmp_path}", f"threshold study:{tmp_path} names a folder; through the API give study:ID"),
    ):
        r = client.post("/api/v1/experiments", json={"threshold": threshold}, headers=AUTH)
        assert r.status_code == 422 and r.json()["detail"].startswith(message), r.json()


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ({"check_share": 0.2}, "check_share must be 0 with kind study, got 0.2: a study's pairs are its only queries"),
        ({"study_grid": "5by5"}, "study_grid must be ROWSxCOLUMNS such as 5x5, got '5by5'"),
        ({"study_grid": "2x2", "study_pairs": 7}, "study_pairs 7 is more than the 6 distinct pairs of a grid of 4"),
        ({"task": "trot_only"}, "a study grid spans 2 features and task 'trot_only' has 4"),
    ],
)
def test_a_study_refuses_what_it_cannot_run(client, body, message):
    r = client.post("/api/v1/experiments", json={"preset": "tiny", "kind": "study", **body}, headers=AUTH)
    assert r.status_code == 422 and r.json()["detail"].startswith(message), r.json()


def test_a_study_asks_its_pairs_in_one_batch(client):
    made = create(client, kind="study", study_grid="3X2", study_pairs=9, labels_per_query=3)
    cfg = made["config"]
    assert (cfg["study_grid"], made["max_queries"], cfg["seed_queries"], cfg["seed_policies"]) == ("3x2", 9, 9, 6)
