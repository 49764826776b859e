"""Command search: a from-scratch gait policy as one gait command held for the episode, found by CMA-ES.

Why: the paper's features are trajectory means of quantities the gait controller already tracks (body height,
incline, gait cycle, phase offsets), so what a policy has to learn is *which* command to hold, to a precision of a
few millimetres and a fraction of a degree. PPO's Gaussian noise, drawn afresh every 20 ms, averages out over a
stride and spends the velocity budgets while the policy learns to walk under it, and its final mean stops short
of that precision (docs/benchmarks.md, PPO gait learner). Here each sampled command is held for whole episodes
(exploration in parameter space, as in evolution strategies), the episode returns under the caller's reward rank
the samples, and CMA-ES (Hansen's ``cma`` package) moves the command distribution. The controller in the
environment does all the feedback; the policy is state-independent.

Each command is scored on ``episodes_per_candidate`` episodes whose starts, drawn afresh every generation from
the pool of walking states, all candidates share (common random numbers). An episode's mean body height moves
with the height it starts at by more than the precision asked of the search, so with one random start per sample
the ranking follows the starts' luck (docs/benchmarks.md, `fast` preset); shared starts leave only the commands to
tell the samples apart, and several per candidate keep the search from fitting one start.

The search moves only the commands of the features the reward judges (``searched``; the caller knows the
task), the rest hold the controller's nominal gait: searched as well, speed, turning and swing height drift
where the reward is flat and take the robot out of the budgets more often (docs/benchmarks.md, `fast` preset).

The constraints enter as an exact penalty on each episode's excess over the budget d: an episode within every
budget pays nothing, one that spends k steps too many on a constraint pays ``excess_penalty * k / T`` plus a
fixed ``violation_penalty``. A Lagrangian on the mean cost (as in PPO) charges the population's exploration costs
to the mean command and pulls it off target while the mean itself is within budget; without the fixed charge,
episodes a step or two over budget cost almost nothing and the search settles where many of them break a budget
(docs/benchmarks.md, `fast` preset).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import cma
import numpy as np

from trainer.rl.config import TrainingConfig
from trainer.rl.constraints import CONSTRAINT_NAMES, step_costs
from trainer.rl.policy import Policy
from trainer.rl.result import ProgressFn, TrainResult, seed_everything
from trainer.rl.rewards import RewardFn
from trainer.sim.env import QuadrupedEnv
from trainer.sim.gait import N_COMMANDS


def _cma_seed(seed: int) -> int:
    """pycma takes 0 (and None) to mean "seed from the clock"; map every seed to a positive 31-bit one."""
    return seed % (2**31 - 2) + 1


def train_command(
    cfg: TrainingConfig,
    reward_fn: RewardFn,
    seed: int,
    progress: ProgressFn | None = None,
    resume: dict | None = None,
    initial_action: np.ndarray | None = None,
    searched: Sequence[int] | None = None,
) -> TrainResult:
    """A command policy searched from scratch (``initial_action``'s commands, default the nominal gait).

    ``searched``: the command dimensions the search moves (default all ten); the others hold their initial
    value. With ``resume`` (a previous result's ``state``) the search continues from that distribution
    instead, for the PbRL baseline that keeps one policy across reward updates.
    """
    start = time.perf_counter()
    seed_everything(seed)
    env = QuadrupedEnv(cfg.num_envs, cfg.action_space, cfg.episode_length, seed=seed, nthread=cfg.nthread)
    try:
        if resume is not None:
            es = resume["es"]
            held = resume.get("held", np.zeros(N_COMMANDS))
            dims = np.asarray(resume.get("searched", np.arange(N_COMMANDS)))
        else:
            held = np.zeros(N_COMMANDS) if initial_action is None else np.clip(initial_action[:N_COMMANDS], -0.9, 0.9)
            dims = np.arange(N_COMMANDS) if searched is None else np.asarray(sorted(searched))
            options = {
                "popsize": cfg.num_envs // cfg.episodes_per_candidate,
                "seed": _cma_seed(seed),
                "bounds": [-1.0, 1.0],
                "CMA_stds": env.exploration[dims].tolist(),
                "verbose": -9,
                "verb_log": 0,
                "verb_disp": 0,
                "tolfun": 0.0,
                "tolx": 0.0,
                "tolflatfitness": np.inf,
                "tolstagnation": np.inf,
            }
            es = cma.CMAEvolutionStrategy(held[dims], cfg.init_std, options)
        history: list[dict] = []
        env_steps = 0
        for it in range(cfg.num_iterations):
            t0 = time.perf_counter()
            samples = np.asarray(es.ask())
            candidates = np.tile(held, (len(samples), 1))
            candidates[:, dims] = samples
            fitness, stats = _episodes(env, cfg, reward_fn, candidates)
            t1 = time.perf_counter()
            es.tell(list(samples), (-fitness).tolist())
            env_steps += cfg.num_envs * cfg.episode_length
            stats.update(iteration=it, rollout_s=t1 - t0, update_s=time.perf_counter() - t1)
            history.append(stats)
            if progress is not None:
                progress(it + 1, cfg.num_iterations, stats)
        action = np.zeros(env.num_actions)
        action[:N_COMMANDS] = held
        action[dims] = es.result.xfavorite
        spread = np.zeros(env.num_actions)
        spread[dims] = es.result.stds
        meta = {
            "config": cfg.to_dict(),
            "seed": seed,
            "num_obs": env.num_obs,
            "num_actions": env.num_actions,
            "learner": "command",
            "action_std": spread.tolist(),
        }
        policy = Policy.constant(action, meta)
        state = {"es": es, "held": held, "searched": dims}
        return TrainResult(policy, env_steps, time.perf_counter() - start, history, state)
    finally:
        env.close()


def episode_fitness(total: np.ndarray, costs: np.ndarray, cfg: TrainingConfig) -> np.ndarray:
    """Mean per-step reward of each episode (``total`` summed over its steps, (N,)) less the exact penalty on
    each constraint's episode cost (N, 4) beyond the budget d and a fixed charge if any budget broke."""
    excess = np.maximum(costs - cfg.cost_limit, 0.0)
    broke = (excess > 0).any(axis=1)
    return (total - cfg.excess_penalty * excess.sum(axis=1)) / cfg.episode_length - cfg.violation_penalty * broke


def _episodes(
    env: QuadrupedEnv, cfg: TrainingConfig, reward_fn: RewardFn, candidates: np.ndarray
) -> tuple[np.ndarray, dict]:
    """Each row of ``candidates`` held for one episode in each of ``num_envs / len(candidates)`` environments,
    on starts shared by all candidates; returns each candidate's mean fitness (``episode_fitness``: the caller's
    reward plus the alive bonus, minus the fall penalty) and the generation's stats."""
    n, length = cfg.num_envs, cfg.episode_length
    per = n // len(candidates)
    action = np.zeros((n, env.num_actions))
    action[:, :N_COMMANDS] = np.repeat(candidates, per, axis=0)
    rows = np.tile(env.rng.integers(env.num_starts, size=per), len(candidates)) if env.num_starts else None
    env.reset(start_rows=rows)
    task_return = np.zeros(n)
    total = np.zeros(n)
    costs = np.zeros((n, len(CONSTRAINT_NAMES)))
    running = np.ones(n, dtype=bool)
    fell = np.zeros(n, dtype=bool)
    for _ in range(length):
        batch = env.step(action)
        reward = np.asarray(reward_fn(batch), dtype=np.float64)
        task_return += np.where(running, reward, 0.0)
        total += np.where(running, reward + cfg.alive_bonus - cfg.fall_penalty * batch.fell, 0.0)
        costs += np.where(running[:, None], step_costs(batch, length), 0.0)
        fell |= batch.fell & running
        running &= ~batch.done
        if not running.any():
            break
    fitness = episode_fitness(total, costs, cfg)
    within = (costs <= cfg.cost_limit).all(axis=1) & ~fell
    stats = {
        "reward": float(fitness.mean()),
        "task_reward": float(task_return.mean() / length),
        "fall_rate_per_episode": float(fell.mean()),
        "within_budgets": float(within.mean()),
        "episode_costs": dict(zip(CONSTRAINT_NAMES, costs.mean(axis=0).round(3).tolist(), strict=True)),
        "lambdas": dict.fromkeys(CONSTRAINT_NAMES, cfg.excess_penalty),
    }
    return fitness.reshape(len(candidates), per).mean(axis=1), stats
