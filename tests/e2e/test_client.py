"""The Python client (``dapper_client``) against a live server and worker, through the example script that uses it.

One live experiment, run by the example script (a tiny one, 10 labels from the simulated annotator, ~60 s): the
test records what the client's ``follow`` yielded on the way and then reads the finished experiment with the client.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest
from live_platform import TOKEN, free_port

from dapper_client import DapperClient, DapperError, Progress

TINY = {"preset": "tiny", "annotator": "simulated", "max_queries": 10, "queries_per_iteration": 5, "seed_queries": 0}
"""The example script's experiment, and the one the error tests create (never started by a worker)."""
EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "examples" / "client_example.py"


def example() -> ModuleType:
    """The example script as a module (docs/ is no package)."""
    spec = importlib.util.spec_from_file_location("client_example", EXAMPLE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_example_runs_an_experiment_that_the_client_follows_and_reads(platform, tmp_path, capsys, monkeypatch):
    seen: list[Progress] = []
    follow = DapperClient.follow

    def recording(self: DapperClient, *args: Any, **kwargs: Any) -> Iterator[Progress]:
        for progress in follow(self, *args, **kwargs):
            seen.append(progress)
            yield progress

    monkeypatch.setattr(DapperClient, "follow", recording)
    platform.start_worker()
    url = str(platform.http.base_url)
    assert example().main(["--url", url, "--token", TOKEN, "--timeout", "300"]) == 0
    out, err = capsys.readouterr()
    assert "finished: 10 labels over 2 iterations" in out and "of 10 labels" in out, out
    assert "can't decide: " in out and "answered_at" in out  # the frame's head
    assert "10/10" in err  # the progress bar, labels against max_queries
    assert seen[-1].status == "finished" and seen[-1].labels == 10 and seen[-1].iteration == 2
    assert len(seen) > 2 and any(p.status == "running" and p.phase for p in seen)
    assert [p.labels for p in seen] == sorted(p.labels for p in seen)  # labels only ever accumulate

    with DapperClient(url, token=TOKEN) as dapper:
        (experiment,) = dapper.experiments()
        assert experiment.status == "finished" and experiment.name == "client example" and experiment.labels == 10
        assert experiment.config.items() >= TINY.items()
        assert [p.status for p in dapper.follow(experiment.id)] == ["finished"]  # already there: one and done

        labels = dapper.labels(experiment.id)
        assert len(labels) == 10 and set(labels["y"]) <= {0.0, 0.5, 1.0}
        assert {"query_id", "iteration", "policy_x", "policy_i", "left_is_x", "choice", "annotator"} <= set(labels)
        assert {"x_body_height", "i_body_height", "x_body_incline"} <= set(labels)  # posture's features, spread
        assert all(str(labels[column].dt.tz) == "UTC" for column in ("shown_at", "answered_at"))
        assert (labels["answered_at"] >= labels["shown_at"]).all()
        records = dapper.labels_records(experiment.id)
        assert [r["query_id"] for r in records] == list(labels["query_id"])
        assert records[0]["answered_at"].endswith("Z") and isinstance(records[0]["features_x"], dict)

        iterations = dapper.iterations(experiment.id)
        assert [it.iteration for it in iterations] == [1, 2] and all(it.d_pref is not None for it in iterations)
        learned = [p for p in dapper.policies(experiment.id) if p.kind == "learned"]
        assert len(learned) == 2 and {p.key for p in learned} == {it.policy_id for it in iterations}
        assert len(dapper.queries(experiment.id, status="labelled")) == 10
        assert dapper.queries(experiment.id, status="pending") == []
        out = tmp_path / "out"  # tmp_path itself is the platform's data folder
        out.mkdir()
        saved = dapper.export_policy(experiment.id, learned[0].id, out / "policy.pt", format="torchscript")
        assert saved.stat().st_size > 1000 and [p.name for p in out.iterdir()] == ["policy.pt"]


def test_controls_and_errors_carry_the_status_and_the_servers_words(platform, tmp_path):
    url = str(platform.http.base_url)
    with DapperClient(url, token=TOKEN) as dapper:
        created = dapper.create_experiment(name="no worker", **TINY)
        assert (created.status, created.name, created.preset, created.config["queries_per_iteration"]) == (
            "created",
            "no worker",
            "tiny",
            5,
        )
        assert [dapper.start(created.id).status, dapper.pause(created.id).status] == ["running", "paused"]
        with pytest.raises(DapperError) as conflict:
            dapper.pause(created.id)
        assert conflict.value.status == 409 and conflict.value.detail == "cannot pause an experiment that is paused"
        assert [dapper.resume(created.id).status, dapper.stop(created.id).status] == ["running", "stopped"]
        with pytest.raises(DapperError, match="ended stopped, not finished"):
            dapper.wait(created.id, timeout=5)
        empty = dapper.labels(created.id)
        assert empty.empty and str(empty["answered_at"].dt.tz) == "UTC"

        with pytest.raises(DapperError) as bad:
            dapper.create_experiment(**TINY, beta=2)
        assert bad.value.status == 422 and bad.value.detail == "beta must be in [0, 1], got 2.0"
        with pytest.raises(DapperError) as unknown:
            dapper.create_experiment(bogus=1)
        assert unknown.value.status == 422 and "bogus" in unknown.value.detail
        with pytest.raises(DapperError) as missing:
            dapper.experiment(999)
        assert missing.value.status == 404 and missing.value.detail == "no experiment 999"
        assert "HTTP 404: no experiment 999 (GET " in str(missing.value)
        with pytest.raises(DapperError) as no_policy:
            dapper.export_policy(created.id, 999, tmp_path / "policy.onnx")
        assert no_policy.value.status == 404 and no_policy.value.detail == f"no policy 999 in experiment {created.id}"
        assert not list(tmp_path.glob("policy.onnx*"))  # nothing written, not even a partial file
    with DapperClient(url, token="wrong") as stranger, pytest.raises(DapperError) as denied:
        stranger.experiments()
    assert denied.value.status == 401 and "wrong token" in denied.value.detail
    nowhere = f"http://127.0.0.1:{free_port()}"
    with DapperClient(nowhere, token=TOKEN) as lost, pytest.raises(DapperError) as unreachable:
        lost.experiments()
    assert unreachable.value.status is None and f"could not reach {nowhere}" in str(unreachable.value)


def test_the_client_imports_without_the_server_the_trainer_torch_or_pandas():
    """It must install and run alone against a remote server: nothing heavy at import time."""
    code = "import sys, json, dapper_client; print(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))"
    modules = set(json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True, check=True).stdout))
    assert not modules & {"server", "trainer", "torch", "pandas", "numpy"}, modules
