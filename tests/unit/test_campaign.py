"""Campaign files: parsing and its errors, status of a half-done campaign, resuming through `campaign run`, the
report from logs alone, and collecting the logs to commit."""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest
from campaign_runs import TINY, logs
from light_cli import run_light

from trainer.campaign.engine import Job, run_plan
from trainer.campaign.spec import load_campaign
from trainer.campaign.state import STALE_S, STAMP, State, heartbeat_fresh
from trainer.campaign.status import hours_left, rate, read_states, status_table
from trainer.campaign.version import code_version
from trainer.cli import main
from trainer.loop.experiment import run_experiment

ROOT = Path(__file__).resolve().parents[2]


def write_campaign(folder: Path, text: str, defaults: str = TINY) -> Path:
    path = folder / "c.toml"
    path.write_text(f'out = "{folder / "out"}"\n{defaults}\n{text}')
    return path


def test_the_papers_campaign_expands_to_its_runs_each_once():
    campaign = load_campaign(ROOT / "docs" / "results" / "campaign.toml")
    sizes = {e.name: len(e.runs) for e in campaign.entries}
    # ex1: 2 methods x 3 thresholds x 5 seeds; the probes, ideal-point and ideal-point-with-probes variants 3 x 5
    # each; ablations 4 x 3;
    # calculation time: ex1's medium runs again, and the baseline at 2 J x 3 seeds; ex3 4 values x 3 seeds each;
    # ex5 2 tasks x 2 x 3; gpt 2 x 5. ex3's alpha = 5 and beta = 0.6 are ex1's DAPPER at medium, seeds 0-2: 159
    # named, 133 distinct.
    assert sizes == {
        "ex1": 30,
        "ex1-probes": 15,
        "ex1-ideal": 15,
        "ex1-ideal-probes": 15,
        "ex1-ablations": 12,
        "calculation-time": 10,
        "calculation-time-J": 6,
        "ex3-alpha": 12,
        "ex3-beta": 12,
        "ex5": 12,
        "gpt": 10,
    }
    assert len(campaign.plans) == 133
    shared = {p.name: p.entries for p in campaign.plans if len(p.entries) > 1}
    medium = ("ex1", "calculation-time")
    assert shared == {
        **{f"posture/dapper_medium_s{s}": (*medium, "ex3-alpha", "ex3-beta") for s in range(3)},
        **{f"posture/dapper_medium_s{s}": medium for s in (3, 4)},
        **{f"posture/baseline_medium_s{s}": medium for s in range(5)},
    }
    assert [p.cfg.seed for p in campaign.plans] == sorted(p.cfg.seed for p in campaign.plans)  # seeds slowest
    names = {p.name for p in campaign.plans}
    assert {"posture/dapper_medium_s0_alpha0.001", "normal/baseline_medium_s2"} <= names
    assert "posture_overconfident/dapper_medium_s4" in names
    assert all(p.cfg.preset == "fast" and p.cfg.max_queries == 500 for p in campaign.plans)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('[[entry]]\nname = "x"\nbeta = 2.0', "entry 'x': beta must be in [0, 1], got 2.0"),
        ('[[entry]]\nname = "x"\nbetas = [0.5, 2]', "entry 'x': beta must be in [0, 1], got 2.0"),
        ('[[entry]]\nname = "x"\ngamma = 1', "entry 'x': unknown field 'gamma'"),
        ('[[entry]]\nname = "x"\nmethods = "dapper"', "entry 'x': methods must be a non-empty list"),
        ('[[entry]]\nname = "x"\nseed = [0, 1]', "entry 'x': seed is one value; a list of them is seeds"),
        ('[[entry]]\nname = "x"\nthresholds = ["small", "huge"]', "entry 'x': unknown threshold 'huge'"),
        (
            '[[entry]]\nname = "x"\nmethods = ["baseline", "dapper"]\nseed_queries = 20\nseed_policies = 4',
            "entry 'x' (method='dapper'): seed_queries 20 exceeds the 6 pairs of 4 seeds",
        ),
        (
            '[[entry]]\nname = "a"\n[[entry]]\nname = "b"\nmax_queries = 20',
            "entries 'a' and 'b' both name run posture_tiny/baseline_medium_s0 but with max_queries 10 and 20",
        ),
        ('[[entry]]\nname = "a b"', "entry 1 needs a name"),
        ('[[entry]]\nname = "x"\nkind = "study"', "entry 'x': kind study: a campaign runs the loop"),
        # The file's 13th line: out, a blank line, the 7 of [defaults], a blank line, then these.
        ("[[entry]]\nname = 'x'\nmethod = dapper", "is not valid TOML: Invalid value (at line 13, column 10)"),
    ],
)
def test_a_bad_campaign_file_names_the_file_the_entry_and_the_field(tmp_path, text, message):
    path = write_campaign(tmp_path, text)
    with pytest.raises(ValueError, match="^" + str(path)) as err:
        load_campaign(path)
    assert message in str(err.value)


