"""D: how likely an annotator can tell two trajectories apart, and R_D, the reward for staying discriminable.

D(a, b) = sigmoid(g([h(a) + h(b), |h(a) - h(b)|])) with h the mean over a trajectory's valid steps of a per-step
embedding of its normalised task features. The sum and absolute difference make D symmetric by construction,
and the mean embedding is defined for any prefix, which is what R_D needs: at step t it compares the partial
trajectory of the policy in training with each archived policy's trajectory. g carries dropout that stays on
at inference (Monte Carlo dropout), averaged over ``mc_samples`` masks, to steady R_D early in training.

Training (Eq. proposed_disc_loss): BCE with target 1 ("discriminable") for y in {0, 1} and 0 for y = 0.5,
from fresh weights at every reward update. Each training pair also appears with the first side cut to a random
prefix, so that D's answer on the partial trajectories R_D feeds it is learned rather than extrapolated.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from trainer.features.tasks import Task
from trainer.preference.features import masked_mean, task_inputs
from trainer.preference.reward_model import mlp


@dataclass(frozen=True)
class DiscriminatorConfig:
    embedding_dim: int = 16
    hidden_dims: tuple[int, ...] = (64,)
    dropout: float = 0.2
    mc_samples: int = 8
    learning_rate: float = 1e-3
    weight_decay: float = 1e-4
    gradient_steps: int = 1000
    """Telling pairs apart is |d_pref(a) - d_pref(b)| > threshold, a folded function that D learns far better with
    this many steps than with a few hundred (docs/benchmarks.md, evidence behind the code's defaults)."""
    batch_size: int = 128
    min_prefix: int = 8
    """Shortest prefix used in training (steps): R_D starts to matter after a few steps of an episode."""


class DiscriminatorNet(nn.Module):
    """Embedding h, then the head g with dropout whose masks come from a caller's generator: Monte Carlo
    samples are then reproducible and cheap to draw at once, without touching torch's global generator."""

    def __init__(self, inputs: int, cfg: DiscriminatorConfig) -> None:
        super().__init__()
        self.embed = mlp(inputs, (cfg.embedding_dim * 2,), cfg.embedding_dim)
        widths = (2 * cfg.embedding_dim, *cfg.hidden_dims)
        self.hidden = nn.ModuleList(nn.Linear(a, b) for a, b in itertools.pairwise(widths))
        self.out = nn.Linear(widths[-1], 1)
        self.dropout = cfg.dropout

    def embedding(self, inputs: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        return masked_mean(self.embed(inputs), valid)

    def logit(
        self, h_a: torch.Tensor, h_b: torch.Tensor, masks: torch.Generator | None, samples: int = 1, shared: bool = True
    ) -> torch.Tensor:
        """Logits (samples, ...) of D(a, b); ``masks`` None switches dropout off (and returns one sample).

        With ``shared`` each sample is one thinned network applied to every pair (Monte Carlo dropout; drawing
        a mask per pair made R_D several times slower); training draws a mask per pair.
        """
        x = torch.cat([h_a + h_b, (h_a - h_b).abs()], dim=-1)
        x = x.unsqueeze(0).expand(samples if masks is not None else 1, *x.shape)
        for layer in self.hidden:
            x = nn.functional.elu(layer(x))
            if masks is not None and self.dropout > 0:
                shape = (x.shape[0], *[1] * (x.dim() - 2), x.shape[-1]) if shared else x.shape
                keep = torch.rand(shape, generator=masks) >= self.dropout
                x = x * keep / (1.0 - self.dropout)
        return self.out(x).squeeze(-1)


class Discriminator:
    def __init__(self, task: Task, seed: int, cfg: DiscriminatorConfig | None = None) -> None:
        self.task = task
        self.cfg = cfg or DiscriminatorConfig()
        self._generator = torch.Generator().manual_seed(seed)
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            self.net = DiscriminatorNet(len(task.indices), self.cfg)
        self.trained = False
        """False until fitted on labels of both kinds; an untrained D says nothing and R_D must not use it."""

    def embed(self, features: np.ndarray) -> torch.Tensor:
        """h of whole trajectories (..., T, N_FEATURES) -> (..., embedding_dim)."""
        inputs, valid = task_inputs(features, self.task)
        with torch.no_grad():
            return self.net.embedding(inputs, valid)

    def prob_from_embeddings(self, h_a: torch.Tensor, h_b: torch.Tensor, samples: int | None = None) -> np.ndarray:
        """Monte Carlo dropout mean of D over ``samples`` masks (default ``mc_samples``); h_a and h_b broadcast."""
        with torch.no_grad():
            logits = self.net.logit(h_a, h_b, self._generator, samples or self.cfg.mc_samples)
        return torch.sigmoid(logits).mean(0).numpy().astype(np.float64)

    def prob(self, features_a: np.ndarray, features_b: np.ndarray) -> np.ndarray:
        """D(G(a), G(b)) for trajectories (..., T, N_FEATURES) on both sides."""
        return self.prob_from_embeddings(self.embed(features_a), self.embed(features_b))

    def fit(self, features_x: np.ndarray, features_i: np.ndarray, y: np.ndarray) -> dict:
        """Fit on labelled pairs (P, T, N_FEATURES) x 2 with labels y in {0, 0.5, 1}; returns training statistics."""
        c = self.cfg
        target = torch.as_tensor(y != 0.5, dtype=torch.float32)
        stats = {
            "pairs": len(y),
            "discriminable": float(target.mean()) if len(y) else None,
            "loss": None,
            "accuracy": None,
        }
        if len(y) == 0 or target.min() == target.max():
            return stats
        xi, xv = task_inputs(features_x, self.task)
        ii, iv = task_inputs(features_i, self.task)
        length = xv.shape[-1]
        opt = torch.optim.AdamW(self.net.parameters(), lr=c.learning_rate, weight_decay=c.weight_decay)
        bce = nn.BCEWithLogitsLoss()
        g = self._generator
        for _ in range(c.gradient_steps):
            idx = torch.randint(len(target), (min(c.batch_size, len(target)),), generator=g)
            prefix = torch.randint(min(c.min_prefix, length), length + 1, (len(idx),), generator=g)
            cut = xv[idx] & (torch.arange(length) < prefix[:, None])
            h_x, h_i = self.net.embedding(xi[idx], xv[idx]), self.net.embedding(ii[idx], iv[idx])
            h_cut = self.net.embedding(xi[idx], cut)
            logits = torch.cat(
                [self.net.logit(h_x, h_i, g, shared=False)[0], self.net.logit(h_cut, h_i, g, shared=False)[0]]
            )
            loss = bce(logits, target[idx].repeat(2))
            opt.zero_grad()
            loss.backward()
            opt.step()
        self.trained = True
        p = self.prob(features_x, features_i)
        stats["loss"] = float(bce(torch.logit(torch.as_tensor(p).clamp(1e-6, 1 - 1e-6)).float(), target))
        stats["accuracy"] = float(((p > 0.5) == target.numpy().astype(bool)).mean())
        return stats
