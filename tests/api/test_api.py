"""The REST API on a real SQLite file migrated by Alembic: every route, auth and bad input."""

from __future__ import annotations

import csv
import io
import json
import re

import numpy as np
import pytest
from fastapi.testclient import TestClient

from server.main import create_app
from trainer.annotators.base import Query
from trainer.store.annotator import DatabaseAnnotator
from trainer.store.media import MediaLayout
from trainer.store.models import IterationRow
from trainer.store.settings import Settings

TOKEN = "test-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture
def client(tmp_path, database_url):
    settings = Settings(data_dir=tmp_path, api_token=TOKEN, lease_seconds=60, database_url=database_url)
    with TestClient(create_app(settings)) as c:
        yield c


def create(client, **body) -> dict:
    r = client.post(
        "/api/v1/experiments", json={"preset": "tiny", "max_queries": 20, "annotator": "human", **body}, headers=AUTH
    )
    assert r.status_code == 201, r.text
    return r.json()


def add_queries(client, experiment_id: int, n: int, iteration: int = 1) -> None:
    f = np.tile([45.0, 0.0, 0.4, 50.0, 50.0, 0.0], (16, 1))
    other = "it-0001" if iteration else "seed-09"
    qs = [Query(k, iteration, f"seed-{k:02d}", 0, other, k, f, f) for k in range(n)]
    DatabaseAnnotator(client.app.state.db, experiment_id, seed=0).request(qs)


def test_health_and_openapi(client):
    r = client.get("/api/v1/health")
    assert r.json() == {"status": "ok"} and r.headers["server-timing"].startswith("app;dur=")
    assert "/api/v1/experiments" in client.get("/openapi.json").json()["paths"]


def test_the_openapi_spec_declares_the_bearer_token_so_docs_can_authorize(client):
    spec = client.get("/openapi.json").json()
    ((name, scheme),) = spec["components"]["securitySchemes"].items()
    assert (scheme["type"], scheme["scheme"]) == ("http", "bearer") and "DAPPER_API_TOKEN" in scheme["description"]
    assert spec["paths"]["/api/v1/experiments"]["get"]["security"] == [{name: []}]
    assert "security" not in spec["paths"]["/api/v1/experiments/{experiment_id}/queries/next"]["get"]
    # What Swagger UI sends after Authorize is what the researcher endpoints accept.
    assert client.get("/api/v1/experiments", headers={"Authorization": f"bearer {TOKEN}"}).status_code == 200


def test_every_json_endpoint_declares_its_response(client):
    """Typed responses: the spec says what each endpoint returns, so clients and fuzzers can check it."""
    untyped = []
    for path, operations in client.get("/openapi.json").json()["paths"].items():
        for method, op in operations.items():
            for status, response in op["responses"].items():
                schema = response.get("content", {}).get("application/json", {}).get("schema")
                if status.startswith("2") and schema is not None:
                    inner = schema.get("items", schema)
                    if "$ref" not in inner and "anyOf" not in inner:
                        untyped.append(f"{method.upper()} {path}")
    assert untyped == []


@pytest.mark.parametrize("headers", [{}, {"Authorization": "Bearer nope"}, {"Authorization": TOKEN}])
def test_researcher_endpoints_need_the_token(client, headers):
    r = client.get("/api/v1/experiments", headers=headers)
    assert r.status_code == 401 and "token" in r.json()["detail"]


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ({"method": "ppo"}, "choose one of: dapper"),
        ({"task": "gallop"}, "choose one of: posture"),
        ({"threshold": "huge"}, "small, medium, large"),
        ({"preset": "huge"}, "choose one of: tiny, fast, paper"),
        ({"annotator": "gpt"}, "annotator"),
        ({"max_queries": 0}, "max_queries"),
        ({"seed_queries": 46}, "exceeds the 45 pairs of 10 seeds"),
        ({"seed": 2**70}, "seed"),  # overflowed SQLite's integer: a 500 the fuzzer found
        ({"seed": -1}, "seed"),
        ({"colour": "red"}, "colour"),
    ],
)
def test_bad_experiments_are_422_with_a_message(client, body, message):
    r = client.post("/api/v1/experiments", json=body, headers=AUTH)
    assert r.status_code == 422 and message in r.json()["detail"]


