"""The view of a trajectory that R_H and D learn from: the task's features, normalised, with a validity mask."""

from __future__ import annotations

import numpy as np
import torch

from trainer.features.tasks import Task, normalise


def task_inputs(features: np.ndarray, task: Task) -> tuple[torch.Tensor, torch.Tensor]:
    """(..., T, N_FEATURES) features in table units -> ((..., T, k) normalised task features, (..., T) validity mask).

    A step whose task features are not all measured yet (gait features before the first touchdowns, steps after
    an episode ended) is masked out and its inputs are set to 0.5 so that no NaN reaches a network.
    """
    f = normalise(features[..., task.indices], task.indices)
    valid = ~np.isnan(f).any(axis=-1)
    f = np.where(valid[..., None], f, 0.5)
    return torch.as_tensor(f, dtype=torch.float32), torch.as_tensor(valid)


def masked_mean(values: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Mean over the time axis (-1 of ``valid``) of the valid steps; 0 where none is valid."""
    w = valid.to(values.dtype)
    while w.dim() < values.dim():
        w = w.unsqueeze(-1)
    return (values * w).sum(dim=valid.dim() - 1) / w.sum(dim=valid.dim() - 1).clamp_min(1.0)
