"""Annotators through the REST API: leases, labels, undo, skips, the export, blinding, instructions, several
annotators per query and their agreement."""

from __future__ import annotations

import csv
import io
import json
import re

import numpy as np
import pytest
from rest_api import AUTH, BEYOND_64_BITS, add_queries, create

from trainer.annotators.base import Query
from trainer.features.tasks import FEATURE_NAMES
from trainer.store.annotator import DatabaseAnnotator
from trainer.store.media import MediaLayout


def step_features(body_height: float = 45.0) -> np.ndarray:
    """16 steps of per-step features with the trunk at ``body_height``, whatever the feature table's width."""
    f = np.zeros((16, len(FEATURE_NAMES)))
    f[:, FEATURE_NAMES.index("body_height")] = body_height
    return f


def test_the_batch_between_seeds_counts_the_seed_queries(client):
    e = create(client, queries_per_iteration=2, seed_queries=3)
    add_queries(client, e["id"], 1, iteration=0)  # the worker is still rendering the other two
    client.post(f"/api/v1/experiments/{e['id']}/start", headers=AUTH)
    first = client.get(f"/api/v1/experiments/{e['id']}/queries/next", params={"annotator": "ann"}).json()
    assert first["batch_total"] == 3


def test_labeling_flow(client):
    e = create(client, queries_per_iteration=2)
    add_queries(client, e["id"], 2)
    url = f"/api/v1/experiments/{e['id']}/queries/next"
    r = client.get(url, params={"annotator": "ann"})
    assert r.status_code == 409 and "not started" in r.json()["detail"]
    client.post(f"/api/v1/experiments/{e['id']}/start", headers=AUTH)
    first = client.get(url, params={"annotator": "ann"}).json()
    assert first["batch_total"] == 2 and first["batch_answered"] == 0 and first["max_queries"] == 20
    assert client.get(url, params={"annotator": "ann"}).json()["query_id"] == first["query_id"]
    second = client.get(url, params={"annotator": "bob"}).json()
    assert second["query_id"] != first["query_id"]
    assert client.get(url, params={"annotator": "cid"}).status_code == 204

    label = f"/api/v1/queries/{first['query_id']}/label"
    r = client.post(label, json={"choice": "left", "annotator": "ann"})
    assert r.status_code == 201 and r.json()["created"]
    assert r.json()["y"] == (1.0 if r.json()["left_is_x"] else 0.0)
    assert client.post(label, json={"choice": "left", "annotator": "ann"}).status_code == 200
    assert client.post(label, json={"choice": "right", "annotator": "ann"}).status_code == 409
    assert client.post(label, json={"choice": "up", "annotator": "ann"}).status_code == 422
    assert client.post("/api/v1/queries/999/label", json={"choice": "left", "annotator": "ann"}).status_code == 404
    r = client.post(f"/api/v1/queries/{second['query_id']}/label", json={"choice": "left", "annotator": "ann"})
    assert r.status_code == 409 and "not leased" in r.json()["detail"]

    assert client.delete(label, params={"annotator": "bob"}).status_code == 403
    assert client.delete(label, params={"annotator": "ann"}).json() == {"query_id": first["query_id"], "undone": True}
    assert client.post(label, json={"choice": "cant_decide", "annotator": "ann"}).json()["y"] == 0.5

    queries = client.get(f"/api/v1/experiments/{e['id']}/queries", params={"status": "labelled"}, headers=AUTH)
    assert [q["id"] for q in queries.json()] == [first["query_id"]] and queries.json()[0]["annotator"] == "ann"
    assert (
        client.get(f"/api/v1/experiments/{e['id']}/queries", params={"status": "odd"}, headers=AUTH).status_code == 422
    )
    lines = client.get(f"/api/v1/experiments/{e['id']}/export", headers=AUTH).text.splitlines()
    assert [json.loads(line)["choice"] for line in lines] == ["cant_decide"]  # one record per label
    assert client.get(f"/api/v1/experiments/{e['id']}", headers=AUTH).json()["metrics"]["labels"] == 1


