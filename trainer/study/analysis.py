"""What the study's answers say: P(decided | d_disc) as a logistic curve, its threshold, and the wrong answers.

The paper's simulated annotator (Eq. d) answers "can't decide" exactly when d_disc <= its threshold, so people
who behave like it give a decided share that rises from 0 to 1 around one d_disc. The curve fitted is
P(decided | d) = sigmoid((d - t) / s) by maximum likelihood over every answer (each a Bernoulli observation at its
pair's d_disc): t is the d_disc at which half the answers decide, the threshold to give the simulated annotator,
and s how gradual the change is. The fit runs in the convex form sigmoid(a d + b), a = 1/s, b = -t/s, with s
held at or above ``MIN_SCALE``: answers that switch from undecided to decided at one d_disc (a step, as Eq. d
gives) have no finite maximum, and with s at its floor t lands between the last undecided and the first decided
pair. The interval resamples pairs (all of a pair's answers together, since they share its d_disc) with
replacement. The wrong share is the paper's Fig. ex4 (c): among decided answers to pairs with d_disc above t,
the share that picked the policy farther from f*.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.special import expit

from trainer.study.records import StudyPair

MIN_SCALE = 1e-3
"""The sharpest change of the decided share the fit resolves, in d_disc units (a tenth of a bin of a 100-pair
study over d_disc 0-1)."""
LEVEL = 0.95
DIGITS = 4
"""Decimals of the summary's numbers."""
BOOTSTRAP_STREAM = 13
"""Keeps the bootstrap's random numbers apart from the pair draw's and the annotators' under one --seed."""


class NoFit(ValueError):
    """The answers place no curve: there are none yet, or all are of one kind (decided, or not)."""


@dataclass(frozen=True)
class Logistic:
    """P(decided | d_disc) = sigmoid((d_disc - threshold) / scale)."""

    threshold: float
    scale: float

    def __call__(self, d_disc: np.ndarray) -> np.ndarray:
        return expit((np.asarray(d_disc) - self.threshold) / self.scale)


def fit_logistic(d_disc: np.ndarray, decided: np.ndarray, weights: np.ndarray | None = None) -> Logistic:
    """The maximum-likelihood curve through decided (1) / undecided (0) observations at their d_disc."""
    d = np.asarray(d_disc, dtype=np.float64)
    y = np.asarray(decided, dtype=np.float64)
    w = np.ones_like(d) if weights is None else np.asarray(weights, dtype=np.float64)
    observed = y[w > 0]
    if observed.size == 0 or observed.min() == observed.max():
        share = "every" if observed.size and observed[0] == 1.0 else "no"
        raise NoFit(
            f"{share} answer was decided, so the answers place no threshold; the pairs' d_disc "
            f"({d.min():.3f}-{d.max():.3f}) must reach on both sides of it"
        )
    # Standardised d keeps the two parameters on one scale.
    centre, spread = float(d.mean()), float(d.std()) or 1.0
    u = (d - centre) / spread
    a, b = _newton(lambda a, b: _loss(a * u + b, u, y, w), spread / MIN_SCALE)
    return Logistic(threshold=centre - b * spread / a, scale=spread / a)


