"""`dapper study`: the logistic fit, the pair design, threshold recovery from scripted answers, the command."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from trainer.annotators import parse_threshold
from trainer.cli import build_parser, experiment_config, main
from trainer.features.tasks import get_task
from trainer.loop.sweep import sweep_specs
from trainer.study.analysis import Observations, analyse, fit_logistic, wrong_share
from trainer.study.answering import answer_pairs, make_annotators
from trainer.study.design import choose_pairs
from trainer.study.records import Answer, GridPolicy, StudyPair, policy_error
from trainer.study.study import StudyConfig, summarise, write_study
from trainer.study.threshold import sweep_levels

POSTURE = get_task("posture")


def synthetic_grid(n: int = 40) -> list[GridPolicy]:
    """Policies with made-up f(pi) drawn over the table's whole posture range: d_pref 0-0.71, no rollouts."""
    rng = np.random.default_rng(42)
    policies = []
    for k in range(n):
        features = {"body_height": float(rng.uniform(25.0, 65.0)), "body_incline": float(rng.uniform(-10.0, 10.0))}
        policies.append(GridPolicy(f"p{k}", features, features, policy_error(features, POSTURE)))
    return policies


def answered(kind: str, seed: int, participants: int = 1, pairs: int = 60) -> list[StudyPair]:
    chosen = choose_pairs(synthetic_grid(), pairs, seed)
    answer_pairs(chosen, make_annotators(kind, POSTURE, 0.3, 0.1, participants, seed))
    return chosen


def test_the_fit_recovers_a_known_sigmoid():
    rng = np.random.default_rng(0)
    d = rng.uniform(0.0, 1.0, 3000)
    decided = rng.random(3000) < 1.0 / (1.0 + np.exp(-(d - 0.3) / 0.05))
    curve = fit_logistic(d, decided)
    assert curve.threshold == pytest.approx(0.3, abs=0.01)
    assert curve.scale == pytest.approx(0.05, abs=0.008)
    assert curve(np.array([curve.threshold]))[0] == pytest.approx(0.5)


def test_a_step_puts_the_threshold_at_the_step():
    d = np.linspace(0.0, 1.0, 101)
    curve = fit_logistic(d, d > 0.305)  # undecided up to 0.30, decided from 0.31
    assert 0.30 < curve.threshold < 0.31
    assert curve.scale < 0.002


def test_answers_of_one_kind_place_no_threshold():
    with pytest.raises(ValueError, match="every answer was decided"):
        fit_logistic(np.linspace(0.0, 1.0, 10), np.ones(10, dtype=bool))


def test_the_wrong_share_counts_decided_answers_against_eq_d_above_the_threshold():
    def pair(k: int, d_x: float, d_i: float, *ys: float) -> StudyPair:
        answers = [Answer(f"a{j}", y) for j, y in enumerate(ys)]
        return StudyPair(k, "x", "i", {}, {}, d_x, d_i, abs(d_x - d_i), answers)

    pairs = [
        pair(0, 0.1, 0.5, 1.0, 0.0, 0.5),  # x nearer f*: one right, one wrong, one undecided
        pair(1, 0.6, 0.1, 0.0, 0.0, 0.0),  # i nearer: three right
        pair(2, 0.2, 0.25, 0.0, 0.0, 0.0),  # d_disc 0.05, below the threshold: not counted
    ]
    assert wrong_share(Observations.of(pairs), 0.3) == pytest.approx(1 / 5)
    assert wrong_share(Observations.of(pairs, "a1"), 0.3) == pytest.approx(1 / 2)
    assert wrong_share(Observations.of(pairs), 0.9) is None


def test_pairs_cover_d_disc_evenly_with_sides_at_random():
    grid = synthetic_grid()
    pairs = choose_pairs(grid, 60, seed=3)
    d = np.array([p.d_disc for p in pairs])
    everything = [abs(a.d_pref - b.d_pref) for k, a in enumerate(grid) for b in grid[k + 1 :]]
    edges = np.linspace(min(everything), max(everything), 61)
    # One pair from each of 60 equal bins that has candidates; the pairs of empty bins come from their nearest.
    has_candidates = np.histogram(everything, edges)[0] > 0
    assert not has_candidates.all()  # the largest d_disc are rare: a test of the fallback too
    chosen = np.histogram(d, edges)[0]
    assert (chosen[has_candidates] >= 1).all() and chosen[~has_candidates].sum() == 0
    assert chosen.sum() == 60
    assert len({frozenset((p.policy_x, p.policy_i)) for p in pairs}) == 60
    x_nearer = sum(p.d_pref_x < p.d_pref_i for p in pairs)
    assert 15 < x_nearer < 45
    again = choose_pairs(grid, 60, seed=3)
    assert [p.to_dict() for p in again] == [p.to_dict() for p in pairs]
    assert [p.to_dict() for p in choose_pairs(grid, 60, seed=4)] != [p.to_dict() for p in pairs]
    assert all(p.d_disc == pytest.approx(abs(p.d_pref_x - p.d_pref_i)) for p in pairs)


