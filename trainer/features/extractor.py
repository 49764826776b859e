"""Per-step features f(s, a) from trunk pose and foot contacts, their trajectory mean f(pi), and d_pref.

Gait cycle and phase differences follow the paper's table: they are updated at each foot touchdown and the
latest value is held in between. Two decisions the table leaves open, made here:

* A touchdown counts only after the foot was off the ground for ``min_air_steps`` policy steps, so a foot that
  chatters on landing does not register a spurious short cycle.
* Phase is circular, so "0 %" and "100 %" are the same timing, but the table scores it on a line. Each phase
  difference is therefore reported within half a cycle of its table target, so that |f - f*| is the circular
  distance to the target: FL-FR and FL-RL (target 50 %) as the delay in [0, 100) %, FL-RR (target 0 %) as the
  size of the delay or lead, in [0, 50] %. A trot's diagonal pair lands together, and a plain [0, 100) delay
  made FL-RR flip between 5 % and 95 % with 20 ms of landing jitter.

Before a gait feature has its first measurement in an episode it is NaN; trajectory means skip NaN steps and
a feature never measured in a whole episode counts as the worst possible error.
"""

from __future__ import annotations

import numpy as np

from trainer.features.tasks import FEATURES, Task, normalise

N_FEATURES = len(FEATURES)
PHASE_TARGET_IS_ZERO = tuple(f.target == 0.0 for f in FEATURES[3:])
"""Which of FL-FR, FL-RL, FL-RR the table targets at 0 % (reported as a circular distance to 0)."""


class FeatureExtractor:
    """Batched, stateful extractor: one instance follows N environments through their episodes."""

    def __init__(self, num_envs: int, dt: float, min_air_steps: int = 2) -> None:
        self.num_envs = num_envs
        self.dt = dt
        self.min_air_steps = min_air_steps
        self.prev_contact = np.zeros((num_envs, 4), dtype=bool)
        self.air_steps = np.zeros((num_envs, 4), dtype=np.int64)
        self.last_touchdown = np.full((num_envs, 4), np.nan)
        self.cycle = np.full(num_envs, np.nan)
        self.phase = np.full((num_envs, 3), np.nan)

    def reset(self, idx: np.ndarray, contact: np.ndarray | None = None) -> None:
        """Forget the gait history of the given environments (a new episode starts there)."""
        self.prev_contact[idx] = False if contact is None else contact
        self.air_steps[idx] = 0
        self.last_touchdown[idx] = np.nan
        self.cycle[idx] = np.nan
        self.phase[idx] = np.nan

    def update(
        self, time: np.ndarray, contact: np.ndarray, height_m: np.ndarray, incline_deg: np.ndarray
    ) -> np.ndarray:
        """Features (N, 6) in table units at episode time ``time`` (N,) given foot contacts (N, 4)."""
        touchdown = contact & ~self.prev_contact & (self.air_steps >= self.min_air_steps)
        self.air_steps = np.where(contact, 0, self.air_steps + 1)
        self.prev_contact = contact.copy()

        fl = touchdown[:, 0]
        self.cycle = np.where(fl & ~np.isnan(self.last_touchdown[:, 0]), time - self.last_touchdown[:, 0], self.cycle)
        self.last_touchdown[:, 0] = np.where(fl, time, self.last_touchdown[:, 0])
        measured = ~np.isnan(self.cycle)
        delay = (time - self.last_touchdown[:, 0]) / np.where(measured, self.cycle, 1.0) % 1.0
        for j in range(1, 4):
            d = np.minimum(delay, 1.0 - delay) if PHASE_TARGET_IS_ZERO[j - 1] else delay
            self.phase[:, j - 1] = np.where(touchdown[:, j] & measured, 100.0 * d, self.phase[:, j - 1])
            self.last_touchdown[:, j] = np.where(touchdown[:, j], time, self.last_touchdown[:, j])
        return np.column_stack([100.0 * height_m, incline_deg, self.cycle, self.phase])


def policy_features(step_features: np.ndarray) -> np.ndarray:
    """f(pi): mean over the time axis (-2) of per-step features (..., T, 6), skipping unmeasured steps."""
    valid = ~np.isnan(step_features)
    return measured_mean(np.where(valid, step_features, 0.0).sum(axis=-2), valid.sum(axis=-2))


def measured_mean(total: np.ndarray, count: np.ndarray) -> np.ndarray:
    """Means from sums over measured steps and their counts; NaN where a feature was never measured."""
    return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def d_pref(features: np.ndarray, task: Task, unmeasured: str = "worst") -> np.ndarray:
    """Eq. d_pref: (1/sqrt|f|) sum_k |f_k - f*_k| on normalised task features; features in table units (..., 6).

    An unmeasured (NaN) feature counts as the largest error its normalised range allows (``unmeasured="worst"``,
    for f(pi) of a whole episode) or as no error (``"ignore"``, for per-step rewards: every episode starts with
    unmeasured gait features, and charging them would reward hurrying the first touchdowns).
    """
    f = normalise(features[..., task.indices], task.indices)
    target = task.target_normalised
    missing = np.maximum(target, 1.0 - target) if unmeasured == "worst" else 0.0
    err = np.where(np.isnan(f), missing, np.abs(f - target))
    return err.sum(axis=-1) / np.sqrt(len(task.indices))


def d_disc(features_i: np.ndarray, features_j: np.ndarray, task: Task) -> np.ndarray:
    """Eq. d_disc: how far apart two trajectories' preference errors are."""
    return np.abs(d_pref(features_i, task) - d_pref(features_j, task))
