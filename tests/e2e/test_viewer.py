"""`dapper view`: a real database and archive bank from a real rollout, the robot's viser scene, the served page."""

from __future__ import annotations

import inspect
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import urllib.request
from pathlib import Path

import mujoco
import numpy as np
import pytest
import viser

from trainer.features.tasks import get_task
from trainer.loop.config import ExperimentConfig
from trainer.preference.archive import ArchiveEntry, PolicyArchive, seed_policy
from trainer.preference.commands import seed_commands
from trainer.rl.evaluate import generate_trajectories
from trainer.rl.policy import Policy
from trainer.sim.env import MODEL_PATH, QuadrupedEnv
from trainer.sim.gait import N_GAIT_ACTIONS
from trainer.sim.kinematics import stand_pose
from trainer.store.db import Database
from trainer.store.models import PolicyRow, experiment_row
from trainer.store.settings import Settings
from trainer.viewer import STEP_DT, RobotScene, load_replay, serve

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def viewer_data(tmp_path_factory, tiny_cfg):
    """Data folder with experiment 1 as the worker leaves it: a seed policy with its bank (2 episodes of a real
    rollout) in the run's archive, and a reference policy with a checkpoint but no bank (an older data folder)."""
    data = tmp_path_factory.mktemp("data")
    settings = Settings(data_dir=data)
    db = Database(settings.url)
    with db.session() as s:
        exp = experiment_row(ExperimentConfig(preset="tiny", nthread=2).validated(), name="viewer test")
        s.add(exp)
        s.flush()
        experiment_id = exp.id
    policies = settings.media / "experiments" / str(experiment_id) / "run" / "policies"
    archive = PolicyArchive(policies)
    policy = seed_policy(seed_commands(get_task("posture"), 1, "stratified", lambda *_: 0)[0])
    rollout = generate_trajectories(policy, tiny_cfg, 2, seed=0)
    entry = ArchiveEntry("seed-00", "seed", 0, {"body_height": 0.48}, d_pref=0.2)
    archive.add(entry, policy, rollout)
    reference = Policy.constant(np.zeros(N_GAIT_ACTIONS), {"kind": "reference"})
    reference.save(settings.media / f"experiments/{experiment_id}/ref.pt")
    with db.session() as s:
        seed = PolicyRow(
            experiment_id=experiment_id,
            key="seed-00",
            kind="seed",
            iteration=0,
            checkpoint=(policies / "seed-00.pt").relative_to(settings.media).as_posix(),
            features=entry.features,
            d_pref=0.2,
        )
        ref = PolicyRow(
            experiment_id=experiment_id,
            key="reference",
            kind="reference",
            iteration=0,
            checkpoint=f"experiments/{experiment_id}/ref.pt",
            features={},
        )
        s.add_all([seed, ref])
        s.flush()
        ids = {"experiment": experiment_id, "seed": seed.id, "reference": ref.id}
    db.dispose()
    return settings, ids, rollout


def _view(settings: Settings, *args: str) -> subprocess.Popen:
    env = {**os.environ, "DAPPER_DATA_DIR": str(settings.data_dir)}
    env.pop("DAPPER_DATABASE_URL", None)
    env.pop("DAPPER_MEDIA_DIR", None)
    return subprocess.Popen(
        [sys.executable, "-m", "trainer.cli", "view", *args],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _first_line(proc: subprocess.Popen, timeout: float) -> str:
    """The process's first stdout line, or '' if it ends or stays silent for ``timeout`` seconds."""
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: lines.put(proc.stdout.readline()), daemon=True).start()
    try:
        return lines.get(timeout=timeout)
    except queue.Empty:
        return ""


def test_replay_comes_from_the_bank_cut_at_the_episode_end(viewer_data):
    settings, ids, rollout = viewer_data
    replay = load_replay(settings, ids["experiment"], ids["seed"], episode=1)
    length = int(rollout.length[1])
    assert replay.qpos.shape == (length, 19) and replay.qpos.dtype == np.float64
    np.testing.assert_allclose(replay.qpos, rollout.qpos[1, :length], atol=1e-6)  # stored as float32
    assert replay.key == "seed-00" and replay.episodes == 2 and "seed-00.npz" in replay.source
    assert "**seed-00**" in replay.describe() and "body_height 0.48" in replay.describe()


