"""The feature registry: dapper's own features by hand, and features of one's own from a module or an entry point
through a whole `dapper run`."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from trainer.features import FeatureExtractor
from trainer.features.extractor import d_pref
from trainer.features.tasks import FEATURE_INDEX, FEATURE_NAMES, N_FEATURES, custom_task
from trainer.loop.config import read_jsonl
from trainer.preference.commands import feature_commands, seed_commands
from trainer.sim.gait import COMMAND_NAMES

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "docs" / "examples"
DT, RADIUS, PERIOD = 0.02, 0.03, 25


def _trot(n_steps: int) -> np.ndarray:
    """Contacts (T, 4) of a 0.5 s trot: each leg down for the first half of its period, FR and RL half a cycle on."""
    t = np.arange(n_steps)[:, None]
    return ((t - np.array([0, 12, 12, 0])) % PERIOD) / PERIOD < 0.5


def _features(contact: np.ndarray, feet: np.ndarray) -> np.ndarray:
    ex = FeatureExtractor(1, DT, RADIUS)
    rows = []
    for k in range(len(contact)):
        args = np.array([k * DT]), contact[k][None], np.array([0.45]), np.array([0.0]), feet[k][None], np.zeros((1, 2))
        rows.append(ex.update(*args)[0])
    return np.array(rows)


def test_foot_clearance_is_the_mean_swing_apex_of_the_four_feet():
    contact = _trot(120)
    lift = np.array([0.04, 0.06, 0.08, 0.10])  # each leg's swing apex above the ground [m]
    swing_step = (np.arange(120)[:, None] + np.array([0, 13, 13, 0])) % PERIOD - 12  # 1..12 in each swing
    profile = np.where(contact, 0.0, lift * np.sin(np.pi * swing_step / 13))
    feet = np.zeros((120, 4, 3))
    feet[..., 2] = RADIUS + np.maximum(profile, 0.0)
    apex = np.max(np.where(contact[:60], 0.0, feet[:60, :, 2] - RADIUS), axis=0)  # what each leg's swing reached
    f = _features(contact, feet)[:, FEATURE_INDEX["foot_clearance"]]
    # FR and RL start in the air and land at step 12, FL and RR start on the ground and land at 25.
    assert np.isnan(f[:25]).all() and not np.isnan(f[25])
    assert f[-1] == pytest.approx(100.0 * apex.mean())
    assert 100.0 * apex.mean() == pytest.approx(7.0, abs=0.3)


def test_stride_length_is_the_distance_between_front_left_touchdowns():
    contact = _trot(120)
    feet = np.zeros((120, 4, 3))
    k = np.arange(120)
    feet[:, 0, 0] = 0.45 * np.ceil(k / PERIOD)  # FL lands 45 cm further on at steps 25, 50, ...
    feet[:, 0, 1] = 0.02 * (k // PERIOD % 2)  # and 2 cm to the side every other stride
    f = _features(contact, feet)[:, FEATURE_INDEX["stride_length"]]
    assert np.isnan(f[:50]).all() and not np.isnan(f[50])  # two touchdowns make a stride
    assert f[-1] == pytest.approx(100.0 * np.hypot(0.45, 0.02))


def test_the_table_lists_the_papers_six_then_dapper_s_and_the_search_moves_their_commands():
    assert FEATURE_NAMES[:8] == (
        "body_height",
        "body_incline",
        "gait_cycle_fl",
        "phase_fl_fr",
        "phase_fl_rl",
        "phase_fl_rr",
        "foot_clearance",
        "stride_length",
    )
    task = custom_task("long_strides", {"stride_length": 60.0, "foot_clearance": 7.0})
    assert feature_commands(task) == sorted(COMMAND_NAMES.index(c) for c in ("cycle", "vx", "swing_height"))
    commands = seed_commands(task, 6, "corners", lambda *_: 0)
    assert np.all(np.delete(commands, feature_commands(task), axis=1) == 0.0)
    assert len({tuple(np.sign(c[feature_commands(task)])) for c in commands}) == 6  # six distinct corners
    assert len(FEATURE_NAMES) == N_FEATURES


def _dapper(tmp_path: Path, *args: str, **env: str) -> subprocess.CompletedProcess:
    paths = [str(EXAMPLES), str(tmp_path), os.environ.get("PYTHONPATH", "")]
    environ = os.environ | {"PYTHONPATH": os.pathsep.join(filter(None, paths))} | env
    cmd = [sys.executable, "-m", "trainer.cli", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=environ, cwd=tmp_path)


def test_a_feature_of_ones_own_runs_two_iterations_and_its_labels_follow_eq_d(tmp_path):
    out = tmp_path / "run"
    flags = ("--preset", "tiny", "--nthread", "2", "--seed-policies", "6", "--queries-per-iteration", "5")
    flags += ("--seed-queries", "0", "--max-queries", "10", "--threshold", "0.05", "--logger", "none")
    proc = _dapper(
        tmp_path,
        "run",
        "--task",
        str(EXAMPLES / "brisk_posture.toml"),
        "--out",
        str(out),
        *flags,
        DAPPER_FEATURES="speed_feature",
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads((out / "config.json").read_text())["targets"] == {"body_height": 50.0, "forward_speed": 1.1}
    assert len(read_jsonl(out / "iterations.jsonl")) == 2
    names = (*FEATURE_NAMES, "forward_speed")  # the plugin's column comes after the built-in ones
    for q in read_jsonl(out / "queries.jsonl"):
        fx, fi = (
            [np.nan if q[side][n] is None else q[side][n] for n in names] for side in ("features_x", "features_i")
        )
        assert 0.5 < q["features_x"]["forward_speed"] < 1.5  # a measured speed, in m/s
        index = [FEATURE_INDEX["body_height"], len(FEATURE_NAMES)]
        err = [float(np.abs((np.array(f)[index] - [50.0, 1.1]) / [40.0, 1.0]).sum() / np.sqrt(2)) for f in (fx, fi)]
        assert (q["d_pref_x"], q["d_pref_i"]) == (pytest.approx(err[0], abs=1e-3), pytest.approx(err[1], abs=1e-3))
        assert q["y"] == (0.5 if abs(err[0] - err[1]) <= 0.05 else float(err[0] < err[1]))
    # Without the plugin the same task file is refused, naming the feature.
    proc = _dapper(tmp_path, "run", "--task", str(EXAMPLES / "brisk_posture.toml"), "--out", str(tmp_path / "x"))
    assert proc.returncode == 2 and "targets.forward_speed: unknown feature" in proc.stderr


def test_an_entry_point_registers_a_feature_and_a_broken_plugin_stops_with_one_line(tmp_path):
    dist = tmp_path / "speed_plugin-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: speed-plugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[dapper.features]\nspeed = speed_feature\n")
    show = ("-c", "from trainer.features.tasks import FEATURE_NAMES; print(FEATURE_NAMES[-1])")
    proc = subprocess.run(
        [sys.executable, *show],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
        env=os.environ | {"PYTHONPATH": os.pathsep.join([str(EXAMPLES), str(tmp_path)])},
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "forward_speed"
    (tmp_path / "bad_feature.py").write_text(
        "from trainer.features.registry import feature\n"
        "feature('too_high', unit='m', low=0, high=1, target=2)(lambda state: state.height_m)\n"
    )
    for module, message in (
        ("bad_feature", "feature 'too_high': target 2.0 is outside [0.0, 1.0]"),
        ("no_such_module", "DAPPER_FEATURES names 'no_such_module', which failed to load"),
    ):
        proc = _dapper(tmp_path, "run", "--help", DAPPER_FEATURES=module)
        assert proc.returncode == 1 and message in proc.stderr and "Traceback" not in proc.stderr, proc.stderr


def test_d_pref_of_a_task_on_dapper_s_features_by_hand():
    task = custom_task("high_steps", {"foot_clearance": 9.0, "stride_length": 50.0})
    f = np.full(N_FEATURES, np.nan)
    f[FEATURE_INDEX["foot_clearance"]], f[FEATURE_INDEX["stride_length"]] = 6.0, 62.0
    # (|6 - 9| / 15 + |62 - 50| / 60) / sqrt(2) = (0.2 + 0.2) / sqrt(2)
    assert d_pref(f, task) == pytest.approx(0.4 / np.sqrt(2))
