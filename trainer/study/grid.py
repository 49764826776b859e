"""The study's grid of commanded postures: its shape, its span and the command of each cell.

The paper trained one policy per cell of a 5 x 5 grid around f* (29-61 cm, -8..8 deg). Here a cell is the gait
controller holding one command (no training), so the grid can only span what the controller walks within the
constraint budgets: ``dapper bench envelope`` (docs/benchmarks.md) finds it reaches 45.7-59.8 cm and
-2.2..5.0 deg from the commands 45-60 cm and -2.5..5 deg, which is the span used. f* of Posture (45 cm, 0 deg)
lies at the low edge of height, so d_pref runs from about 0.01 to 0.44 and d_disc of a pair from 0 to about
0.43, which covers the paper's thresholds 0.2-0.4.
"""

from __future__ import annotations

import re

import numpy as np

from trainer.features.tasks import Task

GRID_SPAN: dict[str, tuple[float, float]] = {
    "body_height": (45.0, 60.0),
    "body_incline": (-2.5, 5.0),
    "gait_cycle_fl": (0.4, 0.5),
}
"""Commanded values (table units) that the controller walks within the budgets (docs/benchmarks.md)."""
GRID_PRESETS = ("fast", "tiny")
"""Rollout presets whose action space is the gait command that a cell holds."""
GRID_FEATURES = 2
MIN_SIDE = 2


def parse_grid(text: str) -> tuple[int, int]:
    """ "RxC" (e.g. "5x5") as (rows, columns); a ValueError naming --grid otherwise."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not match:
        raise ValueError(f"--grid must be ROWSxCOLUMNS such as 5x5, got {text!r}")
    rows, cols = int(match[1]), int(match[2])
    if min(rows, cols) < MIN_SIDE:
        raise ValueError(f"--grid needs at least {MIN_SIDE} values per feature, got {text!r}")
    return rows, cols


def check_grid_task(task: Task) -> None:
    """A grid spans two features that the controller can hold at more than one value."""
    if len(task.feature_names) != GRID_FEATURES:
        raise ValueError(
            f"a study grid spans {GRID_FEATURES} features and task {task.name!r} has {len(task.feature_names)} "
            f"({', '.join(task.feature_names)}); use posture"
        )
    for name in task.feature_names:
        if name not in GRID_SPAN:
            raise ValueError(
                f"task {task.name!r}: the gait controller walks {name} only at the trot (docs/benchmarks.md), so "
                "a grid cannot vary it"
            )


def grid_span(task: Task) -> dict[str, list[float]]:
    return {name: list(GRID_SPAN[name]) for name in task.feature_names}


def grid_cells(task: Task, shape: tuple[int, int]) -> list[tuple[str, dict[str, float]]]:
    """(policy id, commanded value per task feature) for every cell: rows the task's first feature, columns its
    second, each evenly over its span."""
    check_grid_task(task)
    first, second = task.feature_names
    values = [np.linspace(*GRID_SPAN[name], n) for name, n in zip(task.feature_names, shape, strict=True)]
    return [
        (f"r{r}c{c}", {first: round(float(u), 4), second: round(float(v), 4)})
        for r, u in enumerate(values[0])
        for c, v in enumerate(values[1])
    ]