def _loss(z: np.ndarray, u: np.ndarray, y: np.ndarray, w: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Negative log-likelihood of sigmoid(z), z = a u + b, with its gradient and Hessian in (a, b)."""
    p = expit(z)
    r, h = w * (p - y), w * p * (1.0 - p)
    grad = np.array([r @ u, r.sum()])
    hess = np.array([[h @ (u * u), h @ u], [h @ u, h.sum()]])
    return float(w @ (np.logaddexp(0.0, z) - y * z)), grad, hess


def _newton(
    loss: Callable[[float, float], tuple[float, np.ndarray, np.ndarray]],
    a_max: float,
    a_min: float = 1e-6,
    iterations: int = 200,
) -> tuple[float, float]:
    """Minimise a convex loss(a, b) over a in [a_min, a_max] by projected Newton steps with backtracking.

    Hand-written rather than scipy's L-BFGS-B because the bootstrap fits hundreds of times and this converges in
    a few dozen cheap steps; with a at a bound that the gradient pushes against, only b moves.
    """
    a, b = 1.0, 0.0
    f, g, h = loss(a, b)
    for _ in range(iterations):
        pinned = (a >= a_max and g[0] < 0) or (a <= a_min and g[0] > 0)
        step = np.array([0.0, -g[1] / max(h[1, 1], 1e-12)]) if pinned else -np.linalg.solve(h + 1e-12 * np.eye(2), g)
        if np.hypot(0.0 if pinned else g[0], g[1]) < 1e-9 or not np.all(np.isfinite(step)):
            break
        length = 1.0
        for _ in range(60):
            a_new, b_new = float(np.clip(a + length * step[0], a_min, a_max)), b + length * step[1]
            f_new, g_new, h_new = loss(a_new, b_new)
            if f_new <= f + 1e-4 * length * (g @ step):
                break
            length /= 2
        if f_new >= f:
            break
        a, b, f, g, h = a_new, b_new, f_new, g_new, h_new
    return a, b


@dataclass(frozen=True)
class Observations:
    """Every answer of a set as arrays, with the pair it answered (so a bootstrap can resample pairs)."""

    d_disc: np.ndarray
    decided: np.ndarray
    wrong: np.ndarray
    """Decided against Eq. d's correct side (False for undecided answers and ties)."""
    pair: np.ndarray

    @classmethod
    def of(cls, pairs: Sequence[StudyPair], annotator: str | None = None) -> Observations:
        rows = [
            (p.d_disc, a.decided, a.decided and p.correct is not None and a.y != p.correct, k)
            for k, p in enumerate(pairs)
            for a in p.answers
            if annotator is None or a.annotator == annotator
        ]
        d, decided, wrong, pair = (np.array(c) for c in zip(*rows, strict=True)) if rows else ([], [], [], [])
        return cls(np.asarray(d, float), np.asarray(decided, bool), np.asarray(wrong, bool), np.asarray(pair, int))


def wrong_share(obs: Observations, threshold: float) -> float | None:
    """Share of wrong answers among decided answers to pairs with d_disc above ``threshold``; None if none."""
    above = obs.decided & (obs.d_disc > threshold)
    return float(obs.wrong[above].mean()) if above.any() else None


def bootstrap_fits(obs: Observations, n_pairs: int, resamples: int, seed: int) -> list[Logistic]:
    """Fits to ``resamples`` resamplings of the pairs with replacement; a resample whose answers are all of one
    kind places no threshold and is left out."""
    rng = np.random.default_rng([seed, BOOTSTRAP_STREAM])
    fits = []
    for _ in range(resamples):
        weights = np.bincount(rng.integers(0, n_pairs, n_pairs), minlength=n_pairs)[obs.pair]
        kept = obs.decided[weights > 0]
        if kept.min() != kept.max():
            fits.append(fit_logistic(obs.d_disc, obs.decided, weights))
    return fits


@dataclass(frozen=True)
class StudyFit:
    """The curve fitted to one set of answers, its bootstrap, and what it says."""

    curve: Logistic
    resampled: list[Logistic]
    wrong_share: float | None
    pairs: int
    answers: int
    decided: int

    @property
    def interval(self) -> list[float] | None:
        if not self.resampled:
            return None
        tail = 100 * (1 - LEVEL) / 2
        return np.percentile([f.threshold for f in self.resampled], [tail, 100 - tail]).tolist()

    def band(self, d_disc: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Pointwise 95 % band of the resampled curves at ``d_disc``."""
        if not self.resampled:
            return None
        tail = 100 * (1 - LEVEL) / 2
        curves = np.stack([f(d_disc) for f in self.resampled])
        low, high = np.percentile(curves, [tail, 100 - tail], axis=0)
        return low, high

    def summary(self) -> dict:
        return {
            "threshold": round(self.curve.threshold, DIGITS),
            "scale": round(self.curve.scale, DIGITS),
            "interval": None if self.interval is None else [round(v, DIGITS) for v in self.interval],
            "wrong_share": None if self.wrong_share is None else round(self.wrong_share, DIGITS),
            "pairs": self.pairs,
            "answers": self.answers,
            "decided": self.decided,
        }


def fit_study(pairs: Sequence[StudyPair], resamples: int, seed: int, annotator: str | None = None) -> StudyFit:
    """The fit to every answer (``annotator`` None) or to one annotator's."""
    obs = Observations.of(pairs, annotator)
    if obs.d_disc.size == 0:
        raise NoFit("the study has no answers to fit" + (f" from {annotator!r}" if annotator else ""))
    curve = fit_logistic(obs.d_disc, obs.decided)
    return StudyFit(
        curve=curve,
        resampled=bootstrap_fits(obs, len(pairs), resamples, seed),
        wrong_share=wrong_share(obs, curve.threshold),
        pairs=len(np.unique(obs.pair)),
        answers=int(obs.d_disc.size),
        decided=int(obs.decided.sum()),
    )


def fitted_threshold(pairs: Sequence[StudyPair]) -> float:
    """The threshold of the fit to every answer, as the summary rounds it, without the bootstrap (what an
    experiment takes from a study); ``NoFit`` saying why while the answers place none."""
    return round(float(fit_study(pairs, resamples=0, seed=0).curve.threshold), DIGITS)


def annotators(pairs: Sequence[StudyPair]) -> list[str]:
    """The annotators who answered, in the order they first did."""
    return list(dict.fromkeys(a.annotator for p in pairs for a in p.answers))


def analyse(pairs: Sequence[StudyPair], resamples: int, seed: int) -> tuple[StudyFit, dict[str, StudyFit]]:
    """The fit to all answers together and one per annotator."""
    return fit_study(pairs, resamples, seed), {
        name: fit_study(pairs, resamples, seed, name) for name in annotators(pairs)
    }


def binned(pairs: Sequence[StudyPair], edges: np.ndarray, annotator: str | None = None) -> dict[str, np.ndarray]:
    """Per d_disc bin: answers, the decided share and the wrong share among decided answers (NaN when empty)."""
    obs = Observations.of(pairs, annotator)
    k = np.clip(np.searchsorted(edges, obs.d_disc, side="right") - 1, 0, len(edges) - 2)
    count = np.bincount(k, minlength=len(edges) - 1)
    decided = np.bincount(k, weights=obs.decided, minlength=len(edges) - 1)
    wrong = np.bincount(k, weights=obs.wrong, minlength=len(edges) - 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return {"answers": count, "decided_share": decided / count, "wrong_share": wrong / decided}
