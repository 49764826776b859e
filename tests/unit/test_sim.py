"""The robot model, its kinematics and the batched environment, with real MuJoCo physics."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from trainer.sim.env import MODEL_PATH, QuadrupedEnv
from trainer.sim.kinematics import GEOMETRY, LEG_NAMES, leg_fk, leg_ik, leg_jacobian


def test_model_matches_anymal_class_facts():
    model = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
    assert model.body_subtreemass[model.body("trunk").id] == pytest.approx(45.2, abs=0.5)
    assert model.body_mass[model.body("trunk").id] == pytest.approx(19.2, abs=0.1)
    assert model.nu == 12
    assert [model.joint(i).name for i in range(1, 13)] == [
        f"{leg}_{j}" for leg in LEG_NAMES for j in ("HAA", "HFE", "KFE")
    ]


def test_analytic_kinematics_match_mujoco():
    model = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    q = rng.uniform(-0.6, 0.6, size=(4, 3))
    q[:, 2] = GEOMETRY.knee * (0.3 + np.abs(q[:, 2]))
    data.qpos[7:] = q.reshape(-1)
    mujoco.mj_forward(model, data)
    p = leg_fk(q)
    for i, leg in enumerate(LEG_NAMES):
        mj = data.xpos[model.body(f"{leg}_foot").id] - data.xpos[model.body(f"{leg}_hip").id]
        assert p[i] == pytest.approx(mj, abs=1e-9)
    assert leg_ik(p) == pytest.approx(q, abs=1e-9)
    eps = 1e-6
    numeric = np.stack([(leg_fk(q + eps * e) - leg_fk(q - eps * e)) / (2 * eps) for e in np.eye(3)], axis=-1)
    assert leg_jacobian(q) == pytest.approx(numeric, abs=1e-6)


def test_robot_stands_with_default_joint_targets_for_two_seconds():
    with QuadrupedEnv(
        4, action_space="joint", episode_length=1000, init_speed=(0.0, 0.0), init_height=(0.5, 0.5)
    ) as env:
        env.reset(seed=0)
        for _ in range(100):  # 2 s at 50 Hz
            batch = env.step(np.zeros((4, 12)))
            assert not batch.fell.any()
        height = env.state[:, 3]
        assert height == pytest.approx(np.full(4, 0.50), abs=0.04)
        assert batch.foot_contact.all()
        assert (batch.collisions == 0).all()


def test_environment_is_deterministic_under_a_seed():
    def trajectory(seed: int) -> np.ndarray:
        with QuadrupedEnv(8, episode_length=40, seed=seed) as env:
            rng = np.random.default_rng(123)
            out = []
            for _ in range(50):
                out.append(env.step(rng.normal(0, 0.3, size=(8, env.num_actions))).obs)
            return np.array(out)

    a, b, c = trajectory(3), trajectory(3), trajectory(4)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_episodes_time_out_and_restart_in_motion():
    with QuadrupedEnv(4, episode_length=10, seed=0) as env:
        for _ in range(10):
            batch = env.step(np.zeros((4, env.num_actions)))
        assert batch.time_out.all() and (batch.episode_step == 9).all()
        assert (env.episode_step == 0).all()
        assert (env.state[:, 20] > 0.6).all()  # the new episodes start walking (pool states: 0.6-1.4 m/s)


def test_a_trunk_on_the_ground_is_a_fall_with_body_collision():
    with QuadrupedEnv(2, action_space="joint", episode_length=100, seed=0) as env:
        env.state[0, 3] = 0.07  # trunk (half-height 0.075 m) resting on the floor
        env.state[1, 3] = 0.50
        batch = env.step(np.zeros((2, 12)))
        assert batch.fell.tolist() == [True, False]
        assert batch.collisions[0] >= 1 and batch.collisions[1] == 0
        assert env.episode_step[0] == 0  # the fallen environment restarted


def test_unknown_action_space_lists_choices():
    with pytest.raises(ValueError, match="gait, joint"):
        QuadrupedEnv(1, action_space="torque")
