"""Which pairs of grid policies the study asks about: d_disc spread evenly over its range, sides at random.

Most pairs of a grid have a middling d_disc, so pairs drawn at random would leave the ends of the curve, where the
threshold is read, with few answers. The candidate pairs (every two distinct grid policies) are therefore cut
into N equal bins of d_disc between the smallest and the largest, and one pair is drawn from each bin; a bin
that holds no candidate (a small grid has gaps) takes the unused candidate nearest its middle, so the study
always asks N distinct pairs. Which policy is x is a coin flip, and the pairs come in a shuffled order, as the
paper shuffled its queries.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import combinations

import numpy as np

from trainer.study.records import GridPolicy, StudyPair, make_pair

MIN_PAIRS = 4
"""Fewer pairs than this cannot place a two-parameter curve."""
DESIGN_STREAM = 7
"""Keeps the pair draw's random numbers apart from the annotators' and the bootstrap's under one --seed."""


def candidate_count(policies: int) -> int:
    return policies * (policies - 1) // 2


def check_pair_count(pairs: int, policies: int, name: str = "--pairs", grid: str = "--grid") -> None:
    """A ValueError naming the setting (``name``; ``grid`` the grid's) when the grid cannot give that many
    distinct pairs."""
    if pairs < MIN_PAIRS:
        raise ValueError(f"{name} must be at least {MIN_PAIRS}, got {pairs}")
    if pairs > candidate_count(policies):
        raise ValueError(
            f"{name} {pairs} is more than the {candidate_count(policies)} distinct pairs of a grid of {policies} "
            f"policies; ask for fewer or use a larger {grid}"
        )


def choose_pairs(policies: Sequence[GridPolicy], n: int, seed: int) -> list[StudyPair]:
    """n distinct pairs whose d_disc covers its range evenly (module docstring); deterministic in ``seed``."""
    check_pair_count(n, len(policies))
    rng = np.random.default_rng([seed, DESIGN_STREAM])
    candidates = list(combinations(range(len(policies)), 2))
    d_disc = np.array([abs(policies[a].d_pref - policies[b].d_pref) for a, b in candidates])
    edges = np.linspace(d_disc.min(), d_disc.max(), n + 1)
    bins = np.clip(np.searchsorted(edges, d_disc, side="right") - 1, 0, n - 1)
    used = np.zeros(len(candidates), dtype=bool)
    chosen: list[int] = []
    empty = []
    for k in range(n):
        members = np.flatnonzero(bins == k)
        if len(members):
            pick = int(rng.choice(members))
            used[pick] = True
            chosen.append(pick)
        else:
            empty.append(k)
    for k in empty:
        distance = np.where(used, np.inf, np.abs(d_disc - 0.5 * (edges[k] + edges[k + 1])))
        pick = int(rng.choice(np.flatnonzero(distance == distance.min())))
        used[pick] = True
        chosen.append(pick)
    order = rng.permutation(len(chosen))
    pairs = []
    for pair_id, c in enumerate(order):
        a, b = candidates[chosen[c]]
        x, i = (a, b) if rng.random() < 0.5 else (b, a)
        pairs.append(make_pair(pair_id, policies[x], policies[i]))
    return pairs
