"""``reward_landscape.png`` of `dapper report`: R_H as each run last fitted it, refitted read-only from the
run's stored labels and trajectory banks. The one figure that needs the training stack (torch, the archive), which
it imports only when it draws, so that importing this module stays as light as the rest of the report."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from trainer.features.extractor import d_pref
from trainer.features.tasks import FEATURE_INDEX, FEATURES, Task
from trainer.loop.config import ExperimentConfig
from trainer.loop.runs import Run, threshold_label

if TYPE_CHECKING:
    from trainer.preference.reward_model import PreferenceRewardModel

LANDSCAPE_PANELS = 16
LANDSCAPE_GRID = 61


def figure_reward_landscape(runs: list[Run], path: Path) -> None:
    """R_H as each run last fitted it (refitted from its stored labels with its seeds), over the plane of the
    task's first two features with the others at f*, with the archive's policies and R_H's peak. A peak far
    from f* is a run that cannot converge however well its policies optimise R_H. Runs kept without their
    trajectory banks (only the logs, as in docs/results) cannot be refitted and are left out; at least one run
    must have them (``write_report`` skips the figure otherwise)."""
    with_banks = [r for r in runs if r.has_banks]
    if not with_banks:
        raise ValueError("no run kept its trajectory banks (policies/*.npz): R_H cannot be refitted")
    from trainer.loop.experiment import Experiment

    shown = sorted(with_banks, key=lambda r: (r.label, r.config["threshold"], r.config["seed"]))[:LANDSCAPE_PANELS]
    cols = min(4, len(shown))
    rows = -(-len(shown) // cols)
    fig = Figure(figsize=(4.2 * cols + 1, 3.8 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax, run in zip(axes.flat, shown, strict=False):
        exp = Experiment(ExperimentConfig.from_stored(run.config), run.path, read_only=True)
        reward_model, fit = exp.reward_model(run.iterations[-1]["iteration"])
        task = exp.task
        a, b = (task.feature_names * 2)[:2]
        spec_a, spec_b = FEATURES[FEATURE_INDEX[a]], FEATURES[FEATURE_INDEX[b]]
        points, values = reward_grid(reward_model, task)
        image = ax.imshow(
            values.reshape(LANDSCAPE_GRID, LANDSCAPE_GRID),
            origin="lower",
            extent=(spec_a.low, spec_a.high, spec_b.low, spec_b.high),
            aspect="auto",
            cmap="magma",
        )
        entries = list(exp.archive.entries.values())
        for kind, style in (("seed", {"marker": "x", "color": "0.7"}), ("learned", {"marker": ".", "color": "w"})):
            chosen = [e.features for e in entries if e.kind == kind]
            ax.scatter([f[a] for f in chosen], [f[b] for f in chosen], s=20, label=kind, **style)
        peak = points[int(np.argmax(values))]
        ax.scatter([peak[FEATURE_INDEX[a]]], [peak[FEATURE_INDEX[b]]], marker="^", s=60, color="cyan", label="R_H peak")
        ax.scatter([task.targets[a]], [task.targets[b]], marker="+", s=90, color="red", label="f*")
        ax.set_title(
            f"{run.label}, {threshold_label(run.config['threshold'])} s{run.config['seed']}: "
            f"R_H fitted on {fit.get('pairs', 0)} labels, {_decided(run)} decided\n"
            f"R_H peak at d_pref {d_pref(peak, task):.2f}",
            fontsize=9,
        )
        ax.set_xlim(spec_a.low, spec_a.high)
        ax.set_ylim(spec_b.low, spec_b.high)
        ax.set_xlabel(f"{a} [{spec_a.unit}]")
        ax.set_ylabel(f"{b} [{spec_b.unit}]")
    for ax in axes.flat[len(shown) :]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=7, loc="lower left")
    fig.colorbar(image, ax=axes.ravel().tolist(), label="R_H (standardised over the box)")
    fig.savefig(path, dpi=110)


def reward_grid(
    reward_model: PreferenceRewardModel, task: Task, size: int = LANDSCAPE_GRID
) -> tuple[np.ndarray, np.ndarray]:
    """R_H's step reward on a size x size grid over the box of the task's first two features, every other
    feature at f* (the table's default where the task sets none): the points (size^2, N_FEATURES), row by row
    along the second feature, and their rewards. R_H's peak is ``points[argmax(values)]``."""
    a, b = (task.feature_names * 2)[:2]
    spec_a, spec_b = FEATURES[FEATURE_INDEX[a]], FEATURES[FEATURE_INDEX[b]]
    points = np.tile([f.target for f in FEATURES], (size**2, 1))
    for name, value in task.targets.items():
        points[:, FEATURE_INDEX[name]] = value
    va, vb = np.meshgrid(np.linspace(spec_a.low, spec_a.high, size), np.linspace(spec_b.low, spec_b.high, size))
    points[:, FEATURE_INDEX[a]], points[:, FEATURE_INDEX[b]] = va.ravel(), vb.ravel()
    return points, reward_model.step_reward(points)


def _decided(run: Run) -> int:
    """Decided labels (y != 0.5) of the whole run, from its last iteration's cumulative discrimination rate."""
    last = run.iterations[-1] if run.iterations else {}
    return round((last.get("discriminable_rate_cumulative") or 0.0) * last.get("queries", 0))
