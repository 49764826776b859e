"""The `dapper` command: the tiny benchmark end to end, and clear errors for bad choices."""

from __future__ import annotations

import json
import subprocess
import sys


def _dapper(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "trainer.cli", *args], capture_output=True, text=True, timeout=600)


def test_bench_train_tiny_prints_one_json_object(tmp_path):
    video = tmp_path / "out.webm"
    proc = _dapper("bench", "train", "--preset", "tiny", "--task", "crawl", "--seed", "0", "--video", str(video))
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    for key in (
        "wall_s",
        "env_steps",
        "env_steps_per_s",
        "raw_rollout_steps_per_s",
        "mean_vx",
        "constraint_satisfaction",
        "fall_rate",
        "features",
        "d_pref",
    ):
        assert key in out
    assert out["features"]["body_height"] > 0 and out["env_steps"] > 0
    assert video.stat().st_size > 1000


def test_bad_task_and_preset_are_clear_errors():
    proc = _dapper("bench", "train", "--task", "gallop")
    assert proc.returncode == 2 and "invalid choice: 'gallop'" in proc.stderr and "posture" in proc.stderr
    assert "Traceback" not in proc.stderr
    proc = _dapper("bench", "train", "--preset", "huge")
    assert proc.returncode == 2 and "tiny" in proc.stderr and "Traceback" not in proc.stderr
    proc = _dapper("bench", "train", "--video", "out.mp4")
    assert proc.returncode == 2 and ".webm" in proc.stderr
