"""PEBBLE's SAC: relabelling is exact, the entropy reward favours novel states, state round-trips."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from trainer.rl.config import get_preset
from trainer.rl.sac import SAC_PRESETS, SACAgent


@pytest.fixture
def agent():
    a = SACAgent(get_preset("tiny", nthread=1), SAC_PRESETS["tiny"], seed=0)
    a.pretrain()
    yield a
    a.close()


def test_relabelling_recomputes_rewards_from_stored_features(agent):
    batch = agent.buffer.sample(32, np.random.default_rng(0))
    batch["fell"][:] = False
    batch["costs"][:] = 0.0
    agent.multipliers.values[:] = 0.0
    height = batch["features"][:, 0].astype(np.float64)
    first = agent._rewards(batch, lambda f: f[:, 0] / 100.0, scale=1.0)
    second = agent._rewards(batch, lambda f: -f[:, 0] / 100.0, scale=2.0)
    assert first == pytest.approx(height / 100.0 + 1.0)  # + the alive bonus
    assert second == pytest.approx(-2.0 * height / 100.0 + 1.0)


def test_entropy_reward_prefers_novel_states(agent):
    seen = agent.buffer.obs[:4].copy()
    novel = seen + 50.0 * agent.actor.obs_std.numpy()
    r = agent._entropy_reward(np.concatenate([seen, novel]))
    assert r[4:].min() > r[:4].max()


def test_agent_state_round_trips(agent, tmp_path):
    path = tmp_path / "state.pt"
    torch.save(agent.state_dict(), path)
    other = SACAgent(get_preset("tiny", nthread=1), SAC_PRESETS["tiny"], seed=1)
    try:
        other.load_state_dict(torch.load(path, weights_only=False))
        obs = torch.as_tensor(agent.buffer.obs[:5])
        assert torch.equal(agent.actor(obs)[0], other.actor(obs)[0])
        assert other.buffer.size == agent.buffer.size and other.batch_steps == agent.batch_steps
        policy = other.policy()
        assert policy(agent.buffer.obs[:5]).shape == (5, other.env.num_actions)
        assert len(policy.meta["action_std"]) == other.env.num_actions
    finally:
        other.close()
