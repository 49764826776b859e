"""One annotator through the REST API: leases, labels, undo, skips, the export, blinding, instructions
(several annotators per query: test_several_annotators.py)."""

from __future__ import annotations

import csv
import io
import json
import re

from rest_api import AUTH, BEYOND_64_BITS, add_queries, create, trot_features

from trainer.annotators.base import Query
from trainer.store.annotator import DatabaseAnnotator
from trainer.store.media import MediaLayout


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

    f = trot_features()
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
    f = trot_features()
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
