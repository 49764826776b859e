"""The feature registry: every feature a task may judge, the paper's six first, then ours, then other packages'.

A feature is a column of the per-step feature vector: a ``FeatureSpec`` (name, unit, the range that normalises it,
a default target, the gait commands that move it) and a measurement, a function of the step's ``StepState`` that
returns one value per robot (NaN while unmeasured). Stateful measurements (anything that needs the past, like a
touchdown's timing) are classes built once per batch of robots with ``reset(idx)`` for episodes that restart.

Where features come from, in column order: the paper's Table feature_extractor (``trainer.features.extractor``),
dapper's own (``trainer.features.extra``), then the modules that the ``dapper.features`` entry point group names
(sorted by entry point name) and those that the ``DAPPER_FEATURES`` environment variable lists (comma-separated
module paths, in that order). Those modules call ``register`` or use the ``feature`` decorator when imported. The
table is read once per process, the first time anything asks for it, so that the command line, the worker and the
server (which validates task files) all see the same columns; registering later is an error.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from importlib.metadata import entry_points
from typing import Protocol

import numpy as np

from trainer.sim.gait import COMMAND_NAMES

ENTRY_POINT_GROUP = "dapper.features"
ENV_VAR = "DAPPER_FEATURES"


@dataclass(frozen=True)
class FeatureSpec:
    """One column of the feature table: name, unit, and the [low, high] used to normalise it to [0, 1]."""

    name: str
    unit: str
    low: float
    high: float
    target: float
    """The default f* of this feature (tasks may override it)."""
    commands: tuple[str, ...] = COMMAND_NAMES
    """Gait commands (``trainer.sim.gait.COMMAND_NAMES``) that move this feature: what the command search moves
    for a task that judges it. The default, all of them, is for a feature one cannot tell the search about."""
    description: str = ""


@dataclass
class StepState:
    """What the environment measured at one policy step for each of N robots: the input of every feature."""

    time: np.ndarray
    """Episode time [s] at the end of the step (N,)."""
    dt: float
    """Policy step [s]."""
    contact: np.ndarray
    """Foot contacts LF, RF, LH, RH (N, 4) during the step."""
    touchdown: np.ndarray
    """Feet that landed in this step after at least ``min_air_steps`` steps in the air (N, 4): the touchdowns that
    gait features count (a foot that chatters on landing does not register twice)."""
    touchdown_time: np.ndarray
    """Episode time [s] of the physics step at which each foot first touched in this step (N, 4); meaningful where
    ``touchdown`` is set."""
    height_m: np.ndarray
    """Trunk height above the ground [m] (N,)."""
    incline_deg: np.ndarray
    """Trunk pitch, nose up positive [deg] (N,)."""
    foot_pos: np.ndarray
    """Foot centres in the world frame [m] (N, 4, 3); the ground is z = 0."""
    foot_radius: float
    """Foot sphere radius [m]: a foot's sole is ``foot_pos[..., 2] - foot_radius`` above the ground."""
    velocity: np.ndarray
    """Trunk velocity in the heading frame [m/s] (N, 2): forward and lateral."""


class Measurement(Protocol):
    """A stateful measurement of some columns, built for a batch of robots: ``Cls(num_envs)``."""

    def reset(self, idx: np.ndarray) -> None:
        """The given robots start a new episode: forget their history."""

    def __call__(self, state: StepState) -> np.ndarray:
        """(N,) for one column, (N, k) for k."""


StepFunction = Callable[[StepState], np.ndarray]
MeasurementClass = Callable[[int], Measurement]


@dataclass
class _Registry:
    specs: list[FeatureSpec] = field(default_factory=list)
    makers: list[tuple[tuple[str, ...], MeasurementClass]] = field(default_factory=list)
    frozen: bool = False


_REGISTRY = _Registry()


class _Stateless:
    """A per-step function as a measurement with nothing to reset."""

    def __init__(self, fn: StepFunction, num_envs: int) -> None:
        self.fn = fn

    def reset(self, idx: np.ndarray) -> None:
        pass

    def __call__(self, state: StepState) -> np.ndarray:
        return self.fn(state)


