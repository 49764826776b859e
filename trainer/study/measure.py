"""f(pi) of every grid cell by rollouts, kept in DIR/grid.json as it goes so an interrupted study resumes.

Every cell is rolled out from the same start states (one seed for all), as ``dapper bench envelope`` does, so
the differences between cells are the commands' and not the start states'.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

import numpy as np
from tqdm import tqdm

from trainer.envelope import command_action
from trainer.features.tasks import Task
from trainer.preference.archive import seed_policy, write_json_atomic
from trainer.rl.config import get_preset
from trainer.rl.evaluate import evaluate_policy
from trainer.sim.gait import N_GAIT_ACTIONS
from trainer.study.grid import grid_cells
from trainer.study.records import GridPolicy, policy_error


def cell_command(command: dict[str, float]) -> np.ndarray:
    """The gait action holding every commanded feature at its value (each feature has its own action dimension)."""
    action = np.zeros(N_GAIT_ACTIONS)
    for feature, value in command.items():
        action += command_action(feature, value)
    return action


CellFn = Callable[[int, int], None]
"""Called with (cells measured, cells) after each cell; the worker publishes it as progress (and learns there
whether the experiment still runs)."""


def measure_cell(
    policy_id: str, command: dict[str, float], task: Task, preset: str, seed: int, nthread: int | None = None
) -> GridPolicy:
    evaluation = evaluate_policy(seed_policy(cell_command(command)), get_preset(preset, nthread=nthread), task, seed)
    features = {k: (None if np.isnan(v) else v) for k, v in evaluation.features.items()}
    return GridPolicy(
        policy_id=policy_id,
        command=command,
        features=features,
        d_pref=round(policy_error(features, task), 6),
        constraint_satisfaction=round(evaluation.constraint_satisfaction, 4),
    )


def measure_grid(
    task: Task,
    shape: tuple[int, int],
    preset: str,
    seed: int,
    out: Path,
    nthread: int | None = None,
    on_cell: CellFn | None = None,
) -> list[GridPolicy]:
    """Every cell's GridPolicy, reusing those ``out``/grid.json holds from a run with the same settings; progress
    goes to ``on_cell`` when given, else to a bar on stderr."""
    settings = {"task": task.name, "grid": list(shape), "preset": preset, "seed": seed}
    path = out / "grid.json"
    done: dict[str, GridPolicy] = {}
    if path.exists():
        stored = json.loads(path.read_text())
        for key, value in settings.items():
            if stored["settings"].get(key) != value:
                raise ValueError(
                    f"{out} holds a grid measured with {key} {stored['settings'].get(key)!r}, not {value!r}; "
                    "use another --out"
                )
        done = {row["policy_id"]: GridPolicy(**row) for row in stored["policies"]}
    cells = grid_cells(task, shape)
    out.mkdir(parents=True, exist_ok=True)
    with tqdm(
        total=len(cells),
        initial=len(done),
        desc=f"grid {shape[0]}x{shape[1]} {task.name}",
        unit="policy",
        disable=on_cell is not None,
    ) as bar:
        if on_cell is not None:
            on_cell(len(done), len(cells))
        for policy_id, command in cells:
            if policy_id in done:
                continue
            done[policy_id] = measure_cell(policy_id, command, task, preset, seed, nthread)
            write_json_atomic(path, {"settings": settings, "policies": [asdict(p) for p in done.values()]})
            bar.update()
            if on_cell is not None:
                on_cell(len(done), len(cells))
    return [done[policy_id] for policy_id, _ in cells]