SETTINGS = {
    "method": "dapper-dm",
    "task": "low_crawl",
    "targets": {"body_height": 35.0, "gait_cycle_fl": 0.4},
    "annotator": "human",
    "threshold": 0.25,
    "preset": "tiny",
    "seed": 7,
    "max_queries": 30,
    "queries_per_iteration": 5,
    "labels_per_query": 3,
    "aggregation": "mean",
    "alpha": 2.0,
    "beta": 0.4,
    "seed_policies": 6,
    "convergence": 0.03,
    "stop_at_convergence": False,
    "deadlock_breaker": False,
    "ties": False,
    "reward_scale": 0.2,
    "rd_partners": 12,
    "rd_every": 4,
    "seed_queries": 4,
    "seed_design": "stratified",
    "standardise_diversity": True,
    "init_spread": 0.25,
    "ppo_iterations": 3,
}
"""A value other than the default for every setting the API and the form offer."""


def _cli_flags(settings: dict) -> list[str]:
    flags = []
    for name, value in settings.items():
        flag = name.replace("_", "-")
        if isinstance(value, dict):
            value = ",".join(f"{k}={v}" for k, v in value.items())
        flags += [f"--{flag}" if value else f"--no-{flag}"] if isinstance(value, bool) else [f"--{flag}", str(value)]
    return flags


def test_every_setting_is_settable_from_the_api_the_form_and_the_command_line(client, tmp_path):
    from server.cli import parser as dapper_parser
    from server.schemas import API_OPTIONS
    from trainer.cli import experiment_config

    # One list: the request schema and the form offer the API's settings; `dapper run` and `dapper up` take them
    # as flags (`up` answers by a person or by --simulated THRESHOLD instead of --annotator and --threshold).
    assert set(SETTINGS) == {opt.name for opt in API_OPTIONS}
    schema = client.get("/openapi.json").json()["components"]["schemas"]["ExperimentCreate"]["properties"]
    assert set(schema) == {*SETTINGS, "name", "access_code", "instructions"}
    form = client.get("/experiments/new").text
    assert all(f'name="{name}"' in form for name in SETTINGS)

    made = create(client, **SETTINGS)
    assert {k: made["config"][k] for k in SETTINGS} == SETTINGS
    machine = {"nthread": 2, "poll_interval": 0.5}
    run = dapper_parser().parse_args(["run", "--out", str(tmp_path), *_cli_flags(SETTINGS | machine)])
    assert experiment_config(run).to_dict() == made["config"] | machine
    answered = {k: v for k, v in SETTINGS.items() if k not in ("annotator", "threshold")}
    up = dapper_parser().parse_args(["up", *_cli_flags(answered)])
    assert experiment_config(up, annotator="human", threshold=0.25).to_dict() == made["config"] | {
        "nthread": None,
        "poll_interval": 1.0,
    }


@pytest.mark.parametrize(
    ("name", "value"), [("beta", 2), ("task", "gallop"), ("seed", -1), ("seed_design", "grid"), ("threshold", "huge")]
)
def test_a_bad_setting_reads_the_same_from_the_api_and_the_command_line(client, tmp_path, capsys, name, value):
    from trainer.cli import main

    detail = client.post("/api/v1/experiments", json={name: value}, headers=AUTH).json()["detail"]
    assert main(["run", "--out", str(tmp_path / "run"), f"--{name.replace('_', '-')}", str(value)]) == 2
    assert capsys.readouterr().err.strip() == f"dapper: error: {detail}"
    assert not (tmp_path / "run").exists()