def test_the_export_is_one_record_per_label_as_json_lines_or_csv(client):
    e = create(client)
    add_queries(client, e["id"], 3)
    client.post(f"/api/v1/experiments/{e['id']}/start", headers=AUTH)
    for annotator, choice in (("ann", "left"), ("bob", "cant_decide")):
        q = client.get(f"/api/v1/experiments/{e['id']}/queries/next", params={"annotator": annotator}).json()
        client.post(f"/api/v1/queries/{q['query_id']}/label", json={"choice": choice, "annotator": annotator})
    url = f"/api/v1/experiments/{e['id']}/export"
    records = [json.loads(line) for line in client.get(url, headers=AUTH).text.splitlines()]
    assert [(r["annotator"], r["choice"]) for r in records] == [("ann", "left"), ("bob", "cant_decide")]
    first = records[0]
    assert first["y"] == (1.0 if first["left_is_x"] else 0.0) and records[1]["y"] == 0.5
    assert first["experiment_id"] == e["id"] and first["policy_x"].startswith("seed-")
    assert first["features_x"]["body_height"] == 45.0 and first["response_ms"] >= 0
    assert first["shown_at"].endswith("Z") and first["answered_at"].endswith("Z")
    assert first["shown_at"] <= first["answered_at"]
    table = list(csv.DictReader(io.StringIO(client.get(url, params={"format": "csv"}, headers=AUTH).text)))
    assert [row["choice"] for row in table] == ["left", "cant_decide"]
    assert float(table[0]["x_body_height"]) == 45.0 and table[0]["query_id"] == str(first["query_id"])
    assert client.get(url, params={"format": "xls"}, headers=AUTH).status_code == 422


def test_access_code_and_paused_experiments(client):
    e = create(client, access_code="s3cret")
    add_queries(client, e["id"], 1)
    client.post(f"/api/v1/experiments/{e['id']}/start", headers=AUTH)
    url = f"/api/v1/experiments/{e['id']}/queries/next"
    assert client.get(url, params={"annotator": "ann"}).status_code == 403
    q = client.get(url, params={"annotator": "ann", "code": "s3cret"}).json()
    client.post(f"/api/v1/experiments/{e['id']}/pause", headers=AUTH)
    r = client.post(
        f"/api/v1/queries/{q['query_id']}/label", json={"choice": "left", "annotator": "ann", "code": "s3cret"}
    )
    assert r.status_code == 409 and "paused" in r.json()["detail"]
    assert client.get("/api/v1/experiments/999/queries/next", params={"annotator": "a"}).status_code == 404
    assert client.get(url).status_code == 422  # no annotator name


def test_an_annotator_cannot_tell_the_sides_apart_from_what_it_can_reach(client, tmp_path):
    """Clip names, the query, the page state and the media it may fetch say nothing of which side is the new
    policy, which policies are compared or what their features are."""
    e = create(client)
    files = MediaLayout(tmp_path / "media").experiment(e["id"])

    def render(policy: str, episode: int) -> str:
        path = files.clip(policy, episode)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"webm")
        return files.relative(path)

    f = step_features()
    queries = [Query(k, 1, f"seed-{k:02d}", 2, "it-0001", k, f, f + 1) for k in range(4)]
    DatabaseAnnotator(client.app.state.db, e["id"], seed=0, media=files, render=render).request(queries)
    client.post(f"/api/v1/experiments/{e['id']}/start", headers=AUTH)
    seen = []
    for _ in queries:
        q = client.get(f"/api/v1/experiments/{e['id']}/queries/next", params={"annotator": "eve"})
        seen.append(q.text)
        for side in ("left_url", "right_url"):
            clip = client.get(q.json()[side])
            assert clip.status_code == 200 and clip.content == b"webm"
        client.post(f"/api/v1/queries/{q.json()['query_id']}/label", json={"choice": "left", "annotator": "eve"})
    seen.append(client.get(f"/api/v1/experiments/{e['id']}/annotation").text)
    seen.append(client.get(f"/label/{e['id']}").text)
    reachable = "\n".join(seen)
    for secret in ("seed-", "it-0001", "ep00", "policy", "features", "45.0", "left_is_x", "_x", '_i"'):
        assert secret not in reachable, secret
    assert not any("iteration" in json.loads(t) for t in seen[:4])  # how far the run is: a batch name only
    assert len({json.loads(t)["batch"] for t in seen[:4]}) == 1
    urls = [json.loads(t)[side] for t in seen[:4] for side in ("left_url", "right_url")]
    assert all(re.fullmatch(r"/media/experiments/\d+/clips/[0-9a-f]{32}\.webm", u) for u in urls)
    for private in ("run/config.json", "run/policies/index.json", "clip.key"):
        assert client.get(f"/media/experiments/{e['id']}/{private}").status_code == 401


