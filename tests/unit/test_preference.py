"""R_H, D, R_D, the combined reward and the query sampler: behaviour against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from trainer.annotators import SimulatedAnnotator
from trainer.annotators.base import Query
from trainer.features import d_pref, get_task
from trainer.features.tasks import FEATURE_HIGH, FEATURE_LOW, N_FEATURES, custom_task
from trainer.preference.commands import SEED_COMMAND_RANGE, feature_commands, seed_commands
from trainer.preference.discriminator import Discriminator, DiscriminatorConfig
from trainer.preference.features import task_inputs
from trainer.preference.reward_model import PreferencePairs, PreferenceRewardConfig, PreferenceRewardModel
from trainer.preference.rewards import CombinedReward, DiscriminabilityReward, DistanceReward
from trainer.preference.sampler import QuerySampler
from trainer.sim.env import StepBatch
from trainer.sim.gait import N_GAIT_ACTIONS

POSTURE = get_task("posture")
T = 32
QUICK = DiscriminatorConfig(gradient_steps=200)
"""For tests that need a trained D, not an accurate one."""


def posture_trajectories(n: int, rng: np.random.Generator, jitter: float = 0.01) -> np.ndarray:
    """n trajectories (n, T, 6) at random points of the posture box, with small per-step jitter."""
    height = rng.uniform(25, 65, n)[:, None] + rng.normal(0, 40 * jitter, (n, T))
    incline = rng.uniform(-10, 10, n)[:, None] + rng.normal(0, 20 * jitter, (n, T))
    f = np.zeros((n, T, 6))
    f[..., 0], f[..., 1], f[..., 2], f[..., 3:] = height, incline, 0.4, 50.0
    return f


def labelled(n: int, threshold: float, seed: int) -> PreferencePairs:
    rng = np.random.default_rng(seed)
    fx, fi = posture_trajectories(n, rng), posture_trajectories(n, rng)
    ann = SimulatedAnnotator(POSTURE, threshold)
    y = np.array([ann.label(Query(k, 1, "x", 0, "i", 0, fx[k], fi[k])) for k in range(n)])
    return PreferencePairs(fx, fi, y)


def step_batch(features: np.ndarray, episode_step: np.ndarray) -> StepBatch:
    n = len(features)
    zeros = np.zeros(n)
    return StepBatch(
        obs=np.zeros((n, 1)),
        privileged=np.zeros((n, 1)),
        features=features,
        velocity=np.zeros((n, 2)),
        yaw_deg=zeros,
        collisions=zeros,
        foot_contact=np.zeros((n, 4), bool),
        fell=zeros.astype(bool),
        time_out=zeros.astype(bool),
        episode_step=episode_step,
    )


def test_reward_model_recovers_a_known_preference():
    model = PreferenceRewardModel(POSTURE, seed=0)
    stats = model.fit(labelled(300, 0.0, seed=1))
    assert stats["pairs"] == 300 and stats["accuracy"] > 0.9
    # Held-out trajectories: R_H's returns rank them as -d_pref does.
    test = posture_trajectories(200, np.random.default_rng(2))
    ret, err = model.returns(test), d_pref(test.mean(axis=1), POSTURE)
    a, b = np.triu_indices(len(test), 1)
    agree = np.sign(ret[a] - ret[b]) == -np.sign(err[a] - err[b])
    assert agree.mean() > 0.85


def test_reward_model_ignores_cant_decide_and_is_standardised():
    pairs = labelled(200, 0.3, seed=3)
    assert (pairs.y == 0.5).any()
    stats = PreferenceRewardModel(POSTURE, seed=0).fit(pairs)
    assert stats["pairs"] == int((pairs.y != 0.5).sum())
    model = PreferenceRewardModel(POSTURE, seed=5)
    box = np.zeros((4000, 6))
    rng = np.random.default_rng(0)
    box[:, 0], box[:, 1] = rng.uniform(25, 65, 4000), rng.uniform(-10, 10, 4000)
    r = model.step_reward(box)
    assert abs(r.mean()) < 0.1 and r.std() == pytest.approx(1.0, abs=0.1)
    box[:10, 1] = np.nan  # an unmeasured task feature gets the box average, 0
    assert np.all(model.step_reward(box)[:10] == 0.0)


def constant(height: float, incline: float) -> np.ndarray:
    """A posture trajectory (T, 6) that holds one point."""
    f = np.tile([height, incline, 0.4, 50.0, 50.0, 0.0], (T, 1))
    return f


def test_a_tie_holds_two_returns_together_that_decided_labels_leave_apart():
    """A (50 cm) and B (35 cm) both beat C (62 cm, 8 deg), A beats D (55 cm), D ties with B. From the decided
    labels alone R_H extrapolates "lower is better" and puts B, the lowest, far above D; fitted with the tie,
    B and D get the same return and C stays the worst."""
    a, b, c, d = constant(50, 0), constant(35, 0), constant(62, 8), constant(55, 0)
    pairs = PreferencePairs(np.stack([a, b, a, d]), np.stack([c, c, d, b]), np.array([1.0, 1.0, 1.0, 0.5]))
    for seed in range(3):
        model = PreferenceRewardModel(POSTURE, seed, PreferenceRewardConfig(ties=True))
        stats = model.fit(pairs)
        assert stats["pairs"] == 4 and stats["accuracy"] == 1.0  # accuracy counts the decided labels
        r_a, r_b, r_c, r_d = model.returns(np.stack([a, b, c, d]))
        assert min(r_a, r_b, r_d) > r_c and abs(r_b - r_d) < 0.1 * (r_a - r_c)
        model = PreferenceRewardModel(POSTURE, seed)
        assert model.fit(pairs)["pairs"] == 3
        r_a, r_b, r_c, r_d = model.returns(np.stack([a, b, c, d]))
        assert r_b - r_d > 0.5 * (r_a - r_c) and r_b > r_a


def test_fitting_every_fourth_step_ranks_trajectories_as_fitting_every_step():
    pairs, test = labelled(120, 0.0, seed=7), posture_trajectories(200, np.random.default_rng(8), jitter=0.05)
    strided, full = (
        PreferenceRewardModel(POSTURE, 0),
        PreferenceRewardModel(POSTURE, 0, PreferenceRewardConfig(fit_stride=1)),
    )
    strided.fit(pairs), full.fit(pairs)
    a, b = np.triu_indices(len(test), 1)
    r_s, r_f = strided.returns(test), full.returns(test)
    assert (np.sign(r_s[a] - r_s[b]) == np.sign(r_f[a] - r_f[b])).mean() > 0.97


def test_reward_model_is_reproducible_from_its_seed():
    pairs = labelled(100, 0.0, seed=4)
    a, b = PreferenceRewardModel(POSTURE, seed=9), PreferenceRewardModel(POSTURE, seed=9)
    a.fit(pairs), b.fit(pairs)
    f = posture_trajectories(5, np.random.default_rng(0))
    assert np.array_equal(a.returns(f), b.returns(f))


def test_surf_pseudo_labels_only_confident_pairs():
    model = PreferenceRewardModel(POSTURE, seed=0)
    rng = np.random.default_rng(6)
    pool = PreferencePairs(posture_trajectories(200, rng), posture_trajectories(200, rng), np.full(200, np.nan))
    stats = model.fit(labelled(200, 0.0, seed=5), pool, crop=True)
    assert 0.0 < stats["pseudo_labels"] < 1.0
    assert stats["accuracy"] > 0.85


def test_discriminator_is_symmetric_and_mc_stable():
    d = Discriminator(POSTURE, seed=0)
    rng = np.random.default_rng(0)
    a, b = posture_trajectories(20, rng), posture_trajectories(20, rng)
    h_a, h_b = d.embed(a), d.embed(b)
    # The same dropout masks on both orders give the same logits.
    ab = d.net.logit(h_a, h_b, torch.Generator().manual_seed(1), samples=4)
    ba = d.net.logit(h_b, h_a, torch.Generator().manual_seed(1), samples=4)
    assert torch.equal(ab, ba)
    estimates = np.stack([d.prob(a, b) for _ in range(20)])
    spread = estimates.std(axis=0)
    single = np.stack([d.prob_from_embeddings(h_a, h_b, samples=1) for _ in range(20)]).std(axis=0)
    assert spread.mean() < 0.6 * single.mean()  # averaging 8 masks steadies the estimate


def test_discriminator_learns_what_is_discriminable():
    pairs = labelled(400, 0.2, seed=7)
    d = Discriminator(POSTURE, seed=0)
    stats = d.fit(pairs.features_x, pairs.features_i, pairs.y)
    assert d.trained and 0.2 < stats["discriminable"] < 0.8
    test = labelled(300, 0.2, seed=8)
    p = d.prob(test.features_x, test.features_i)
    assert ((p > 0.5) == (test.y != 0.5)).mean() > 0.8


def test_discriminator_needs_both_kinds_of_label():
    pairs = labelled(50, 0.99, seed=9)  # nothing is discriminable at this threshold
    d = Discriminator(POSTURE, seed=0, cfg=QUICK)
    d.fit(pairs.features_x, pairs.features_i, pairs.y)
    assert not d.trained


def test_discriminability_reward_follows_the_partial_trajectory():
    pairs = labelled(200, 0.2, seed=7)
    d = Discriminator(POSTURE, seed=0, cfg=QUICK)
    d.fit(pairs.features_x, pairs.features_i, pairs.y)
    archive = posture_trajectories(3, np.random.default_rng(1))
    reward = DiscriminabilityReward(d, archive, mc_samples=64)
    episode = posture_trajectories(2, np.random.default_rng(2))
    for t in range(5):
        r = reward(step_batch(episode[:, t], np.full(2, t)))
    expected = d.prob_from_embeddings(d.embed(episode[:, :5])[:, None], d.embed(archive)[None], 256).mean(axis=1)
    assert r == pytest.approx(expected, abs=0.05)
    # A new episode restarts the running trajectory.
    restarted = reward(step_batch(episode[:, 0], np.zeros(2, dtype=int)))
    first = d.prob_from_embeddings(d.embed(episode[:, :1])[:, None], d.embed(archive)[None], 256).mean(axis=1)
    assert restarted == pytest.approx(first, abs=0.05)
    # On the box: a trajectory that holds one step's features is that step's one-step trajectory.
    inputs, _ = task_inputs(episode[:, 0], POSTURE)
    assert reward.on_box(inputs) == pytest.approx(first, abs=0.05)


def test_discriminability_reward_scored_every_fourth_step_keeps_the_return():
    pairs = labelled(200, 0.2, seed=7)
    d = Discriminator(POSTURE, seed=0, cfg=QUICK)
    d.fit(pairs.features_x, pairs.features_i, pairs.y)
    archive = posture_trajectories(3, np.random.default_rng(1))
    episode = posture_trajectories(2, np.random.default_rng(2))
    every_step = DiscriminabilityReward(d, archive, mc_samples=64)
    sparse = DiscriminabilityReward(d, archive, mc_samples=64, every=4)
    dense_r = np.stack([every_step(step_batch(episode[:, t], np.full(2, t))) for t in range(16)])
    sparse_r = np.stack([sparse(step_batch(episode[:, t], np.full(2, t))) for t in range(16)])
    assert np.all(sparse_r[[1, 2, 3, 5, 6, 7, 9, 10, 11, 13, 14, 15]] == 0.0)  # scored at steps 0, 4, 8, 12 only
    assert sparse_r[[0, 4, 8, 12]] == pytest.approx(4 * dense_r[[0, 4, 8, 12]], abs=0.2)  # 4 x D there
    assert sparse_r.sum(axis=0) == pytest.approx(dense_r.sum(axis=0), rel=0.1)  # about the same return


def test_distance_reward_by_hand():
    # Archive: one policy on target (45 cm, 0 deg). An episode at 25 cm, 0 deg: normalised distance
    # (0.5 + 0) / sqrt(2); after a second step at 65 cm the running mean is back at 45 cm: distance 0.
    archive = np.array([[45.0, 0.0, 0.4, 50.0, 50.0, 0.0]])
    reward = DistanceReward(POSTURE, archive)
    step = np.array([[25.0, 0.0, 0.4, 50.0, 50.0, 0.0]])
    assert reward(step_batch(step, np.array([0]))) == pytest.approx([0.5 / math.sqrt(2)])
    step[0, 0] = 65.0
    assert reward(step_batch(step, np.array([1]))) == pytest.approx([0.0])


def test_combined_reward_weights():
    model = PreferenceRewardModel(POSTURE, seed=0)
    archive = np.array([[45.0, 0.0, 0.4, 50.0, 50.0, 0.0]])
    f = np.array([[25.0, 0.0, 0.4, 50.0, 50.0, 0.0]])
    r_h = model.step_reward(f)[0]
    r_d = 0.5 / math.sqrt(2)
    both = CombinedReward(model, DistanceReward(POSTURE, archive), beta=0.6, scale=2.0)
    assert both(step_batch(f, np.array([0])))[0] == pytest.approx(2.0 * (0.4 * r_h + 0.6 * r_d))
    alone = CombinedReward(model, None, beta=0.6, scale=2.0)  # no R_D: beta has nothing to weigh
    assert alone(step_batch(f, np.array([0])))[0] == pytest.approx(2.0 * r_h)


def test_standardised_diversity_has_the_spread_of_r_h_over_the_box():
    model = PreferenceRewardModel(POSTURE, seed=0)
    archive = np.array([[45.0, 0.0, 0.4, 50.0, 50.0, 0.0]])
    combined = CombinedReward(model, DistanceReward(POSTURE, archive), beta=0.6, scale=1.0, standardise_diversity=True)
    # The distance to the box centre of points uniform in [0, 1]^2, (|u - 0.5| + |v - 0.5|) / sqrt(2): each term
    # is uniform on [0, 0.5] (mean 1/4, variance 1/48), so the mean is 0.5 / sqrt(2) and the std 1 / sqrt(48).
    assert combined.diversity_mean == pytest.approx(0.5 / math.sqrt(2), abs=0.01)
    assert combined.diversity_std == pytest.approx(1 / math.sqrt(48), abs=0.005)
    f = np.array([[25.0, 0.0, 0.4, 50.0, 50.0, 0.0]])
    r_d = (0.5 / math.sqrt(2) - combined.diversity_mean) / combined.diversity_std
    assert combined(step_batch(f, np.array([0])))[0] == pytest.approx(0.4 * model.step_reward(f)[0] + 0.6 * r_d)
    # R_D's spread over the box is R_H's after standardising: both 1.
    box = np.random.default_rng(0).uniform(size=(4096, 2))
    features = np.tile(archive, (4096, 1))
    features[:, :2] = [25.0, -10.0] + box * [40.0, 20.0]
    assert model.step_reward(features).std() == pytest.approx(1.0, abs=0.05)


def test_sampler_frequencies_match_the_softmax():
    sampler = QuerySampler(alpha=2.0)
    d = np.array([0.0, 0.5, 1.0])
    p = sampler.probabilities(d)
    assert p == pytest.approx(np.exp(2 * d) / np.exp(2 * d).sum())
    rng = np.random.default_rng(0)
    n = 6000
    picks = [sampler.sample(["a", "b", "c"], d, 1, rng, "i", set())[0] for _ in range(n)]
    freq = np.array([picks.count(k) / n for k in "abc"])
    assert freq == pytest.approx(p, abs=3 * np.sqrt(p * (1 - p) / n).max())
    # alpha = 1e-3 (the paper's): practically uniform.
    assert QuerySampler(1e-3).probabilities(d) == pytest.approx(np.full(3, 1 / 3), abs=1e-3)


def test_sampler_never_repeats_a_pair():
    sampler = QuerySampler()
    rng = np.random.default_rng(0)
    taken = {frozenset(("a", "i")), frozenset(("c", "i"))}
    picks = sampler.sample(["a", "b", "c", "d", "i"], np.zeros(5), 10, rng, "i", taken)
    assert sorted(picks) == ["b", "d"]
    assert sampler.sample(["a", "c"], np.zeros(2), 3, rng, "i", taken) == []


def test_seed_commands_cover_every_stratum_of_each_task_feature():
    task = get_task("normal")
    commands = seed_commands(task, 10, "stratified", lambda *_: 0)
    dims = feature_commands(task)
    assert commands.shape == (10, N_GAIT_ACTIONS)
    others = np.delete(commands, dims, axis=1)
    assert np.all(others == 0.0)  # speed, turning and foot residuals stay at the controller's defaults
    strata = np.floor((commands[:, dims] / SEED_COMMAND_RANGE + 1.0) / 2.0 * 10).astype(int)
    for column in strata.T:  # one seed in each tenth of the +-0.8 range, for every feature
        assert sorted(column) == list(range(10))


def test_corner_seeds_take_every_corner_of_posture_and_distinct_ones_of_normal():
    posture = seed_commands(get_task("posture"), 10, "corners", lambda *_: 0)
    corners = {tuple(c) for c in posture[:4, :2] / SEED_COMMAND_RANGE}
    assert corners == {(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)}
    strata = np.floor((posture[4:, :2] / SEED_COMMAND_RANGE + 1.0) / 2.0 * 6).astype(int)
    assert all(sorted(column) == list(range(6)) for column in strata.T)  # the other six fill the box
    normal = seed_commands(get_task("normal"), 10, "corners", lambda *_: 0)
    # height, incline and cycle have two sides (8 corners); a phase offset at +-1 is one command, half a cycle
    assert len({tuple(c) for c in normal[:8, :6]}) == 8 and np.all(normal[:8, 3:6] == SEED_COMMAND_RANGE)
    assert np.all(np.abs(normal[:, :6]) <= SEED_COMMAND_RANGE)


IDEAL = PreferenceRewardConfig(ties=True, form="ideal-point")


def test_ideal_point_reward_by_hand():
    """Before fitting, the ideal point is the box's centre (45 cm, 0 deg) with weights 5: a step at 53 cm and -2
    deg (normalised 0.7, 0.4) is 5 x 0.2 + 5 x 0.1 = 1.5 below the centre, one at 45 cm and 8 deg (0.5, 0.9) is 2.0
    below; standardising divides both by the same spread."""
    model = PreferenceRewardModel(POSTURE, 0, IDEAL)
    r = model.step_reward(np.stack([constant(53, -2)[0], constant(45, 0)[0], constant(45, 8)[0]]))
    assert (r[0] - r[1]) / (r[2] - r[1]) == pytest.approx(1.5 / 2.0, rel=1e-5)
    with pytest.raises(ValueError, match="unknown R_H form 'tree'; choose one of: mlp, ideal-point"):
        PreferenceRewardModel(POSTURE, 0, PreferenceRewardConfig(form="tree"))


def test_ideal_point_return_is_the_reward_of_the_mean_features():
    """A trunk that bobs 4 cm either side of 45 cm has f(pi) = 45 cm, so its return is that of holding 45 cm (the
    mean of its per-step rewards would be 4 cm lower)."""
    model = PreferenceRewardModel(POSTURE, 0, IDEAL)
    bobbing = constant(45, 0)
    bobbing[::2, 0], bobbing[1::2, 0] = 41.0, 49.0
    held, bobbed = model.returns(np.stack([constant(45, 0), bobbing]))
    assert bobbed == pytest.approx(held, abs=1e-6)
    assert model.step_reward(bobbing).mean() < model.step_reward(constant(45, 0)).mean()


def test_ideal_point_puts_its_target_between_two_tied_points():
    """A (52 cm) beats C (62 cm, 8 deg) and D (58 cm); D ties with B (32 cm). The target starts at the winners'
    centroid, A's 52 cm, and the tie moves it to as far from B as from D: 45 cm."""
    a, b, c, d = constant(52, 0), constant(32, 0), constant(62, 8), constant(58, 0)
    pairs = PreferencePairs(np.stack([a, a, d]), np.stack([c, d, b]), np.array([1.0, 1.0, 0.5]))
    for seed in range(3):
        model = PreferenceRewardModel(POSTURE, seed, IDEAL)
        assert model.fit(pairs)["accuracy"] == 1.0
        height = 25.0 + 40.0 * float(model.net.target.detach()[0])
        assert 44.0 < height < 46.0