BEYOND_64_BITS = 8313050891754043080704


@pytest.mark.parametrize(
    ("method", "url"),
    [
        ("GET", f"/api/v1/experiments/{BEYOND_64_BITS}/export"),
        ("GET", f"/api/v1/experiments/{BEYOND_64_BITS}/policies"),
        ("GET", f"/api/v1/experiments/1/policies/{BEYOND_64_BITS}/checkpoint"),
        ("POST", f"/api/v1/experiments/1/reference/{BEYOND_64_BITS}"),
        ("GET", f"/api/v1/experiments/{BEYOND_64_BITS}/queries/next?annotator=eve"),
        ("POST", f"/api/v1/queries/{BEYOND_64_BITS}/label"),
        ("GET", f"/label/{BEYOND_64_BITS}"),
        ("GET", "/api/v1/experiments/0"),
        ("GET", "/api/v1/experiments/-3"),
    ],
)
def test_ids_outside_the_rows_range_are_refused_not_500(client, method, url):
    """Ids beyond 64 bits overflowed the database driver (a fuzzer found four such 500s)."""
    create(client)
    r = client.request(method, url, headers=AUTH, json={"annotator": "eve", "choice": "left"})
    assert r.status_code == 422, r.text
    assert "_id" in r.json()["detail"]


def test_experiment_lifecycle(client):
    e = create(client, name="study 1")
    assert e["status"] == "created" and e["threshold"] == 0.3 and e["metrics"]["labels"] == 0
    assert client.get(f"/api/v1/experiments/{e['id']}", headers=AUTH).json()["name"] == "study 1"
    assert [x["id"] for x in client.get("/api/v1/experiments", headers=AUTH).json()] == [e["id"]]
    for action, status in (("start", "running"), ("pause", "paused"), ("resume", "running"), ("stop", "stopped")):
        r = client.post(f"/api/v1/experiments/{e['id']}/{action}", headers=AUTH)
        assert r.status_code == 200 and r.json()["status"] == status
    r = client.post(f"/api/v1/experiments/{e['id']}/resume", headers=AUTH)
    assert r.status_code == 409 and "stopped" in r.json()["detail"]
    assert client.post(f"/api/v1/experiments/{e['id']}/explode", headers=AUTH).status_code == 422
    assert client.get("/api/v1/experiments/999", headers=AUTH).status_code == 404
    assert client.get(f"/api/v1/experiments/{e['id']}/progress", headers=AUTH).json()["status"] == "stopped"


def test_every_timestamp_comes_back_in_utc_with_its_zone(client):
    """SQLite keeps no zone: times read back from it came without their Z after the first request."""
    e = create(client)
    client.post(f"/api/v1/experiments/{e['id']}/start", headers=AUTH)
    again = client.get(f"/api/v1/experiments/{e['id']}", headers=AUTH).json()
    add_queries(client, e["id"], 1)
    leased = client.get(f"/api/v1/experiments/{e['id']}/queries/next", params={"annotator": "eve"}).json()
    stamps = [e["created_at"], again["created_at"], again["updated_at"], leased["lease_expires_at"]]
    assert all(t.endswith("Z") for t in stamps), stamps
    assert again["created_at"] == e["created_at"]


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