def test_annotation_state_for_the_label_page(client):
    e = create(client, queries_per_iteration=4, access_code="c")
    add_queries(client, e["id"], 1)
    url = f"/api/v1/experiments/{e['id']}/annotation"
    assert client.get(url).status_code == 403
    state = client.get(url, params={"code": "c"}).json()
    assert state["status"] == "created" and "not started" in state["status_text"]
    assert (state["available"], state["answered_total"], state["max_queries"], state["human"]) == (1, 0, 20, True)
    client.post(f"/api/v1/experiments/{e['id']}/start", headers=AUTH)
    q = client.get(f"/api/v1/experiments/{e['id']}/queries/next", params={"annotator": "a", "code": "c"}).json()
    assert q["batch_total"] == 4, "the batch counts as planned while its queries are still being inserted"
    state = client.get(url, params={"code": "c"}).json()
    assert state["available"] == 0 and state["status_text"] is None
    with client.stream("GET", f"{url}/events", params={"code": "c"}) as r:
        first = next(r.iter_lines())
    assert first.startswith("data: ") and '"available": 0' in first

    scripted = create(client, annotator="simulated")
    client.post(f"/api/v1/experiments/{scripted['id']}/start", headers=AUTH)
    r = client.get(f"/api/v1/experiments/{scripted['id']}/queries/next", params={"annotator": "a"})
    assert r.status_code == 409 and "scripted 'simulated' annotator" in r.json()["detail"]
    assert client.get(f"/api/v1/experiments/{scripted['id']}/annotation").json()["human"] is False
    assert client.get("/api/v1/experiments/999/annotation").status_code == 404


def test_a_closed_tab_releases_its_lease(client):
    e = create(client)
    add_queries(client, e["id"], 1)
    client.post(f"/api/v1/experiments/{e['id']}/start", headers=AUTH)
    url = f"/api/v1/experiments/{e['id']}/queries/next"
    q = client.get(url, params={"annotator": "ann"}).json()
    assert client.get(url, params={"annotator": "bob"}).status_code == 204
    release = f"/api/v1/queries/{q['query_id']}/release"
    assert client.post(release, json={"annotator": "bob"}).json()["released"] is False  # not bob's to give
    assert client.post(release, json={"annotator": "ann"}).json() == {"query_id": q["query_id"], "released": True}
    assert client.post(release, json={"annotator": "ann"}).json()["released"] is False  # a repeat is harmless
    assert client.get(url, params={"annotator": "bob"}).json()["query_id"] == q["query_id"]
    assert client.post("/api/v1/queries/999/release", json={"annotator": "ann"}).status_code == 404
    assert client.post(release, json={}).status_code == 422


def test_a_skip_hands_the_query_back_unanswered_and_others_come_first_for_the_skipper(client):
    e = create(client, queries_per_iteration=3)
    f = step_features()
    loop = DatabaseAnnotator(client.app.state.db, e["id"], seed=0, undo_grace_s=0)  # what the worker reads
    loop.request([Query(k, 1, f"seed-{k:02d}", 0, "it-0001", k, f, f) for k in range(3)])
    client.post(f"/api/v1/experiments/{e['id']}/start", headers=AUTH)
    url = f"/api/v1/experiments/{e['id']}/queries/next"
    first = client.get(url, params={"annotator": "ann"}).json()["query_id"]
    skip = f"/api/v1/queries/{first}/skip"
    r = client.post(skip, json={"annotator": "ann"})
    assert r.status_code == 200 and r.json() == {"query_id": first, "skipped": True}
    status = {q["id"]: q["status"] for q in client.get(f"/api/v1/experiments/{e['id']}/queries", headers=AUTH).json()}
    assert status[first] == "pending", "the skip did not end the lease"
    assert client.post(skip, json={"annotator": "ann"}).json()["skipped"] is False  # a repeat changes nothing
    second = client.get(url, params={"annotator": "ann"}).json()["query_id"]
    assert second != first, "the skipper got the query they skipped while another was free"
    assert client.get(url, params={"annotator": "bob"}).json()["query_id"] == first  # anyone else may take it
    client.post(f"/api/v1/queries/{first}/label", json={"choice": "left", "annotator": "bob"})
    client.post(f"/api/v1/queries/{second}/label", json={"choice": "right", "annotator": "ann"})
    third = client.get(url, params={"annotator": "ann"}).json()["query_id"]
    assert third not in (first, second)

    # A skip is not a label: no answer, no count, nothing in the export, nothing for the loop.
    client.post(f"/api/v1/queries/{third}/skip", json={"annotator": "ann"})
    lines = client.get(f"/api/v1/experiments/{e['id']}/export", headers=AUTH).text.splitlines()
    assert sorted(json.loads(line)["query_id"] for line in lines) == sorted([first, second])
    assert client.get(f"/api/v1/experiments/{e['id']}", headers=AUTH).json()["metrics"]["labels"] == 2
    assert loop.collect() == {}, "the batch was handed to the loop with a skipped query in it"
    # Only what ann skipped is left: it comes back to ann (a batch is trained once all of it is answered).
    again = client.get(url, params={"annotator": "ann"}).json()
    # ann's own progress: one label of hers in the batch (bob answered the other), and this one left for her.
    assert again["query_id"] == third and (again["batch_answered"], again["batch_total"]) == (1, 2)
    r = client.post(f"/api/v1/queries/{third}/label", json={"choice": "cant_decide", "annotator": "ann"})
    assert r.status_code == 201
    assert client.get(url, params={"annotator": "ann"}).status_code == 204
    answers = loop.collect()  # the batch, whole, with the skipped query's later answer
    assert len(answers) == 3 and sum(y == 0.5 for y in answers.values()) == 1


