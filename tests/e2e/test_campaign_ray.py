"""`dapper campaign run --ray`: runs as Ray tasks on a local instance, one of whose workers is killed mid-run; and
the one-line error where Ray is not installed."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from campaign_runs import TINY, logs

from trainer.campaign.spec import load_campaign
from trainer.campaign.state import HEARTBEAT, STAMP
from trainer.cli import main
from trainer.loop.config import read_jsonl

CAMPAIGN = (
    TINY
    + """
[[entry]]
name = "killed"
seed = 0

[[entry]]
name = "short"
seed = 1
max_queries = 5
"""
)


def kill_after_first_iteration(folder: Path, killed: dict, timeout_s: float = 240.0) -> None:
    """SIGKILL the worker process running the run in ``folder`` once its first iteration is logged."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        beat = folder / HEARTBEAT
        if read_jsonl(folder / "iterations.jsonl") and beat.exists():
            killed["iterations"] = len(read_jsonl(folder / "iterations.jsonl"))
            os.kill(json.loads(beat.read_text())["pid"], signal.SIGKILL)
            return
        time.sleep(0.05)


def test_ray_tasks_finish_after_a_worker_is_killed_with_the_logs_of_local_runs(tmp_path):
    ray = pytest.importorskip("ray")
    path = tmp_path / "c.toml"
    path.write_text(f'out = "{tmp_path / "ray"}"\n{CAMPAIGN}')
    campaign = load_campaign(path)
    victim, other = campaign.plans
    killed: dict = {}
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        killer = threading.Thread(target=kill_after_first_iteration, args=(campaign.folder(victim), killed))
        killer.start()
        assert main(["campaign", "run", str(path), "--ray", "auto", "--retries", "2"]) == 0
        killer.join()
    finally:
        ray.shutdown()
    assert killed == {"iterations": 1}  # killed mid-run: one of its two iterations was in
    starts = {p.name: json.loads((campaign.folder(p) / STAMP).read_text())["starts"] for p in (victim, other)}
    assert starts == {victim.name: 2, other.name: 1}  # Ray retried the killed task, and it resumed the run

    assert main(["campaign", "run", str(path), "--out", str(tmp_path / "local"), "--jobs", "1"]) == 0
    local = load_campaign(path, tmp_path / "local")
    for plan, iterations in ((victim, 2), (other, 1)):
        assert logs(campaign.folder(plan)) == logs(local.folder(plan))
        assert len(logs(campaign.folder(plan))[0]) == iterations
        assert not (campaign.folder(plan) / HEARTBEAT).exists()


def test_without_ray_the_error_says_how_to_install_it(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(f'out = "{tmp_path / "out"}"\n{CAMPAIGN}')
    program = (
        "import sys\n"
        "sys.modules['ray'] = None  # as if it were not installed\n"
        "from trainer.cli import main\n"
        f"sys.exit(main(['campaign', 'run', {str(path)!r}, '--ray', 'auto']))"
    )
    proc = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "dapper: error: --ray needs Ray: pip install 'dapper-pbrl[ray]'" in proc.stderr
    assert not (tmp_path / "out").exists()
