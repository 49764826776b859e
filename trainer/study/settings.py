"""A study experiment's settings (``ExperimentConfig`` with kind "study", docs/study.md "With people"): checked
with the command line's rules, in the config's words, and the loop settings they fix.

A study asks each pair of its grid once per label it needs, in one batch before any training (iteration 0, as
the loop's queries between seed policies): its pairs are its ``max_queries`` and that batch's ``seed_queries``,
and its grid policies, fixed gait commands, its ``seed_policies``. So the label page counts a study's answers
the way it counts a loop's, with no case of its own.
"""

from __future__ import annotations

from typing import Protocol

from trainer.features.tasks import Task
from trainer.study.design import check_pair_count
from trainer.study.grid import GRID_PRESETS, check_grid_task, parse_grid

KINDS = ("loop", "study")


class StudySettings(Protocol):
    """What of an ``ExperimentConfig`` a study reads (the loop's config is not imported here)."""

    preset: str
    check_share: float
    study_grid: str
    study_pairs: int

    @property
    def task_spec(self) -> Task: ...


def study_settings(cfg: StudySettings) -> dict[str, object]:
    """The fields a study experiment's config resolves to; a ValueError naming the setting that cannot be."""
    if cfg.check_share > 0:
        raise ValueError(
            f"check_share must be 0 with kind study, got {cfg.check_share}: a study's pairs are its only queries, "
            "and its fit scores every answer"
        )
    if cfg.preset not in GRID_PRESETS:
        raise ValueError(
            f"preset must be one of {', '.join(GRID_PRESETS)} with kind study (its grid holds gait commands), "
            f"got {cfg.preset!r}"
        )
    check_grid_task(cfg.task_spec)
    rows, cols = parse_grid(cfg.study_grid, "study_grid")
    check_pair_count(cfg.study_pairs, rows * cols, "study_pairs", "study_grid")
    return {
        "study_grid": f"{rows}x{cols}",
        "max_queries": cfg.study_pairs,
        "seed_queries": cfg.study_pairs,
        "seed_policies": rows * cols,
    }
