"""`dapper bench train` and `dapper bench precision`: policies trained from scratch on the perfect reward (the
stand-in -d_pref), what they cost and how close to f* they land."""

from __future__ import annotations

import json
import time
from importlib.metadata import version
from pathlib import Path

import numpy as np
from tqdm import tqdm

from trainer.campaign.version import code_version
from trainer.features.tasks import FEATURES, get_task, task_or_file
from trainer.rl.config import TrainingConfig, get_preset
from trainer.rl.evaluate import evaluate_policy
from trainer.rl.policy import Policy
from trainer.rl.rewards import perfect_reward_kind, target_reward
from trainer.rl.standin import render_episode, train_standin
from trainer.sim.env import QuadrupedEnv
from trainer.sim.gait import N_COMMANDS

LIBRARIES = ("mujoco", "torch", "numpy", "rsl-rl-lib")
"""Whose floating point a policy's course depends on: the same seed and code trained differently on two installs
(docs/benchmarks.md, reproducibility), so every benchmark records their versions."""


def raw_rollout_rate(cfg: TrainingConfig, seconds: float = 6.0) -> tuple[float, float]:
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


def _held_command(policy: Policy) -> list[float] | None:
    """The gait command a command policy holds (None for a state-dependent policy)."""
    if policy.meta.get("learner") != "command":
        return None
    return np.round(policy(np.zeros((1, policy.meta["num_obs"])))[0, :N_COMMANDS], 4).tolist()


def _episodes_per_candidate(cfg: TrainingConfig) -> int | None:
    """How many episodes score each command of the command search (None: PPO has no candidates)."""
    return cfg.episodes_per_candidate if cfg.learner == "command" else None


def bench_train(
    preset: str,
    task_name: str,
    seed: int,
    video: Path | None = None,
    iterations: int | None = None,
    reward: str | None = None,
) -> dict:
    """One policy from scratch on a stand-in reward (``reward``: "episode" or "step"; default the learner's
    perfect reward, ``perfect_reward_kind``), evaluated on fresh episodes."""
    task = task_or_file(task_name)
    cfg = get_preset(preset, num_iterations=iterations)
    reward = reward or perfect_reward_kind(cfg.learner)
    raw_rate, physics_rate = raw_rollout_rate(cfg)
    bar = tqdm(total=cfg.num_iterations, desc=f"train {preset}/{task.name}", unit="it", leave=False)

    def progress(_it: int, _total: int, stats: dict) -> None:
        bar.update(1)
        bar.set_postfix(reward=f"{stats['reward']:.3f}", falls=f"{stats['fall_rate_per_episode']:.2f}")

    result = train_standin(cfg, task, seed, progress, reward)
    bar.close()
    evaluation = evaluate_policy(result.policy, cfg, task, seed=seed + 10_000)
    out = {
        "preset": preset,
        "task": task.name,
        "seed": seed,
        "action_space": cfg.action_space,
        "num_envs": cfg.num_envs,
        "iterations": cfg.num_iterations,
        "reward": reward,
        "episodes_per_candidate": _episodes_per_candidate(cfg),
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
        "command": _held_command(result.policy),
        "versions": {name: version(name) for name in LIBRARIES},
    }
    if video is not None:
        render_episode(result.policy, cfg, video, seed=seed + 20_000, episode_length=150)
        out["video"] = str(video)
    return out


PRECISION_TARGETS = {"d_pref_median": 0.005, "d_pref_worst": 0.01, "constraint_satisfaction": 0.9, "fall_rate": 0.02}
"""The precise learner's targets on every task (the paper's DAPPER reaches d_pref 0.005, Table GPT)."""
RUN_FIELDS = (
    "task",
    "seed",
    "preset",
    "learner",
    "reward",
    "episodes_per_candidate",
    "iterations",
    "d_pref",
    "feature_errors",
    "features",
    "constraint_satisfaction",
    "fall_rate",
    "wall_s",
    "env_steps_per_s",
    "raw_rollout_steps_per_s",
    "throughput_ratio",
    "command",
    "versions",
    "code",
)


