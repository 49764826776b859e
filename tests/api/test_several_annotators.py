"""Several annotators through the REST API: per-annotator figures, labels per query aggregated with their
agreement, a query leased to as many people at once as it needs labels, and check queries that score each one."""

from __future__ import annotations

import json

import pytest
from rest_api import AUTH, add_queries, create, trot_features

from trainer.annotators.base import Query
from trainer.store.annotator import DatabaseAnnotator


def test_annotator_figures_against_hand_computed_values(client):
    """Answers, "can't decide" share, median response time (from the lease to the answer) and skips per person."""
    from datetime import timedelta

    from trainer.store.labels import lease_next_query, skip_query, submit_label
    from trainer.store.models import utcnow

    e = create(client, queries_per_iteration=5)
    add_queries(client, e["id"], 5)
    client.post(f"/api/v1/experiments/{e['id']}/start", headers=AUTH)
    t0 = utcnow()
    # ann answers three queries in 1, 3 and 8 s (one "can't decide"); bob skips one, then answers one in 2 s.
    plan = [("ann", "left", 1), ("ann", "cant_decide", 3), ("ann", "right", 8), ("bob", None, 0), ("bob", "left", 2)]
    with client.app.state.db.session() as s:
        for k, (who, choice, seconds) in enumerate(plan):
            now = t0 + timedelta(seconds=10 * k)
            q = lease_next_query(s, e["id"], who, 60.0, now=now)
            if choice is None:
                skip_query(s, q.id, who, now=now)
            else:
                submit_label(s, q.id, who, choice, now=now + timedelta(seconds=seconds))
    out = client.get(f"/api/v1/experiments/{e['id']}/annotators", headers=AUTH).json()
    figures = out["annotators"]
    assert [(f["name"], f["labels"], f["cant_decide_share"], f["median_response_ms"], f["skips"]) for f in figures] == [
        ("ann", 3, 1 / 3, 3000.0, 0),
        ("bob", 1, 0.0, 2000.0, 1),
    ]
    assert all(f["first_label_at"].endswith("Z") and f["first_label_at"] <= f["last_label_at"] for f in figures)
    assert (out["krippendorff_alpha"], out["queries_with_several_labels"], figures[0]["agreement"]) == (None, 0, None)
    assert client.get(f"/api/v1/experiments/{e['id']}/annotators").status_code == 401
    assert client.get("/api/v1/experiments/999/annotators", headers=AUTH).status_code == 404


def test_several_annotators_per_query_aggregated_and_their_agreement(client):
    """labels_per_query 2: a query goes to two different people, never twice to one, a third gets nothing; the loop
    takes the majority (a tie: can't decide); agreement against hand-computed values."""
    e = create(client, queries_per_iteration=4, labels_per_query=2)
    add_queries(client, e["id"], 4)
    client.post(f"/api/v1/experiments/{e['id']}/start", headers=AUTH)
    url = f"/api/v1/experiments/{e['id']}/queries/next"

    def answer(who: str, choice: str) -> int:
        q = client.get(url, params={"annotator": who}).json()
        r = client.post(f"/api/v1/queries/{q['query_id']}/label", json={"choice": choice, "annotator": who})
        assert r.status_code == 201, r.text
        return q["query_id"]

    # ann answers all four, then has nothing left; bob answers the same four; cid finds nothing.
    ann = [answer("ann", c) for c in ("left", "right", "left", "cant_decide")]
    assert client.get(url, params={"annotator": "ann"}).status_code == 204
    bob = [answer("bob", c) for c in ("left", "right", "right", "cant_decide")]
    assert sorted(ann) == sorted(bob)
    assert client.get(url, params={"annotator": "cid"}).status_code == 204
    queries = {q["id"]: q for q in client.get(f"/api/v1/experiments/{e['id']}/queries", headers=AUTH).json()}
    assert [(queries[q]["labels"], queries[q]["annotator"]) for q in ann] == [(2, "ann, bob")] * 4
    left_is_x = {q: queries[q]["left_is_x"] for q in ann}
    y_left = {q: 1.0 if left_is_x[q] else 0.0 for q in ann}
    expected = [y_left[ann[0]], 1.0 - y_left[ann[1]], 0.5, 0.5]  # agree, agree, a tie -> can't decide, agree
    assert [queries[q]["y"] for q in ann] == expected
    assert [queries[q]["choice"] for q in ann] == ["left", "right", None, "cant_decide"]
    # The export's shown_at is each person's own lease: ann saw every query before bob was shown any.
    records = [
        json.loads(line) for line in client.get(f"/api/v1/experiments/{e['id']}/export", headers=AUTH).text.splitlines()
    ]
    shown = {(r["annotator"], r["query_id"]): r["shown_at"] for r in records}
    assert all(r["shown_at"] <= r["answered_at"] for r in records)
    assert max(shown["ann", q] for q in ann) < min(shown["bob", q] for q in ann)

    # What the loop receives: the same aggregated labels, keyed by the loop's query ids.
    annotator = DatabaseAnnotator(client.app.state.db, e["id"], seed=0, undo_grace_s=0.0)
    annotator._outstanding = list(range(4))
    assert sorted(annotator.collect().values()) == sorted(expected)

    # Krippendorff's alpha (nominal) by hand: values per query (ann, bob), y in {0, 0.5, 1}; three pairs agree, one
    # pairs a 1 with a 0 (or 0 with 1). n = 8 pairable values; D_o = 2/8; with the query order above the counts are
    # {yl: 3, 1-yl: 3, 0.5: 2} when q1 and q2 put x on the same side, and D_e = 2 (3*3 + 3*2 + 3*2) / 56 = 0.75.
    ys = [(y_left[ann[0]], y_left[ann[0]]), (1 - y_left[ann[1]],) * 2, (y_left[ann[2]], 1 - y_left[ann[2]]), (0.5, 0.5)]
    values = [v for pair in ys for v in pair]
    counts = [values.count(v) for v in set(values)]
    n = len(values)
    expected_disagreement = (n * n - sum(c * c for c in counts)) / (n * (n - 1))
    alpha = 1 - (2 / n) / expected_disagreement
    out = client.get(f"/api/v1/experiments/{e['id']}/annotators", headers=AUTH).json()
    assert out["queries_with_several_labels"] == 4
    assert out["krippendorff_alpha"] == pytest.approx(alpha)
    assert {f["name"]: f["agreement"] for f in out["annotators"]} == {"ann": 0.75, "bob": 0.75}


