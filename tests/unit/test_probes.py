"""Threshold probes (``dapper-probes``, ``dapper-ideal-probes``): the staircase and the margin's shift by hand,
and the loop's probes on the tiny preset."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from trainer.features.tasks import (
    FEATURE_HIGH,
    FEATURE_LOW,
    FEATURE_NAMES,
    N_FEATURES,
    get_task,
    named,
    normalise,
    unnamed,
)
from trainer.loop.config import ExperimentConfig, read_jsonl
from trainer.loop.experiment import Experiment, run_experiment
from trainer.loop.probes import (
    COARSE,
    FIRST_RANK,
    OVERSHOOT,
    STEP,
    FittedMargin,
    diagonals,
    label_distance,
    next_shift,
)
from trainer.preference.archive import ArchiveEntry, PolicyArchive
from trainer.preference.commands import FEATURE_ACTIONS

POSTURE = get_task("posture")


def table(height: float, incline: float) -> dict:
    """Named table-unit features at normalised (height, incline), every other column mid-range."""
    unit = np.full(N_FEATURES, 0.5)
    unit[POSTURE.indices] = height, incline
    return named(FEATURE_LOW + unit * (FEATURE_HIGH - FEATURE_LOW))


def row(x: str, i: str, y: float, dx: float, di: float) -> dict:
    """A labelled query between trajectories at normalised (0.5 + dx, 0.5) and (0.5, 0.5 + di)."""
    return {
        "policy_x": x,
        "policy_i": i,
        "y": y,
        "features_x": table(0.5 + dx, 0.5),
        "features_i": table(0.5, 0.5 + di),
    }


def probe_entry(policy_id: str, iteration: int, shift: float) -> ArchiveEntry:
    return ArchiveEntry(
        policy_id, "probe", iteration, table(0.5, 0.5), 0.0, {"of": "x", "columns": [0], "signs": [1], "shift": shift}
    )


def test_label_distance_is_the_l1_of_normalised_task_features():
    assert label_distance(row("a", "b", 1.0, 0.1, 0.2), POSTURE) == pytest.approx(0.3)
    assert label_distance(row("a", "b", 1.0, -0.25, 0.0), POSTURE) == pytest.approx(0.25)


def test_first_probes_stand_at_the_third_closest_pair_told_apart(tmp_path):
    archive = PolicyArchive(tmp_path)
    labels = [
        row("a", "b", 1.0, 0.3, 0.0),
        row("a", "c", 0.0, 0.5, 0.0),
        row("a", "d", 0.5, 0.02, 0.0),  # a tie says nothing about the threshold
        row("a", "e", 1.0, 0.2, 0.0) | {"known_y": 1.0},  # a check query is not the method's own
        row("a", "f", 0.0, 0.1, 0.3),
    ]
    assert FIRST_RANK == 3
    assert next_shift(archive, labels[:3], POSTURE) is None  # two pairs told apart: not yet
    assert next_shift(archive, labels, POSTURE) == pytest.approx(0.5)  # told apart at 0.3, 0.4, 0.5


def test_the_staircase_steps_down_after_a_decided_probe_and_up_after_ties(tmp_path):
    archive = PolicyArchive(tmp_path)
    archive.entries["probe-0001-00"] = probe_entry("probe-0001-00", 1, 0.9)
    archive.entries["probe-0002-00"] = probe_entry("probe-0002-00", 2, 0.4)
    archive.entries["probe-0002-01"] = probe_entry("probe-0002-01", 2, 0.4)
    far = [row("a", "b", 1.0, 0.3, 0.0)] * 3
    # The last iteration's probes decide; an older probe's label does not count.
    ties = [*far, row("probe-0002-00", "it-0002", 0.5, 0.4, 0.0), row("probe-0001-00", "it-0001", 1.0, 0.9, 0.0)]
    assert next_shift(archive, ties, POSTURE) == pytest.approx(0.4 / STEP)
    # Down coarsely while the shift has only come down ...
    one_decided = [*ties, row("probe-0002-01", "it-0002", 0.0, 0.4, 0.0)]
    assert next_shift(archive, one_decided, POSTURE) == pytest.approx(0.4 * COARSE)
    # ... and finely once it has gone up after ties.
    archive.entries["probe-0003-00"] = probe_entry("probe-0003-00", 3, 0.4 / STEP)
    decided = [*ties, row("probe-0003-00", "it-0003", 1.0, 0.4 / STEP, 0.0)]
    assert next_shift(archive, decided, POSTURE) == pytest.approx(0.4)
    for k in ("probe-0002-00", "probe-0002-01", "probe-0003-00"):
        del archive.entries[k]
    assert next_shift(archive, ties, POSTURE) == pytest.approx(0.9 * COARSE)
    archive.entries["probe-0001-00"] = probe_entry("probe-0001-00", 1, 0.95)
    assert next_shift(archive, far, POSTURE) == 1.0  # never past a feature's whole range


def test_margin_probes_stand_just_past_the_fitted_margin_along_every_feature(tmp_path):
    asked = []

    def margin(labels, upto):
        asked.append(upto)
        return 0.2 if labels else None

    placement = FittedMargin(POSTURE, margin)
    # Posture's two features: the four sign combinations, each moving height and incline at once.
    height, incline = (int(c) for c in POSTURE.indices)
    assert (
        sorted(placement.directions)
        == sorted(((height, a), (incline, b)) for a in (1, -1) for b in (1, -1))
        == sorted(diagonals(POSTURE))
    )
    archive = PolicyArchive(tmp_path)
    # 0.2 in d_pref is an L1 of 0.2 sqrt 2 on two features; the probes stand 5 % past it, R_H's fit before iteration 3.
    assert OVERSHOOT == 1.05
    assert placement.shift(archive, [row("a", "b", 0.5, 0.1, 0.0)], 3) == pytest.approx(1.05 * 0.2 * np.sqrt(2))
    assert asked == [2]
    assert placement.shift(archive, [], 1) is None


def changed_commands(archive: PolicyArchive, probe_id: str, policy_id: str) -> set[int]:
    """The command dimensions in which a probe's fixed command differs from its learned policy's."""
    moved = np.array(archive.policy(probe_id).meta["action"])
    policy = archive.policy(policy_id)
    base = policy(np.zeros((1, policy.meta["num_obs"])))[0]
    return {int(d) for d in np.flatnonzero(~np.isclose(moved, base, atol=1e-6))}


def probe_config(max_queries: int, method: str = "dapper-probes", threshold: float = 0.05) -> ExperimentConfig:
    # Threshold 0.05: most seed pairs are told apart, so the staircase's first probes come in iteration 1.
    return ExperimentConfig(
        method=method,
        preset="tiny",
        threshold=threshold,
        max_queries=max_queries,
        nthread=2,
        seed_policies=6,
        queries_per_iteration=6,
        seed_queries=6,
        logger="none",
    )


def test_probes_move_one_feature_of_the_new_policy_and_a_crashed_iteration_redoes_them(tmp_path):
    whole = tmp_path / "whole"
    run_experiment(probe_config(12), whole)
    iterations, queries = read_jsonl(whole / "iterations.jsonl"), read_jsonl(whole / "queries.jsonl")
    entries = {e["policy_id"]: e for e in json.loads((whole / "policies" / "index.json").read_text())}
    archive = PolicyArchive(whole / "policies")
    for it in iterations:
        i, own = it["iteration"], [q for q in queries if q["iteration"] == it["iteration"]]
        probes = [q for q in own if q["policy_x"].startswith(f"probe-{i:04d}-")]
        assert 1 <= len(probes) == it["probes"] <= 6 // 2
        assert own[: len(probes)] == probes and all(q["policy_i"] == f"it-{i:04d}" for q in own)
        for q in probes:
            entry, policy = entries[q["policy_x"]], entries[f"it-{i:04d}"]
            place = entry["probe"]
            assert entry["kind"] == "probe" and entry["iteration"] == i and place["of"] == policy["policy_id"]
            assert place["shift"] == pytest.approx(it["probe_shift"])
            # The probe sends its policy's command with only its feature's commands moved, toward its side ...
            changed = changed_commands(archive, q["policy_x"], policy["policy_id"])
            [column], [sign] = place["columns"], place["signs"]
            assert changed <= set(FEATURE_ACTIONS[FEATURE_NAMES[column]]) and changed
            # ... and its measured feature moved that way (by as much as the controller allows: a body raised far
            # also tilts, so the other feature may move too).
            step = normalise(unnamed(entry["features"])) - normalise(unnamed(policy["features"]))
            assert sign * step[column] > 0.05
    pairs = [frozenset((q["policy_x"], q["policy_i"])) for q in queries]
    assert len(set(pairs)) == len(pairs)
    # A crash after iteration 1's probes joined the archive, before its line: the resumed run redoes them exactly.
    part = tmp_path / "part"
    shutil.copytree(whole, part)
    for name, keep in (
        ("iterations.jsonl", lambda r: r["iteration"] < 1),
        ("queries.jsonl", lambda r: r["iteration"] < 1),
    ):
        rows = [r for r in read_jsonl(part / name) if keep(r)]
        (part / name).write_text("".join(json.dumps(r) + "\n" for r in rows))
    stale = [k for k, e in entries.items() if e["kind"] == "probe" and e["iteration"] == 1]
    assert stale
    resumed = Experiment(probe_config(12), part)
    assert not any(k in resumed.archive for k in stale)
    resumed.run()
    assert read_jsonl(part / "queries.jsonl") == queries
    assert [it["d_pref"] for it in read_jsonl(part / "iterations.jsonl")] == [it["d_pref"] for it in iterations]


def test_margin_probes_move_every_feature_of_the_new_policy_by_the_fitted_margin(tmp_path):
    run_experiment(probe_config(18, "dapper-ideal-probes", threshold=0.2), tmp_path)
    iterations, queries = read_jsonl(tmp_path / "iterations.jsonl"), read_jsonl(tmp_path / "queries.jsonl")
    entries = {e["policy_id"]: e for e in json.loads((tmp_path / "policies" / "index.json").read_text())}
    archive = PolicyArchive(tmp_path / "policies")
    assert [it["iteration"] for it in iterations] == [1, 2]
    # Iteration 2's probes stand OVERSHOOT x the margin that iteration 1's reward update fitted, as an L1 over two.
    margin = iterations[0]["reward_model"]["indifference"]
    assert iterations[1]["probe_shift"] == pytest.approx(OVERSHOOT * margin * np.sqrt(2))
    for it in iterations:
        i = it["iteration"]
        probes = [q for q in queries if q["iteration"] == i and q["policy_x"].startswith(f"probe-{i:04d}-")]
        assert 1 <= len(probes) == it["probes"] <= 6 // 2
        for q in probes:
            entry, policy = entries[q["policy_x"]], entries[q["policy_i"]]
            place = entry["probe"]
            assert place["of"] == policy["policy_id"] == f"it-{i:04d}"
            assert sorted(place["columns"]) == sorted(int(c) for c in POSTURE.indices)
            # Both features' commands moved, nothing else ...
            changed = changed_commands(archive, q["policy_x"], policy["policy_id"])
            for column in place["columns"]:
                dims = set(FEATURE_ACTIONS[FEATURE_NAMES[column]])
                assert changed & dims
                changed -= dims
            assert not changed
            # ... and the probe's measured features moved each its own way, by its share of the shift within the
            # secant's error (0.8-1.2 x measured).
            step = normalise(unnamed(entry["features"])) - normalise(unnamed(policy["features"]))
            share = place["shift"] / len(place["columns"])
            for column, sign in zip(place["columns"], place["signs"], strict=True):
                assert 0.5 * share < sign * step[column] < 1.5 * share
