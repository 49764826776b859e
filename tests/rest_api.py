"""The API tests' helpers: the researcher's token, a tiny experiment, queries as the worker stores them."""

from __future__ import annotations

import numpy as np

from trainer.annotators.base import Query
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


def add_queries(client, experiment_id: int, n: int, iteration: int = 1) -> None:
    f = np.tile([45.0, 0.0, 0.4, 50.0, 50.0, 0.0], (16, 1))
    other = "it-0001" if iteration else "seed-09"
    qs = [Query(k, iteration, f"seed-{k:02d}", 0, other, k, f, f) for k in range(n)]
    DatabaseAnnotator(client.app.state.db, experiment_id, seed=0).request(qs)
