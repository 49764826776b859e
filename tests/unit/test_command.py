"""The command learner: its exact constraint penalty by hand, candidates scored on shared starts, a real search
that lands near f*, and that a from-scratch search depends on its seed and start only."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from trainer.features import get_task
from trainer.rl.command import _episodes, episode_fitness
from trainer.rl.config import get_preset
from trainer.rl.evaluate import evaluate_policy
from trainer.rl.rewards import FeatureTargetReward
from trainer.rl.runner import train_policy
from trainer.sim.env import QuadrupedEnv


def test_only_the_excess_over_each_budget_is_charged():
    cfg = get_preset("tiny", excess_penalty=0.5, violation_penalty=0.1)  # d = 10 steps, episodes of 64 steps
    total = np.array([64.0, 64.0, 64.0])
    costs = np.array([[10.0, 0.0, 3.0, 0.0], [12.0, 0.0, 14.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
    fitness = episode_fitness(total, costs, cfg)
    # within budget: no charge; 2 + 4 steps over: 0.5 * 6 = 3 and the fixed 0.1; one collision is within d = 10
    assert fitness == pytest.approx([1.0, (64.0 - 3.0) / 64.0 - 0.1, 1.0])


def test_every_candidate_of_a_generation_is_scored_on_the_same_starts(tiny_cfg):
    cfg = replace(tiny_cfg, num_envs=8, episodes_per_candidate=2, episode_length=24)
    reward = FeatureTargetReward(get_task("posture"))
    heights = np.zeros((4, 10))
    heights[:, 0] = [0.0, 0.2, -0.2, 0.4]
    with QuadrupedEnv(8, "gait", 24, seed=0, nthread=2) as env:
        alike, _ = _episodes(env, cfg, reward, np.zeros((4, 10)))
        apart, _ = _episodes(env, cfg, reward, heights)
    # four copies of one command on the generation's two shared starts score exactly alike; on a new
    # generation's starts, commands that differ score apart
    assert len(alike) == 4 and np.all(alike == alike[0])
    assert len(set(apart.tolist())) == 4


def test_a_short_search_moves_the_command_to_the_target_height():
    # Posture from the nominal 52 cm: 64 robots, 8 generations of 64-step episodes (about 10 s).
    cfg = get_preset("tiny", num_envs=64, num_iterations=8, eval_episodes=16, nthread=2)
    task = get_task("posture")
    neutral = train_policy(replace(cfg, num_iterations=0), FeatureTargetReward(task), seed=0)
    found = train_policy(cfg, FeatureTargetReward(task), seed=0)
    before = evaluate_policy(neutral.policy, cfg, task, seed=5)
    after = evaluate_policy(found.policy, cfg, task, seed=5)
    assert before.features["body_height"] > 49.0
    assert abs(after.features["body_height"] - 45.0) < 2.0
    assert after.d_pref < before.d_pref / 2
    assert found.env_steps == 64 * 64 * 8 and len(found.history) == 8
    assert found.policy.meta["learner"] == "command"


def test_a_search_from_scratch_depends_on_its_seed_and_start_only(tiny_cfg):
    reward = FeatureTargetReward(get_task("crawl"))
    cfg = replace(tiny_cfg, num_iterations=2)
    alone = train_policy(cfg, reward, seed=3)
    train_policy(cfg, FeatureTargetReward(get_task("normal")), seed=4)  # another policy trained in between
    again = train_policy(cfg, reward, seed=3)
    obs = np.zeros((1, alone.policy.meta["num_obs"]))
    assert np.array_equal(alone.policy(obs), again.policy(obs))
    resumed = train_policy(cfg, reward, seed=3, resume=alone.state)
    assert not np.array_equal(resumed.policy(obs), alone.policy(obs))  # resuming goes on from the old search


def test_the_search_moves_only_the_commands_it_is_given(tiny_cfg):
    start = np.zeros(22)
    start[[0, 6, 9]] = [0.2, 0.3, -0.4]  # a height, a forward-speed and a swing-height command
    result = train_policy(
        replace(tiny_cfg, num_iterations=2),
        FeatureTargetReward(get_task("posture")),
        0,
        initial_action=start,
        searched=[0, 1],
    )
    held = result.policy(np.zeros((1, result.policy.meta["num_obs"])))[0]
    assert held[0] != pytest.approx(0.2) and held[1] != 0.0  # height and incline searched
    assert held[2:10] == pytest.approx(start[2:10])  # speed, swing and the rest kept where they started
    resumed = train_policy(
        replace(tiny_cfg, num_iterations=1), FeatureTargetReward(get_task("posture")), 0, resume=result.state
    )
    again = resumed.policy(np.zeros((1, result.policy.meta["num_obs"])))[0]
    assert again[2:10] == pytest.approx(start[2:10])  # and so does the search it goes on with
