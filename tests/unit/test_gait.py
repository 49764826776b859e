"""The gait controller under real physics: it walks at action 0, starts episodes walking, and follows commands."""

from __future__ import annotations

import numpy as np
import pytest

from trainer.features import policy_features
from trainer.sim.env import QuadrupedEnv
from trainer.sim.gait import N_GAIT_ACTIONS


def _walk(
    action: dict[int, float], steps: int = 128, n: int = 32, seed: int = 1, overrides: dict | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-episode features, mean forward speed and falls of n robots holding a constant action."""
    with QuadrupedEnv(n, episode_length=steps, seed=seed, gait_overrides=overrides) as env:
        a = np.zeros((n, N_GAIT_ACTIONS))
        for i, v in action.items():
            a[:, i] = v
        feats, vx = [], []
        alive = np.ones(n, dtype=bool)
        fell = np.zeros(n, dtype=bool)
        for _ in range(steps):
            batch = env.step(a)
            feats.append(np.where(alive[:, None], batch.features, np.nan))
            vx.append(np.where(alive, batch.velocity[:, 0], np.nan))
            fell |= batch.fell & alive
            alive &= ~batch.done
    return policy_features(np.stack(feats, axis=1)), np.nanmean(np.array(vx), axis=0), fell


def test_nominal_gait_walks_forward_at_about_one_meter_per_second():
    features, vx, fell = _walk({})
    assert fell.mean() <= 0.1
    assert 0.85 < np.mean(vx) < 1.15
    f = np.nanmean(features, axis=0)
    assert f[2] == pytest.approx(0.4, abs=0.05)  # the clock's 0.4 s trot, measured from contacts
    assert f[3] == pytest.approx(50.0, abs=10.0) and f[5] < 15.0  # FR half a cycle after FL, RR with FL


def test_a_short_cycle_still_walks_at_the_commanded_speed():
    # a 0.3 s cycle: shorter strides lag their targets more, and a sweep-speed cap fixed at the nominal cycle's
    # held these robots at 0.86 m/s (0.93 with the cap scaled by the cycle)
    features, vx, fell = _walk({2: -0.5})
    assert not fell.any()
    assert np.nanmean(features, axis=0)[2] == pytest.approx(0.3, abs=0.01)
    assert np.mean(vx) > 0.9


def test_height_and_incline_commands_move_the_measured_features():
    low, _, _ = _walk({0: -0.6}, steps=100, n=16)
    high, _, _ = _walk({0: 0.8}, steps=100, n=16)
    up, _, _ = _walk({1: 0.8}, steps=100, n=16)
    assert np.nanmean(low[:, 0]) < 40.0 < 56.0 < np.nanmean(high[:, 0])
    assert np.nanmean(up[:, 1]) > 5.0


def test_episodes_start_walking_at_the_origin_facing_forward():
    with QuadrupedEnv(16, episode_length=50, seed=3) as env:
        qpos, qvel = env.state[:, 1:20], env.state[:, 20:38]
        assert np.abs(qpos[:, :2]).max() == 0.0
        assert np.abs(qpos[:, 4:6]).max() < 0.1  # trunk roughly level, and yaw turned to 0 below
        yaw = np.arctan2(
            2 * (qpos[:, 3] * qpos[:, 6] + qpos[:, 4] * qpos[:, 5]), 1 - 2 * (qpos[:, 5] ** 2 + qpos[:, 6] ** 2)
        )
        assert np.abs(yaw).max() < 1e-9
        assert (qvel[:, 0] > 0.5).all()
        assert len({tuple(np.round(p, 3)) for p in env.controller.phase}) > 1  # clocks differ between robots


def _lateral_speed_sd(overrides: dict[str, float], n: int = 32, steps: int = 128) -> float:
    with QuadrupedEnv(n, episode_length=steps, seed=1, gait_overrides=overrides) as env:
        a = np.zeros((n, N_GAIT_ACTIONS))
        a[:, 2] = 0.25  # a 0.5 s cycle, the trot tasks' target
        vy = [env.step(a).velocity[:, 1] for _ in range(steps)]
    return float(np.std(vy))


def test_pendulum_compensation_reduces_the_long_cycle_sway():
    # On by default. With the tuned gains the lateral speed's spread at a 0.5 s cycle is 0.057 against 0.068 m/s
    # without it (steps outside the 0.2 m/s margin 0.3 % against 0.9 %).
    assert _lateral_speed_sd({}) < 0.9 * _lateral_speed_sd({"pendulum_compensation": 0.0})


def _fl_rr(overrides: dict, seed: int) -> float:
    """Mean FL-RR phase feature [%] of 64 robots trotting at a 0.5 s cycle (its target is 0)."""
    features, _, _ = _walk({2: 0.25}, n=64, seed=seed, overrides=overrides)
    return float(np.nanmean(features[:, 5]))


def test_the_touchdown_floor_lands_the_diagonal_pair_closer_together():
    # A stance leg whose foot is still in the air keeps at least its weight share of force: the pitch and roll terms
    # had taken it from the diagonal's high-side foot, which then landed later still. Measured here: FL-RR 3.0 / 3.1 %
    # with the floor against 4.5 / 4.0 % without it on seeds 1 / 2.
    with_floor = np.mean([_fl_rr({}, seed) for seed in (1, 2)])
    without = np.mean([_fl_rr({"touchdown_share": (0.0, 0.0)}, seed) for seed in (1, 2)])
    assert with_floor < 0.85 * without