def test_policies_iterations_and_media(client, tmp_path):
    e = create(client)
    assert client.get(f"/api/v1/experiments/{e['id']}/iterations", headers=AUTH).json() == []
    if client.app.state.db.url.startswith("sqlite"):  # older SQLite rows hold NaN: pydantic sends null
        with client.app.state.db.session() as s:
            s.add(IterationRow(experiment_id=e["id"], index=1, metrics={"iteration": 1, "loss": float("nan")}))
        its = client.get(f"/api/v1/experiments/{e['id']}/iterations", headers=AUTH)
        assert its.status_code == 200 and its.json() == [{"iteration": 1, "loss": None}]
    add_queries(client, e["id"], 1)
    policies = client.get(f"/api/v1/experiments/{e['id']}/policies", headers=AUTH).json()
    assert {p["key"] for p in policies} == {"seed-00", "it-0001"}
    r = client.get(policies[0]["checkpoint_url"], headers=AUTH)
    assert r.status_code == 404 and "not on disk" in r.json()["detail"]
    clip = tmp_path / "media" / "experiments" / "1" / "clips" / "0123abcd.webm"
    clip.parent.mkdir(parents=True)
    clip.write_bytes(bytes(range(256)) * 4)
    r = client.get("/media/experiments/1/clips/0123abcd.webm", headers={"Range": "bytes=10-19"})
    assert r.status_code == 206 and r.content == bytes(range(10, 20)) and r.headers["content-type"] == "video/webm"
    (tmp_path / "secret.webm").write_bytes(b"x")
    for path in ("/media/../secret.webm", "/media/%2e%2e/secret.webm", "/media/experiments/1/clips/none.webm"):
        assert client.get(path, headers=AUTH).status_code == 404
    # The run folder tells the answer key (every policy's features): the researcher's only.
    config = tmp_path / "media" / "experiments" / "1" / "run" / "config.json"
    config.parent.mkdir(parents=True)
    config.write_text("{}")
    assert client.get("/media/experiments/1/run/config.json").status_code == 401
    assert client.get("/media/experiments/1/run/config.json", headers=AUTH).json() == {}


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

    f = np.tile([45.0, 0.0, 0.4, 50.0, 50.0, 0.0], (16, 1))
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


def test_reference_clip_upload_and_pick(client):
    e = create(client)
    url = f"/api/v1/experiments/{e['id']}/reference"
    webm = b"\x1a\x45\xdf\xa3" + b"\0" * 100
    assert client.put(url, content=webm, headers={**AUTH, "Content-Type": "video/mp4"}).status_code == 415
    assert client.put(url, content=b"not a clip", headers={**AUTH, "Content-Type": "video/webm"}).status_code == 422
    r = client.put(url, content=webm, headers={**AUTH, "Content-Type": "video/webm"})
    assert r.status_code == 200 and client.get(r.json()["reference_url"]).content == webm
    add_queries(client, e["id"], 1)
    policies = client.get(f"/api/v1/experiments/{e['id']}/policies", headers=AUTH).json()
    r = client.post(f"{url}/{policies[0]['id']}", headers=AUTH)
    assert r.status_code == 409 and "no rendered clip" in r.json()["detail"]
    assert client.post(f"{url}/999", headers=AUTH).status_code == 404
    client.post(f"/api/v1/experiments/{e['id']}/start", headers=AUTH)
    q = client.get(f"/api/v1/experiments/{e['id']}/queries/next", params={"annotator": "a"}).json()
    assert q["reference_url"].endswith("reference_upload.webm")


def test_progress_stream(client):
    e = create(client)
    with client.stream("GET", f"/api/v1/experiments/{e['id']}/events", headers=AUTH) as r:
        assert r.headers["content-type"].startswith("text/event-stream")
        first = next(r.iter_lines())
    assert first.startswith("data: ") and '"status": "created"' in first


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


def test_pages_are_served(client):
    assert client.get("/", follow_redirects=False).headers["location"] == "/experiments"
    for path in ("/experiments", "/experiments/new", "/experiments/1"):
        r = client.get(path)
        assert r.status_code == 200 and "text/html" in r.headers["content-type"]
    assert client.get("/label/1").status_code == 404
    create(client)
    assert "label.js" in client.get("/label/1").text
    assert client.get("/static/label.js").status_code == 200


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
    f = np.tile([45.0, 0.0, 0.4, 50.0, 50.0, 0.0], (16, 1))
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
    assert again["query_id"] == third and again["batch_answered"] == 2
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


