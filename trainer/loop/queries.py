"""Which trajectory pairs a run asks about: seed pairs before iteration 1, then the new policy's queries.

Functions of the archive and a generator only, so the loop decides when to ask and these decide what.
"""

from __future__ import annotations

import numpy as np

from trainer.annotators import Query
from trainer.preference.archive import PolicyArchive
from trainer.preference.discriminator import Discriminator
from trainer.preference.sampler import QuerySampler


def seed_pair_queries(
    archive: PolicyArchive, total: int, first: int, count: int, rng: np.random.Generator
) -> list[Query]:
    """Queries ``first`` .. ``first + count - 1`` of one draw of ``total`` distinct seed pairs (iteration 0):
    pairs uniform (D knows nothing yet), sides and episodes at random. The whole draw is made every time, so
    a run that stopped inside it asks the rest of the same queries."""
    seeds = archive.ids("seed")
    pairs = [(a, b) for k, a in enumerate(seeds) for b in seeds[k + 1 :]]
    picks = rng.choice(len(pairs), size=total, replace=False)
    flips, draws = rng.random(total) < 0.5, rng.random((total, 2))
    queries = []
    for k in range(first, first + count):
        x, i = pairs[picks[k]][::-1] if flips[k] else pairs[picks[k]]
        bank_x, bank_i = archive.features(x), archive.features(i)
        ex, ei = int(draws[k, 0] * len(bank_x)), int(draws[k, 1] * len(bank_i))
        queries.append(Query(k, 0, x, ex, i, ei, bank_x[ex], bank_i[ei]))
    return queries


def policy_queries(
    archive: PolicyArchive,
    iteration: int,
    current: str,
    n: int,
    first_id: int,
    rng: np.random.Generator,
    partners: tuple[QuerySampler, Discriminator, set[frozenset[str]]] | None,
) -> tuple[list[Query], dict]:
    """Up to ``n`` queries with the current policy's episodes on the i side. ``partners`` (sampler, D, pairs
    already asked): policy-to-policy, an archived partner per query drawn by D; None: two distinct episodes of
    the current policy (the PbRL baseline)."""
    bank_i = archive.features(current)
    info: dict = {}
    if partners is not None:
        sampler, discriminator, taken = partners
        candidates = [k for k in archive.ids() if k != current]
        if discriminator.trained:
            probs = np.array([discriminator.prob(archive.features(k)[0], bank_i[0]) for k in candidates])
        else:
            probs = np.full(len(candidates), 0.5)
        chosen = sampler.sample(candidates, probs, n, rng, current, taken)
        info["partner_d_mean"] = float(probs.mean()) if len(probs) else None
        pairs = [(x, int(rng.integers(len(archive.features(x)))), int(rng.integers(len(bank_i)))) for x in chosen]
    else:
        first = rng.choice(len(bank_i), size=n, replace=len(bank_i) < 2 * n)
        second = (first + rng.integers(1, len(bank_i), size=n)) % len(bank_i)
        pairs = [(current, int(a), int(b)) for a, b in zip(first, second, strict=True)]
    queries = [
        Query(first_id + k, iteration, x, ex, current, ei, archive.features(x)[ex], bank_i[ei])
        for k, (x, ex, ei) in enumerate(pairs)
    ]
    return queries, info
