"""The paper's Table feature_extractor: body height and incline, the front-left leg's gait cycle and the phase
differences to the other legs.

Gait cycle and phase differences follow the table: they are updated at each foot touchdown and the latest value is
held in between. Phase is circular, so "0 %" and "100 %" are the same timing, but the table scores it on a line.
Each phase difference is therefore reported within half a cycle of its table target, so that |f - f*| is the
circular distance to the target: FL-FR and FL-RL (target 50 %) as the delay in [0, 100) %, FL-RR (target 0 %) as
the size of the delay or lead, in [0, 50] %. A trot's diagonal pair lands together, and a plain [0, 100) delay made
FL-RR flip between 5 % and 95 % with 20 ms of landing jitter.

Gait-cycle erratum. The table gives the gait-cycle range 0.2-0.4 s but the target f* = 0.5 s, outside it, so
normalised to [0, 1] the target would be 1.5 and a clipped feature could never reach it. We keep the target
(0.5 s is a natural ANYmal trot period) and widen the range to 0.2-0.8 s, which puts f* in the middle of its
range like body height (45 in 25-65 cm), incline (0 in -10..10 deg) and the FL-FR/FL-RL phases (50 in 0-100 %).
"""

from __future__ import annotations

import numpy as np

from trainer.features.registry import FeatureSpec, StepState, register

PHASES = (
    FeatureSpec("phase_fl_fr", "%", 0.0, 100.0, 50.0, ("offset_fr",), "front-right touchdown after front-left's"),
    FeatureSpec("phase_fl_rl", "%", 0.0, 100.0, 50.0, ("offset_rl",), "rear-left touchdown after front-left's"),
    FeatureSpec("phase_fl_rr", "%", 0.0, 100.0, 0.0, ("offset_rr",), "rear-right touchdown from front-left's"),
)
PHASE_TARGET_IS_ZERO = tuple(f.target == 0.0 for f in PHASES)
"""Which of FL-FR, FL-RL, FL-RR the table targets at 0 % (reported as a circular distance to 0)."""


class GaitTiming:
    """The front-left leg's gait cycle and the three phase differences, from touchdown times."""

    def __init__(self, num_envs: int) -> None:
        self.last_touchdown = np.full((num_envs, 4), np.nan)
        self.cycle = np.full(num_envs, np.nan)
        self.phase = np.full((num_envs, 3), np.nan)

    def reset(self, idx: np.ndarray) -> None:
        self.last_touchdown[idx] = np.nan
        self.cycle[idx] = np.nan
        self.phase[idx] = np.nan

    def __call__(self, state: StepState) -> np.ndarray:
        time, touchdown = state.touchdown_time, state.touchdown
        fl = touchdown[:, 0]
        since = time[:, 0] - self.last_touchdown[:, 0]
        self.cycle = np.where(fl & ~np.isnan(self.last_touchdown[:, 0]), since, self.cycle)
        self.last_touchdown[:, 0] = np.where(fl, time[:, 0], self.last_touchdown[:, 0])
        measured = ~np.isnan(self.cycle)
        for j in range(1, 4):
            delay = (time[:, j] - self.last_touchdown[:, 0]) / np.where(measured, self.cycle, 1.0) % 1.0
            d = np.minimum(delay, 1.0 - delay) if PHASE_TARGET_IS_ZERO[j - 1] else delay
            self.phase[:, j - 1] = np.where(touchdown[:, j] & measured, 100.0 * d, self.phase[:, j - 1])
            self.last_touchdown[:, j] = np.where(touchdown[:, j], time[:, j], self.last_touchdown[:, j])
        return np.column_stack([self.cycle, self.phase])


def body_height(state: StepState) -> np.ndarray:
    return 100.0 * state.height_m


def body_incline(state: StepState) -> np.ndarray:
    return state.incline_deg


def register_features() -> None:
    height = FeatureSpec("body_height", "cm", 25.0, 65.0, 45.0, ("height",), "trunk height above the ground")
    register(height, body_height)
    register(FeatureSpec("body_incline", "deg", -10.0, 10.0, 0.0, ("incline",), "trunk pitch, nose up"), body_incline)
    cycle = FeatureSpec("gait_cycle_fl", "s", 0.2, 0.8, 0.5, ("cycle",), "time between front-left touchdowns")
    register((cycle, *PHASES), GaitTiming)
