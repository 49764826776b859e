"""Table policy_constraint as indicator costs c = 1[|x - x*| > g], and the Lagrange multipliers that enforce them.

The multipliers follow the PPO-Lagrangian of Ray et al. (as in OmniSafe's ``Lagrange``): after each rollout,
lambda_k <- clip(lambda_k + lr * (J_k - d), 0, lambda_max), where J_k is the episode cost of constraint k and
d = 10 steps. The policy then maximises (r - sum_k lambda_k c_k) / (1 + sum_k lambda_k), which keeps the reward
scale fixed as the multipliers grow.

A fall ends the episode; it is charged as an absorbing state that violates every constraint: each remaining step
of the episode counts against each budget, so a policy can never escape costs by falling.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trainer.sim.env import StepBatch


@dataclass(frozen=True)
class Constraint:
    name: str
    unit: str
    target: float
    margin: float


CONSTRAINTS: tuple[Constraint, ...] = (
    Constraint("velocity_x", "m/s", 1.0, 0.2),
    Constraint("velocity_y", "m/s", 0.0, 0.2),
    Constraint("yaw", "deg", 0.0, 10.0),
    Constraint("collisions", "count", 0.0, 0.0),
)
CONSTRAINT_NAMES = tuple(c.name for c in CONSTRAINTS)


def constraint_values(batch: StepBatch) -> np.ndarray:
    """The constrained quantities x_t of one step, shape (N, 4), in the units of CONSTRAINTS."""
    return np.column_stack([batch.velocity[:, 0], batch.velocity[:, 1], batch.yaw_deg, batch.collisions])


def step_costs(batch: StepBatch, episode_length: int) -> np.ndarray:
    """Indicator costs (N, 4) of one step; a fall adds the rest of the episode to every constraint."""
    targets = np.array([c.target for c in CONSTRAINTS])
    margins = np.array([c.margin for c in CONSTRAINTS])
    costs = (np.abs(constraint_values(batch) - targets) > margins).astype(np.float64)
    remaining = np.maximum(episode_length - 1 - batch.episode_step, 0)
    costs += np.where(batch.fell, remaining, 0.0)[:, None]
    return costs


class LagrangeMultipliers:
    """One non-negative multiplier per constraint, updated by dual ascent on episode costs."""

    def __init__(self, n: int, cost_limit: float, lr: float, init: float = 0.0, upper: float = 10.0) -> None:
        self.values = np.full(n, max(init, 0.0))
        self.cost_limit = cost_limit
        self.lr = lr
        self.upper = upper

    def update(self, episode_costs: np.ndarray) -> np.ndarray:
        """One ascent step from the mean episode cost of each constraint (shape (n,)); returns the new values."""
        self.values = np.clip(self.values + self.lr * (episode_costs - self.cost_limit), 0.0, self.upper)
        return self.values

    def penalise(self, reward: np.ndarray, costs: np.ndarray) -> np.ndarray:
        """(r - sum_k lambda_k c_k) / (1 + sum_k lambda_k) for rewards (N,) and costs (N, n)."""
        return (reward - costs @ self.values) / (1.0 + self.values.sum())