def test_a_simulated_annotators_threshold_is_recovered():
    pooled, per_annotator = analyse(answered("simulated", seed=0), resamples=200, seed=0)
    assert pooled.curve.threshold == pytest.approx(0.3, abs=0.02)
    lo, hi = pooled.interval
    assert lo <= pooled.curve.threshold <= hi
    assert pooled.wrong_share == 0.0
    assert list(per_annotator) == ["simulated"]
    assert pooled.pairs == 60 and pooled.answers == 60


def test_a_noisy_annotators_threshold_and_mistakes_are_recovered():
    pairs = answered("noisy", seed=1, participants=5)
    pooled, per_annotator = analyse(pairs, resamples=200, seed=1)
    assert pooled.curve.threshold == pytest.approx(0.3, abs=0.04)
    assert pooled.wrong_share == pytest.approx(0.1, abs=0.05)
    assert list(per_annotator) == [f"noisy-{k}" for k in range(1, 6)]
    for fit in per_annotator.values():
        assert fit.curve.threshold == pytest.approx(0.3, abs=0.04)
        assert fit.answers == 60
    assert pooled.answers == 300 and pooled.pairs == 60
    # Mistakes flip decided answers only, so the share decided is Eq. d's: the pairs above 0.3, five times over.
    assert pooled.decided == 5 * sum(p.d_disc > 0.3 for p in pairs)


def study_args(out, *extra: str) -> list[str]:
    return [
        "study", "discriminability", "--task", "posture", "--grid", "3x3", "--pairs", "12", "--annotator",
        "simulated", "--threshold", "0.15", "--seed", "0", "--preset", "tiny", "--bootstrap", "50", "--out",
        str(out), *extra,
    ]  # fmt: skip


def test_the_command_measures_answers_and_reports(tmp_path, capsys):
    out = tmp_path / "study"
    assert main(study_args(out)) == 0
    printed = json.loads(capsys.readouterr().out)
    stored = json.loads((out / "study.json").read_text())
    assert stored["config"]["grid"] == [3, 3] and stored["reference"] == {"body_height": 45.0, "body_incline": 0.0}
    assert len(stored["grid"]) == 9 and len(stored["pairs"]) == 12
    heights = sorted({p["command"]["body_height"] for p in stored["grid"]})
    assert heights == [35.0, 47.5, 60.0]
    # f(pi) was measured: the trunk goes where each cell commands (the tiny preset's short episodes end a crouch
    # a few centimetres short), in the commands' order.
    by_command = sorted(stored["grid"], key=lambda row: row["command"]["body_height"])
    achieved = [row["features"]["body_height"] for row in by_command]
    assert all(abs(row["features"]["body_height"] - row["command"]["body_height"]) < 5.0 for row in by_command)
    assert np.mean(achieved[:3]) < np.mean(achieved[3:6]) < np.mean(achieved[6:])
    for row in stored["pairs"]:
        (answer,) = row["answers"]
        assert answer["annotator"] == "simulated" and answer["response_time_s"] is None
        assert answer["y"] == (0.5 if row["d_disc"] <= 0.15 else (1.0 if row["d_pref_x"] < row["d_pref_i"] else 0.0))
    undecided = max(r["d_disc"] for r in stored["pairs"] if r["answers"][0]["y"] == 0.5)
    decided = min(r["d_disc"] for r in stored["pairs"] if r["answers"][0]["y"] != 0.5)
    assert undecided < printed["threshold"] < decided
    assert printed["pairs"] == 12 and printed["wrong_share"] == 0.0
    assert printed["decided"] == sum(r["answers"][0]["y"] != 0.5 for r in stored["pairs"])
    assert printed["interval"][0] <= printed["threshold"] <= printed["interval"][1]
    assert set(printed["annotators"]) == {"simulated"}
    assert (out / "study.png").stat().st_size > 0

    # A rerun reuses the measured grid (grid.json is not rewritten) and gives the same study.
    grid_written = (out / "grid.json").stat().st_mtime_ns
    assert main(study_args(out)) == 0
    assert json.loads(capsys.readouterr().out) == printed
    assert (out / "grid.json").stat().st_mtime_ns == grid_written
    assert json.loads((out / "study.json").read_text()) == stored

    (out / "study.png").unlink()
    assert main(["study", "report", str(out)]) == 0
    assert json.loads(capsys.readouterr().out) == printed
    assert (out / "study.png").exists()

    assert main(study_args(out, "--seed", "1")) == 2
    assert "holds a grid measured with seed 0" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("--grid", "5by5"), "--grid must be ROWSxCOLUMNS"),
        (("--pairs", "3"), "--pairs must be at least 4"),
        (("--pairs", "40"), "more than the 36 distinct pairs"),
        (("--task", "galloping"), "unknown task 'galloping'"),
        (("--task", "trot_only"), "a study grid spans 2 features and task 'trot_only' has 4"),
        (("--threshold", "1.5"), "threshold 1.5 is out of range"),
        (("--annotator", "oracle"), "--annotator must be one of"),
    ],
)
def test_bad_input_is_a_one_line_error(tmp_path, capsys, change, message):
    assert main(study_args(tmp_path / "study", *change)) == 2
    err = capsys.readouterr().err
    assert err.startswith("dapper: error: ") and message in err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "study").exists()