def test_status_of_a_half_done_campaign_then_run_resumes_it_and_leaves_other_code_alone(tmp_path, capsys):
    path = write_campaign(tmp_path, '[[entry]]\nname = "b"\nseeds = [0, 1, 3]\n[[entry]]\nname = "c"\nseed = 2\n')
    campaign = load_campaign(path)
    code = code_version()
    done, cut, other, missing = (next(p for p in campaign.plans if p.cfg.seed == s) for s in (0, 1, 3, 2))
    run_plan(Job(done, str(campaign.folder(done)), 1), code, "test")
    # Interrupted after its first iteration: the same run with its cap at 5 of its 10 labels.
    run_plan(Job(replace(cut, cfg=replace(cut.cfg, max_queries=5)), str(campaign.folder(cut)), 1), code, "test")
    # A run folder of another code version: reported, left alone.
    shutil.copytree(campaign.folder(done), campaign.folder(other))
    (campaign.folder(other) / STAMP).write_text(json.dumps({"code": "0123456789ab", "threads": 1, "starts": 1}))
    before = {p.name: p.read_bytes() for p in campaign.folder(other).iterdir() if p.is_file()}

    states = read_states(campaign, list(campaign.plans), code)
    assert {n: s.state for n, s in states.items()} == {
        done.name: State.DONE,
        cut.name: State.UNFINISHED,
        other.name: State.FOREIGN,
        missing.name: State.MISSING,
    }
    wall_s = json.loads((campaign.folder(done) / "summary.json").read_text())["wall_s"]
    per_query = rate([states[n] for n in campaign.entries[0].runs], list(states.values()), "tiny")
    assert per_query.source == "measured" and per_query.cpu_s_per_query == pytest.approx(wall_s * 1 / 10)
    assert hours_left(states[cut.name], per_query) == pytest.approx(5 * wall_s / 10 / 3600)
    table = status_table(campaign, states).splitlines()
    columns = ["entry", "runs", "done", "running", "left (started)", "left alone", "CPU h left"]
    assert [c.strip() for c in table[0].split("  ") if c.strip()] == columns
    assert table[1].split()[:7] == ["b", "3", "1", "0", "1", "(1)", "1"]
    assert table[2].split()[:7] == ["c", "1", "0", "0", "1", "(0)", "0"]
    # Entry c has no finished run of its own: the campaign's finished tiny run gives the rate, 10 labels to go.
    assert float(table[2].split()[7]) == pytest.approx(10 * wall_s / 10 / 3600, rel=0.05)
    fresh = load_campaign(path, tmp_path / "elsewhere")  # nothing finished anywhere: the stated default, marked
    untouched = status_table(fresh, read_states(fresh, list(fresh.plans), code))
    assert untouched.splitlines()[1].split()[-1] == f"{3 * 10 * 1.0 / 3600:.2g}*" and "the stated default" in untouched
    assert f"left alone: {other.name}: made by code version 0123456789ab, this is {code}" in table

    assert main(["campaign", "run", str(path), "--only", "b", "--jobs", "1"]) == 0
    err = capsys.readouterr().err
    assert f"left alone: {other.name}" in err and "1 of 3 runs to run" in err
    states = read_states(campaign, list(campaign.plans), code)
    after = [states[p.name].state for p in (done, cut, other, missing)]
    assert after == [State.DONE, State.DONE, State.FOREIGN, State.MISSING]
    assert {p.name: p.read_bytes() for p in campaign.folder(other).iterdir() if p.is_file()} == before
    assert json.loads((campaign.folder(cut) / STAMP).read_text())["starts"] == 2
    whole = tmp_path / "whole"
    run_experiment(replace(cut.cfg, nthread=1), whole)
    assert logs(campaign.folder(cut)) == logs(whole)
    assert len(logs(whole)[0]) == 2