def _check(spec: FeatureSpec, taken: set[str]) -> None:
    where = f"feature {spec.name!r}"
    if not spec.name.isidentifier() or spec.name != spec.name.lower():
        raise ValueError(f"{where}: a feature's name is a lower-case identifier (it is a task file's key)")
    if spec.name in taken:
        raise ValueError(f"{where} is registered twice")
    if not (np.isfinite(spec.low) and np.isfinite(spec.high) and spec.low < spec.high):
        raise ValueError(f"{where}: low must be below high, got [{spec.low}, {spec.high}]")
    if not spec.low <= spec.target <= spec.high:
        raise ValueError(f"{where}: target {spec.target} is outside [{spec.low}, {spec.high}]")
    unknown = sorted(set(spec.commands) - set(COMMAND_NAMES))
    if unknown or not spec.commands:
        raise ValueError(f"{where}: commands must be some of {', '.join(COMMAND_NAMES)}; got {list(spec.commands)}")


def register(specs: FeatureSpec | Sequence[FeatureSpec], measure: StepFunction | type) -> None:
    """Add columns to the table: ``measure`` is a per-step function of ``StepState`` (one spec) or a
    ``Measurement`` class that ``FeatureExtractor`` builds with the number of robots (one or several specs, one
    output column each, in order)."""
    specs = (specs,) if isinstance(specs, FeatureSpec) else tuple(specs)
    if _REGISTRY.frozen:
        raise ValueError(
            f"feature {specs[0].name!r} registered after the feature table was read: register features in a "
            f"module named by the {ENTRY_POINT_GROUP!r} entry point group or the {ENV_VAR} environment variable"
        )
    taken = {s.name for s in _REGISTRY.specs}
    for spec in specs:
        _check(spec, taken)
        taken.add(spec.name)
    if isinstance(measure, type):
        make: MeasurementClass = measure
    elif len(specs) == 1:
        make = partial(_Stateless, measure)
    else:
        raise ValueError("a per-step function measures one feature; use a Measurement class for several")
    _REGISTRY.specs.extend(specs)
    _REGISTRY.makers.append((tuple(s.name for s in specs), make))


def feature(
    name: str,
    *,
    unit: str,
    low: float,
    high: float,
    target: float,
    commands: Sequence[str] = COMMAND_NAMES,
    description: str = "",
) -> Callable[[StepFunction | type], StepFunction | type]:
    """Decorator form of ``register`` for one feature: ``@feature("foot_clearance", unit="cm", ...)`` on a
    per-step function or a ``Measurement`` class."""
    spec = FeatureSpec(name, unit, float(low), float(high), float(target), tuple(commands), description)

    def add(measure: StepFunction | type) -> StepFunction | type:
        register(spec, measure)
        return measure

    return add


def _load_plugins() -> None:
    """Import the modules that register plugin features. The table is read when ``trainer.features`` is first
    imported, before any command's error handling runs, so a plugin that cannot load stops the process with one
    line naming it (``SystemExit``), as a bad setting does, rather than a traceback from deep in an import."""
    for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        try:
            ep.load()
        except Exception as err:  # whatever a plugin raises, say which one it was
            message = f"feature entry point {ep.name!r} ({ep.value}) failed to load: {err}"
            raise SystemExit(f"dapper: error: {message}") from None
    for module in filter(None, (m.strip() for m in os.environ.get(ENV_VAR, "").split(","))):
        try:
            importlib.import_module(module)
        except Exception as err:
            raise SystemExit(f"dapper: error: {ENV_VAR} names {module!r}, which failed to load: {err}") from None


def feature_table() -> tuple[tuple[FeatureSpec, ...], tuple[tuple[tuple[str, ...], MeasurementClass], ...]]:
    """The registered features and their measurements, every plugin's included; read once. ``trainer.features.tasks``
    registers the built-in features, in column order, before it asks."""
    if not _REGISTRY.frozen:
        _load_plugins()
        _REGISTRY.frozen = True
    return tuple(_REGISTRY.specs), tuple(_REGISTRY.makers)
