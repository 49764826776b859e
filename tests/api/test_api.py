"""The REST API on a real SQLite file migrated by Alembic: the spec, auth, bad input, experiments and their
settings, policies, media and pages."""

from __future__ import annotations

import pytest
from rest_api import AUTH, BEYOND_64_BITS, TOKEN, add_queries, create

from trainer.store.models import IterationRow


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
    "check_share": 0.2,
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
    "study_grid": "3x2",
    "study_pairs": 8,
}
"""A value other than the default for every setting the API and the form offer, but ``kind``: a study refuses some
of these and sets others (tests/api/test_study_api.py and the browser test create studies)."""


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
    assert {*SETTINGS, "kind"} == {opt.name for opt in API_OPTIONS}
    schema = client.get("/openapi.json").json()["components"]["schemas"]["ExperimentCreate"]["properties"]
    assert set(schema) == {*SETTINGS, "kind", "name", "access_code", "instructions"}
    form = client.get("/experiments/new").text
    assert all(f'name="{name}"' in form for name in (*SETTINGS, "kind"))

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


def test_pages_are_served(client):
    assert client.get("/", follow_redirects=False).headers["location"] == "/experiments"
    for path in ("/experiments", "/experiments/new", "/experiments/1"):
        r = client.get(path)
        assert r.status_code == 200 and "text/html" in r.headers["content-type"]
    assert client.get("/label/1").status_code == 404
    create(client)
    assert "label.js" in client.get("/label/1").text
    assert client.get("/static/label.js").status_code == 200