def test_the_report_comes_from_logs_alone_without_the_training_stack(tmp_path):
    # The committed runs of docs/results/ties (four seeds of each method), laid out as a campaign's; seed 4 has none.
    entry = '[[entry]]\nname = "ex1"\nmethods = ["dapper", "baseline"]\nseeds = [0, 1, 2, 3, 4]\n'
    path = write_campaign(tmp_path, entry, defaults="")
    campaign = load_campaign(path)
    code = code_version()
    for plan in campaign.plans:
        stored = ROOT / "docs" / "results" / "ties" / "logs" / plan.name.split("/")[1]
        if stored.exists():
            shutil.copytree(stored, campaign.folder(plan))
            (campaign.folder(plan) / STAMP).write_text(json.dumps({"code": code, "threads": 2, "starts": 1}))
    listing, loaded = run_light(["campaign", "report", str(path)])
    assert loaded == "[]"
    report = tmp_path / "out" / "report"
    for figure in ("ex1a", "ex1b", "ex3", "threshold", "calculation_time", "d_pref_curve"):
        assert (report / "ex1" / f"{figure}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # The numbers docs/results/README.md gives for these runs; the simulated annotator is never wrong.
    table = (report / "results.md").read_text()
    assert f"8 of 10 runs (5 finished), code version {code}" in table  # three baselines stopped at 200 of 500 labels
    results, by_pair = table.split("## Decided labels by pair")
    rows = [line.split(" | ")[2:] for line in results.splitlines() if line.startswith("| ex1 | posture |")]
    assert rows == [
        ["baseline", "medium", "4", "1/4", "≥ 190 ± 17", "0.00 ± 0.00", "0.105 ± 0.096", "1.00 ± 0.00 |"],
        ["dapper", "medium", "4", "4/4", "88 ± 51", "0.61 ± 0.07", "0.016 ± 0.004", "1.00 ± 0.00 |"],
    ]
    # Which pairs carried the decided labels: DAPPER's against its seed policies, never two learned ones.
    pairs = [line.split(" | ")[2:] for line in by_pair.splitlines() if line.startswith("| ex1 | posture |")]
    assert pairs == [
        ["baseline", "medium", "4", "0/0", "0/0", "1/770", "0/0", "0.312 |"],
        ["dapper", "medium", "4", "11/40", "230/301", "0/49", "0/0", "0.164 |"],
    ]
    assert "- posture/baseline_medium_s4: no finished iteration" in table
    assert "skipped posture/baseline_medium_s4: no finished iteration" in listing
    assert any("ex1/reward_landscape.png: " in line and "trajectory banks" in line for line in listing)


def test_the_code_version_ignores_docstrings_comments_and_layout_but_not_code(tmp_path):
    from trainer.campaign.version import _executed

    original, reworded, changed = (tmp_path / f"{n}.py" for n in ("a", "b", "c"))
    original.write_text('"""Doc."""\nX = 1\n"""What X is."""\n\n\ndef f():\n    """f."""\n    return X  # why\n')
    reworded.write_text('"""Other words."""\n\nX = 1  # a comment\ndef f():\n    return X\n')
    changed.write_text('"""Doc."""\nX = 2\n\n\ndef f():\n    return X\n')
    assert _executed(original) == _executed(reworded)
    assert _executed(original) != _executed(changed)


def test_collect_copies_the_logs_to_commit_and_leaves_models_and_other_code_behind(tmp_path, capsys):
    entry = '[[entry]]\nname = "ex1"\nmethod = "dapper"\nseeds = [0, 1, 2]\n'
    path = write_campaign(tmp_path, entry, defaults="")
    campaign = load_campaign(path)
    code = code_version()
    for plan, made_by in zip(campaign.plans, (code, "0123456789ab", None), strict=True):
        folder = campaign.folder(plan)
        if made_by is None:  # started, nothing finished yet
            folder.mkdir(parents=True)
            continue
        shutil.copytree(ROOT / "docs" / "results" / "ties" / "logs" / plan.name.split("/")[1], folder)
        (folder / STAMP).write_text(json.dumps({"code": made_by, "threads": 2, "starts": 1}))
        (folder / "policies").mkdir()
        (folder / "policies" / "it-0001.pt").write_bytes(b"weights")
        (folder / "heartbeat.json").write_text("{}")
    ours, other, empty = (p.name for p in campaign.plans)

    assert main(["campaign", "collect", str(path)]) == 0
    out = capsys.readouterr().out
    assert f"skipped {other}: made by code version 0123456789ab, this is {code}" in out
    assert f"skipped {empty}: no finished iteration" in out
    assert f"collected the logs of 1 of 3 runs in {tmp_path / 'runs'}" in out
    copied = tmp_path / "runs" / ours
    assert sorted(p.name for p in copied.iterdir()) == sorted(
        ["campaign.json", "config.json", "iterations.jsonl", "queries.jsonl", "summary.json"]
    )
    assert logs(copied) == logs(campaign.folder(campaign.plans[0]))
    assert not (tmp_path / "runs" / other).exists()
    # the collected folder is a campaign folder the report (and status) read
    assert read_states(campaign, list(campaign.plans), code)[ours].state == State.DONE
    recollected = load_campaign(path, tmp_path / "runs")
    assert read_states(recollected, list(recollected.plans), code)[ours].state == State.DONE

    assert main(["campaign", "collect", str(path), "--any-code", "--to", str(tmp_path / "all")]) == 0
    assert (tmp_path / "all" / other / "iterations.jsonl").exists()
    assert main(["campaign", "collect", str(path), "--to", str(campaign.out)]) == 2
    assert "is the campaign's own folder" in capsys.readouterr().err


def test_a_heartbeat_whose_process_died_on_this_host_does_not_hold_its_run():
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    here, now = socket.gethostname(), time.time()

    def beat(host: str, pid: int, age: float = 0.0) -> dict:
        return {"owner": "o", "host": host, "pid": pid, "time": now - age}

    assert heartbeat_fresh(beat(here, os.getpid()))
    assert not heartbeat_fresh(beat(here, int(dead.stdout)))  # a killed `campaign run` can be resumed at once
    assert heartbeat_fresh(beat(here + "-elsewhere", int(dead.stdout)))  # another host's pids are not ours to see
    assert not heartbeat_fresh(beat(here + "-elsewhere", os.getpid(), age=STALE_S))
    assert not heartbeat_fresh(None)
