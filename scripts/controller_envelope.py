"""What the gait controller alone reaches at fixed commands: the envelope a policy starts from.

Each row holds one constant action (all other dimensions 0) for 64 episodes of 128 steps on each of two seeds
and prints the features, the constraint budgets it spends, the share of episodes within every budget, and the
share of steps outside the forward-velocity margin per 16-step block, so one can see whether violations are a
transient (a crouch) or a steady state (a long cycle's sway). Each command runs with the controller's defaults
and with the inverted-pendulum compensation of ``GaitControllerConfig.pendulum_compensation`` at 0.5.
Usage: python scripts/controller_envelope.py
"""

from __future__ import annotations

import numpy as np

from trainer.features.extractor import policy_features
from trainer.rl.constraints import CONSTRAINT_NAMES, step_costs
from trainer.sim.env import QuadrupedEnv

# (label, body-height action, cycle action): 0.52 m / 0.40 s neutral, 0.30 m is crawl's f*, 0.50 s the cycle f*.
COMMANDS = [("neutral", 0.0, 0.0), ("cycle 0.5 s", 0.0, 0.25), ("height 0.30 m", -0.815, 0.0)]
CONTROLLERS = [("defaults", {}), ("pendulum compensation 0.5", {"pendulum_compensation": 0.5})]
EPISODES, LENGTH, BUDGET = 64, 128, 10


def envelope(height: float, cycle: float, overrides: dict[str, float], seed: int) -> dict[str, np.ndarray]:
    action = np.zeros((EPISODES, 22))
    action[:, 0], action[:, 2] = height, cycle
    with QuadrupedEnv(EPISODES, "gait", LENGTH, seed=seed, gait_overrides=overrides) as env:
        env.reset()
        features = np.full((EPISODES, LENGTH, 6), np.nan)
        outside = np.zeros((EPISODES, LENGTH))
        costs, fell, ended = np.zeros((EPISODES, 4)), np.zeros(EPISODES, bool), np.zeros(EPISODES, bool)
        for t in range(LENGTH):
            batch = env.step(action)
            running = ~ended
            features[running, t] = batch.features[running]
            outside[running, t] = np.abs(batch.velocity[running, 0] - 1.0) > 0.2
            costs[running] += step_costs(batch, LENGTH)[running]
            fell |= batch.fell & running
            ended |= batch.done
    return {"features": features, "outside": outside, "costs": costs, "fell": fell}


def main() -> None:
    for label, height, cycle in COMMANDS:
        for name, overrides in CONTROLLERS:
            runs = [envelope(height, cycle, overrides, seed) for seed in (1, 2)]
            sat = [float(((r["costs"] <= BUDGET).all(axis=1) & ~r["fell"]).mean()) for r in runs]
            f_pi = np.nanmean(np.concatenate([policy_features(r["features"]) for r in runs]), axis=0)
            costs = np.concatenate([r["costs"] for r in runs]).mean(axis=0)
            blocks = np.concatenate([r["outside"] for r in runs]).mean(axis=0).reshape(-1, 16).mean(axis=1)
            print(f"{label}, {name}: features {np.round(f_pi, 2).tolist()}")
            falls = np.mean([r["fell"] for r in runs])
            print(f"  satisfaction {sat[0]:.2f} / {sat[1]:.2f} (seeds 1 / 2), falls {falls:.2f}")
            print(f"  mean steps outside: {dict(zip(CONSTRAINT_NAMES, np.round(costs, 2).tolist(), strict=True))}")
            print(f"  share outside the vx margin per 16 steps: {np.round(blocks, 2).tolist()}")


if __name__ == "__main__":
    main()