def test_skipped_queries_come_back_the_longest_skipped_first(client):
    e = create(client)
    add_queries(client, e["id"], 2)
    client.post(f"/api/v1/experiments/{e['id']}/start", headers=AUTH)
    url = f"/api/v1/experiments/{e['id']}/queries/next"
    order = []
    for _ in range(4):
        q = client.get(url, params={"annotator": "ann"}).json()["query_id"]
        assert client.post(f"/api/v1/queries/{q}/skip", json={"annotator": "ann"}).json()["skipped"] is True
        order.append(q)
    assert order[0] != order[1] and order[2:] == order[:2], order  # no bouncing on one query


def test_bad_skips_are_refused(client):
    e = create(client, access_code="c")
    add_queries(client, e["id"], 2)
    client.post(f"/api/v1/experiments/{e['id']}/start", headers=AUTH)
    q = client.get(f"/api/v1/experiments/{e['id']}/queries/next", params={"annotator": "ann", "code": "c"}).json()
    skip = f"/api/v1/queries/{q['query_id']}/skip"
    assert client.post("/api/v1/queries/999/skip", json={"annotator": "ann", "code": "c"}).status_code == 404
    assert client.post(f"/api/v1/queries/{BEYOND_64_BITS}/skip", json={"annotator": "ann"}).status_code == 422
    assert client.post(skip, json={"annotator": "ann"}).status_code == 403  # no access code
    assert client.post(skip, json={"code": "c"}).status_code == 422  # no name
    assert client.post(skip, json={"annotator": "", "code": "c"}).status_code == 422
    assert client.post(skip, json={"annotator": "ann", "code": "c", "why": "boring"}).status_code == 422
    r = client.post(skip, json={"annotator": "bob", "code": "c"})
    assert r.status_code == 409 and "not leased" in r.json()["detail"]  # not bob's to skip
    client.post(f"/api/v1/queries/{q['query_id']}/label", json={"choice": "left", "annotator": "ann", "code": "c"})
    r = client.post(skip, json={"annotator": "ann", "code": "c"})
    assert r.status_code == 409 and "answered" in r.json()["detail"]
    other = client.get(f"/api/v1/experiments/{e['id']}/queries/next", params={"annotator": "ann", "code": "c"})
    client.post(f"/api/v1/experiments/{e['id']}/pause", headers=AUTH)
    r = client.post(f"/api/v1/queries/{other.json()['query_id']}/skip", json={"annotator": "ann", "code": "c"})
    assert r.status_code == 409 and "paused" in r.json()["detail"]


def test_instructions_round_trip_as_plain_text(client):
    text = "Look at the trunk height.\n\n<b>Skip</b> if a clip does not load & say so."
    e = create(client, instructions=text)
    assert e["instructions"] == text
    assert client.get(f"/api/v1/experiments/{e['id']}", headers=AUTH).json()["instructions"] == text
    state = client.get(f"/api/v1/experiments/{e['id']}/annotation").json()
    assert state["instructions"] == text  # as written: the page puts it in as text, never as HTML
    assert create(client)["instructions"] == ""
    assert client.get(f"/api/v1/experiments/{e['id'] + 1}/annotation").json()["instructions"] == ""
    r = client.post("/api/v1/experiments", json={"instructions": "x" * 5001}, headers=AUTH)
    assert r.status_code == 422 and "instructions" in r.text
    assert client.post("/api/v1/experiments", json={"instructions": ["a"]}, headers=AUTH).status_code == 422
    assert 'name="instructions"' in client.get("/experiments/new").text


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
    f = step_features()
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
