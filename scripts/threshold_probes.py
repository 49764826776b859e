"""Would threshold probes placed about d_disc from the current best move R_H's peak toward f*? An offline study.

A run's logged labels (its ``queries.jsonl``) are refitted with R_H (ties included, as the loop does), and each
round adds labels between the policy at R_H's peak and four probe policies, one each side of it along each
task feature, then refits. Idealised on purpose, to bound what the idea can give: every trajectory is constant at
its policy's mean features plus noise, the next policy lands exactly on R_H's peak, probes land exactly where
they are put, and the simulated annotator's threshold is known (the loop's `dapper-probes` has to find it). The offset
is a multiple of the feature change that moves d_pref by the threshold: ``calibrated`` (1.05, so that a pair is
decided on the side away from f* and a tie on the side toward it), ``far`` (2.0, always decided) and ``near``
(0.5, always a tie) as controls. ``--moves diagonal`` moves every task feature at once by an equal share of the
offset (four probes on Posture, one per sign pair), the only probes that reach the large threshold's d_pref from
near a mid-box f*; ``--form`` picks R_H's form. Prints the d_pref of R_H's peak each round:

    .venv/bin/python scripts/threshold_probes.py docs/results/runs/posture/dapper_small_s2/queries.jsonl calibrated
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import numpy as np

from trainer.annotators import THRESHOLDS, SimulatedAnnotator
from trainer.annotators.base import Query
from trainer.features import d_pref, get_task
from trainer.features.tasks import FEATURE_HIGH, FEATURE_INDEX, FEATURE_LOW, unnamed
from trainer.loop.landscape import reward_grid
from trainer.preference.reward_model import PreferencePairs, PreferenceRewardConfig, PreferenceRewardModel

OFFSETS = {"calibrated": 1.05, "far": 2.0, "near": 0.5}
T = 32
"""Steps per synthetic trajectory."""
NOISE = {"body_height": 0.5, "body_incline": 0.3}
"""Per-step spread of the synthetic trajectories [table units], about what an episode of the fast preset shows."""


def trajectory(mean: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    steps = np.repeat(mean[None], T, axis=0)
    for name, sd in NOISE.items():
        steps[:, FEATURE_INDEX[name]] += rng.normal(0.0, sd, T)
    return steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("queries", type=Path)
    parser.add_argument("mode", choices=sorted(OFFSETS))
    parser.add_argument("--threshold", default="small", choices=sorted(THRESHOLDS))
    parser.add_argument("--rounds", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--moves", default="single", choices=("single", "diagonal"))
    parser.add_argument("--form", default="mlp", choices=("mlp", "ideal-point"))
    args = parser.parse_args()
    task, threshold = get_task("posture"), THRESHOLDS[args.threshold]
    rng = np.random.default_rng(args.seed)
    rows = [json.loads(line) for line in args.queries.read_text().splitlines()]
    fx = [trajectory(unnamed(r["features_x"]), rng) for r in rows]
    fi = [trajectory(unnamed(r["features_i"]), rng) for r in rows]
    y = [r["y"] for r in rows]
    annotator = SimulatedAnnotator(task, threshold)
    per_threshold = {
        n: threshold * np.sqrt(len(task.targets)) * (FEATURE_HIGH[k] - FEATURE_LOW[k])
        for n, k in ((n, FEATURE_INDEX[n]) for n in task.feature_names)
    }
    if args.moves == "single":
        moves = [{n: sign * change} for n, change in per_threshold.items() for sign in (1.0, -1.0)]
    else:
        share = 1.0 / len(per_threshold)
        signs = itertools.product((1.0, -1.0), repeat=len(per_threshold))
        moves = [{n: s * share * c for s, (n, c) in zip(sign, per_threshold.items(), strict=True)} for sign in signs]
    found = []
    for round_ in range(args.rounds):
        model = PreferenceRewardModel(task, args.seed, PreferenceRewardConfig(ties=True, form=args.form))
        model.fit(PreferencePairs(np.stack(fx), np.stack(fi), np.array(y)))
        points, values = reward_grid(model, task, size=161)
        best = points[int(np.argmax(values))]
        found.append(float(d_pref(best, task)))
        shown = ", ".join(f"{n} {best[FEATURE_INDEX[n]]:.2f}" for n in task.feature_names)
        print(f"round {round_}: {len(y)} labels, R_H's peak at {shown}: d_pref {found[-1]:.4f}", flush=True)
        for move in moves:
            probe = best.copy()
            for name, change in move.items():
                probe[FEATURE_INDEX[name]] += OFFSETS[args.mode] * change
            for _ in range(2):
                a, b = trajectory(best, rng), trajectory(probe, rng)
                fx.append(a)
                fi.append(b)
                y.append(annotator.label(Query(len(y), round_, "best", 0, "probe", 0, a, b)))
    print(f"{args.mode}: d_pref of R_H's peak by round {' '.join(f'{v:.4f}' for v in found)}")


if __name__ == "__main__":
    main()
