"""The feature table (the registered features in column order) and the tasks that judge some of them.

The table's columns come from ``trainer.features.registry``: the paper's six (``trainer.features.paper``), dapper's
own (``trainer.features.extra``) and any plugin's. Tasks name features by name, so adding columns changes no task.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trainer.features import extra, paper
from trainer.features.registry import FeatureSpec, feature_table

paper.register_features()
extra.register_features()
FEATURES: tuple[FeatureSpec, ...] = feature_table()[0]
FEATURE_NAMES = tuple(f.name for f in FEATURES)
FEATURE_INDEX = {f.name: i for i, f in enumerate(FEATURES)}
FEATURE_LOW = np.array([f.low for f in FEATURES])
FEATURE_HIGH = np.array([f.high for f in FEATURES])
N_FEATURES = len(FEATURES)


def named(values: np.ndarray) -> dict[str, float | None]:
    """One value per feature (table units) as {name: value}, rounded for the logs; NaN (unmeasured) as None."""
    return {n: (None if np.isnan(v) else round(float(v), 4)) for n, v in zip(FEATURE_NAMES, values, strict=True)}


def unnamed(values: dict[str, float | None]) -> np.ndarray:
    """``named``'s inverse: {name: value} as a vector in table order, NaN for unmeasured features and for columns
    the record predates (a feature added to the table later)."""
    return np.array([values.get(n) for n in FEATURE_NAMES], dtype=np.float64)


def normalise(features: np.ndarray, columns: np.ndarray | None = None) -> np.ndarray:
    """Table units to [0, 1] by the table's min/max (clipped); NaN stays NaN.

    ``features`` holds every column of the table, or only ``columns`` (indices into the table) when those are given.
    """
    low, high = (FEATURE_LOW, FEATURE_HIGH) if columns is None else (FEATURE_LOW[columns], FEATURE_HIGH[columns])
    return np.clip((features - low) / (high - low), 0.0, 1.0)


@dataclass(frozen=True)
class Task:
    """A walking pattern: which features the annotator judges, and their targets in table units."""

    name: str
    targets: dict[str, float]

    @property
    def indices(self) -> np.ndarray:
        """Columns of the full feature vector that this task uses, in table order."""
        return np.array([FEATURE_INDEX[n] for n in FEATURE_NAMES if n in self.targets])

    @property
    def feature_names(self) -> tuple[str, ...]:
        return tuple(n for n in FEATURE_NAMES if n in self.targets)

    @property
    def target_normalised(self) -> np.ndarray:
        """f* of the task's features, normalised like the features."""
        return normalise(np.array([self.targets[n] for n in self.feature_names]), self.indices)


def _targets(*names: str, body_height: float | None = None) -> dict[str, float]:
    out = {n: FEATURES[FEATURE_INDEX[n]].target for n in names}
    if body_height is not None:
        out["body_height"] = body_height
    return out


_GAIT = ("gait_cycle_fl", "phase_fl_fr", "phase_fl_rl", "phase_fl_rr")
TASKS: dict[str, Task] = {
    "posture": Task("posture", _targets("body_height", "body_incline", body_height=45.0)),
    "trot_only": Task("trot_only", _targets(*_GAIT)),
    "normal": Task("normal", _targets("body_height", "body_incline", *_GAIT, body_height=55.0)),
    "crawl": Task("crawl", _targets("body_height", "body_incline", *_GAIT, body_height=30.0)),
}


def custom_task(name: str, targets: dict) -> Task:
    """A task of one's own: a name and targets f* on some of the table's features, in table units, each within
    its feature's range; a ValueError naming the bad field otherwise."""
    if not isinstance(name, str) or not name.strip() or len(name) > 40:
        raise ValueError(f"name must be a non-empty string of at most 40 characters, got {name!r}")
    if not isinstance(targets, dict) or not targets:
        raise ValueError(f"targets must name at least one feature: {', '.join(FEATURE_NAMES)}")
    checked = {}
    for feature, value in targets.items():
        if feature not in FEATURE_INDEX:
            raise ValueError(f"targets.{feature}: unknown feature; choose from: {', '.join(FEATURE_NAMES)}")
        spec = FEATURES[FEATURE_INDEX[feature]]
        if isinstance(value, bool) or not isinstance(value, int | float) or not spec.low <= value <= spec.high:
            raise ValueError(
                f"targets.{feature}: {value!r} is not a number in the feature's range [{spec.low:g}, {spec.high:g}] "
                f"{spec.unit}"
            )
        checked[feature] = float(value)
    return Task(name.strip(), checked)


def load_toml(path: Path, kind: str) -> dict:
    """A TOML file's table; a ValueError naming the ``kind`` of file and the path (and TOML's line) otherwise."""
    try:
        return tomllib.loads(path.read_text())
    except OSError as err:
        raise ValueError(f"cannot read {kind} file {path}: {err.strerror}") from None
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"{path} is not valid TOML: {err}") from None


def load_task_file(path: Path) -> Task:
    """A task file (TOML): ``name = "..."`` and a ``[targets]`` table of feature = f* in table units
    (docs/tasks.md). Errors name the file and the field."""
    data = load_toml(path, "task")
    unknown = sorted(set(data) - {"name", "description", "targets"})
    if unknown:
        raise ValueError(f"{path}: unknown field {unknown[0]!r}; a task file has name, description and [targets]")
    try:
        return custom_task(data.get("name", path.stem), data.get("targets", {}))
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None


def task_or_file(name: str) -> Task:
    """One of the paper's tasks by name, or a task file (a path ending in .toml)."""
    return load_task_file(Path(name)) if name.endswith(".toml") else get_task(name)


def get_task(name: str) -> Task:
    """The task called ``name``; an unknown name raises a ValueError that lists the choices."""
    key = name.strip().lower().replace("-", "_").replace(" ", "_")
    if key not in TASKS:
        raise ValueError(f"unknown task {name!r}; choose one of: {', '.join(TASKS)}")
    return TASKS[key]