OFF_CENTRE = custom_task("off-centre", {"body_height": 55.0, "body_incline": 4.0})


@pytest.mark.parametrize("threshold", [0.2, 0.4])
def test_ideal_point_finds_f_star_and_the_threshold_from_eq_d_labels_with_ties(threshold):
    """300 pairs of random postures labelled by Eq. d for f* = (55 cm, 4 deg), off the box's centre where the
    target would start without labels: the target lands within 0.01 of f* in d_pref and the margin, read as a gap
    in d_pref, within 0.02 of the annotator's threshold (the ties say how far apart is too near to tell)."""
    rng = np.random.default_rng(11)
    fx, fi = posture_trajectories(300, rng), posture_trajectories(300, rng)
    ann = SimulatedAnnotator(OFF_CENTRE, threshold)
    y = np.array([ann.label(Query(k, 1, "x", 0, "i", 0, fx[k], fi[k])) for k in range(300)])
    assert 0.2 < (y == 0.5).mean() < 0.85
    model = PreferenceRewardModel(OFF_CENTRE, 0, IDEAL)
    stats = model.fit(PreferencePairs(fx, fi, y))
    target = model.net.target.detach().numpy()
    assert np.abs(target - OFF_CENTRE.target_normalised).sum() / math.sqrt(2) < 0.01
    assert stats["indifference"] == pytest.approx(threshold, abs=0.02)


def test_ideal_point_finds_a_gait_tasks_f_star_from_eq_d_labels():
    """Trot Only has four features, so the search's grid is coarse (10 points a side, 0.11 apart) and the gradient
    steps carry the fit the last stretch: 100 random pairs of the feature box labelled by Eq. d at 0.2."""
    task = get_task("trot_only")
    rng = np.random.default_rng(0)

    def episodes(n: int) -> np.ndarray:
        return (FEATURE_LOW + rng.uniform(0.0, 1.0, (n, 1, N_FEATURES)) * (FEATURE_HIGH - FEATURE_LOW)).copy()

    fx, fi = episodes(100), episodes(100)
    ann = SimulatedAnnotator(task, 0.2)
    y = np.array([ann.label(Query(k, 1, "x", 0, "i", 0, fx[k], fi[k])) for k in range(100)])
    model = PreferenceRewardModel(task, 0, IDEAL)
    stats = model.fit(PreferencePairs(fx, fi, y))
    target = model.net.target.detach().numpy()
    assert np.abs(target - task.target_normalised).sum() / 2.0 < 0.02
    assert stats["indifference"] == pytest.approx(0.2, abs=0.03)
