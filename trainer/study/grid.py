"""The study's grid of commanded postures: its shape, its span and the command of each cell.

The paper trained one policy per cell of a 5 x 5 grid around f* (29-61 cm, -8..8 deg). Here a cell is the gait
controller holding one command (no training), so the grid spans what the controller walks without falling:
``dapper bench envelope`` (docs/benchmarks.md) holds commands of 35-60 cm and -7.5..7.5 deg at 36.9-59.8 cm and
-7.2..7.4 deg with no falls. Posture's f* (45 cm, 0 deg) lies inside, as in the paper, and a pair's d_disc runs
from 0 to about 0.5, past the paper's thresholds 0.2-0.4. The extremes walk outside the velocity budgets (a
35 cm crouch in 22 % of episodes within them, -7.5 deg in 36 %): the study shows postures, and a grid kept within
the budgets (45-60 cm, -2.5..5 deg) put f* on its edge and d_disc under 0.43, with few pairs above 0.3.
"""

from __future__ import annotations

import re

import numpy as np

from trainer.features.tasks import Task

GRID_SPAN: dict[str, tuple[float, float]] = {
    "body_height": (35.0, 60.0),
    "body_incline": (-7.5, 7.5),
    "gait_cycle_fl": (0.4, 0.5),
}
"""Commanded values (table units) that the controller walks without falling (docs/benchmarks.md)."""
GRID_PRESETS = ("fast", "tiny")
"""Rollout presets whose action space is the gait command that a cell holds."""
GRID_FEATURES = 2
MIN_SIDE = 2


def parse_grid(text: str, name: str = "--grid") -> tuple[int, int]:
    """ "RxC" (e.g. "5x5") as (rows, columns); a ValueError naming the setting (``name``) otherwise."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", str(text))
    if not match:
        raise ValueError(f"{name} must be ROWSxCOLUMNS such as 5x5, got {text!r}")
    rows, cols = int(match[1]), int(match[2])
    if min(rows, cols) < MIN_SIDE:
        raise ValueError(f"{name} needs at least {MIN_SIDE} values per feature, got {text!r}")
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
