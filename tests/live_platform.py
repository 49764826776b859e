"""A live platform for the tests: `dapper serve` and `dapper worker` as real processes on one data folder."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

TOKEN = "platform-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Platform:
    def __init__(self, data: Path) -> None:
        self.port = free_port()
        self.env = {
            **os.environ,
            "DAPPER_DATA_DIR": str(data),
            "DAPPER_API_TOKEN": TOKEN,
            "DAPPER_PORT": str(self.port),
            "DAPPER_LEASE_SECONDS": "20",
        }
        self.server = subprocess.Popen([sys.executable, "-m", "server.cli", "serve"], env=self.env)
        self.workers: list[subprocess.Popen] = []
        self.http = httpx.Client(base_url=f"http://127.0.0.1:{self.port}", timeout=30)
        for _ in range(200):
            try:
                if self.http.get("/api/v1/health").status_code == 200:
                    break
            except httpx.TransportError:
                time.sleep(0.1)
        else:
            self.close()
            raise RuntimeError("server did not come up")

    def start_worker(self, worker_id: str | None = None, threads: int | None = None) -> subprocess.Popen:
        """One more `dapper worker` on the platform's data folder (``DAPPER_WORKER_ID`` and
        ``DAPPER_WORKER_THREADS`` when given)."""
        env = dict(self.env)
        if worker_id is not None:
            env["DAPPER_WORKER_ID"] = worker_id
        if threads is not None:
            env["DAPPER_WORKER_THREADS"] = str(threads)
        worker = subprocess.Popen(
            [sys.executable, "-m", "trainer.cli", "worker"],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        self.workers.append(worker)
        return worker

    def experiment(self, **body) -> int:
        body = {"preset": "tiny", "max_queries": 10, "queries_per_iteration": 5, "seed_queries": 0, **body}
        r = self.http.post("/api/v1/experiments", json=body, headers=AUTH)
        assert r.status_code == 201, r.text
        eid = r.json()["id"]
        assert self.http.post(f"/api/v1/experiments/{eid}/start", headers=AUTH).status_code == 200
        return eid

    def get(self, eid: int) -> dict:
        return self.http.get(f"/api/v1/experiments/{eid}", headers=AUTH).json()

    def wait(self, eid: int, until, timeout: float = 300) -> dict:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            e = self.get(eid)
            if until(e):
                return e
            assert e["status"] != "failed", e["message"]
            time.sleep(0.5)
        raise AssertionError(f"timed out; last state {e}")

    def close(self) -> None:
        """Stop every process; one that ignores TERM for 20 s is killed, so no test leaves a server behind."""
        for p in (*self.workers, self.server):
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
        self.http.close()
