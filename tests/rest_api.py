"""The API tests' helpers: the researcher's token, a tiny experiment, queries as the worker stores them."""

from __future__ import annotations

import numpy as np

from trainer.annotators.base import Query
from trainer.features.tasks import FEATURES
from trainer.store.annotator import DatabaseAnnotator

TOKEN = "test-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
BEYOND_64_BITS = 8313050891754043080704
"""An id beyond SQLite's 64-bit integer: refused with 422, never a 500 (the fuzzer found such 500s)."""


def create(client, **body) -> dict:
    r = client.post(
        "/api/v1/experiments", json={"preset": "tiny", "max_queries": 20, "annotator": "human", **body}, headers=AUTH
    )
    assert r.status_code == 201, r.text
    return r.json()


def trot_features(steps: int = 16) -> np.ndarray:
    """Per-step features (steps, N_FEATURES) of a trot at Posture's f*, every later column at its default target."""
    return np.tile([45.0, 0.0, 0.4, 50.0, 50.0, 0.0, *(f.target for f in FEATURES[6:])], (steps, 1))


def add_queries(client, experiment_id: int, n: int, iteration: int = 1) -> None:
    f = trot_features()
    other = "it-0001" if iteration else "seed-09"
    qs = [Query(k, iteration, f"seed-{k:02d}", 0, other, k, f, f) for k in range(n)]
    DatabaseAnnotator(client.app.state.db, experiment_id, seed=0).request(qs)
