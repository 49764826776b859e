"""What fitting R_H and D on every k-th step of each trajectory costs and changes.

128 labelled Posture pairs of 128-step trajectories (medium threshold, ties included) are fitted at each stride;
printed: seconds per fit on one thread, R_H's rank correlation with the every-step fit and with -d_pref on 300
held-out trajectories, and D's held-out accuracy at telling pairs 0.3 apart in d_pref.

    .venv/bin/python scripts/bench_fit_stride.py 1 4
"""

from __future__ import annotations

import sys
import time

import numpy as np
import torch
from scipy.stats import spearmanr

from trainer.annotators import SimulatedAnnotator
from trainer.annotators.base import Query
from trainer.features import d_pref, get_task
from trainer.preference.discriminator import Discriminator
from trainer.preference.reward_model import PreferencePairs, PreferenceRewardConfig, PreferenceRewardModel

TASK, T, PAIRS = get_task("posture"), 128, 128


def trajectories(n: int, rng: np.random.Generator) -> np.ndarray:
    f = np.zeros((n, T, 6))
    f[..., 0] = rng.uniform(25, 65, (n, 1)) + rng.normal(0, 1, (n, T))
    f[..., 1] = rng.uniform(-10, 10, (n, 1)) + rng.normal(0, 1, (n, T))
    f[..., 2], f[..., 3:] = 0.4, 50.0
    return f


def main(strides: list[int]) -> None:
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    fx, fi, test = trajectories(PAIRS, rng), trajectories(PAIRS, rng), trajectories(300, rng)
    annotator = SimulatedAnnotator(TASK, 0.3)
    y = np.array([annotator.label(Query(k, 1, "x", 0, "i", 0, fx[k], fi[k])) for k in range(PAIRS)])
    truth = np.abs(d_pref(test[:150].mean(1), TASK) - d_pref(test[150:].mean(1), TASK)) > 0.3
    first = None
    for stride in strides:
        t = time.perf_counter()
        model = PreferenceRewardModel(TASK, 0, PreferenceRewardConfig(ties=True, fit_stride=stride))
        model.fit(PreferencePairs(fx, fi, y))
        r_h_s = time.perf_counter() - t
        t = time.perf_counter()
        discriminator = Discriminator(TASK, 0)
        discriminator.fit(fx[:, ::stride], fi[:, ::stride], y)
        d_s = time.perf_counter() - t
        returns = model.returns(test)
        first = returns if first is None else first
        accuracy = ((discriminator.prob(test[:150], test[150:]) > 0.5) == truth).mean()
        print(
            f"stride {stride}: R_H {r_h_s:.1f} s, rank corr with stride {strides[0]} "
            f"{spearmanr(first, returns).correlation:.5f}, with -d_pref "
            f"{spearmanr(returns, -d_pref(test.mean(1), TASK)).correlation:.4f}; D {d_s:.1f} s, accuracy {accuracy:.3f}"
        )


if __name__ == "__main__":
    main([int(s) for s in sys.argv[1:]] or [1, 4])