def test_several_labels_per_query_need_people(client):
    r = client.post(
        "/api/v1/experiments", json={"annotator": "simulated", "labels_per_query": 2, "preset": "tiny"}, headers=AUTH
    )
    assert (
        r.status_code == 422
        and r.json()["detail"] == "labels_per_query above 1 needs people to answer: use annotator human"
    )


def test_a_query_is_leased_to_as_many_people_at_once_as_it_needs_labels(client):
    """labels_per_query 2 and a batch of one query: ann and bob hold it side by side, cid gets nothing; both answer,
    the query is labelled and aggregated, and nobody gets it twice."""
    e = create(client, queries_per_iteration=1, labels_per_query=2)
    add_queries(client, e["id"], 1)
    client.post(f"/api/v1/experiments/{e['id']}/start", headers=AUTH)
    url = f"/api/v1/experiments/{e['id']}/queries/next"
    ann = client.get(url, params={"annotator": "ann"}).json()
    bob = client.get(url, params={"annotator": "bob"}).json()
    assert ann["query_id"] == bob["query_id"]
    assert client.get(url, params={"annotator": "cid"}).status_code == 204
    assert client.get(url, params={"annotator": "ann"}).json()["query_id"] == ann["query_id"]  # a reload
    state = f"/api/v1/experiments/{e['id']}/annotation"
    assert client.get(state, params={"annotator": "cid"}).json()["available"] == 0
    (listed,) = client.get(f"/api/v1/experiments/{e['id']}/queries", params={"status": "leased"}, headers=AUTH).json()
    assert listed["id"] == ann["query_id"]

    label = f"/api/v1/queries/{ann['query_id']}/label"
    assert client.post(label, json={"choice": "left", "annotator": "ann"}).status_code == 201
    assert client.get(url, params={"annotator": "ann"}).status_code == 204  # never twice to one person
    assert client.get(state, params={"annotator": "ann"}).json()["available"] == 0
    assert client.get(url, params={"annotator": "cid"}).status_code == 204  # bob still holds the other place
    assert client.post(label, json={"choice": "left", "annotator": "bob"}).status_code == 201
    (done,) = client.get(f"/api/v1/experiments/{e['id']}/queries", headers=AUTH).json()
    assert (done["status"], done["labels"], done["annotator"]) == ("labelled", 2, "ann, bob")
    assert done["y"] == (1.0 if done["left_is_x"] else 0.0)
    loop = DatabaseAnnotator(client.app.state.db, e["id"], seed=0, undo_grace_s=0.0)
    loop._outstanding = [0]
    assert loop.collect() == {0: done["y"]}
    assert client.get(url, params={"annotator": "cid"}).status_code == 204


