"""What the gait controller alone reaches at fixed commands: the envelope a policy starts from.

Each row holds one constant action (all other dimensions 0) for 64 evaluation episodes of the fast preset and
prints the features, the constraint budgets it spends and the share of steps outside the forward-velocity
margin per 16-step block, so one can see whether violations are a transient (a crouch) or a steady state (a
long cycle's sway). Usage: python scripts/controller_envelope.py
"""

from __future__ import annotations

import numpy as np

from trainer.features.tasks import get_task
from trainer.rl.config import get_preset
from trainer.rl.evaluate import evaluate_policy, generate_trajectories

# (label, body-height action, cycle action): 0.52 m / 0.40 s neutral, 0.30 m is crawl's f*, 0.50 s the cycle f*.
COMMANDS = [("neutral", 0.0, 0.0), ("cycle 0.5 s", 0.0, 0.25), ("height 0.30 m", -0.815, 0.0)]


class ConstantAction:
    def __init__(self, action: np.ndarray) -> None:
        self.action = action

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.repeat(self.action[None], obs.shape[0], axis=0)


def main() -> None:
    cfg = get_preset("fast")
    for label, height, cycle in COMMANDS:
        action = np.zeros(22)
        action[0], action[2] = height, cycle
        policy = ConstantAction(action)
        ev = evaluate_policy(policy, cfg, get_task("normal"), seed=1)
        roll = generate_trajectories(policy, cfg, cfg.eval_episodes, seed=1)
        outside = (np.abs(roll.velocity_x - 1.0) > 0.2).mean(axis=0).reshape(-1, 16).mean(axis=1)
        print(f"{label}: features {ev.features}")
        print(f"  satisfaction {ev.constraint_satisfaction:.2f}, falls {ev.fall_rate:.2f}, costs {ev.episode_costs}")
        print(f"  share outside the vx margin per 16 steps: {np.round(outside, 2).tolist()}")


if __name__ == "__main__":
    main()