def test_a_policy_without_a_bank_is_a_clear_error(viewer_data):
    settings, ids, _ = viewer_data
    with pytest.raises(ValueError, match=r"policy reference has no stored trajectory \(.*ref\.npz is missing\)"):
        load_replay(settings, ids["experiment"], ids["reference"])


def test_bad_ids_are_value_errors_naming_what_exists(viewer_data):
    settings, ids, _ = viewer_data
    with pytest.raises(ValueError, match="no experiment 99"):
        load_replay(settings, 99, ids["seed"])
    with pytest.raises(ValueError, match=rf"no policy 999; its policies: {ids['seed']} \(seed-00\)"):
        load_replay(settings, ids["experiment"], 999)
    with pytest.raises(ValueError, match=r"--episode must be in 0\.\.1"):
        load_replay(settings, ids["experiment"], ids["seed"], episode=2)
    with pytest.raises(ValueError, match="no database at"):
        load_replay(Settings(data_dir=settings.data_dir / "nowhere"), 1, 1)
    assert not (settings.data_dir / "nowhere").exists()
    with pytest.raises(ValueError, match=r"cannot listen on --host 192\.0\.2\.1"):  # viser itself would hang
        serve(load_replay(settings, ids["experiment"], ids["seed"]), host="192.0.2.1")


def test_robot_scene_poses_bodies_from_kinematics():
    model = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        robot = RobotScene(server, model)
        assert len(robot.geoms) == int((model.geom_bodyid != 0).sum()) == model.ngeom - 1  # all but the floor
        assert len(robot.bodies) == model.nbody - 1
        height = 0.5
        qpos = np.concatenate([[0.3, -0.2, height], [np.cos(0.2), 0, 0, np.sin(0.2)], stand_pose(height)])
        robot.show(qpos)
        np.testing.assert_allclose(robot.frame("trunk").position, qpos[:3])
        np.testing.assert_allclose(robot.frame("trunk").wxyz, qpos[3:7], atol=1e-12)
        for leg in ("LF", "RF", "LH", "RH"):  # the standing pose puts each foot sphere on the ground
            assert robot.frame(f"{leg}_foot").position[2] == pytest.approx(0.03, abs=2e-3)
        trunk = robot.geoms[0]
        assert trunk.name == "/robot/trunk/trunk" and trunk.color == (237, 140, 33)  # the trunk material's colour
        np.testing.assert_allclose(trunk.dimensions, (0.56, 0.22, 0.15))
    finally:
        server.stop()


def test_replay_runs_at_the_policy_rate():
    decimation = inspect.signature(QuadrupedEnv).parameters["decimation"].default
    model = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
    assert pytest.approx(model.opt.timestep * decimation) == STEP_DT


def test_view_serves_the_viewer_until_ctrl_c(viewer_data):
    settings, ids, rollout = viewer_data
    proc = _view(settings, "--experiment", str(ids["experiment"]), "--policy", str(ids["seed"]), "--port", "0")
    try:
        line = _first_line(proc, timeout=60)
        match = re.fullmatch(r"dapper view: (http://127\.0\.0\.1:(\d+)) \(policy seed-00, (\d+) frames\)\n", line)
        assert match, (line, proc.poll())
        assert int(match[2]) > 0 and int(match[3]) == int(rollout.length[0])
        with urllib.request.urlopen(match[1], timeout=10) as page:
            assert page.status == 200 and page.headers.get_content_type() == "text/html"
            assert b"<html" in page.read().lower()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=20)
        assert proc.returncode == 0 and "Traceback" not in err, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_view_of_an_unknown_policy_is_a_one_line_error(viewer_data):
    settings, ids, _ = viewer_data
    proc = _view(settings, "--experiment", str(ids["experiment"]), "--policy", "999", "--port", "0")
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2 and out == ""
    assert err.strip().splitlines() == [
        f"dapper: error: experiment {ids['experiment']} has no policy 999; its policies: "
        f"{ids['seed']} (seed-00), {ids['reference']} (reference)"
    ]
