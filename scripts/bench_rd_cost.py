"""What R_D costs per policy step: 256 robots against 24 archived partners, D scored every k-th step.

An untrained discriminator is enough (the cost does not depend on its weights); the episode return of the same
synthetic Posture steps shows that scoring every k-th step at k times the value keeps it. Usage:
    python scripts/bench_rd_cost.py [k ...]        (default: 1 4 8)
"""

from __future__ import annotations

import sys
import time

import numpy as np
import torch

from trainer.features.tasks import get_task
from trainer.preference.discriminator import Discriminator
from trainer.preference.rewards import DiscriminabilityReward
from trainer.sim.env import StepBatch

ROBOTS, PARTNERS, STEPS = 256, 24, 128


def batches(rng: np.random.Generator) -> list[StepBatch]:
    """One synthetic episode of Posture features for every robot (heights near 45 cm, inclines near 0)."""
    out = []
    zeros = np.zeros(ROBOTS)
    for t in range(STEPS):
        features = np.full((ROBOTS, 6), np.nan)
        features[:, 0] = 45.0 + rng.normal(size=ROBOTS)
        features[:, 1] = rng.normal(size=ROBOTS)
        out.append(
            StepBatch(
                obs=np.zeros((ROBOTS, 1)),
                privileged=np.zeros((ROBOTS, 1)),
                features=features,
                velocity=np.zeros((ROBOTS, 2)),
                yaw_deg=zeros,
                collisions=zeros,
                foot_contact=np.zeros((ROBOTS, 4), bool),
                fell=zeros.astype(bool),
                time_out=np.full(ROBOTS, t == STEPS - 1),
                episode_step=np.full(ROBOTS, t),
            )
        )
    return out


def main() -> None:
    every = [int(k) for k in sys.argv[1:]] or [1, 4, 8]
    torch.set_num_threads(2)
    rng = np.random.default_rng(0)
    task = get_task("posture")
    partners = np.full((PARTNERS, STEPS, 6), np.nan)
    partners[..., :2] = rng.uniform([30.0, -8.0], [60.0, 8.0], (PARTNERS, 1, 2))
    episode = batches(rng)
    for k in every:
        reward = DiscriminabilityReward(Discriminator(task, seed=0), partners, every=k)
        start, total = time.perf_counter(), np.zeros(ROBOTS)
        for batch in episode * 3:
            total += reward(batch)
        ms = (time.perf_counter() - start) / (3 * STEPS) * 1000
        print(f"every {k}: {ms:.2f} ms per step, mean episode return {total.mean() / 3:.3f}")


if __name__ == "__main__":
    main()
