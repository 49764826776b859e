"""What a run's labels say about f*, and how much of it R_H takes: an offline study of a finished run.

Consistent targets: every target t on a grid over the task's normalised box is asked whether Eq. d with the run's
threshold, had t been f*, gives every label the run got (its ``queries.jsonl``: each episode's features and
label). The consistent set after each iteration, and the largest d_pref from the true f* within it, bound what
any R_H that knew the annotator's rule could conclude. ``--refit`` then refits R_H on the same labels with each
form (the paper's MLP, the ideal point) as the loop does, from the run's trajectory banks (the run's folder as
``dapper run`` left it), and prints the d_pref of each form's peak (on an 81 x 81 grid) and, for the run's own form,
how far the next learned policy landed from the peak (on the fine grid):

    .venv/bin/python scripts/label_information.py runs/dapper_small_s0 --refit

``--ideal`` needs only the committed logs: it fits the ideal point (with its tie margin) on the labels' episode
features, as one-step trajectories, and beside it the best target on the grid when ties are read as Bradley-Terry's
y = 0.5 (one weight for both features, the best of several), so that the two readings of a tie are compared at
their global optima; it prints each one's d_pref from f*, and the margin as a d_pref gap:

    .venv/bin/python scripts/label_information.py docs/results/probes/logs/dapper_small_s0 --ideal
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from trainer.features import d_pref, get_task
from trainer.features.tasks import FEATURE_HIGH, FEATURE_LOW, N_FEATURES, normalise, unnamed
from trainer.loop.config import ExperimentConfig, read_jsonl
from trainer.loop.landscape import reward_grid
from trainer.preference.reward_model import PreferencePairs, PreferenceRewardConfig, PreferenceRewardModel

GRID = 201
"""Grid points per normalised feature: 0.005 apart, a d_pref step of 0.0035 along one feature of Posture."""
FORMS = {"mlp": "dapper", "ideal-point": "dapper-ideal"}
"""R_H's form and a method that fits it (the loop's other parts do not enter the refit)."""
BT_WEIGHTS = (5.0, 10.0, 20.0, 50.0, 100.0)
"""Bradley-Terry logits per unit of d_pref tried for the grid's y = 0.5 reading (its scale is free)."""


def consistent_targets(rows: list[dict], task, threshold: float, upto: int) -> np.ndarray:
    """Grid targets (M, k) under which Eq. d labels every query of iterations 0..upto as it was labelled."""
    fx, fi, y = label_arrays(rows, task, upto)
    targets = grid_targets(len(task.indices))
    keep = np.ones(len(targets), bool)
    for a, b, label in zip(fx, fi, y, strict=True):
        gap = target_gaps(targets, a[None], b[None])[:, 0]
        said = np.where(np.abs(gap) <= threshold, 0.5, np.where(gap > 0, 1.0, 0.0))
        keep &= said == label
    return targets[keep]


