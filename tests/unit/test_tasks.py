"""Tasks of one's own: a task file's targets f* drive the simulated annotator, and a bad file names its field."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from trainer.features.extractor import d_pref
from trainer.features.tasks import FEATURE_NAMES, get_task, load_task_file
from trainer.loop.config import ExperimentConfig, read_jsonl
from trainer.loop.experiment import run_experiment
from trainer.loop.options import parse_targets

EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "examples" / "high_posture.toml"


def test_a_task_file_runs_two_iterations_and_its_labels_follow_eq_d_on_its_targets(tmp_path):
    task = load_task_file(EXAMPLE)
    assert (task.name, task.targets) == ("high_posture", {"body_height": 55.0, "body_incline": -4.0})
    cfg = ExperimentConfig(
        method="dapper",
        task=task.name,
        targets=task.targets,
        preset="tiny",
        nthread=2,
        seed_policies=6,
        queries_per_iteration=5,
        seed_queries=0,
        max_queries=10,
        threshold=0.05,
    )
    run_experiment(cfg, tmp_path)
    assert len(read_jsonl(tmp_path / "iterations.jsonl")) == 2
    queries = read_jsonl(tmp_path / "queries.jsonl")
    posture = get_task("posture")
    differs = False
    for q in queries:
        fx, fi = (np.array([q[side][n] for n in FEATURE_NAMES], dtype=float) for side in ("features_x", "features_i"))
        ex, ei = float(d_pref(fx, task)), float(d_pref(fi, task))
        assert (q["d_pref_x"], q["d_pref_i"]) == (pytest.approx(ex, abs=1e-3), pytest.approx(ei, abs=1e-3))
        expected = 0.5 if abs(q["d_pref_x"] - q["d_pref_i"]) <= 0.05 else float(q["d_pref_x"] < q["d_pref_i"])
        assert q["y"] == expected
        differs |= abs(float(d_pref(fx, posture)) - ex) > 1e-3  # the paper's Posture would have judged otherwise
    assert differs


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('name = "x"\n[targets]\nbody_hieght = 50\n', "targets.body_hieght: unknown feature"),
        ('name = "x"\n[targets]\nbody_height = 80\n', r"targets.body_height: 80 is not a number in .*\[25, 65\] cm"),
        ('name = "x"\n[targets]\nbody_height = "tall"\n', "targets.body_height: 'tall'"),
        ('name = "x"\n', "targets must name at least one feature"),
        ('name = "x"\ncolour = "red"\n[targets]\nbody_height = 50\n', "unknown field 'colour'"),
        ('name = "x"\n[targets\n', "is not valid TOML"),
    ],
)
def test_a_bad_task_file_names_the_file_and_the_field(tmp_path, text, message):
    path = tmp_path / "mine.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=message) as err:
        load_task_file(path)
    assert str(path) in str(err.value)


def test_targets_on_the_command_line_and_the_checks_of_a_config():
    assert parse_targets("body_height=50, body_incline=-2") == {"body_height": 50.0, "body_incline": -2.0}
    with pytest.raises(ValueError, match="'body_height' is not feature=value"):
        parse_targets("body_height")
    with pytest.raises(ValueError, match="one of the paper's"):
        ExperimentConfig(task="posture", targets={"body_height": 50.0}).validated()
    with pytest.raises(ValueError, match="or give the targets of a task of one's own"):
        ExperimentConfig(task="mine").validated()
    assert ExperimentConfig(task="mine", targets={"body_height": 50}).validated().task_spec.targets == {
        "body_height": 50.0
    }


def test_the_command_line_takes_a_task_file_and_refuses_a_bad_one(tmp_path, capsys):
    from trainer.cli import build_parser, experiment_config, main

    args = build_parser()[0].parse_args(["run", "--task", str(EXAMPLE), "--out", str(tmp_path / "run")])
    cfg = experiment_config(args)
    assert (cfg.task, cfg.targets) == ("high_posture", {"body_height": 55.0, "body_incline": -4.0})
    bad = tmp_path / "mine.toml"
    bad.write_text('name = "mine"\n[targets]\nbody_height = 80\n')
    assert main(["run", "--task", str(bad), "--out", str(tmp_path / "run")]) == 2
    assert "targets.body_height: 80 is not a number in the feature's range [25, 65] cm" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()
