"""Policies out of the platform through the REST API: ONNX that onnxruntime runs like torch, TorchScript as
stored, and bad requests."""

from __future__ import annotations

import json

import numpy as np
from rest_api import AUTH, BEYOND_64_BITS, add_queries, create

from trainer.store.media import MediaLayout


def _policy_on_disk(client, tmp_path, experiment_id: int, key: str, policy) -> int:
    """A policy row whose checkpoint is on disk, as the worker's mirror of the archive leaves it; its id."""
    from trainer.store.models import PolicyRow

    files = MediaLayout(tmp_path / "media").experiment(experiment_id)
    policy.save(files.checkpoint(key))
    with client.app.state.db.session() as s:
        row = PolicyRow(
            experiment_id=experiment_id,
            key=key,
            kind="learned",
            iteration=1,
            checkpoint=files.relative(files.checkpoint(key)),
            features={},
        )
        s.add(row)
        s.flush()
        return row.id


def test_a_policy_downloads_as_onnx_that_onnxruntime_runs_like_torch(client, tmp_path, monkeypatch):
    import tempfile

    import onnxruntime

    from trainer.export import INPUT, META_KEY, OUTPUT, record_observations
    from trainer.preference.archive import seed_policy
    from trainer.sim.gait import N_GAIT_ACTIONS

    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))  # where the server writes the export it sends
    e = create(client)
    policy = seed_policy(np.linspace(-0.5, 0.5, N_GAIT_ACTIONS))
    policy_id = _policy_on_disk(client, tmp_path, e["id"], "it-0001", policy)
    url = f"/api/v1/experiments/{e['id']}/policies/{policy_id}/export"
    assert client.get(url).status_code == 401
    r = client.get(url, headers=AUTH)
    assert r.status_code == 200, r.text
    assert r.headers["content-disposition"] == f'attachment; filename="experiment_{e["id"]}_it-0001.onnx"'
    session = onnxruntime.InferenceSession(r.content, providers=["CPUExecutionProvider"])
    assert json.loads(session.get_modelmeta().custom_metadata_map[META_KEY]) == policy.meta
    obs = record_observations(policy, episodes=2, steps=16)
    (actions,) = session.run([OUTPUT], {INPUT: obs})
    assert np.abs(actions - policy(obs)).max() < 1e-5
    assert not list(scratch.iterdir())  # the temporary export went with the response

    r = client.get(url, params={"format": "torchscript"}, headers=AUTH)
    assert r.status_code == 200 and r.headers["content-disposition"].endswith('_it-0001.pt"')
    checkpoint = MediaLayout(tmp_path / "media").experiment(e["id"]).checkpoint("it-0001")
    assert r.content == checkpoint.read_bytes()


def test_a_policy_export_refuses_bad_requests_with_404_or_422(client, tmp_path):
    from trainer.preference.archive import seed_policy

    e, other = create(client), create(client)
    add_queries(client, e["id"], 1)  # policy rows without checkpoints on disk
    listed = client.get(f"/api/v1/experiments/{e['id']}/policies", headers=AUTH).json()
    policy_id = _policy_on_disk(client, tmp_path, e["id"], "it-0002", seed_policy(np.zeros(4)))
    base = f"/api/v1/experiments/{e['id']}/policies"
    for url, status, detail in (
        (f"{base}/{listed[0]['id']}/export", 404, "not on disk"),
        (f"{base}/999/export", 404, "no policy 999"),
        (f"/api/v1/experiments/{other['id']}/policies/{policy_id}/export", 404, "no policy"),
        (f"/api/v1/experiments/999/policies/{policy_id}/export", 404, "no experiment 999"),
        (f"{base}/{policy_id}/export?format=tflite", 422, None),
        (f"{base}/{BEYOND_64_BITS}/export", 422, None),
    ):
        r = client.get(url, headers=AUTH)
        assert r.status_code == status, (url, r.text)
        assert detail is None or detail in r.json()["detail"]
    checkpoint = MediaLayout(tmp_path / "media").experiment(e["id"]).checkpoint("it-0002")
    checkpoint.write_bytes(b"not a policy")
    r = client.get(f"{base}/{policy_id}/export", headers=AUTH)
    assert r.status_code == 422 and "is not a saved policy" in r.json()["detail"]
