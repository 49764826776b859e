"""The DAPPER loop on Posture in feature space, with a precise learner: which R_H design lets it converge?

A policy is a point (body height, incline); its episodes are that point plus noise. The learner is exact: each
iteration's policy sits at the argmax of r = (1 - beta) R_H + beta R_D over the reachable box (34-62 cm,
-10..8 deg, the corner seeds' reach) plus 0.5 cm / 0.5 deg of learner noise, which is what a search that
reaches its reward's optimum does. R_H, D, R_D and the partner sampler are the loop's own classes; the
annotator is Eq. d at the medium threshold. Seeds: the four corners the gait controller reaches at +-0.8,
then a Latin hypercube; one batch of queries between seed pairs before iteration 1.

    .venv/bin/python scripts/loop_feature_model.py --variant ties --seeds 0,1,2,3,4

prints one JSON line per run. Variants: "no-ties" (R_H on decided labels only, as the paper), "ties" (also
"can't decide", as equal returns), "no-ties-std-rd" (the paper's R_H with R_D standardised over the box).
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from trainer.features.extractor import d_pref
from trainer.features.tasks import get_task
from trainer.preference.discriminator import Discriminator
from trainer.preference.reward_model import PreferencePairs, PreferenceRewardConfig, PreferenceRewardModel
from trainer.preference.rewards import DiscriminabilityReward
from trainer.preference.sampler import QuerySampler

TASK = get_task("posture")
T, EPISODES, N, BETA, THRESHOLD = 32, 16, 10, 0.6, 0.3
LOW, SPAN = np.array([25.0, -10.0]), np.array([40.0, 20.0])
"""The feature table's posture box, for normalising."""
GRID = np.array([(h, i) for h in np.linspace(34.0, 62.0, 57) for i in np.linspace(-10.0, 8.0, 37)])
CORNERS = np.array([[34.5, -10.45], [61.7, -8.67], [34.0, 8.06], [62.3, 7.36]])
"""Measured f of the corner seeds (docs/results/README.md)."""
NOMINAL = np.array([0.4, 50.0, 50.0, 0.0])


def six(points: np.ndarray) -> np.ndarray:
    return np.concatenate([points, np.broadcast_to(NOMINAL, (*points.shape[:-1], 4))], axis=-1)


def episodes(point: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(EPISODES, T, 6): an episode offset of 0.4 cm / 0.4 deg and per-step noise of 1 cm / 1 deg."""
    mean = point + rng.normal(0, 0.4, (EPISODES, 2))
    return six(mean[:, None] + rng.normal(0, 1.0, (EPISODES, T, 2)))


def label(fx: np.ndarray, fi: np.ndarray) -> float:
    ex, ei = d_pref(fx.mean(0), TASK), d_pref(fi.mean(0), TASK)
    return 0.5 if abs(ex - ei) <= THRESHOLD else float(ex < ei)


def run(seed: int, variant: str, max_queries: int = 200) -> dict:
    rng = np.random.default_rng(seed)
    strata = np.stack([(rng.permutation(6) + rng.random(6)) / 6 for _ in range(2)], axis=1)
    seeds = np.concatenate([CORNERS, [34.0, -10.0] + strata * [28.0, 18.0]])
    archive = {f"seed-{k}": episodes(p, rng) for k, p in enumerate(seeds)}
    pairs = [(a, b) for k, a in enumerate(archive) for b in list(archive)[k + 1 :]]
    queries = []
    for pick in rng.choice(len(pairs), N, replace=False):
        (x, i), (ex, ei) = pairs[pick], rng.integers(EPISODES, size=2)
        queries.append((x, ex, i, ei, label(archive[x][ex], archive[i][ei])))
    sampler, history = QuerySampler(5.0), []
    for it in range(1, max_queries // N):
        fx = np.stack([archive[q[0]][q[1]] for q in queries])
        fi = np.stack([archive[q[2]][q[3]] for q in queries])
        y = np.array([q[4] for q in queries])
        reward_model = PreferenceRewardModel(TASK, seed, PreferenceRewardConfig(ties=variant == "ties"))
        reward_model.fit(PreferencePairs(fx, fi, y))
        discriminator = Discriminator(TASK, seed + 1)
        discriminator.fit(fx, fi, y)
        r = reward_model.step_reward(six(GRID))
        if discriminator.trained:
            box = torch.as_tensor((GRID - LOW) / SPAN, dtype=torch.float32)
            trajectories = np.stack([bank[0] for bank in archive.values()])
            r_d = DiscriminabilityReward(discriminator, trajectories).on_box(box)
            if variant == "no-ties-std-rd":
                r_d = (r_d - r_d.mean()) / max(r_d.std(), 1e-6)
            r = (1 - BETA) * r + BETA * r_d
        point = GRID[int(np.argmax(r))] + rng.normal(0, 0.5, 2)
        current = f"it-{it:04d}"
        archive[current] = episodes(point, rng)
        error = float(d_pref(six(point), TASK))
        candidates = [k for k in archive if k != current]
        probs = np.full(len(candidates), 0.5)
        if discriminator.trained:
            probs = np.array([discriminator.prob(archive[k][0], archive[current][0]) for k in candidates])
        taken = {frozenset((q[0], q[2])) for q in queries}
        new = []
        for x in sampler.sample(candidates, probs, N, rng, current, taken):
            ex, ei = rng.integers(EPISODES, size=2)
            new.append((x, ex, current, ei, label(archive[x][ex], archive[current][ei])))
        history.append(
            {"height": round(float(point[0]), 1), "incline": round(float(point[1]), 1), "d_pref": round(error, 3)}
        )
        queries_before = len(queries)
        queries += new
        if error < 0.02:
            return {"seed": seed, "variant": variant, "converged_after": queries_before, **_totals(queries, history)}
    return {"seed": seed, "variant": variant, "converged_after": None, **_totals(queries, history)}


def _totals(queries: list, history: list[dict]) -> dict:
    return {
        "queries": len(queries),
        "decided": sum(q[4] != 0.5 for q in queries),
        "min_d_pref": min(h["d_pref"] for h in history),
        "policies": history,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variant", default="ties", choices=("no-ties", "ties", "no-ties-std-rd"))
    parser.add_argument("--seeds", default="0,1,2,3,4")
    parser.add_argument("--max-queries", type=int, default=200)
    args = parser.parse_args()
    torch.set_num_threads(1)
    for seed in (int(s) for s in args.seeds.split(",")):
        print(json.dumps(run(seed, args.variant, args.max_queries)), flush=True)


if __name__ == "__main__":
    main()
