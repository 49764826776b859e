"""Platform benchmark: label latency under concurrent annotators, and the wait between two batches.

    python scripts/bench_platform.py latency [--annotators 20 --labels 25]
    python scripts/bench_platform.py wait [--preset fast]

`latency` starts `dapper serve` on a fresh SQLite file, stores annotators x labels queries, and lets that many
annotator threads lease (GET .../queries/next) and answer (POST /queries/{id}/label) over loopback HTTP until
none is left, each pausing ``--think`` seconds on average between answers (0 floods the server; people take
about 7 s per query in the paper's study), all starting at once or, with ``--stagger``, spread over one think
time; it prints p50/p95/max of both calls as the client saw them and of the POST inside the server (its
``Server-Timing`` header), and checks that no query was served twice.
`wait` starts server and worker on a human experiment, answers the first batch as soon as it appears, and
measures the seconds from the batch's last answer to the first query of the next batch. Each prints one JSON
object. Goals (issue 4): label POST p95 < 50 ms; wait <= 90 s on `fast`.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np

TOKEN = "bench-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(data: Path, *commands: list[str]) -> tuple[list[subprocess.Popen], httpx.Client]:
    port = free_port()
    env = {**os.environ, "DAPPER_DATA_DIR": str(data), "DAPPER_API_TOKEN": TOKEN, "DAPPER_PORT": str(port)}
    procs = [subprocess.Popen([sys.executable, "-m", *c], env=env, stdout=subprocess.DEVNULL) for c in commands]
    http = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=60)
    wait_healthy(http)
    return procs, http


def wait_healthy(http: httpx.Client) -> None:
    """Return once the server behind ``http`` answers its health check (30 s at most)."""
    for _ in range(300):
        try:
            if http.get("/api/v1/health").status_code == 200:
                return
        except httpx.TransportError:
            time.sleep(0.1)
    raise RuntimeError("the server did not start")


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        p.terminate()
        p.wait(timeout=30)


def percentiles(ms: list[float]) -> dict[str, float] | None:
    """n, p50, p95 and max of latencies in ms; None for none."""
    if not ms:
        return None
    a = np.array(ms)
    return {
        "n": len(a),
        "p50_ms": round(float(np.percentile(a, 50)), 2),
        "p95_ms": round(float(np.percentile(a, 95)), 2),
        "max_ms": round(float(a.max()), 2),
    }


def latency(annotators: int, labels: int, think: float, stagger: bool) -> dict:
    from trainer.annotators.base import Query
    from trainer.store.annotator import DatabaseAnnotator
    from trainer.store.db import Database

    with tempfile.TemporaryDirectory() as tmp:
        procs, http = _start(Path(tmp), ["server.cli", "serve"])
        try:
            body = {"annotator": "human", "preset": "tiny", "max_queries": annotators * labels}
            eid = http.post("/api/v1/experiments", json=body, headers=AUTH).json()["id"]
            http.post(f"/api/v1/experiments/{eid}/start", headers=AUTH)
            f = np.tile([45.0, 0.0, 0.4, 50.0, 50.0, 0.0], (128, 1))
            db = Database(f"sqlite:///{Path(tmp) / 'dapper.db'}", apply_migrations=False)
            DatabaseAnnotator(db, eid, seed=0).request(
                [Query(k, 1, "seed-00", 0, "it-0001", k, f, f) for k in range(annotators * labels)]
            )
            db.dispose()
            get_ms: list[float] = []
            post_ms: list[float] = []
            post_server_ms: list[float] = []
            served: list[int] = []
            failures: list[str] = []
            start = threading.Barrier(annotators)

            def annotator(name: str) -> None:
                rng = np.random.default_rng(int(name[1:]))
                with httpx.Client(base_url=http.base_url, timeout=60) as c:
                    start.wait()
                    if stagger and think:
                        time.sleep(rng.uniform(0, think))  # people do not all open the page in the same ms
                    while True:
                        t0 = time.perf_counter()
                        r = c.get(f"/api/v1/experiments/{eid}/queries/next", params={"annotator": name})
                        get_ms.append(1000 * (time.perf_counter() - t0))
                        if r.status_code == 204:
                            return
                        qid = r.json()["query_id"]
                        served.append(qid)
                        t0 = time.perf_counter()
                        r = c.post(f"/api/v1/queries/{qid}/label", json={"choice": "left", "annotator": name})
                        post_ms.append(1000 * (time.perf_counter() - t0))
                        post_server_ms.append(float(r.headers["server-timing"].split("dur=")[1]))
                        if r.status_code != 201:
                            failures.append(r.text)
                        if think:
                            time.sleep(rng.uniform(0.5 * think, 1.5 * think))

            threads = [threading.Thread(target=annotator, args=(f"a{k}",)) for k in range(annotators)]
            t0 = time.perf_counter()
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            wall = time.perf_counter() - t0
            labelled = http.get(f"/api/v1/experiments/{eid}", headers=AUTH).json()["metrics"]["labels"]
        finally:
            _stop(procs)
    return {
        "annotators": annotators,
        "think_s": think,
        "staggered_start": stagger,
        "queries": annotators * labels,
        "labels_stored": labelled,
        "served_twice": len(served) - len(set(served)),
        "failed_posts": len(failures),
        "labels_per_s": round(len(post_ms) / wall, 1),
        "post_label": percentiles(post_ms),
        "post_label_in_server": percentiles(post_server_ms),
        "get_next": percentiles(get_ms),
    }


def wait_between_batches(preset: str, timeout: float) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        procs, http = _start(Path(tmp), ["server.cli", "serve"], ["trainer.cli", "worker"])
        try:
            body = {"annotator": "human", "preset": preset, "max_queries": 20, "queries_per_iteration": 10}
            eid = http.post("/api/v1/experiments", json=body, headers=AUTH).json()["id"]
            http.post(f"/api/v1/experiments/{eid}/start", headers=AUTH)
            deadline = time.monotonic() + timeout
            answered, last_label_at, first_of_batch_2 = 0, None, None
            started = time.monotonic()
            batch1_ready = None
            while time.monotonic() < deadline and first_of_batch_2 is None:
                r = http.get(f"/api/v1/experiments/{eid}/queries/next", params={"annotator": "bench"})
                if r.status_code != 200:
                    time.sleep(0.2)
                    continue
                q = r.json()
                if q["iteration"] == 1:
                    batch1_ready = batch1_ready or time.monotonic() - started
                    http.post(f"/api/v1/queries/{q['query_id']}/label", json={"choice": "left", "annotator": "bench"})
                    answered += 1
                    last_label_at = time.monotonic()
                else:
                    first_of_batch_2 = time.monotonic()
            phases = http.get(f"/api/v1/experiments/{eid}/iterations", headers=AUTH).json()
        finally:
            _stop(procs)
    if first_of_batch_2 is None:
        raise RuntimeError(f"the second batch did not arrive within {timeout} s")
    return {
        "preset": preset,
        "first_batch_after_start_s": round(batch1_ready, 1),
        "wait_after_last_label_s": round(first_of_batch_2 - last_label_at, 1),
        "iteration_1_phases_s": {
            k: round(phases[0][k], 1) for k in ("policy_learning_s", "query_collection_s", "reward_update_s")
        }
        if phases
        else None,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("part", choices=("latency", "wait"))
    parser.add_argument("--annotators", type=int, default=20)
    parser.add_argument("--labels", type=int, default=25, help="labels per annotator")
    parser.add_argument(
        "--think",
        type=float,
        default=0.0,
        help="mean seconds an annotator takes between answers (0: as fast as the server allows)",
    )
    parser.add_argument(
        "--stagger",
        action="store_true",
        help="annotators start at random moments within one think time instead of all at once",
    )
    parser.add_argument("--preset", default="fast")
    parser.add_argument("--timeout", type=float, default=1200)
    args = parser.parse_args()
    if args.part == "latency":
        print(json.dumps(latency(args.annotators, args.labels, args.think, args.stagger), indent=2))
    else:
        print(json.dumps(wait_between_batches(args.preset, args.timeout), indent=2))


if __name__ == "__main__":
    main()
