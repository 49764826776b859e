"""Per-step features f(s, a) of every registered feature, their trajectory mean f(pi), and d_pref.

``FeatureExtractor`` builds each registered feature's measurement for a batch of robots and gives them one
``StepState`` per step. It owns the one touchdown rule that every gait feature shares: a touchdown counts only
after the foot was off the ground for ``min_air_steps`` policy steps, so a foot that chatters on landing does not
register a spurious short cycle (a decision the paper's table leaves open).

Before a gait feature has its first measurement in an episode it is NaN; trajectory means skip NaN steps and
a feature never measured in a whole episode counts as the worst possible error.
"""

from __future__ import annotations

import numpy as np

from trainer.features.registry import StepState, feature_table
from trainer.features.tasks import N_FEATURES, Task, normalise


class FeatureExtractor:
    """Batched, stateful extractor: one instance follows N environments through their episodes."""

    def __init__(self, num_envs: int, dt: float, foot_radius: float, min_air_steps: int = 2) -> None:
        self.num_envs = num_envs
        self.dt = dt
        self.foot_radius = foot_radius
        self.min_air_steps = min_air_steps
        self.prev_contact = np.zeros((num_envs, 4), dtype=bool)
        self.air_steps = np.zeros((num_envs, 4), dtype=np.int64)
        self.measurements = [make(num_envs) for _, make in feature_table()[1]]

    def reset(self, idx: np.ndarray, contact: np.ndarray | None = None) -> None:
        """Forget the history of the given environments (a new episode starts there)."""
        self.prev_contact[idx] = False if contact is None else contact
        self.air_steps[idx] = 0
        for m in self.measurements:
            m.reset(idx)

    def update(
        self,
        time: np.ndarray,
        contact: np.ndarray,
        height_m: np.ndarray,
        incline_deg: np.ndarray,
        foot_pos: np.ndarray,
        velocity: np.ndarray,
    ) -> np.ndarray:
        """Features (N, N_FEATURES) in table units at episode time ``time`` (N,) from foot contacts at each physics
        step of the policy step (N, S, 4; or (N, 4) for one), trunk height and incline (N,), foot centres in the
        world (N, 4, 3) and the heading-frame velocity (N, 2).

        A touchdown is timed at the physics step its foot first touched: timed at the policy step, a trot whose
        diagonal feet land a few milliseconds apart reads as 0 or a whole 20 ms step apart, and because the gait's
        clock runs in step with the policy steps the rounding does not average out (docs/benchmarks.md)."""
        substeps = contact[:, None] if contact.ndim == 2 else contact
        contact = substeps.any(axis=1)
        first = np.argmax(substeps, axis=1)
        touchdown_time = time[:, None] - self.dt * (1.0 - (first + 1) / substeps.shape[1])
        touchdown = contact & ~self.prev_contact & (self.air_steps >= self.min_air_steps)
        self.air_steps = np.where(contact, 0, self.air_steps + 1)
        self.prev_contact = contact.copy()
        state = StepState(
            time,
            self.dt,
            contact,
            touchdown,
            touchdown_time,
            height_m,
            incline_deg,
            foot_pos,
            self.foot_radius,
            velocity,
        )
        columns = [np.asarray(m(state), dtype=np.float64).reshape(self.num_envs, -1) for m in self.measurements]
        out = np.concatenate(columns, axis=1)
        if out.shape[1] != N_FEATURES:
            raise ValueError(f"the feature measurements returned {out.shape[1]} columns for {N_FEATURES} features")
        return out


def policy_features(step_features: np.ndarray) -> np.ndarray:
    """f(pi): mean over the time axis (-2) of per-step features (..., T, N_FEATURES), skipping unmeasured steps."""
    valid = ~np.isnan(step_features)
    return measured_mean(np.where(valid, step_features, 0.0).sum(axis=-2), valid.sum(axis=-2))


def measured_mean(total: np.ndarray, count: np.ndarray) -> np.ndarray:
    """Means from sums over measured steps and their counts; NaN where a feature was never measured."""
    return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def d_pref(features: np.ndarray, task: Task, unmeasured: str = "worst") -> np.ndarray:
    """Eq. d_pref: (1/sqrt|f|) sum_k |f_k - f*_k| on normalised task features of features (..., N_FEATURES).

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