def test_a_report_needs_a_study(tmp_path, capsys):
    assert main(["study", "report", str(tmp_path)]) == 2
    assert "has no study.json" in capsys.readouterr().err


def test_d_pref_of_the_records_is_eq_d_pref():
    # 25 cm, 10 deg: normalised errors 0.5 and 0.5 -> (0.5 + 0.5) / sqrt(2).
    assert policy_error({"body_height": 25.0, "body_incline": 10.0}, POSTURE) == pytest.approx(1 / math.sqrt(2))


def headless_study(out, threshold: float) -> dict:
    """A study folder as `dapper study discriminability` leaves it (made-up grid: no rollouts); its record."""
    cfg = StudyConfig.checked("posture", "5x8", 60, "simulated", threshold, 0.0, 1, 0, "tiny", 50)
    pairs = choose_pairs(synthetic_grid(), 60, seed=0)
    answer_pairs(pairs, make_annotators("simulated", POSTURE, threshold, 0.0, 1, 0))
    return write_study(out, cfg, synthetic_grid(), pairs)


def test_an_experiment_and_a_sweep_take_a_study_folders_threshold(tmp_path):
    fitted = summarise(headless_study(tmp_path / "study", 0.3), tmp_path / "study")["threshold"]
    assert fitted == pytest.approx(0.3, abs=0.02)
    reference = f"study:{tmp_path / 'study'}"
    args = build_parser()[0].parse_args(["run", "--out", str(tmp_path / "run"), "--threshold", reference])
    cfg = experiment_config(args)
    assert (cfg.threshold, cfg.threshold_source) == (fitted, reference)
    plain = experiment_config(
        build_parser()[0].parse_args(["run", "--out", str(tmp_path / "run"), "--threshold", "small"])
    )
    assert (plain.threshold, plain.threshold_source) == (0.2, None)

    # A sweep's study:DIR is three runs in the paper's proportions 0.2 : 0.3 : 0.4 around the fit.
    levels = sweep_levels(reference) + sweep_levels("large")
    specs = sweep_specs(
        experiment_config(build_parser()[0].parse_args(["sweep", "--out", "x"])), ["dapper"], levels, [0], tmp_path
    )
    assert [(s.cfg.threshold, s.cfg.threshold_source) for s in specs] == [
        (round(fitted * 2 / 3, 4), f"{reference} x 2/3"),
        (fitted, reference),
        (round(fitted * 4 / 3, 4), f"{reference} x 4/3"),
        (0.4, None),
    ]
    assert specs[1].out == str(tmp_path / f"dapper_{fitted:g}_s0")


def test_a_study_without_a_fit_or_a_folder_without_a_study_is_a_clear_error(tmp_path, capsys):
    headless_study(tmp_path / "study", 1.0)  # every pair undecided
    for reference, message in (
        (tmp_path / "study", f"threshold study:{tmp_path / 'study'}: the study has no fit yet: no answer was decided"),
        (tmp_path / "none", f"threshold study:{tmp_path / 'none'}: {tmp_path / 'none'} has no study.json"),
    ):
        assert main(["run", "--out", str(tmp_path / "run"), "--threshold", f"study:{reference}"]) == 2
        assert capsys.readouterr().err.startswith(f"dapper: error: {message}")
    assert main(["sweep", "--out", str(tmp_path / "runs"), "--thresholds", f"small,study:{tmp_path / 'none'}"]) == 2
    assert "has no study.json" in capsys.readouterr().err
    assert not (tmp_path / "run").exists() and not (tmp_path / "runs").exists()
    with pytest.raises(ValueError, match="names a study, whose fit is read when an experiment is created"):
        parse_threshold("study:3")


def test_the_loops_commands_refuse_a_study(tmp_path, capsys):
    assert main(["run", "--out", str(tmp_path / "run"), "--kind", "study", "--preset", "tiny"]) == 2
    assert "kind study runs on the platform" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()
