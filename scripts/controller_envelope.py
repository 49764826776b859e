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

from trainer.rl.config import get_preset
from trainer.rl.constraints import CONSTRAINT_NAMES
from trainer.rl.evaluate import Rollout, generate_trajectories
from trainer.rl.policy import Policy
from trainer.sim.gait import N_GAIT_ACTIONS

# (label, body-height action, cycle action): 0.52 m / 0.40 s neutral, 0.30 m is crawl's f*, 0.50 s the cycle f*.
COMMANDS = [("neutral", 0.0, 0.0), ("cycle 0.5 s", 0.0, 0.25), ("height 0.30 m", -0.815, 0.0)]
CONTROLLERS = [("defaults", {}), ("pendulum compensation 0.5", {"pendulum_compensation": 0.5})]
CFG = get_preset("fast")


def envelope(height: float, cycle: float, overrides: dict[str, float], seed: int) -> Rollout:
    action = np.zeros(N_GAIT_ACTIONS)
    action[0], action[2] = height, cycle
    policy = Policy.constant(action, {"kind": "constant"})
    return generate_trajectories(policy, CFG, CFG.eval_episodes, seed, gait_overrides=overrides)


def main() -> None:
    for label, height, cycle in COMMANDS:
        for name, overrides in CONTROLLERS:
            runs = [envelope(height, cycle, overrides, seed) for seed in (1, 2)]
            sat = [float(((r.costs <= CFG.cost_limit).all(axis=1) & ~r.fell).mean()) for r in runs]
            f_pi = np.nanmean(np.concatenate([r.episode_features for r in runs]), axis=0)
            costs = np.concatenate([r.costs for r in runs]).mean(axis=0)
            outside = np.concatenate([np.abs(r.velocity_x - 1.0) > 0.2 for r in runs])
            blocks = outside.mean(axis=0).reshape(-1, 16).mean(axis=1)
            print(f"{label}, {name}: features {np.round(f_pi, 2).tolist()}")
            falls = np.mean([r.fell for r in runs])
            print(f"  satisfaction {sat[0]:.2f} / {sat[1]:.2f} (seeds 1 / 2), falls {falls:.2f}")
            print(f"  mean steps outside: {dict(zip(CONSTRAINT_NAMES, np.round(costs, 2).tolist(), strict=True))}")
            print(f"  share outside the vx margin per 16 steps: {np.round(blocks, 2).tolist()}")


if __name__ == "__main__":
    main()
