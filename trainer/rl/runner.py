"""Train one policy from scratch: Lagrangian PPO (rsl_rl's PPO plus our multipliers and reward contract), or
the command search of ``trainer.rl.command``, as the configuration's ``learner`` says.

rsl_rl's ``OnPolicyRunner.learn`` has no hook between rollout and update, where the dual step of the Lagrange
multipliers belongs, so this module runs the same loop itself with rsl_rl's ``PPO`` (act, process_env_step,
compute_returns, update), its ``MLPModel`` actor/critic and its ``RolloutStorage``.
"""

from __future__ import annotations

import contextlib
import copy
import io
import time
from collections.abc import Sequence

import numpy as np
import torch
from rsl_rl.algorithms import PPO

from trainer.rl.command import train_command
from trainer.rl.config import TrainingConfig
from trainer.rl.constraints import CONSTRAINT_NAMES
from trainer.rl.policy import Policy
from trainer.rl.result import ProgressFn, TrainResult, seed_everything
from trainer.rl.rewards import RewardFn
from trainer.rl.vec_env import OBS_GROUPS, ConstrainedVecEnv
from trainer.sim.env import QuadrupedEnv


def _rsl_cfg(cfg: TrainingConfig) -> dict:
    model = {
        "class_name": "MLPModel",
        "hidden_dims": list(cfg.hidden_dims),
        "activation": "elu",
        "obs_normalization": True,
    }
    return {
        "num_steps_per_env": cfg.num_steps_per_env,
        "obs_groups": copy.deepcopy(OBS_GROUPS),
        "multi_gpu": None,
        "algorithm": {
            "class_name": "PPO",
            "num_learning_epochs": cfg.num_learning_epochs,
            "num_mini_batches": cfg.num_mini_batches,
            "clip_param": cfg.clip_param,
            "gamma": cfg.gamma,
            "lam": cfg.lam,
            "value_loss_coef": cfg.value_loss_coef,
            "entropy_coef": cfg.entropy_coef,
            "learning_rate": cfg.learning_rate,
            "max_grad_norm": cfg.max_grad_norm,
            "schedule": "adaptive",
            "desired_kl": cfg.desired_kl,
        },
        "actor": {
            **model,
            "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": cfg.init_std, "std_type": "scalar"},
        },
        "critic": dict(model),
    }


def train_policy(
    cfg: TrainingConfig,
    reward_fn: RewardFn,
    seed: int,
    progress: ProgressFn | None = None,
    resume: dict | None = None,
    initial_action: np.ndarray | None = None,
    searched: Sequence[int] | None = None,
) -> TrainResult:
    """A new policy trained from scratch (fresh weights, fresh environments) on ``reward_fn``.

    With ``resume`` (a previous result's ``state``) training continues from that policy instead: the PbRL
    baseline keeps one policy across reward updates. The environments are fresh either way.
    ``initial_action`` is the fresh policy's starting mean action (default 0, the controller's nominal gait).
    ``searched``: the gait commands the command search moves (``feature_commands(task)``: those of the
    features the reward judges; default all); PPO's state-dependent policy sets every action.
    """
    if cfg.learner == "command":
        return train_command(cfg, reward_fn, seed, progress, resume, initial_action, searched)
    return _train_ppo(cfg, reward_fn, seed, progress, resume, initial_action)


def _train_ppo(
    cfg: TrainingConfig,
    reward_fn: RewardFn,
    seed: int,
    progress: ProgressFn | None,
    resume: dict | None,
    initial_action: np.ndarray | None,
) -> TrainResult:
    start = time.perf_counter()
    seed_everything(seed)
    if cfg.torch_threads:
        torch.set_num_threads(cfg.torch_threads)
    env = QuadrupedEnv(cfg.num_envs, cfg.action_space, cfg.episode_length, seed=seed, nthread=cfg.nthread)
    try:
        vec = ConstrainedVecEnv(env, reward_fn, cfg)
        with contextlib.redirect_stdout(io.StringIO()):  # rsl_rl prints the model summaries
            alg = PPO.construct_algorithm(vec.get_observations(), vec, _rsl_cfg(cfg), "cpu")
        with torch.no_grad():
            # Start at the controller's nominal gait (action 0) with per-dimension exploration noise; a random
            # last layer would start every policy at a random gait, most of which break the constraints.
            last = [m for m in alg.actor.mlp.modules() if isinstance(m, torch.nn.Linear)][-1]
            last.weight.mul_(cfg.init_output_scale)
            last.bias.zero_()
            if initial_action is not None:
                last.bias.copy_(torch.as_tensor(initial_action, dtype=last.bias.dtype))
            alg.actor.distribution.std_param.copy_(torch.as_tensor(cfg.init_std * env.exploration))
        if resume is not None:
            alg.load(resume["algorithm"], None, strict=True)
            vec.multipliers.values = np.asarray(resume["lambdas"], dtype=np.float64).copy()
        obs = vec.get_observations()
        alg.train_mode()
        history: list[dict] = []
        env_steps = 0
        for it in range(cfg.num_iterations):
            t0 = time.perf_counter()
            reward_sum, task_sum, falls = 0.0, 0.0, 0
            with torch.inference_mode():
                for _ in range(cfg.num_steps_per_env):
                    actions = alg.act(obs)
                    obs, rewards, dones, extras = vec.step(actions)
                    alg.process_env_step(obs, rewards, dones, extras)
                    reward_sum += float(rewards.sum())
                    task_sum += float(vec.last_task_reward.sum())
                    falls += int(vec.last_batch.fell.sum())
                alg.compute_returns(obs)
            t1 = time.perf_counter()
            losses = alg.update()
            episode_costs, lambdas = vec.update_multipliers()
            steps = cfg.num_envs * cfg.num_steps_per_env
            env_steps += steps
            stats = {
                "iteration": it,
                "reward": reward_sum / steps,
                "task_reward": task_sum / steps,
                "fall_rate_per_episode": falls / steps * cfg.episode_length,
                "episode_costs": dict(zip(CONSTRAINT_NAMES, episode_costs.round(3).tolist(), strict=True)),
                "lambdas": dict(zip(CONSTRAINT_NAMES, lambdas.round(4).tolist(), strict=True)),
                "losses": losses,
                "rollout_s": t1 - t0,
                "update_s": time.perf_counter() - t1,
            }
            history.append(stats)
            if progress is not None:
                progress(it + 1, cfg.num_iterations, stats)
        meta = {
            "config": cfg.to_dict(),
            "seed": seed,
            "num_obs": env.num_obs,
            "num_actions": env.num_actions,
            "action_std": alg.actor.distribution.std_param.detach().tolist(),
        }
        policy = Policy.from_actor(alg.get_policy(), meta)
        state = {"algorithm": alg.save(), "lambdas": vec.multipliers.values.copy()}
        return TrainResult(policy, env_steps, time.perf_counter() - start, history, state)
    finally:
        env.close()
