"""Scripted annotators: the paper's simulated annotator (Eq. d), B-Pref-style noise, and an overconfident
frame-wise judge that mimics the paper's VLM study."""

from __future__ import annotations

import warnings

import numpy as np
from scipy import stats

from trainer.annotators.base import InstantAnnotator, Query
from trainer.features.extractor import d_pref, policy_features
from trainer.features.tasks import FEATURE_HIGH, FEATURE_LOW, Task

THRESHOLDS = {"small": 0.2, "medium": 0.3, "large": 0.4}
"""d_disc levels from the paper's human study."""
STUDY_PREFIX = "study:"
"""A threshold ``study:ID`` or ``study:DIR`` is a study's fitted one (``trainer.study.threshold``)."""


def parse_threshold(value: str | float) -> float:
    """A named level (small / medium / large) or a number in [0, 1]; anything else is a ValueError (a study's
    threshold, ``study:...``, is resolved to its number before it gets here)."""
    if isinstance(value, int | float):
        number = float(value)
    elif value.strip().lower().startswith(STUDY_PREFIX):
        raise ValueError(
            f"threshold {value.strip()!r} names a study, whose fit is read when an experiment is created (REST API, "
            "form, dapper run, up and sweep); give its number here"
        )
    elif value.strip().lower() in THRESHOLDS:
        return THRESHOLDS[value.strip().lower()]
    else:
        try:
            number = float(value)
        except ValueError:
            raise ValueError(
                f"unknown threshold {value!r}; choose one of: {', '.join(THRESHOLDS)} or a number"
            ) from None
    if not 0.0 <= number <= 1.0:
        raise ValueError(
            f"threshold {number} is out of range; use a number in [0, 1] or one of {', '.join(THRESHOLDS)}"
        )
    return number


class SimulatedAnnotator(InstantAnnotator):
    """Eq. d exactly: "can't decide" when d_disc <= threshold, otherwise the trajectory with smaller d_pref."""

    def __init__(self, task: Task, threshold: float) -> None:
        super().__init__()
        self.task = task
        self.threshold = threshold

    def errors(self, query: Query) -> tuple[float, float]:
        """d_pref of f(tau_x) and f(tau_i)."""
        f = policy_features(np.stack([query.features_x, query.features_i]))
        e = d_pref(f, self.task)
        return float(e[0]), float(e[1])

    def label(self, query: Query) -> float:
        e_x, e_i = self.errors(query)
        if abs(e_x - e_i) <= self.threshold:
            return 0.5
        return 1.0 if e_x < e_i else 0.0


class NoisyAnnotator(SimulatedAnnotator):
    """B-Pref's scripted teacher on top of Eq. d: Boltzmann-rational choices and random mistakes.

    ``rationality`` is B-Pref's teacher_beta on the return -d_pref (None: perfectly rational); ``mistake`` is
    teacher_eps_mistake, the chance that a decided label is flipped. "Can't decide" still follows the threshold.
    """

    def __init__(
        self, task: Task, threshold: float, mistake: float = 0.1, rationality: float | None = None, seed: int = 0
    ) -> None:
        super().__init__(task, threshold)
        if not 0.0 <= mistake <= 1.0:
            raise ValueError(f"mistake probability {mistake} is not in [0, 1]")
        self.mistake = mistake
        self.rationality = rationality
        self.rng = np.random.default_rng(seed)

    def label(self, query: Query) -> float:
        e_x, e_i = self.errors(query)
        if abs(e_x - e_i) <= self.threshold:
            return 0.5
        if self.rationality is None:
            y = 1.0 if e_x < e_i else 0.0
        else:
            p_x = 1.0 / (1.0 + np.exp(-self.rationality * (e_i - e_x)))
            y = float(self.rng.random() < p_x)
        if self.rng.random() < self.mistake:
            y = 1.0 - y
        return y


class OverconfidentAnnotator(SimulatedAnnotator):
    """A judge that looks at a few frames per clip and estimates each feature, like the paper's VLM study.

    Each clip's estimates carry a bias shared by all its frames (``bias``, the judge misreading that clip) plus
    per-frame noise (``noise``), both in units of each feature's range. "Can't decide" comes only from Welch's
    t-test on the frame-wise errors finding no significant difference, with frames taken as i.i.d. as in the
    paper; since they are not (the bias is shared), the test is overconfident: close or even equal pairs get
    firm answers, some of them wrong. No discriminability threshold applies.
    """

    def __init__(
        self,
        task: Task,
        frame_times: tuple[float, ...] = (0.5, 1.5, 2.5),
        bias: float = 0.1,
        noise: float = 0.03,
        significance: float = 0.05,
        dt: float = 0.02,
        seed: int = 0,
    ) -> None:
        super().__init__(task, threshold=0.0)
        self.frame_steps = [round(t / dt) for t in frame_times]
        self.bias = bias
        self.noise = noise
        self.significance = significance
        self.rng = np.random.default_rng(seed)

    def _frame_errors(self, features: np.ndarray) -> np.ndarray:
        steps = [min(s, len(features) - 1) for s in self.frame_steps]
        columns = self.task.indices  # the judge misreads only what it judges
        span = (FEATURE_HIGH - FEATURE_LOW)[columns]
        k = len(columns)
        misread = self.rng.normal(0.0, self.bias, k) + self.rng.normal(0.0, self.noise, (len(steps), k))
        seen = features[steps].copy()
        seen[:, columns] += misread * span
        return d_pref(seen, self.task)

    def label(self, query: Query) -> float:
        e_x, e_i = self._frame_errors(query.features_x), self._frame_errors(query.features_i)
        with warnings.catch_warnings():  # near-identical frames: scipy warns and returns a NaN p-value
            warnings.simplefilter("ignore", RuntimeWarning)
            result = stats.ttest_ind(e_x, e_i, equal_var=False)
        if not np.isfinite(result.pvalue) or result.pvalue >= self.significance:
            return 0.5
        return 1.0 if e_x.mean() < e_i.mean() else 0.0
