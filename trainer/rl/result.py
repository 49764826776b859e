"""What every policy learner returns, and the seeding they share."""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from trainer.rl.policy import Policy

ProgressFn = Callable[[int, int, dict], None]
"""Called after every iteration with (iteration, total iterations, that iteration's statistics)."""


@dataclass
class TrainResult:
    policy: Policy
    env_steps: int
    wall_s: float
    history: list[dict] = field(default_factory=list)
    """Per-iteration statistics: reward, episode costs, multipliers, fall rate, seconds (and PPO's losses)."""
    state: dict = field(default_factory=dict)
    """Everything needed to continue this training later (``train_policy(..., resume=state)``);
    ``torch.save``-able."""


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
