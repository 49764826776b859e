"""`dapper bench envelope`: commands that ask for a feature value, what a short rollout reaches, the files."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from trainer.envelope import SWEEPS, command_action, reachable_ranges
from trainer.features.tasks import FEATURE_INDEX
from trainer.rl.config import get_preset
from trainer.rl.evaluate import generate_trajectories
from trainer.rl.policy import Policy
from trainer.sim.gait import GaitController, GaitControllerConfig


@pytest.mark.parametrize(
    ("feature", "value", "index", "action"),
    [
        ("body_height", 25.0, 0, -1.0),  # 52 cm at 0, 25 cm at -1, 65 cm at +1
        ("body_height", 58.5, 0, 0.5),
        ("body_incline", -6.0, 1, -0.5),  # +-12 deg at +-1
        ("gait_cycle_fl", 0.3, 2, -0.5),  # 0.4 s at 0, 0.2 s at -1, 0.8 s at +1
        ("gait_cycle_fl", 0.8, 2, 1.0),
        ("phase_fl_fr", 50.0, 3, 0.0),  # the nominal trot
        ("phase_fl_fr", 75.0, 3, 0.5),
        ("phase_fl_fr", 0.0, 3, -1.0),  # half a cycle away either way: one phase
        ("phase_fl_rr", 25.0, 5, 0.5),
    ],
)
def test_a_commanded_value_becomes_the_controllers_command(feature, value, index, action):
    a = command_action(feature, value)
    assert a[index] == pytest.approx(action)
    assert np.count_nonzero(a) == (action != 0.0)
    controller = GaitController(1, GaitControllerConfig(dt=0.02, mass=50.0, gravity=9.81, kp=200.0))
    for _ in range(200):  # the height, incline and cycle commands are filtered and rate-limited
        controller.targets(a[None])
    commanded = {
        "body_height": 100 * controller.height[0],
        "body_incline": np.degrees(controller.incline[0]),
        "gait_cycle_fl": controller.cycle[0],
    }
    if feature in commanded:
        assert commanded[feature] == pytest.approx(value, abs=1e-6)
    else:
        assert 100 * controller.offsets[0, index - 3] == pytest.approx(value % 100.0, abs=1e-6)


@pytest.mark.parametrize(
    ("feature", "value", "tolerance"),
    [
        ("body_incline", -10.0, 1.0),
        ("body_incline", 10.0, 1.0),
        ("gait_cycle_fl", 0.2, 0.02),
        ("body_height", 65.0, 3.0),
    ],
)
def test_the_envelopes_reached_extremes_in_a_short_rollout(feature, value, tolerance):
    cfg = get_preset("tiny", nthread=2)
    policy = Policy.constant(command_action(feature, value), {"kind": "envelope"})
    roll = generate_trajectories(policy, cfg, episodes=8, seed=1)
    achieved = np.nanmean(roll.episode_features[:, FEATURE_INDEX[feature]])
    assert abs(achieved - value) < tolerance
    assert not roll.fell.any()


def test_reachable_ranges_take_only_rows_within_the_budgets():
    rows = [
        {"feature": "body_height", "achieved_mean": 31.0, "constraint_satisfaction": 0.5},
        {"feature": "body_height", "achieved_mean": 40.0, "constraint_satisfaction": 0.9},
        {"feature": "body_height", "achieved_mean": 63.0, "constraint_satisfaction": 0.95},
        {"feature": "gait_cycle_fl", "achieved_mean": 0.7, "constraint_satisfaction": 0.2},
    ]
    spans = reachable_ranges(rows)
    assert spans["body_height"] == {"table": [25.0, 65.0], "reached_within_budgets": [40.0, 63.0]}
    assert spans["gait_cycle_fl"]["reached_within_budgets"] is None


def test_bench_envelope_writes_the_table_and_the_figure(tmp_path):
    cmd = [sys.executable, "-m", "trainer.cli", "bench", "envelope", "--preset", "tiny", "--episodes", "1"]
    proc = subprocess.run([*cmd, "--out", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    saved = json.loads((tmp_path / "envelope.json").read_text())
    assert len(saved["rows"]) == 9 + 9 + 7 + 3 * 9 and set(saved["reachable"]) == set(SWEEPS)
    assert {"commanded", "achieved_mean", "achieved_std", "constraint_satisfaction", "fall_rate"} <= set(
        saved["rows"][0]
    )
    assert "| body_height | 25 |" in (tmp_path / "envelope.md").read_text()
    assert (tmp_path / "envelope.png").stat().st_size > 10_000
    bad = subprocess.run([*cmd[:-1], "0"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "--episodes" in bad.stderr and "Traceback" not in bad.stderr
