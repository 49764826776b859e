"""Policy export: the ONNX file computes what the TorchScript policy computes, on observations it met in the sim."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import onnx
import onnxruntime
import pytest
import torch
from rsl_rl.models import MLPModel
from tensordict import TensorDict

from trainer.export import (
    INPUT,
    META_KEY,
    OUTPUT,
    export_policy,
    load_policy,
    onnx_difference,
    record_observations,
    to_onnx,
)
from trainer.features.tasks import get_task
from trainer.preference.archive import seed_policy
from trainer.rl.policy import Policy
from trainer.rl.rewards import FeatureTargetReward
from trainer.rl.runner import train_policy
from trainer.rl.vec_env import OBS_GROUPS
from trainer.sim.env import QuadrupedEnv
from trainer.sim.gait import N_GAIT_ACTIONS

TOLERANCE = 1e-5
"""The issue's bound on |ONNX - torch| per action; float32 on both sides stays near 1e-7."""


def mlp_policy(cfg) -> Policy:
    """An actor built as Lagrangian PPO builds one (rsl_rl's MLPModel with its observation normaliser and the
    Gaussian mean, exported by ``Policy.from_actor`` through ``as_jit``), the normaliser fitted to the observations
    of its own walk: in joint space its actions reach a few radians, so the comparison is not one of near-zeros."""
    with QuadrupedEnv(2, cfg.action_space, warmup_steps=0, nthread=1) as env:
        num_obs, num_actions = env.num_obs, env.num_actions
    meta = {"config": cfg.to_dict(), "seed": 0, "num_obs": num_obs, "num_actions": num_actions}
    meta = json.loads(json.dumps(meta))  # as a checkpoint gives it back (lists for tuples)
    torch.manual_seed(0)
    sample = TensorDict({"policy": torch.zeros(1, num_obs)}, batch_size=[1])
    distribution = {"class_name": "GaussianDistribution", "init_std": 1.0, "std_type": "scalar"}
    actor = MLPModel(sample, OBS_GROUPS, "actor", num_actions, list(cfg.hidden_dims), "elu", True, distribution)
    walked = torch.as_tensor(record_observations(Policy.from_actor(actor.eval(), meta), episodes=4, steps=16))
    actor.train().update_normalization(TensorDict({"policy": walked}, batch_size=[len(walked)]))
    return Policy.from_actor(actor.eval(), meta)


@pytest.fixture(scope="module")
def mlp(tiny_cfg) -> Policy:
    return mlp_policy(replace(tiny_cfg, learner="ppo", action_space="joint"))


@pytest.fixture(scope="module")
def trained(tiny_cfg) -> Policy:
    """A policy as the loop archives it: Lagrangian PPO's actor after one iteration of the tiny preset."""
    cfg = replace(tiny_cfg, learner="ppo", num_iterations=1)
    return train_policy(cfg, FeatureTargetReward(get_task("posture")), seed=0).policy


@pytest.fixture(scope="module")
def seed() -> Policy:
    return seed_policy(np.linspace(-0.6, 0.6, N_GAIT_ACTIONS))


@pytest.mark.parametrize("name", ["seed", "trained", "mlp"])
def test_the_onnx_file_matches_torch_on_recorded_observations(tmp_path, request, name):
    policy = request.getfixturevalue(name)
    out = export_policy(policy.save(tmp_path / "policy.pt"), "onnx", tmp_path / "policy.onnx")
    obs = record_observations(policy)
    assert obs.shape == (4 * 32, policy.meta.get("num_obs", obs.shape[1])) and np.isfinite(obs).all()
    assert onnx_difference(out, policy, obs) < TOLERANCE
    if name == "mlp":  # actions that follow the observations, so the comparison is not between constants
        assert np.ptp(policy(obs), axis=0).max() > 1.0


def test_the_onnx_file_takes_any_batch_and_carries_the_policy_meta(tmp_path, mlp):
    out = export_policy(mlp.save(tmp_path / "policy.pt"), "onnx", tmp_path / "policy.onnx")
    model = onnx.load(str(out))
    (obs,), (action,) = model.graph.input, model.graph.output
    assert (obs.name, action.name) == (INPUT, OUTPUT)
    dims = [(d.dim_param, d.dim_value) for d in obs.type.tensor_type.shape.dim]
    assert dims == [("batch", 0), ("", mlp.meta["num_obs"])]
    assert json.loads({p.key: p.value for p in model.metadata_props}[META_KEY]) == mlp.meta
    session = onnxruntime.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    assert json.loads(session.get_modelmeta().custom_metadata_map[META_KEY]) == mlp.meta
    obs = record_observations(mlp, episodes=2, steps=4)
    for batch in (obs[:1], obs):
        (actions,) = session.run([OUTPUT], {INPUT: batch})
        assert actions.shape == (len(batch), mlp.meta["num_actions"])


def test_exporting_leaves_the_policy_usable(mlp):
    obs = np.zeros((3, mlp.meta["num_obs"]))
    before = mlp(obs)
    to_onnx(mlp)
    np.testing.assert_array_equal(mlp(obs), before)


def test_the_torchscript_export_is_the_checkpoint_and_loads_back(tmp_path, mlp):
    checkpoint = mlp.save(tmp_path / "policy.pt")
    out = export_policy(checkpoint, "torchscript", tmp_path / "out" / "policy.pt")
    assert out.read_bytes() == checkpoint.read_bytes()
    again = load_policy(out)
    obs = record_observations(mlp, episodes=2, steps=4)
    assert again.meta == mlp.meta
    np.testing.assert_array_equal(again(obs), mlp(obs))


def test_bad_formats_and_files_are_value_errors(tmp_path, seed):
    checkpoint = seed.save(tmp_path / "policy.pt")
    with pytest.raises(ValueError, match="choose one of: onnx, torchscript"):
        export_policy(checkpoint, "tflite", tmp_path / "policy.tflite")
    (tmp_path / "broken.pt").write_bytes(b"not a policy")
    with pytest.raises(ValueError, match=r"broken\.pt is not a saved policy"):
        export_policy(tmp_path / "broken.pt", "onnx", tmp_path / "broken.onnx")
