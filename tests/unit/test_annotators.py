"""Scripted annotators against hand-computed d_pref / d_disc, and the label convention y = P(x over i)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from trainer.annotators import (
    NoisyAnnotator,
    OverconfidentAnnotator,
    Query,
    SimulatedAnnotator,
    make_annotator,
    parse_threshold,
)
from trainer.features import get_task

T = 64
POSTURE = get_task("posture")


def trajectory(height_cm: float, incline_deg: float, cycle: float = 0.5) -> np.ndarray:
    f = np.tile([height_cm, incline_deg, cycle, 50.0, 50.0, 0.0], (T, 1)).astype(float)
    return f


def query(fx: np.ndarray, fi: np.ndarray, qid: int = 0) -> Query:
    return Query(qid, 1, "x", 0, "i", 0, fx, fi)


def test_simulated_labels_follow_eq_d():
    # x on target (d_pref 0); i at 25 cm, 0 deg: normalised height 0 vs 0.5 -> d_pref = 0.5 / sqrt(2) = 0.354.
    on_target, low = trajectory(45, 0), trajectory(25, 0)
    medium = SimulatedAnnotator(POSTURE, parse_threshold("medium"))
    assert medium.errors(query(on_target, low)) == pytest.approx((0.0, 0.5 / math.sqrt(2)))
    assert medium.label(query(on_target, low)) == 1.0  # y = 1: the partner x is preferred
    assert medium.label(query(low, on_target)) == 0.0
    # d_disc = 0.354 does not exceed the large threshold 0.4: can't decide.
    assert SimulatedAnnotator(POSTURE, parse_threshold("large")).label(query(on_target, low)) == 0.5


def test_simulated_uses_only_the_task_features():
    # Different gait cycles do not matter to a posture annotator; height 35 vs 45 cm at threshold 0 decides.
    a, b = trajectory(45, 0, cycle=0.3), trajectory(35, 0, cycle=0.7)
    zero = SimulatedAnnotator(POSTURE, 0.0)
    assert zero.errors(query(a, b)) == pytest.approx((0.0, 0.25 / math.sqrt(2)))
    assert zero.label(query(b, a)) == 0.0


def test_asynchronous_interface_returns_each_answer_once():
    ann = SimulatedAnnotator(POSTURE, 0.0)
    ann.request([query(trajectory(45, 0), trajectory(25, 0), qid=7), query(trajectory(25, 0), trajectory(45, 0), 8)])
    assert ann.collect() == {7: 1.0, 8: 0.0}
    assert ann.collect() == {}


@pytest.mark.parametrize(
    ("value", "expected"), [("small", 0.2), ("Medium", 0.3), ("large", 0.4), ("0.25", 0.25), (0, 0.0)]
)
def test_thresholds(value, expected):
    assert parse_threshold(value) == expected


@pytest.mark.parametrize("bad", ["huge", "-0.1", "2"])
def test_bad_threshold_lists_the_choices(bad):
    with pytest.raises(ValueError, match="small, medium, large"):
        parse_threshold(bad)


def test_unknown_annotator_lists_the_choices():
    with pytest.raises(ValueError, match="simulated, noisy, overconfident"):
        make_annotator("oracle", POSTURE, 0.3)


def test_noisy_mistake_rate_and_rationality():
    good, bad = trajectory(45, 0), trajectory(25, 8)
    assert NoisyAnnotator(POSTURE, 0.0, mistake=1.0).label(query(good, bad)) == 0.0
    flips = NoisyAnnotator(POSTURE, 0.0, mistake=0.1, seed=3)
    share = np.mean([flips.label(query(good, bad)) == 0.0 for _ in range(4000)])
    assert share == pytest.approx(0.1, abs=0.02)
    # Boltzmann: P(x preferred) = sigmoid(beta * (d_i - d_x)); d_i - d_x = (0.5 + 0.4) / sqrt(2) = 0.636.
    boltz = NoisyAnnotator(POSTURE, 0.0, mistake=0.0, rationality=2.0, seed=4)
    p = np.mean([boltz.label(query(good, bad)) for _ in range(4000)])
    assert p == pytest.approx(1 / (1 + math.exp(-2.0 * 0.9 / math.sqrt(2))), abs=0.025)
    # Can't decide still follows the threshold.
    assert NoisyAnnotator(POSTURE, 0.3, mistake=1.0).label(query(good, trajectory(44, 0))) == 0.5


def test_overconfident_answers_firmly_even_when_it_should_not():
    judge = OverconfidentAnnotator(POSTURE, seed=0)

    def labels(a, b, n=600):
        return np.array([judge.label(query(trajectory(*a), trajectory(*b))) for _ in range(n)])

    clear = labels((45, 0), (30, 7))
    assert (clear == 1.0).mean() > 0.95
    # Identical clips: Eq. d would always say "can't decide"; the i.i.d. t-test over biased frames often does not.
    same = labels((40, 2), (40, 2))
    assert 0.3 < (same != 0.5).mean() < 0.8
    # A 1 cm difference: decided answers are close to a coin flip, as the VLM's 60 % accuracy in the paper.
    close = labels((45, 0), (44, 0))
    decided = close[close != 0.5]
    assert 0.35 < (decided == 1.0).mean() < 0.75


def test_several_labels_aggregate_by_majority_or_mean():
    from trainer.annotators import aggregate

    assert aggregate([1.0, 1.0, 0.0]) == 1.0
    assert aggregate([1.0, 0.0]) == 0.5  # a tie: can't decide
    assert aggregate([0.5, 0.5, 1.0]) == 0.5
    assert aggregate([1.0, 0.5]) == 0.5
    assert aggregate([0.0]) == 0.0
    assert aggregate([1.0, 1.0, 0.5], "mean") == pytest.approx(2.5 / 3)
    with pytest.raises(ValueError, match="no label"):
        aggregate([])