def test_an_expired_lease_goes_back_to_the_pool_and_stays_its_holders_until_then(client):
    """Two labels per query: ann's lease lapses; bob takes the other place and ann may still answer in hers. When a
    lapsed lease's place is wanted, it goes to whoever asks, and the late answer is refused."""
    from datetime import timedelta

    from trainer.store.errors import Conflict
    from trainer.store.labels import lease_next_query, submit_label
    from trainer.store.models import utcnow

    e = create(client, queries_per_iteration=2, labels_per_query=2)
    add_queries(client, e["id"], 2)
    client.post(f"/api/v1/experiments/{e['id']}/start", headers=AUTH)
    db, long_ago = client.app.state.db, utcnow() - timedelta(seconds=120)
    with db.session() as s:
        first = lease_next_query(s, e["id"], "ann", 60, now=long_ago).id
        assert lease_next_query(s, e["id"], "bob", 60).id == first  # its second place
    with db.session() as s:
        late = submit_label(s, first, "ann", "left")  # nobody needed ann's place: her answer counts
        assert late.created and late.label.response_ms >= 120_000
        second = lease_next_query(s, e["id"], "ann", 60, now=long_ago).id
        assert second != first
        assert lease_next_query(s, e["id"], "bob", 60).id == first  # bob's own lease comes back on a reload
        submit_label(s, first, "bob", "right")
        assert lease_next_query(s, e["id"], "bob", 60).id == second
        assert lease_next_query(s, e["id"], "cid", 60).id == second  # ann's lapsed place, wanted now
    with pytest.raises(Conflict, match="not leased to 'ann'"), db.session() as s:
        submit_label(s, second, "ann", "left")
    with db.session() as s:
        assert lease_next_query(s, e["id"], "ann", 60) is None  # both places are taken
    assert client.post(f"/api/v1/queries/{second}/release", json={"annotator": "cid"}).json()["released"]
    with db.session() as s:
        assert lease_next_query(s, e["id"], "ann", 60).id == second  # a released place is free at once
        assert lease_next_query(s, e["id"], "dan", 60) is None


def test_check_queries_look_like_any_other_and_score_each_annotator(client):
    """The known answer never reaches an annotator (same keys, same kind of clip names); the figures score it:
    eve answers every check on the wrong side (accuracy 0), ann rightly once and "can't decide" once (0.5)."""
    from trainer.loop.queries import CheckQuery

    e = create(client, queries_per_iteration=4, labels_per_query=2, check_share=0.5)
    f = trot_features()
    ordinary = [Query(k, 1, f"seed-{k:02d}", 0, "it-0001", k, f, f) for k in (0, 2)]
    checks = [CheckQuery(k, 1, "seed-05", k, f"seed-0{k}", 1, f, f, known_y=y) for k, y in ((1, 1.0), (3, 0.0))]
    DatabaseAnnotator(client.app.state.db, e["id"], seed=0).request(
        sorted([*ordinary, *checks], key=lambda q: q.query_id)
    )
    client.post(f"/api/v1/experiments/{e['id']}/start", headers=AUTH)
    listed = {q["id"]: q for q in client.get(f"/api/v1/experiments/{e['id']}/queries", headers=AUTH).json()}
    assert sorted(q["known_y"] for q in listed.values() if q["known_y"] is not None) == [0.0, 1.0]

    def right_side(q: dict) -> str:
        return "left" if (q["known_y"] == 1.0) == q["left_is_x"] else "right"

    served: dict[str, list[dict]] = {"check": [], "own": []}
    wrong = {"left": "right", "right": "left"}
    for who in ("eve", "ann"):
        for _ in range(4):
            shown = client.get(f"/api/v1/experiments/{e['id']}/queries/next", params={"annotator": who})
            q = listed[shown.json()["query_id"]]
            served["own" if q["known_y"] is None else "check"].append(shown.json())
            if q["known_y"] is None:
                choice = "left"
            elif who == "eve":
                choice = wrong[right_side(q)]
            else:
                choice = right_side(q) if q["known_y"] == 1.0 else "cant_decide"
            client.post(f"/api/v1/queries/{q['id']}/label", json={"choice": choice, "annotator": who})
    assert {frozenset(r) for r in served["check"]} == {frozenset(r) for r in served["own"]}
    assert all(word not in json.dumps(served["check"]) for word in ("known", "check"))
    figures = {
        a["name"]: a for a in client.get(f"/api/v1/experiments/{e['id']}/annotators", headers=AUTH).json()["annotators"]
    }
    assert (figures["eve"]["checks"], figures["eve"]["check_accuracy"]) == (2, 0.0)
    assert (figures["ann"]["checks"], figures["ann"]["check_accuracy"]) == (2, 0.5)
    records = [
        json.loads(line) for line in client.get(f"/api/v1/experiments/{e['id']}/export", headers=AUTH).text.splitlines()
    ]
    assert sorted(r["known_y"] is not None for r in records) == [False] * 4 + [True] * 4
