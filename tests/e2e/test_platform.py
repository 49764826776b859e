"""Server and worker as real processes on one SQLite file: headless runs, human labels over HTTP, kill -9."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import httpx
from live_platform import AUTH, free_port

from trainer.store.db import Database
from trainer.store.models import ExperimentRow
from trainer.store.settings import Settings


def test_headless_experiment_through_the_database(platform, tmp_path):
    platform.start_worker()
    eid = platform.experiment(annotator="simulated", threshold="small")
    e = platform.wait(eid, lambda e: e["status"] == "finished")
    assert e["metrics"]["labels"] == 10 and e["metrics"]["iterations"] == 2 and e["iteration"] == 2
    its = platform.http.get(f"/api/v1/experiments/{eid}/iterations", headers=AUTH).json()
    assert [it["iteration"] for it in its] == [1, 2] and all("d_pref" in it for it in its)
    policies = platform.http.get(f"/api/v1/experiments/{eid}/policies", headers=AUTH).json()
    learned = [p for p in policies if p["kind"] == "learned"]
    assert len(learned) == 2
    ckpt = platform.http.get(learned[0]["checkpoint_url"], headers=AUTH)
    assert ckpt.status_code == 200 and len(ckpt.content) > 1000
    queries = platform.http.get(f"/api/v1/experiments/{eid}/queries", headers=AUTH).json()
    assert len(queries) == 10 and all(q["annotator"] == "simulated-0.2" for q in queries)
    reference = tmp_path / "media" / "experiments" / str(eid)
    assert (reference / "reference.webm").is_file() and (reference / "reference.npz").is_file()


def test_annotators_over_http_and_a_killed_worker(platform):
    platform.start_worker()
    eid = platform.experiment(annotator="human")
    served: list[int] = []
    errors: list[str] = []
    stop = threading.Event()

    def annotator(name: str) -> None:
        with httpx.Client(base_url=platform.http.base_url, timeout=30) as http:
            while not stop.is_set():
                r = http.get(f"/api/v1/experiments/{eid}/queries/next", params={"annotator": name})
                if r.status_code != 200:
                    if r.status_code not in (204, 409):
                        errors.append(r.text)
                    stop.wait(0.2)
                    continue
                q = r.json()
                served.append(q["query_id"])
                assert q["left_url"] and q["right_url"] and q["reference_url"]
                r = http.post(f"/api/v1/queries/{q['query_id']}/label", json={"choice": "left", "annotator": name})
                if r.status_code not in (200, 201):
                    errors.append(r.text)

    # Kill the worker while it trains iteration 2's policy or waits for its labels, then start another.
    platform.wait(eid, lambda e: e["iteration"] >= 1 and e["metrics"]["pending"] > 0, timeout=300)
    threads = [threading.Thread(target=annotator, args=(f"ann{k}",)) for k in range(4)]
    for t in threads:
        t.start()
    try:
        platform.wait(eid, lambda e: e["metrics"]["iterations"] >= 1, timeout=300)
        platform.workers[-1].send_signal(signal.SIGKILL)
        platform.workers[-1].wait()
        platform.start_worker()
        e = platform.wait(eid, lambda e: e["status"] == "finished", timeout=400)
    finally:
        stop.set()
        for t in threads:
            t.join()
    assert errors == []
    assert e["metrics"]["labels"] == 10 and e["metrics"]["pending"] == 0
    queries = platform.http.get(f"/api/v1/experiments/{eid}/queries", headers=AUTH).json()
    assert len(queries) == 10 and len({q["id"] for q in queries}) == 10
    assert sorted(set(served)) == sorted(q["id"] for q in queries)  # every query reached an annotator
    r = platform.http.get(f"/api/v1/experiments/{eid}/queries/next", params={"annotator": "late"})
    assert r.status_code == 409 and "finished" in r.json()["detail"]


def test_two_workers_take_turns_over_three_experiments(platform):
    """With more running experiments than workers, none runs to its end while another waits for a worker, and
    the one whose labels are out with a person does not hold a worker while it waits for them."""
    scripted = [platform.experiment(annotator="simulated", max_queries=10) for _ in range(2)]  # 2 iterations
    human = platform.experiment(annotator="human")  # 2 iterations
    for k in range(2):
        platform.start_worker(worker_id=f"w{k}", threads=1)
    stop = threading.Event()
    answered: list[int] = []

    def person() -> None:
        with httpx.Client(base_url=platform.http.base_url, timeout=30) as http:
            while not stop.is_set():
                r = http.get(f"/api/v1/experiments/{human}/queries/next", params={"annotator": "pat"})
                if r.status_code != 200:
                    stop.wait(0.5)
                    continue
                q = r.json()["query_id"]
                http.post(f"/api/v1/queries/{q}/label", json={"choice": "left", "annotator": "pat"})
                answered.append(q)

    thread = threading.Thread(target=person)
    thread.start()
    try:
        for eid in (*scripted, human):
            platform.wait(eid, lambda e: e["status"] == "finished", timeout=600)
    finally:
        stop.set()
        thread.join()
    db = Database(Settings(data_dir=platform.env["DAPPER_DATA_DIR"]).url)
    with db.session() as s:
        done = {eid: [it.created_at for it in s.get(ExperimentRow, eid).iterations] for eid in (*scripted, human)}
    db.dispose()
    assert [len(done[eid]) for eid in (*scripted, human)] == [2, 2, 2] and len(answered) == 10
    first_finish = min(done[eid][-1] for eid in scripted)
    assert all(stamps[0] < first_finish for stamps in done.values()), done  # everyone had a turn before that


def test_dapper_up_runs_a_headless_experiment_and_stops_cleanly(tmp_path):
    port = free_port()
    env = {**os.environ, "DAPPER_DATA_DIR": str(tmp_path), "DAPPER_PORT": str(port)}
    env.pop("DAPPER_API_TOKEN", None)
    proc = subprocess.Popen(
        [sys.executable, "-m", "server.cli", "up", "--simulated", "small", "--preset", "tiny", "--max-queries", "10"],
        env=env,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        lines = [proc.stdout.readline() for _ in range(5)]
        assert lines[0].startswith(f"dapper is up: http://127.0.0.1:{port}")
        assert lines[2].split()[-1] == f"http://127.0.0.1:{port}/label/1"
        token = lines[4].rsplit(": ", 1)[1].strip()
        assert token == (tmp_path / "api_token").read_text().strip()
        assert lines[3].split()[-1] == f"http://127.0.0.1:{port}/experiments/1#token={token}"
        http = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30)
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:
            try:
                e = http.get("/api/v1/experiments/1", headers={"Authorization": f"Bearer {token}"}).json()
            except httpx.TransportError:
                e = {}
            if e.get("status") == "finished":
                break
            time.sleep(0.5)
        assert e["status"] == "finished" and e["metrics"]["labels"] == 10 and e["annotator"] == "simulated"
    finally:
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) is not None
