"""`dapper bench train`: train one policy from scratch on a stand-in reward and print what it cost and reached."""

from __future__ import annotations

import time
from importlib.metadata import version
from pathlib import Path

import numpy as np
from tqdm import tqdm

from trainer.features.tasks import get_task
from trainer.render.video import render_clip
from trainer.rl.config import LagrangianPPOConfig, get_preset
from trainer.rl.evaluate import evaluate_policy, generate_trajectories
from trainer.rl.rewards import FeatureTargetReward
from trainer.rl.runner import train_policy
from trainer.sim.env import QuadrupedEnv

LIBRARIES = ("mujoco", "torch", "numpy", "rsl-rl-lib")
"""Whose floating point a policy's course depends on: the same seed and code trained posture seed 0 to d_pref
0.025 on 2026-12-13 and to 0.060 on the install of 2026-12-15 (docs/benchmarks.md)."""


def raw_rollout_rate(cfg: LagrangianPPOConfig, seconds: float = 6.0) -> tuple[float, float]:
    """Policy steps per second of the same environment batch with zero actions and no learning.

    Returns (env rate, physics-only rate): the first includes the gait controller, observations and features,
    the second only MuJoCo stepping the batch with fixed joint targets.
    """
    with QuadrupedEnv(cfg.num_envs, cfg.action_space, cfg.episode_length, seed=0, nthread=cfg.nthread) as env:
        zeros = np.zeros((env.num_envs, env.num_actions))
        rates = []
        for step in (lambda: env.step(zeros), lambda: env.physics_step(env.q_default[None].repeat(env.num_envs, 0))):
            step()
            n, t0 = 0, time.perf_counter()
            while time.perf_counter() - t0 < seconds / 2:
                step()
                n += 1
            rates.append(n * env.num_envs / (time.perf_counter() - t0))
    return rates[0], rates[1]


def bench_train(
    preset: str, task_name: str, seed: int, video: Path | None = None, iterations: int | None = None
) -> dict:
    task = get_task(task_name)
    cfg = get_preset(preset, num_iterations=iterations)
    raw_rate, physics_rate = raw_rollout_rate(cfg)
    bar = tqdm(total=cfg.num_iterations, desc=f"train {preset}/{task.name}", unit="it", leave=False)

    def progress(_it: int, _total: int, stats: dict) -> None:
        bar.update(1)
        bar.set_postfix(reward=f"{stats['reward']:.3f}", falls=f"{stats['fall_rate_per_episode']:.2f}")

    result = train_policy(cfg, FeatureTargetReward(task), seed, progress)
    bar.close()
    evaluation = evaluate_policy(result.policy, cfg, task, seed=seed + 10_000)
    out = {
        "preset": preset,
        "task": task.name,
        "seed": seed,
        "action_space": cfg.action_space,
        "num_envs": cfg.num_envs,
        "iterations": cfg.num_iterations,
        "wall_s": round(result.wall_s, 2),
        "env_steps": result.env_steps,
        "env_steps_per_s": round(result.env_steps / result.wall_s, 1),
        "raw_rollout_steps_per_s": round(raw_rate, 1),
        "raw_physics_steps_per_s": round(physics_rate, 1),
        "throughput_ratio": round(result.env_steps / result.wall_s / raw_rate, 3),
        "update_share": round(
            sum(h["update_s"] for h in result.history) / sum(h["update_s"] + h["rollout_s"] for h in result.history),
            3,
        ),
        **evaluation.to_dict(),
        "final_lambdas": result.history[-1]["lambdas"],
        "versions": {name: version(name) for name in LIBRARIES},
    }
    if video is not None:
        roll = generate_trajectories(result.policy, cfg, episodes=1, seed=seed + 20_000, episode_length=150)
        render_clip(roll.qpos[0, : roll.length[0]], video)
        out["video"] = str(video)
    return out
