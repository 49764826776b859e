"""Lagrange multipliers, constraint costs and a real tiny-preset training run."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from trainer.features import get_task
from trainer.rl.config import get_preset
from trainer.rl.constraints import LagrangeMultipliers, step_costs
from trainer.rl.evaluate import evaluate_policy, generate_trajectories
from trainer.rl.policy import Policy
from trainer.rl.rewards import EpisodeTargetReward, FeatureTargetReward
from trainer.rl.runner import train_policy
from trainer.rl.vec_env import ConstrainedVecEnv
from trainer.sim.env import QuadrupedEnv, StepBatch


def test_multiplier_rises_above_budget_and_falls_back_below():
    lag = LagrangeMultipliers(2, cost_limit=10.0, lr=0.1)
    for _ in range(3):
        lag.update(np.array([30.0, 0.0]))
    assert lag.values[0] == pytest.approx(6.0)  # 3 steps of 0.1 * (30 - 10)
    assert lag.values[1] == 0.0  # never negative
    peak = lag.values[0]
    lag.update(np.array([4.0, 0.0]))
    assert lag.values[0] == pytest.approx(peak - 0.1 * 6.0)
    for _ in range(100):
        lag.update(np.array([0.0, 0.0]))
    assert lag.values[0] == 0.0


def test_penalised_reward_by_hand():
    lag = LagrangeMultipliers(2, cost_limit=10.0, lr=0.1)
    lag.values = np.array([1.0, 3.0])
    reward = lag.penalise(np.array([2.0]), np.array([[1.0, 1.0]]))
    assert reward == pytest.approx([(2.0 - 4.0) / 5.0])


def _batch(**overrides) -> StepBatch:
    n = 3
    base = {
        "obs": np.zeros((n, 1)),
        "privileged": np.zeros((n, 1)),
        "features": np.zeros((n, 6)),
        "velocity": np.array([[1.0, 0.0], [1.3, -0.25], [0.9, 0.1]]),
        "yaw_deg": np.array([0.0, 12.0, -5.0]),
        "collisions": np.array([0, 1, 0]),
        "foot_contact": np.ones((n, 4), dtype=bool),
        "fell": np.array([False, False, True]),
        "time_out": np.zeros(n, dtype=bool),
        "episode_step": np.array([5, 5, 100]),
    }
    base.update(overrides)
    return StepBatch(**base)


def test_episode_reward_pays_minus_length_times_d_pref_of_the_episode_mean_at_its_end():
    reward = EpisodeTargetReward(get_task("posture"))  # 45 cm in 25-65, 0 deg in -10..10, two features

    def step(heights, inclines, episode_step, fell, time_out):
        features = np.full((3, 6), np.nan)  # gait features unmeasured: Posture does not judge them
        features[:, 0], features[:, 1] = heights, inclines
        done = {"fell": np.array(fell), "time_out": np.array(time_out)}
        return reward(_batch(features=features, episode_step=np.array(episode_step), **done))

    # env 0: one episode at 44, 46, 48 cm; env 1: the end of an older episode, then a new one that falls after
    # two steps; env 2: on target, never done
    no = (False, False, False)
    assert step([44.0, 45.0, 45.0], [0.0, 2.0, 0.0], [0, 7, 3], no, no) == pytest.approx([0.0, 0.0, 0.0])
    assert step([46.0, 47.0, 45.0], [0.0, 0.0, 0.0], [1, 0, 4], no, no) == pytest.approx([0.0, 0.0, 0.0])
    last = step([48.0, 43.0, 45.0], [0.0, 1.0, 0.0], [2, 1, 5], (False, True, False), (True, False, False))
    # env 0: mean 46 cm -> (1/40) / sqrt(2), 3 steps; env 1: mean (45 cm, 0.5 deg) -> (0.5/20) / sqrt(2), 2 steps
    assert last == pytest.approx([-3 * 0.025 / np.sqrt(2), -2 * 0.025 / np.sqrt(2), 0.0])


def test_indicator_costs_and_a_fall_charges_the_rest_of_the_episode():
    costs = step_costs(_batch(), episode_length=128)
    assert costs[0] == pytest.approx([0, 0, 0, 0])
    assert costs[1] == pytest.approx([1, 1, 1, 1])
    assert costs[2] == pytest.approx([27, 27, 27, 27])  # within margins, but 27 steps were left


def test_short_training_run_improves_its_return_and_checkpoint_round_trips(tmp_path):
    # 128 robots for 24 iterations (about 10 s). The multipliers are held at zero so that the return is the
    # task reward the policy optimises. Episode clocks are staggered but every robot starts walking at once,
    # so only after the first 128 steps (four iterations) does each iteration mix all parts of an episode.
    cfg = get_preset("fast", learner="ppo", num_envs=128, num_iterations=24, lambda_lr=0.0, nthread=2)
    result = train_policy(cfg, FeatureTargetReward(get_task("posture")), seed=0)
    rewards = [h["task_reward"] for h in result.history]
    assert np.mean(rewards[-4:]) > np.mean(rewards[4:8]) + 0.02
    assert result.env_steps == cfg.num_envs * cfg.num_steps_per_env * cfg.num_iterations
    path = result.policy.save(tmp_path / "policy.pt")
    loaded = Policy.load(path)
    obs = np.random.default_rng(0).normal(size=(5, result.policy.meta["num_obs"]))
    assert np.array_equal(loaded(obs), result.policy(obs))
    assert loaded.meta["config"]["preset"] == "fast"


def test_training_episodes_start_staggered_over_the_episode_length(tiny_cfg):
    env = QuadrupedEnv(16, episode_length=64, seed=0, nthread=2)
    try:
        vec = ConstrainedVecEnv(env, FeatureTargetReward(get_task("posture")), tiny_cfg)
        start = env.episode_step.copy()
        assert len(set(start.tolist())) >= 10 and start.min() >= 0 and start.max() < 64
        first_time_out = np.full(16, -1)
        for t in range(1, 65):
            vec.step(torch.zeros(16, env.num_actions))
            first_time_out = np.where((first_time_out < 0) & vec.last_batch.time_out, t, first_time_out)
        timed_out = first_time_out > 0
        assert timed_out.sum() >= 12  # the nominal gait does not fall in 1.3 s
        assert np.array_equal(first_time_out[timed_out], 64 - start[timed_out])
    finally:
        env.close()


@pytest.mark.parametrize("learner", ["command", "ppo"])
def test_training_is_reproducible_under_a_seed(tiny_cfg, learner):
    cfg = replace(tiny_cfg, num_iterations=2, learner=learner)
    reward = FeatureTargetReward(get_task("posture"))
    a, b = train_policy(cfg, reward, seed=7), train_policy(cfg, reward, seed=7)
    obs = np.random.default_rng(1).normal(size=(4, a.policy.meta["num_obs"]))
    assert np.array_equal(a.policy(obs), b.policy(obs))


@pytest.mark.parametrize("learner", ["command", "ppo"])
def test_a_fresh_policy_starts_at_its_initial_command(tiny_cfg, learner):
    cfg = replace(tiny_cfg, num_iterations=0, learner=learner)
    reward = FeatureTargetReward(get_task("posture"))
    crouch = np.zeros(22)
    crouch[0] = -0.6  # body height command: 52 cm at 0, 25 cm at -1
    neutral, low = train_policy(cfg, reward, seed=0), train_policy(cfg, reward, seed=0, initial_action=crouch)
    obs = np.random.default_rng(2).normal(size=(4, low.policy.meta["num_obs"]))
    assert np.allclose(low.policy(obs), crouch, atol=0.05)
    assert np.allclose(neutral.policy(obs), 0.0, atol=0.05)
    height = [
        np.nanmean(generate_trajectories(r.policy, cfg, 4, seed=3).episode_features[:, 0]) for r in (neutral, low)
    ]
    assert height[0] - height[1] > 8.0  # 0.6 of the 27 cm between action 0 and -1 is 16 cm


def test_evaluation_reports_benchmark_metrics(tiny_cfg):
    cfg = replace(tiny_cfg, num_iterations=1)
    task = get_task("posture")
    result = train_policy(cfg, FeatureTargetReward(task), seed=0)
    ev = evaluate_policy(result.policy, cfg, task, seed=1)
    assert 0.0 <= ev.constraint_satisfaction <= 1.0 and 0.0 <= ev.fall_rate <= 1.0
    paper = {"body_height", "body_incline", "gait_cycle_fl", "phase_fl_fr", "phase_fl_rl", "phase_fl_rr"}
    assert set(ev.features) == paper | {"foot_clearance", "stride_length"}
    assert 25.0 < ev.features["body_height"] < 65.0
    roll = generate_trajectories(result.policy, cfg, episodes=2, seed=3)
    assert roll.qpos.shape[:2] == (2, cfg.episode_length)


def test_unknown_preset_lists_choices():
    with pytest.raises(ValueError, match="tiny, fast, paper"):
        get_preset("huge")
