"""Stand-in policies: trained from scratch toward a task's f* on the perfect reward, then shown in a clip.

The benchmarks measure what such a policy costs and how close it lands; the worker trains one per experiment as
the reference the label page shows above the candidates. Both train and render it the same way, here.
"""

from __future__ import annotations

from pathlib import Path

from trainer.features.tasks import Task
from trainer.preference.commands import feature_commands
from trainer.render.video import render_clip
from trainer.rl.config import TrainingConfig
from trainer.rl.evaluate import Rollout, generate_trajectories
from trainer.rl.policy import Policy
from trainer.rl.result import ProgressFn, TrainResult
from trainer.rl.rewards import perfect_reward_kind, target_reward
from trainer.rl.runner import train_policy


def train_standin(
    cfg: TrainingConfig, task: Task, seed: int, progress: ProgressFn | None = None, reward: str | None = None
) -> TrainResult:
    """A policy trained from scratch on the stand-in reward ``reward`` ("episode" or "step"; default the
    learner's perfect one), the command search moving only the commands of the task's features."""
    reward_fn = target_reward(task, reward or perfect_reward_kind(cfg.learner))
    return train_policy(cfg, reward_fn, seed, progress, searched=feature_commands(task))


def render_episode(
    policy: Policy,
    cfg: TrainingConfig,
    path: Path,
    seed: int,
    episode_length: int | None = None,
    size: tuple[int, int] = (640, 360),
) -> Rollout:
    """One fresh episode of ``policy``, rendered to ``path`` (WebM, ``size`` = width, height); returns its
    rollout, for callers that keep the trajectory beside the clip."""
    rollout = generate_trajectories(policy, cfg, episodes=1, seed=seed, episode_length=episode_length)
    render_clip(rollout.qpos[0, : int(rollout.length[0])], path, width=size[0], height=size[1])
    return rollout