def _policy_on_disk(client, tmp_path, experiment_id: int, key: str, policy) -> int:
    """A policy row whose checkpoint is on disk, as the worker's mirror of the archive leaves it; its id."""
    from trainer.store.models import PolicyRow

    files = MediaLayout(tmp_path / "media").experiment(experiment_id)
    policy.save(files.checkpoint(key))
    with client.app.state.db.session() as s:
        row = PolicyRow(
            experiment_id=experiment_id,
            key=key,
            kind="learned",
            iteration=1,
            checkpoint=files.relative(files.checkpoint(key)),
            features={},
        )
        s.add(row)
        s.flush()
        return row.id


def test_a_policy_downloads_as_onnx_that_onnxruntime_runs_like_torch(client, tmp_path, monkeypatch):
    import tempfile

    import onnxruntime

    from trainer.export import INPUT, META_KEY, OUTPUT, record_observations
    from trainer.preference.archive import seed_policy
    from trainer.sim.gait import N_GAIT_ACTIONS

    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))  # where the server writes the export it sends
    e = create(client)
    policy = seed_policy(np.linspace(-0.5, 0.5, N_GAIT_ACTIONS))
    policy_id = _policy_on_disk(client, tmp_path, e["id"], "it-0001", policy)
    url = f"/api/v1/experiments/{e['id']}/policies/{policy_id}/export"
    assert client.get(url).status_code == 401
    r = client.get(url, headers=AUTH)
    assert r.status_code == 200, r.text
    assert r.headers["content-disposition"] == f'attachment; filename="experiment_{e["id"]}_it-0001.onnx"'
    session = onnxruntime.InferenceSession(r.content, providers=["CPUExecutionProvider"])
    assert json.loads(session.get_modelmeta().custom_metadata_map[META_KEY]) == policy.meta
    obs = record_observations(policy, episodes=2, steps=16)
    (actions,) = session.run([OUTPUT], {INPUT: obs})
    assert np.abs(actions - policy(obs)).max() < 1e-5
    assert not list(scratch.iterdir())  # the temporary export went with the response

    r = client.get(url, params={"format": "torchscript"}, headers=AUTH)
    assert r.status_code == 200 and r.headers["content-disposition"].endswith('_it-0001.pt"')
    checkpoint = MediaLayout(tmp_path / "media").experiment(e["id"]).checkpoint("it-0001")
    assert r.content == checkpoint.read_bytes()


def test_a_policy_export_refuses_bad_requests_with_404_or_422(client, tmp_path):
    from trainer.preference.archive import seed_policy

    e, other = create(client), create(client)
    add_queries(client, e["id"], 1)  # policy rows without checkpoints on disk
    listed = client.get(f"/api/v1/experiments/{e['id']}/policies", headers=AUTH).json()
    policy_id = _policy_on_disk(client, tmp_path, e["id"], "it-0002", seed_policy(np.zeros(4)))
    base = f"/api/v1/experiments/{e['id']}/policies"
    for url, status, detail in (
        (f"{base}/{listed[0]['id']}/export", 404, "not on disk"),
        (f"{base}/999/export", 404, "no policy 999"),
        (f"/api/v1/experiments/{other['id']}/policies/{policy_id}/export", 404, "no policy"),
        (f"/api/v1/experiments/999/policies/{policy_id}/export", 404, "no experiment 999"),
        (f"{base}/{policy_id}/export?format=tflite", 422, None),
        (f"{base}/{BEYOND_64_BITS}/export", 422, None),
    ):
        r = client.get(url, headers=AUTH)
        assert r.status_code == status, (url, r.text)
        assert detail is None or detail in r.json()["detail"]
    checkpoint = MediaLayout(tmp_path / "media").experiment(e["id"]).checkpoint("it-0002")
    checkpoint.write_bytes(b"not a policy")
    r = client.get(f"{base}/{policy_id}/export", headers=AUTH)
    assert r.status_code == 422 and "is not a saved policy" in r.json()["detail"]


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
