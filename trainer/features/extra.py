"""Features beyond the paper's table that people ask for when they describe a gait: how high the feet swing and
how far a step reaches. Both are measured from the feet's world positions at touchdowns, like the paper's gait
features, and held between touchdowns.

Ranges: foot clearance 0-15 cm, its default target 6 cm; the gait controller's swing command moves the measured
apex between 3.5 and 7.3 cm (5.3 cm nominal; the sole trails the commanded 7.8 cm lift of the foot's centre).
Stride length 20-80 cm, the distance a 1 m/s walk covers in the table's 0.2-0.8 s gait cycles, its default target
at the 0.5 s cycle (the nominal 0.4 s gait measures 40.0 cm).
"""

from __future__ import annotations

import numpy as np

from trainer.features.registry import FeatureSpec, StepState, register


class FootClearance:
    """Each foot's highest sole height over its swing, recorded when it lands; the mean of the four legs' latest
    swings (NaN until every leg has landed once in the episode)."""

    def __init__(self, num_envs: int) -> None:
        self.apex = np.zeros((num_envs, 4))
        self.last = np.full((num_envs, 4), np.nan)

    def reset(self, idx: np.ndarray) -> None:
        self.apex[idx] = 0.0
        self.last[idx] = np.nan

    def __call__(self, state: StepState) -> np.ndarray:
        sole = np.maximum(state.foot_pos[..., 2] - state.foot_radius, 0.0)
        self.apex = np.where(state.contact, self.apex, np.maximum(self.apex, sole))
        self.last = np.where(state.touchdown, 100.0 * self.apex, self.last)
        self.apex = np.where(state.contact, 0.0, self.apex)
        return self.last.mean(axis=1)


class StrideLength:
    """Where the front-left foot landed last; the distance from there to its next landing."""

    def __init__(self, num_envs: int) -> None:
        self.landed_at = np.full((num_envs, 2), np.nan)
        self.stride = np.full(num_envs, np.nan)

    def reset(self, idx: np.ndarray) -> None:
        self.landed_at[idx] = np.nan
        self.stride[idx] = np.nan

    def __call__(self, state: StepState) -> np.ndarray:
        fl = state.touchdown[:, 0]
        here = state.foot_pos[:, 0, :2]
        step = 100.0 * np.linalg.norm(here - self.landed_at, axis=1)
        self.stride = np.where(fl & ~np.isnan(step), step, self.stride)
        self.landed_at = np.where(fl[:, None], here, self.landed_at)
        return self.stride


def register_features() -> None:
    clearance = "highest sole height above the ground over each foot's last swing, mean of the four feet"
    register(FeatureSpec("foot_clearance", "cm", 0.0, 15.0, 6.0, ("swing_height",), clearance), FootClearance)
    stride = "horizontal distance between the front-left foot's last two touchdowns"
    register(FeatureSpec("stride_length", "cm", 20.0, 80.0, 50.0, ("cycle", "vx"), stride), StrideLength)