def precision_run(
    preset: str, task_name: str, seed: int, iterations: int | None = None, reward: str | None = None
) -> dict:
    """One `bench train` run reduced to what the precision table needs, with each feature's error to f*."""
    out = bench_train(preset, task_name, seed, iterations=iterations, reward=reward)
    task = task_or_file(task_name)
    out["feature_errors"] = {n: round(abs(out["features"][n] - task.targets[n]), 4) for n in task.feature_names}
    out["learner"] = get_preset(preset).learner
    out["code"] = code_version()
    return {k: out[k] for k in RUN_FIELDS}


def precision_summary(runs: list[dict]) -> dict[str, dict]:
    """Per task: d_pref median and worst, each feature's median and worst error, the worst satisfaction and fall
    rate, the median wall and throughputs, and whether the targets are met."""
    summary: dict[str, dict] = {}
    for task in dict.fromkeys(r["task"] for r in runs):
        rows = [r for r in runs if r["task"] == task]
        d = np.array([r["d_pref"] for r in rows])
        errors = {n: [r["feature_errors"][n] for r in rows] for n in rows[0]["feature_errors"]}
        s = {
            "seeds": [r["seed"] for r in rows],
            "d_pref_median": round(float(np.median(d)), 4),
            "d_pref_worst": round(float(d.max()), 4),
            "feature_error_median": {n: round(float(np.median(e)), 3) for n, e in errors.items()},
            "feature_error_worst": {n: round(float(np.max(e)), 3) for n, e in errors.items()},
            "constraint_satisfaction_worst": min(r["constraint_satisfaction"] for r in rows),
            "fall_rate_worst": max(r["fall_rate"] for r in rows),
            "wall_s_median": round(float(np.median([r["wall_s"] for r in rows])), 1),
            "env_steps_per_s_median": round(float(np.median([r["env_steps_per_s"] for r in rows])), 0),
            "raw_rollout_steps_per_s_median": round(float(np.median([r["raw_rollout_steps_per_s"] for r in rows])), 0),
        }
        s["targets_met"] = bool(
            s["d_pref_median"] <= PRECISION_TARGETS["d_pref_median"]
            and s["d_pref_worst"] <= PRECISION_TARGETS["d_pref_worst"]
            and s["constraint_satisfaction_worst"] >= PRECISION_TARGETS["constraint_satisfaction"]
            and s["fall_rate_worst"] <= PRECISION_TARGETS["fall_rate"]
        )
        summary[task] = s
    return summary


_UNITS = {f.name: f.unit for f in FEATURES}


