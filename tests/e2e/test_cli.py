"""The `dapper` command: the tiny benchmark end to end, and clear errors for bad choices."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from light_cli import run_light

from trainer.campaign.version import code_version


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
    assert out["versions"]["mujoco"].startswith("4.") and set(out["versions"]) >= {"torch", "numpy"}
    assert video.stat().st_size > 1000


def test_bench_precision_writes_both_files_with_every_field_and_resumes(tmp_path):
    args = ("bench", "precision", "--preset", "tiny", "--tasks", "posture", "--seeds", "0", "--out", str(tmp_path))
    proc = _dapper(*args)
    assert proc.returncode == 0, proc.stderr
    saved = json.loads((tmp_path / "precision.json").read_text())
    (run,) = saved["runs"]
    assert set(run) == {
        "task",
        "seed",
        "preset",
        "learner",
        "reward",
        "episodes_per_candidate",
        "iterations",
        "d_pref",
        "feature_errors",
        "features",
        "constraint_satisfaction",
        "fall_rate",
        "wall_s",
        "env_steps_per_s",
        "raw_rollout_steps_per_s",
        "throughput_ratio",
        "command",
        "versions",
        "code",
    }
    assert run["code"] == saved["code"] and len(run["code"]) == 12  # a changed controller is measured anew
    assert len(run["command"]) == 10
    assert (run["reward"], run["episodes_per_candidate"]) == ("episode", 2)  # the command search's own defaults
    assert set(run["feature_errors"]) == {"body_height", "body_incline"}
    assert run["feature_errors"]["body_height"] == pytest.approx(abs(run["features"]["body_height"] - 45.0), abs=1e-3)
    summary = saved["summary"]["posture"]
    assert summary["d_pref_median"] == summary["d_pref_worst"] == pytest.approx(run["d_pref"], abs=1e-4)
    assert summary["targets_met"] == (
        summary["d_pref_median"] <= 0.005
        and summary["d_pref_worst"] <= 0.01
        and summary["constraint_satisfaction_worst"] >= 0.9
        and summary["fall_rate_worst"] <= 0.02
    )
    table = (tmp_path / "precision.md").read_text()
    assert "| posture | 1 |" in table and "| posture | 0 | command | episode | 2 | 4 |" in table
    assert json.loads(proc.stdout)["summary"]["posture"]["seeds"] == [0]
    again = _dapper(*args)  # the run is in the file already: nothing is trained again
    assert again.returncode == 0 and json.loads((tmp_path / "precision.json").read_text())["runs"] == [run]
    bad = _dapper("bench", "precision", "--tasks", "posture,gallop", "--out", str(tmp_path))
    assert bad.returncode == 2 and "gallop" in bad.stderr and "Traceback" not in bad.stderr


def test_bad_task_and_preset_are_clear_errors():
    proc = _dapper("bench", "train", "--task", "gallop")
    assert proc.returncode == 2 and "unknown task 'gallop'; choose one of: posture" in proc.stderr
    assert "Traceback" not in proc.stderr
    proc = _dapper("bench", "train", "--task", "missing.toml")
    assert proc.returncode == 2 and "cannot read task file missing.toml" in proc.stderr
    proc = _dapper("bench", "train", "--preset", "huge")
    assert proc.returncode == 2 and "tiny" in proc.stderr and "Traceback" not in proc.stderr
    proc = _dapper("bench", "train", "--video", "out.mp4")
    assert proc.returncode == 2 and ".webm" in proc.stderr


def test_run_resume_and_report(tmp_path):
    out = tmp_path / "run"
    # 5 queries between seeds, then one iteration of 5.
    args = ("run", "--method", "dapper", "--preset", "tiny", "--max-queries", "10", "--queries-per-iteration", "5")
    args += ("--out", str(out))
    proc = _dapper(*args)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["queries"] == 10 and {"converged", "convergence_queries", "min_d_pref", "wall_s"} <= summary.keys()
    again = _dapper(*args)  # finished: resuming does no more work and reports the same run
    assert again.returncode == 0 and json.loads(again.stdout)["iterations"] == summary["iterations"]
    proc = _dapper("report", str(out), "--out", str(tmp_path / "report"))
    assert proc.returncode == 0, proc.stderr
    figures = ("ex1a", "ex1b", "ex3", "threshold", "calculation_time", "d_pref_curve", "reward_landscape")
    for name in (f"{f}.png" for f in figures):
        assert (tmp_path / "report" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = (tmp_path / "report" / "results.md").read_text()
    assert "| dapper | medium | 1 |" in table
    # The run names the code that made it, in its summary and in the report's row.
    assert summary["code_versions"] == [code_version()] and table.rstrip().endswith(f"| {code_version()} |")
    if not summary["converged"]:  # censored at the 10 queries it made, and marked so
        assert "| 0/1 | ≥ 10 ± 0 |" in table


def test_report_over_logs_alone_needs_no_training_stack(tmp_path):
    # A committed run keeps only its logs (no policies/): its figures and table must come without torch or MuJoCo,
    # and the landscape, which needs the trajectory banks to refit R_H, is skipped out loud.
    run = tmp_path / "runs" / "dapper_medium_s0"
    shutil.copytree(Path(__file__).parents[2] / "docs" / "results" / "ties" / "logs" / "dapper_medium_s0", run)
    out = tmp_path / "report"
    listing, loaded = run_light(["report", str(run), "--out", str(out)])
    assert loaded == "[]", loaded
    figures = ("ex1a", "ex1b", "ex3", "threshold", "calculation_time", "d_pref_curve")
    for name in (f"{f}.png" for f in figures):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert str(out / name) in listing
    assert "| dapper | medium | 1 | 1/1 | 30 ± 0 |" in (out / "results.md").read_text()
    assert not (out / "reward_landscape.png").exists()
    (skipped,) = [line for line in listing if "reward_landscape.png" in line]
    assert skipped.startswith("skipped") and "trajectory banks" in skipped


def test_sweep_runs_each_combination(tmp_path):
    proc = _dapper(
        "sweep",
        "--preset",
        "tiny",
        "--methods",
        "baseline,dapper-no-rd",
        "--thresholds",
        "small",
        "--seeds",
        "3",
        "--max-queries",
        "10",
        "--queries-per-iteration",
        "5",
        "--jobs",
        "2",
        "--out",
        str(tmp_path),
    )
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["baseline_small_s3", "dapper-no-rd_small_s3"]
    assert all(r["queries"] == 10 for r in json.loads(proc.stdout))


def test_run_errors_are_clear(tmp_path):
    for args, message in (
        (("--method", "ppo"), "choose one of: dapper"),
        (("--threshold", "huge"), "small, medium, large"),
    ):
        proc = _dapper("run", "--preset", "tiny", "--out", str(tmp_path / "x"), *args)
        assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr
    proc = _dapper("report", str(tmp_path / "missing"))
    assert proc.returncode == 2 and "does not exist" in proc.stderr


def test_the_command_line_and_the_server_start_without_the_training_stack():
    # So that `dapper --help`, a bad argument and `dapper serve` answer within a second or two: importing torch,
    # rsl_rl and MuJoCo took about 4 s of the 7 s `dapper bench train --task gallop` needed to say what is wrong.
    code = (
        "import sys, trainer.cli, server.cli, server.main\n"
        "print([m for m in ('torch', 'rsl_rl', 'mujoco') if m in sys.modules])"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "[]", proc.stdout + proc.stderr


def test_export_writes_a_policy_as_onnx_checked_against_torch_and_says_what_is_wrong(tmp_path, monkeypatch, capsys):
    import os

    import numpy as np
    import onnx

    from trainer.cli import main
    from trainer.loop.config import ExperimentConfig
    from trainer.preference.archive import seed_policy
    from trainer.sim.gait import N_GAIT_ACTIONS
    from trainer.store.db import Database
    from trainer.store.media import MediaLayout
    from trainer.store.models import PolicyRow, experiment_row

    db = Database(f"sqlite:///{tmp_path / 'dapper.db'}")
    files = MediaLayout(tmp_path / "media").experiment(1)
    seed_policy(np.linspace(-0.5, 0.5, N_GAIT_ACTIONS)).save(files.checkpoint("seed-00"))
    with db.session() as s:
        s.add(experiment_row(ExperimentConfig(preset="tiny").validated()))
        for key in ("seed-00", "seed-01"):  # the second one's checkpoint is not on disk
            path = files.relative(files.checkpoint(key))
            s.add(PolicyRow(experiment_id=1, key=key, kind="seed", iteration=0, checkpoint=path, features={}))
    db.dispose()

    env = dict(os.environ, DAPPER_DATA_DIR=str(tmp_path), PYTHONPATH=str(Path(__file__).parents[2]))
    args = [sys.executable, "-m", "trainer.cli", "export", "--experiment", "1", "--policy", "1", "--check"]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=300, cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stderr
    written, check = proc.stdout.strip().splitlines()
    assert written == "experiment_1_seed-00.onnx"
    onnx.checker.check_model(str(tmp_path / written))
    assert check.startswith("max |ONNX - TorchScript| = ") and check.endswith(" on 128 recorded observations")
    assert float(check.split(" = ")[1].split()[0]) < 1e-5

    monkeypatch.setenv("DAPPER_DATA_DIR", str(tmp_path))
    out = tmp_path / "copy.pt"
    assert main(["export", "--experiment", "1", "--policy", "1", "--format", "torchscript", "--out", str(out)]) == 0
    assert out.read_bytes() == files.checkpoint("seed-00").read_bytes()
    capsys.readouterr()
    for flags, message in (
        (["--policy", "2"], "the checkpoint of policy 2 (seed-01) is not on disk"),
        (["--policy", "9"], "experiment 1 has no policy 9; its policies: 1 (seed-00), 2 (seed-01)"),
        (["--experiment", "5"], "no experiment 5 in the database"),
        (["--format", "tflite"], "unknown export format 'tflite'; choose one of: onnx, torchscript"),
        (["--format", "torchscript", "--check"], "--check compares an ONNX file with its policy: use --format onnx"),
    ):
        assert main(["export", "--experiment", "1", "--policy", "1", *flags]) == 2, flags  # the last flag counts
        assert capsys.readouterr().err.strip() == f"dapper: error: {message}"