def label_arrays(rows: list[dict], task, upto: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normalised task features (P, k) of both sides of iterations 0..upto's labels, and the labels (P,)."""
    rows = [r for r in rows if r["iteration"] <= upto]
    fx = normalise(np.stack([unnamed(r["features_x"]) for r in rows])[:, task.indices], task.indices)
    fi = normalise(np.stack([unnamed(r["features_i"]) for r in rows])[:, task.indices], task.indices)
    return fx, fi, np.array([r["y"] for r in rows])


def grid_targets(k: int, points: int = GRID) -> np.ndarray:
    axes = np.meshgrid(*[np.linspace(0.0, 1.0, points)] * k, indexing="ij")
    return np.stack(axes, axis=-1).reshape(-1, k)


def target_gaps(targets: np.ndarray, fx: np.ndarray, fi: np.ndarray) -> np.ndarray:
    """d_pref(i) - d_pref(x) of every pair (P, k) x (P, k) had each target (M, k) been f*: (M, P), positive where
    x is nearer."""
    scale = np.sqrt(targets.shape[1])
    return np.abs(targets[:, None] - fi).sum(-1) / scale - np.abs(targets[:, None] - fx).sum(-1) / scale


def half_tie_optimum(fx: np.ndarray, fi: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The grid target of the largest Bradley-Terry likelihood, ties as y = 0.5, at equal weights."""
    targets = grid_targets(fx.shape[1], 101)
    gap = target_gaps(targets, fx, fi)
    best, where = -np.inf, targets[0]
    for weight in BT_WEIGHTS:
        p = np.clip(1.0 / (1.0 + np.exp(-weight * gap)), 1e-12, 1.0 - 1e-12)
        log_likelihood = (y * np.log(p) + (1.0 - y) * np.log(1.0 - p)).sum(1)
        if log_likelihood.max() > best:
            best, where = log_likelihood.max(), targets[int(np.argmax(log_likelihood))]
    return where


def peak_distance(model: PreferenceRewardModel, task, features: dict[str, float]) -> float:
    """A policy's d_pref-like distance from R_H's peak on the fine grid: how far the learner landed from where
    R_H sent it (the diversity term pulls it off, and no learner is exact)."""
    points, values = reward_grid(model, task, GRID)
    peak = normalise(points[int(np.argmax(values))][task.indices], task.indices)
    policy = normalise(unnamed(features)[task.indices], task.indices)
    return float(np.abs(peak - policy).sum() / np.sqrt(len(task.indices)))


def ideal_point_fit(fx: np.ndarray, fi: np.ndarray, y: np.ndarray, task) -> tuple[np.ndarray, float]:
    """The ideal point's target and margin (a d_pref gap) fitted on one-step trajectories of the features."""

    def table(f: np.ndarray) -> np.ndarray:
        out = np.full((len(f), 1, N_FEATURES), np.nan)
        low, high = FEATURE_LOW[task.indices], FEATURE_HIGH[task.indices]
        out[:, 0, task.indices] = low + f * (high - low)
        return out

    model = PreferenceRewardModel(task, 0, PreferenceRewardConfig(ties=True, form="ideal-point", fit_stride=1))
    stats = model.fit(PreferencePairs(table(fx), table(fi), y))
    return model.net.target.detach().numpy(), stats["indifference"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a run's folder (config.json and queries.jsonl)")
    parser.add_argument("--refit", action="store_true", help="refit R_H in each form from the trajectory banks")
    parser.add_argument("--ideal", action="store_true", help="the ideal point and ties at 0.5, from the logs alone")
    args = parser.parse_args()
    config = ExperimentConfig.from_stored(json.loads((args.run / "config.json").read_text()))
    task, threshold = get_task(config.task), float(config.threshold)
    if len(task.indices) > 3:
        raise SystemExit(f"{task.name} has {len(task.indices)} features; the grid covers tasks of at most 3")
    rows = [r for r in read_jsonl(args.run / "queries.jsonl") if r["y"] is not None]
    experiments = {}
    learned = {it["iteration"]: it["features"] for it in read_jsonl(args.run / "iterations.jsonl")}
    if args.refit:
        from trainer.loop.experiment import Experiment

        for form, method in FORMS.items():
            experiments[form] = Experiment(dataclasses.replace(config, method=method), args.run, read_only=True)
    scale = np.sqrt(len(task.indices))
    for upto in range(max(r["iteration"] for r in rows) + 1):
        targets = consistent_targets(rows, task, threshold, upto)
        far = np.abs(targets - task.target_normalised).sum(1).max() / scale if len(targets) else float("nan")
        line = f"after iteration {upto:2d}: {len(targets):5d} consistent targets, farthest {far:.4f} from f*"
        for form, experiment in experiments.items():
            model, _ = experiment.reward_model(upto)
            points, values = reward_grid(model, task, 81)
            line += f" | {form} peak {float(d_pref(points[int(np.argmax(values))], task)):.4f}"
            if FORMS[form] == config.method and upto + 1 in learned:
                line += f" (next policy {peak_distance(model, task, learned[upto + 1]):.4f} from it)"
        if args.ideal:
            fx, fi, y = label_arrays(rows, task, upto)
            target, margin = ideal_point_fit(fx, fi, y, task)
            half = half_tie_optimum(fx, fi, y)
            line += f" | ideal point {np.abs(target - task.target_normalised).sum() / scale:.4f} (margin {margin:.3f})"
            line += f" | ties at 0.5 {np.abs(half - task.target_normalised).sum() / scale:.4f}"
        print(line, flush=True)


if __name__ == "__main__":
    main()
