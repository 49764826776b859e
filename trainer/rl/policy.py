"""A trained actor as a self-contained TorchScript file, and a numpy-in/numpy-out wrapper for rollouts."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch


class _ConstantAction(torch.nn.Module):
    def __init__(self, action: torch.Tensor) -> None:
        super().__init__()
        self.register_buffer("action", action)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.action.expand(obs.shape[0], -1)


class Policy:
    """Deterministic policy: observation normaliser, MLP and the Gaussian mean, no training state."""

    def __init__(self, module: torch.jit.ScriptModule, meta: dict) -> None:
        self.module = module
        self.meta = meta

    @classmethod
    def from_actor(cls, actor: torch.nn.Module, meta: dict) -> Policy:
        exported = actor.as_jit()
        exported.to("cpu").eval()
        return cls(torch.jit.script(exported), meta)

    @classmethod
    def constant(cls, action: np.ndarray, meta: dict) -> Policy:
        """A policy that sends the same action whatever it observes (a fixed gait command)."""
        module = torch.jit.script(_ConstantAction(torch.as_tensor(action, dtype=torch.float32)))
        return cls(module, meta)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            return self.module(torch.as_tensor(obs, dtype=torch.float32)).numpy().astype(np.float64)

    def save(self, path: Path | str) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.jit.save(self.module, str(path), _extra_files={"meta.json": json.dumps(self.meta)})
        return path

    @classmethod
    def load(cls, path: Path | str) -> Policy:
        extra = {"meta.json": ""}
        module = torch.jit.load(str(path), _extra_files=extra)
        return cls(module, json.loads(extra["meta.json"]))
