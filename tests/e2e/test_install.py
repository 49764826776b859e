"""A plain install, not the editable one of the checkout, starts the platform: the wheel must carry the migrations.

The wheel is built from a copy of the checkout (an in-tree build would leave build/ behind, whose stale files end
up in later wheels) and installed with ``--target``, without dependencies: the .venv already has them, and
installing torch again would take minutes and the network.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import httpx
import pytest
from live_platform import AUTH, TOKEN, free_port

CHECKOUT = Path(__file__).resolve().parents[2]
PACKAGES = ("trainer", "server", "labeling_ui", "dapper_client")
MIGRATIONS = "trainer/store/migrations"
NOT_SOURCE = shutil.ignore_patterns(
    ".git", ".venv", "build", "dist", "*.egg-info", "__pycache__", "*.pyc", ".*_cache", "data", "runs"
)
"""What a fresh clone lacks: version control, environments, build outputs, caches and the data of local runs."""

WHERE = """
import json, alembic.command, dapper_client, labeling_ui, server, trainer
from trainer.store.db import ALEMBIC_DIR
print(json.dumps({"trainer": trainer.__file__, "server": server.__file__, "labeling_ui": labeling_ui.__file__,
                  "dapper_client": dapper_client.__file__,
                  "alembic": alembic.command.__file__, "migrations": str(ALEMBIC_DIR)}))
"""
"""Where the subprocess environment imports the project and Alembic from, and where db.py finds the migrations."""


def run(*cmd: str | Path, **kwargs) -> subprocess.CompletedProcess:
    """Run a command and fail with its output, so that a broken build or install says why."""
    result = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=120, **kwargs)
    assert result.returncode == 0, f"{' '.join(map(str, cmd))} failed:\n{result.stdout}\n{result.stderr}"
    return result


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The project's wheel, built once for the module with the .venv's own setuptools."""
    for tool in ("pip", "setuptools"):
        assert importlib.util.find_spec(tool), f"{tool} is missing from {sys.executable}'s environment"
    tmp_path = tmp_path_factory.mktemp("wheel")
    source = tmp_path / "source"
    shutil.copytree(CHECKOUT, source, ignore=NOT_SOURCE)
    dist = tmp_path / "dist"
    run(sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index", "-w", dist, source)
    (wheel,) = dist.glob("*.whl")
    return wheel


def test_wheel_holds_the_packages_and_the_migrations_under_trainer(wheel: Path) -> None:
    with zipfile.ZipFile(wheel) as z:
        shipped = set(z.namelist())
    expected = {
        p.relative_to(CHECKOUT).as_posix()
        for package in PACKAGES
        for p in (CHECKOUT / package).rglob("*")
        if p.is_file() and "__pycache__" not in p.parts
    }
    expected |= {
        f"{MIGRATIONS}/{p.relative_to(CHECKOUT / 'alembic').as_posix()}"
        for p in (CHECKOUT / "alembic").rglob("*")
        if p.is_file() and "__pycache__" not in p.parts
    }
    missing = sorted(expected - shipped)
    assert not missing, f"not in the wheel (a new package goes on pyproject.toml's packages list): {missing}"
    top_level = {name.split("/")[0] for name in shipped}
    assert {t for t in top_level if not t.endswith(".dist-info")} == set(PACKAGES)  # no top-level alembic/


def test_installed_wheel_runs_dapper_up_outside_the_checkout(wheel: Path, tmp_path: Path) -> None:
    site = tmp_path / "site"
    run(sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "--target", site, wheel)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    assert not elsewhere.resolve().is_relative_to(CHECKOUT)
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("DAPPER_")}
    env |= {
        "PYTHONPATH": str(site),
        "DAPPER_DATA_DIR": str(tmp_path / "data"),
        "DAPPER_API_TOKEN": TOKEN,
        "DAPPER_PORT": str(port),
    }

    where = json.loads(run(sys.executable, "-c", WHERE, cwd=elsewhere, env=env).stdout)
    for package in PACKAGES:
        assert Path(where[package]).is_relative_to(site), where
    assert Path(where["migrations"]) == site / MIGRATIONS, where
    assert not Path(where["alembic"]).is_relative_to(site), where  # the migrations do not shadow the library

    log = tmp_path / "up.log"
    with log.open("w") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "server.cli", "up", "--preset", "tiny", "--port", str(port)],
            cwd=elsewhere,
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    try:
        experiments = wait_for_experiments(proc, port, log)
        assert [(e["id"], e["preset"]) for e in experiments] == [(1, "tiny")]
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            code = proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise
    assert code == 0, log.read_text()  # uvicorn shut down on the interrupt and `up` stopped its worker


def wait_for_experiments(proc: subprocess.Popen, port: int, log: Path, timeout: float = 60) -> list[dict]:
    """The experiment list once the server answers: it reads the database, so the migrations must have run."""
    deadline = time.monotonic() + timeout
    with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10) as http:
        while time.monotonic() < deadline:
            assert proc.poll() is None, f"dapper up exited with {proc.returncode}:\n{log.read_text()}"
            try:
                r = http.get("/api/v1/experiments", headers=AUTH)
            except httpx.TransportError:
                time.sleep(0.2)
                continue
            assert r.status_code == 200, r.text
            return r.json()
    raise AssertionError(f"dapper up did not answer within {timeout} s:\n{log.read_text()}")
