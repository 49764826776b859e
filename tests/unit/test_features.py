"""Gait and posture features against hand-built contact sequences, and d_pref / d_disc by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from trainer.features import FeatureExtractor, d_disc, d_pref, get_task, normalise, policy_features

DT = 0.02
FOOT_RADIUS = 0.03


def contacts(period_steps: int, offsets_steps: tuple[int, int, int, int], duty: float, n_steps: int) -> np.ndarray:
    """Boolean contacts (T, 4): each leg is down for the first `duty` of its period, shifted by its offset."""
    t = np.arange(n_steps)[:, None]
    phase = ((t - np.array(offsets_steps)[None, :]) % period_steps) / period_steps
    return phase < duty


def run(seq: np.ndarray, height: float = 0.45, incline: float = 0.0, feet: np.ndarray | None = None) -> np.ndarray:
    """Features (T, N_FEATURES) of one robot given contacts (T, 4) and optionally foot centres (T, 4, 3)."""
    ex = FeatureExtractor(1, DT, FOOT_RADIUS)
    feet = np.zeros((len(seq), 4, 3)) if feet is None else feet
    out = []
    for k, c in enumerate(seq):
        args = np.array([k * DT]), c[None], np.array([height]), np.array([incline]), feet[k][None], np.zeros((1, 2))
        out.append(ex.update(*args)[0])
    return np.array(out)


def test_synthetic_trot_gives_50_50_0():
    # FL and RR land together, FR and RL half a cycle later: a trot with a 0.5 s cycle (25 steps).
    seq = contacts(25, (0, 12, 12, 0), duty=0.5, n_steps=200)
    f = run(seq)
    last = f[-1]
    assert last[2] == pytest.approx(0.5)
    assert last[3] == pytest.approx(48.0)  # 12 of 25 steps: the nearest a 50 Hz clock gets to 50 %
    assert last[4] == pytest.approx(48.0)
    assert last[5] == pytest.approx(0.0)


def test_diagonal_leg_landing_early_reads_as_its_circular_distance():
    # RR lands one step *before* FL: circularly a 4 % lead, reported as 4 %, not 96 %.
    seq = contacts(25, (1, 13, 13, 0), duty=0.5, n_steps=200)
    assert run(seq)[-1, 5] == pytest.approx(4.0)
    # FL-FR keeps the plain delay: FR lands 12 steps after FL.
    assert run(seq)[-1, 3] == pytest.approx(48.0)


def test_touchdowns_are_timed_at_the_physics_step():
    # Four 5 ms physics steps per policy step: RR lands 5 ms after FL, or 5 ms before it, at a 0.5 s cycle. Timed
    # at the policy step the pair would read 0 % or a whole step (4 %) apart, depending on where the step ends.
    for rr_offset in (1, -1, 3):
        fine = contacts(100, (0, 50, 50, rr_offset % 100), duty=0.5, n_steps=800)  # (T * 4, 4)
        ex = FeatureExtractor(1, DT, FOOT_RADIUS)
        for k in range(200):
            step = fine[4 * k : 4 * k + 4][None]  # (1, 4 substeps, 4 feet)
            args = np.array([(k + 1) * DT]), step, np.array([0.45]), np.array([0.0]), np.zeros((1, 4, 3))
            last = ex.update(*args, np.zeros((1, 2)))[0]
        assert last[2] == pytest.approx(0.5)
        assert last[5] == pytest.approx(100.0 * abs(rr_offset) * 0.005 / 0.5)
        assert last[3] == pytest.approx(50.0) and last[4] == pytest.approx(50.0)


def test_quarter_offsets_crawl():
    # Lateral-sequence walk: FL, then RR at 25 %, FR at 50 %, RL at 75 %.
    seq = contacts(40, (0, 20, 30, 10), duty=0.75, n_steps=400)
    last = run(seq)[-1]
    assert last[2] == pytest.approx(0.8)
    assert last[3:6] == pytest.approx([50.0, 75.0, 25.0])  # FL-RR 25 % after FL (or 75 % before): 25 %


def test_gait_features_are_nan_until_measured_and_held_between_touchdowns():
    seq = contacts(25, (0, 12, 12, 0), duty=0.5, n_steps=100)
    f = run(seq)
    assert np.isnan(f[0, 2:]).all()  # gait timing, foot clearance and stride length alike
    first_cycle = np.flatnonzero(~np.isnan(f[:, 2]))[0]
    # FL starts on the ground (not a touchdown), lands at step 25 and again at 50: the first cycle is known at 50.
    assert first_cycle == 50
    assert (f[first_cycle:, 2] == 0.5).all()


def test_chatter_on_landing_is_not_a_touchdown():
    seq = contacts(25, (0, 12, 12, 0), duty=0.5, n_steps=200)
    seq[26, 0] = False  # one-step bounce right after FL lands
    assert run(seq)[-1, 2] == pytest.approx(0.5)


def test_posture_features_are_in_table_units():
    f = run(contacts(25, (0, 12, 12, 0), 0.5, 10), height=0.45, incline=3.0)
    assert f[-1, 0] == pytest.approx(45.0)
    assert f[-1, 1] == pytest.approx(3.0)


def test_d_pref_by_hand():
    task = get_task("posture")
    # 55 cm -> (55-25)/40 = 0.75 vs 0.5; 5 deg -> 0.75 vs 0.5: (0.25 + 0.25) / sqrt(2)
    f = np.array([55.0, 5.0, np.nan, np.nan, np.nan, np.nan])
    assert d_pref(f, task) == pytest.approx(0.5 / math.sqrt(2))
    g = np.array([45.0, 0.0, 0.3, 10.0, 10.0, 10.0])
    assert d_pref(g, task) == pytest.approx(0.0)
    assert d_disc(f, g, task) == pytest.approx(0.5 / math.sqrt(2))


def test_d_pref_six_features_and_unmeasured_feature():
    task = get_task("normal")  # height 55
    f = np.array([55.0, 0.0, 0.5, 50.0, 50.0, 0.0])
    assert d_pref(f, task) == pytest.approx(0.0)
    f2 = f.copy()
    f2[5] = 20.0  # FL-RR 20 % -> 0.2 normalised
    assert d_pref(f2, task) == pytest.approx(0.2 / math.sqrt(6))
    f3 = f.copy()
    f3[2] = np.nan  # never measured: the largest error its range allows (target 0.5 -> 0.5)
    assert d_pref(f3, task) == pytest.approx(0.5 / math.sqrt(6))


def test_normalise_clips_to_table_range_and_policy_features_skip_nan():
    table = np.array([70.0, -20.0, 0.1, 50.0, 0.0, 100.0, 3.0, 110.0])
    assert normalise(table) == pytest.approx([1, 0, 0, 0.5, 0, 1, 0.2, 1])
    steps = np.array([[40.0, 1.0, np.nan, np.nan, np.nan, np.nan], [50.0, 3.0, 0.4, 50.0, 50.0, 0.0]])
    assert policy_features(steps) == pytest.approx([45.0, 2.0, 0.4, 50.0, 50.0, 0.0])


def test_unknown_task_lists_choices():
    with pytest.raises(ValueError, match="posture, trot_only, normal, crawl"):
        get_task("gallop")
    assert get_task("Trot-Only").name == "trot_only"
