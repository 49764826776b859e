"""What a run's labels say about f*, and how much of it R_H takes: an offline study of a finished run.

Consistent targets: every target t on a grid over the task's normalised box is asked whether Eq. d with the run's
threshold, had t been f*, gives every label the run got (its ``queries.jsonl``: each episode's features and
label). The consistent set after each iteration, and the largest d_pref from the true f* within it, bound what
any R_H that knew the annotator's rule could conclude. ``--refit`` then refits R_H on the same labels with each
form (the paper's MLP, the ideal point) as the loop does, from the run's trajectory banks (the run's folder as
``dapper run`` left it), and prints the d_pref of each form's peak:

    .venv/bin/python scripts/label_information.py runs/dapper_small_s0 --refit
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from trainer.features import d_pref, get_task
from trainer.features.tasks import normalise, unnamed
from trainer.loop.config import ExperimentConfig
from trainer.loop.landscape import reward_grid

GRID = 201
"""Grid points per normalised feature: 0.005 apart, a d_pref step of 0.0035 along one feature of Posture."""
FORMS = {"mlp": "dapper", "ideal-point": "dapper-ideal"}
"""R_H's form and a method that fits it (the loop's other parts do not enter the refit)."""


def consistent_targets(rows: list[dict], task, threshold: float, upto: int) -> np.ndarray:
    """Grid targets (M, k) under which Eq. d labels every query of iterations 0..upto as it was labelled."""
    rows = [r for r in rows if r["iteration"] <= upto]
    fx = normalise(np.stack([unnamed(r["features_x"]) for r in rows])[:, task.indices], task.indices)
    fi = normalise(np.stack([unnamed(r["features_i"]) for r in rows])[:, task.indices], task.indices)
    y = np.array([r["y"] for r in rows])
    axes = np.meshgrid(*[np.linspace(0.0, 1.0, GRID)] * len(task.indices), indexing="ij")
    targets = np.stack(axes, axis=-1).reshape(-1, len(task.indices))
    keep = np.ones(len(targets), bool)
    scale = np.sqrt(len(task.indices))
    for a, b, label in zip(fx, fi, y, strict=True):
        ea, eb = np.abs(targets - a).sum(1) / scale, np.abs(targets - b).sum(1) / scale
        said = np.where(np.abs(ea - eb) <= threshold, 0.5, np.where(ea < eb, 1.0, 0.0))
        keep &= said == label
    return targets[keep]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a run's folder (config.json and queries.jsonl)")
    parser.add_argument("--refit", action="store_true", help="refit R_H in each form from the trajectory banks")
    args = parser.parse_args()
    config = ExperimentConfig.from_stored(json.loads((args.run / "config.json").read_text()))
    task, threshold = get_task(config.task), float(config.threshold)
    if len(task.indices) > 3:
        raise SystemExit(f"{task.name} has {len(task.indices)} features; the grid covers tasks of at most 3")
    rows = [json.loads(line) for line in (args.run / "queries.jsonl").read_text().splitlines()]
    rows = [r for r in rows if r["y"] is not None]
    experiments = {}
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
        print(line, flush=True)


if __name__ == "__main__":
    main()