def precision_markdown(runs: list[dict], summary: dict[str, dict], setting: tuple) -> str:
    """The summary table (one row per task, over the runs of ``setting``) and every run, one row each."""
    preset, iterations, reward, per, code = setting
    lines = [
        "# Precision with the perfect reward",
        "",
        "Written by `dapper bench precision`; targets: d_pref median <= {d_pref_median}, worst <= {d_pref_worst}, "
        "constraint satisfaction >= {constraint_satisfaction}, falls <= {fall_rate} on every run.".format(
            **PRECISION_TARGETS
        ),
        "",
        f"Summary: preset {preset}, J = {iterations}, reward {reward}"
        + (f", {per} episodes per candidate" if per else "")
        + f", code version {code}.",
        "",
        "| task | seeds | d_pref median | d_pref worst | feature errors, median (worst) | satisfaction worst | "
        "falls worst | wall_s median | env steps/s | raw steps/s | targets |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for task, s in summary.items():
        errors = ", ".join(
            f"{n} {s['feature_error_median'][n]} ({s['feature_error_worst'][n]}) {_UNITS[n]}"
            for n in s["feature_error_median"]
        )
        lines.append(
            f"| {task} | {len(s['seeds'])} | {s['d_pref_median']:.4f} | {s['d_pref_worst']:.4f} | {errors} | "
            f"{s['constraint_satisfaction_worst']:.2f} | {s['fall_rate_worst']:.2f} | {s['wall_s_median']} | "
            f"{s['env_steps_per_s_median']:.0f} | {s['raw_rollout_steps_per_s_median']:.0f} | "
            f"{'met' if s['targets_met'] else 'not met'} |"
        )
    lines += [
        "",
        "| task | seed | learner | reward | episodes per candidate | J | d_pref | features | satisfaction | falls | "
        "wall_s | env steps/s | raw steps/s | ratio | code |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        features = ", ".join(f"{r['features'][n]}" for n in r["feature_errors"])
        lines.append(
            f"| {r['task']} | {r['seed']} | {r['learner']} | {r['reward']} | {r['episodes_per_candidate'] or '-'} | "
            f"{r['iterations']} | {r['d_pref']:.4f} | {features} | "
            f"{r['constraint_satisfaction']:.2f} | {r['fall_rate']:.2f} | {r['wall_s']} | {r['env_steps_per_s']:.0f} | "
            f"{r['raw_rollout_steps_per_s']:.0f} | {r['throughput_ratio']:.2f} | {r['code'] or '-'} |"
        )
    return "\n".join(lines) + "\n"


def bench_precision(
    preset: str,
    tasks: list[str],
    seeds: list[int],
    out_dir: Path,
    iterations: int | None = None,
    reward: str | None = None,
) -> dict:
    """Every task x seed on the perfect reward; ``precision.json`` and ``precision.md`` in ``out_dir``.

    Runs already in ``precision.json`` (same task, seed and setting: preset, iterations, reward, episodes per
    candidate, code version) are kept, so an interrupted benchmark resumes; the files are rewritten after every
    run. The code version (``trainer.campaign.version``) is part of the setting because a change of the controller
    or the learner changes every figure: without it, re-running the benchmark after such a change kept the old
    rows and measured nothing.
    """
    names = [get_task(t).name for t in tasks]  # a bad name fails before anything runs
    cfg = get_preset(preset, num_iterations=iterations)
    reward = reward or perfect_reward_kind(cfg.learner)
    target_reward(get_task(names[0]), reward)  # and so does a bad reward
    setting = (preset, cfg.num_iterations, reward, _episodes_per_candidate(cfg), code_version())
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "precision.json"
    runs: list[dict] = json.loads(path.read_text())["runs"] if path.exists() else []
    for r in runs:  # rows written before these fields existed: the dense reward, one episode per candidate
        r.setdefault("reward", "step")
        r.setdefault("episodes_per_candidate", 1 if r["learner"] == "command" else None)
        r.setdefault("code", None)  # and before the code version was recorded

    def done(task: str, seed: int) -> bool:
        return any((r["task"], r["seed"]) == (task, seed) and _setting(r) == setting for r in runs)

    todo = [(t, s) for t in names for s in seeds if not done(t, s)]
    for task, seed in tqdm(todo, desc="bench precision", unit="run"):
        runs.append(precision_run(preset, task, seed, iterations, reward))
        if (task, seed) != todo[-1]:  # the last run's files are written below with the rest
            _write_precision(runs, names, seeds, setting, out_dir)
    summary = _write_precision(runs, names, seeds, setting, out_dir)
    return {"summary": summary, "files": [str(path), str(out_dir / "precision.md")]}


def _setting(run: dict) -> tuple:
    return run["preset"], run["iterations"], run["reward"], run["episodes_per_candidate"], run["code"]


def _write_precision(
    runs: list[dict], tasks: list[str], seeds: list[int], setting: tuple, out_dir: Path
) -> dict[str, dict]:
    """Rewrite both files: every run kept, the summary over this call's tasks, seeds and setting."""
    runs.sort(key=lambda r: (*_setting(r)[:3], r["episodes_per_candidate"] or 0, r["code"] or "", r["task"], r["seed"]))
    chosen = [r for r in runs if r["task"] in tasks and r["seed"] in seeds and _setting(r) == setting]
    summary = precision_summary(sorted(chosen, key=lambda r: (tasks.index(r["task"]), r["seed"])))
    preset, iterations, reward, per, code = setting
    payload = {
        "preset": preset,
        "iterations": iterations,
        "reward": reward,
        "episodes_per_candidate": per,
        "code": code,
        "targets": PRECISION_TARGETS,
        "summary": summary,
        "runs": runs,
    }
    (out_dir / "precision.json").write_text(json.dumps(payload, indent=2) + "\n")
    (out_dir / "precision.md").write_text(precision_markdown(runs, summary, setting))
    return summary
