"""Evaluation rollouts G(pi): one full episode per environment with the deterministic policy."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from trainer.features.extractor import d_pref, policy_features
from trainer.features.tasks import FEATURE_NAMES, N_FEATURES, Task
from trainer.rl.config import TrainingConfig
from trainer.rl.constraints import CONSTRAINT_NAMES, step_costs
from trainer.rl.policy import Policy
from trainer.sim.env import QuadrupedEnv


@dataclass
class Rollout:
    """Per-step records of E episodes of one policy, each cut at its end (fall or time-out)."""

    features: np.ndarray
    """(E, T, N_FEATURES) per-step features in table units; NaN after an episode ended or before a measurement."""
    qpos: np.ndarray
    """(E, T, nq) generalised positions after each step, for rendering and replay."""
    velocity_x: np.ndarray
    """(E, T) forward velocity; NaN after the episode ended."""
    costs: np.ndarray
    """(E, 4) episode costs per constraint."""
    fell: np.ndarray
    """(E,) whether the episode ended in a fall."""
    length: np.ndarray
    """(E,) steps each episode lasted."""

    @property
    def episode_features(self) -> np.ndarray:
        """f(pi) of each episode, (E, N_FEATURES)."""
        return policy_features(self.features)

    def within_budgets(self, cost_limit: float) -> np.ndarray:
        """(E,) whether each episode kept every constraint within ``cost_limit`` steps and did not fall."""
        return (self.costs <= cost_limit).all(axis=1) & ~self.fell


def generate_trajectories(
    policy: Policy,
    cfg: TrainingConfig,
    episodes: int,
    seed: int,
    episode_length: int | None = None,
    action_std: np.ndarray | None = None,
    gait_overrides: dict[str, float] | None = None,
) -> Rollout:
    """Roll out ``episodes`` episodes of ``policy`` in parallel, one per environment.

    The policy acts deterministically (its mean) unless ``action_std`` gives Gaussian action noise, as in the
    stochastic policy that collected its training data: drawn every step for a PPO policy, once per episode for
    a command policy (``meta["learner"] == "command"``), whose search holds each sample for an episode.
    ``gait_overrides`` change gait-controller gains
    (``QuadrupedEnv``), for studies of the controller itself.
    """
    length = episode_length or cfg.episode_length
    noise = np.random.default_rng(seed)
    hold = policy.meta.get("learner") == "command"
    draw: np.ndarray | None = None
    with QuadrupedEnv(
        episodes, cfg.action_space, length, seed=seed, nthread=cfg.nthread, gait_overrides=gait_overrides
    ) as env:
        obs = env.reset()
        features = np.full((episodes, length, N_FEATURES), np.nan)
        qpos = np.zeros((episodes, length, env.model.nq))
        vx = np.full((episodes, length), np.nan)
        costs = np.zeros((episodes, 4))
        fell = np.zeros(episodes, dtype=bool)
        ended = np.zeros(episodes, dtype=bool)
        steps = np.zeros(episodes, dtype=np.int64)
        for t in range(length):
            running = ~ended
            # Read the state before the step resets finished episodes: the replay must show the fall.
            action = policy(obs)
            if action_std is not None:
                if draw is None or not hold:
                    draw = noise.normal(0.0, 1.0, action.shape)
                action = action + draw * np.asarray(action_std)
            batch = env.step(action)
            obs = batch.obs
            features[running, t] = batch.features[running]
            vx[running, t] = batch.velocity[running, 0]
            qpos[:, t] = np.where(running[:, None], env.last_qpos, qpos[:, max(t - 1, 0)])
            costs[running] += step_costs(batch, length)[running]
            fell |= batch.fell & running
            steps += running
            ended |= batch.done
            if ended.all():
                break
    return Rollout(features, qpos, vx, costs, fell, steps)


@dataclass
class Evaluation:
    features: dict[str, float]
    d_pref: float
    mean_vx: float
    constraint_satisfaction: float
    fall_rate: float
    episode_costs: dict[str, float]

    def to_dict(self) -> dict:
        return asdict(self)


def evaluate_policy(policy: Policy, cfg: TrainingConfig, task: Task, seed: int) -> Evaluation:
    """The benchmark's metrics over ``cfg.eval_episodes`` fresh episodes (seeded apart from training)."""
    roll = generate_trajectories(policy, cfg, cfg.eval_episodes, seed)
    f_pi = np.nanmean(roll.episode_features, axis=0)
    return Evaluation(
        features=dict(zip(FEATURE_NAMES, np.round(f_pi, 3).tolist(), strict=True)),
        d_pref=float(d_pref(f_pi, task)),
        mean_vx=float(np.nanmean(roll.velocity_x)),
        constraint_satisfaction=float(roll.within_budgets(cfg.cost_limit).mean()),
        fall_rate=float(roll.fell.mean()),
        episode_costs=dict(zip(CONSTRAINT_NAMES, roll.costs.mean(axis=0).round(2).tolist(), strict=True)),
    )
