"""`dapper export` and the REST API's policy export: a saved policy as ONNX or as its TorchScript file.

A policy is stored as TorchScript (``trainer.rl.policy``), which needs libtorch to run. ONNX runs on robots and in
browsers without it, so an export must compute exactly what the stored policy computes: ``onnx_difference`` runs
the ONNX file with onnxruntime on observations that the policy itself met in the simulator and compares it with
the TorchScript module.

torch, onnx and MuJoCo are imported inside the functions that use them, so that a mistyped id or format is
answered before the training stack loads (seconds).
"""

from __future__ import annotations

import io
import json
import shutil
import threading
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from trainer.store.lookup import find_policy
from trainer.store.settings import Settings

if TYPE_CHECKING:
    from trainer.rl.policy import Policy

FORMATS = ("onnx", "torchscript")
SUFFIXES = {"onnx": ".onnx", "torchscript": ".pt"}
INPUT = "obs"
"""The ONNX graph's input: (batch, num_obs) float32 observations, the batch axis dynamic."""
OUTPUT = "action"
"""The ONNX graph's output: (batch, num_actions) float32 actions (the Gaussian mean)."""
META_KEY = "meta.json"
"""The ONNX metadata_props key of the policy's meta, named like the TorchScript file's extra file."""
_EXPORT_LOCK = threading.Lock()
"""The TorchScript-based ONNX exporter keeps its settings (opset, export state) in module globals: two exports at
once, as the server's thread pool can run them, would mix them up."""
_EXPORTER_NOTICES = (
    "You are using the legacy TorchScript-based ONNX export",
    "The feature will be removed",
    "no signature found for",
)
"""What the TorchScript-based exporter warns of on every export (see ``to_onnx``)."""


@dataclass(frozen=True)
class StoredPolicy:
    """A policy row of the database and the checkpoint file it names."""

    experiment_id: int
    key: str
    checkpoint: Path

    def filename(self, fmt: str) -> str:
        """The export's file name: policy keys repeat across experiments (``it-0001``, ``reference``)."""
        return f"experiment_{self.experiment_id}_{self.key}{SUFFIXES[fmt]}"


def check_format(fmt: str) -> str:
    if fmt not in FORMATS:
        raise ValueError(f"unknown export format {fmt!r}; choose one of: {', '.join(FORMATS)}")
    return fmt


def stored_policy(settings: Settings, experiment_id: int, policy_id: int) -> StoredPolicy:
    """The policy ``policy_id`` (the ``PolicyRow.id`` the REST API lists) of an experiment, with its checkpoint on
    disk; ValueError for unknown ids or a missing file."""
    record = find_policy(settings, experiment_id, policy_id)
    if not record.checkpoint.is_file():
        raise ValueError(f"the checkpoint of policy {policy_id} ({record.key}) is not on disk")
    return StoredPolicy(experiment_id, record.key, record.checkpoint)


def load_policy(checkpoint: Path) -> Policy:
    """The policy of a checkpoint file; ValueError when the file is not one (a truncated copy, another file)."""
    from trainer.rl.policy import Policy

    try:
        return Policy.load(checkpoint)
    except (RuntimeError, ValueError, KeyError) as err:
        raise ValueError(f"{checkpoint.name} is not a saved policy: {str(err).splitlines()[0]}") from None


def _action_space(meta: dict) -> str:
    """The environment a policy acts in: its training config says; seed policies (fixed gait commands, which
    store only their command) drive the gait controller."""
    return meta.get("config", {}).get("action_space", "gait")


def _observation_width(meta: dict) -> int:
    if "num_obs" in meta:
        return int(meta["num_obs"])
    from trainer.sim.env import QuadrupedEnv

    with QuadrupedEnv(1, _action_space(meta), warmup_steps=0, nthread=1) as env:
        return env.num_obs


def to_onnx(policy: Policy) -> bytes:
    """The ONNX model of a policy, its meta in metadata_props.

    The ``torch.export``-based exporter (``dynamo=True``, torch's default) traces Python code and cannot read a
    ScriptModule, which is all a checkpoint holds; the TorchScript-based exporter (``dynamo=False``) converts the
    scripted graph itself, whatever module made it. It is deprecated but present in the pinned torch 2.13; its
    notices about that are silenced, as they would tell a ``dapper export`` user to change our code. Exporting
    leaves a module (and its deep copies, which share its graph) unusable under ``torch.inference_mode``, as
    ``Policy.__call__`` runs it, so it works on a reloaded copy and the caller's policy keeps working.
    """
    import onnx
    import torch

    saved = io.BytesIO()
    torch.jit.save(policy.module, saved)
    saved.seek(0)
    module = torch.jit.load(saved)
    example = torch.zeros(1, _observation_width(policy.meta))
    exported = io.BytesIO()
    with _EXPORT_LOCK, torch.no_grad(), warnings.catch_warnings():
        for notice in _EXPORTER_NOTICES:
            warnings.filterwarnings("ignore", message=notice)
        try:
            torch.onnx.export(
                module,
                (example,),
                exported,
                input_names=[INPUT],
                output_names=[OUTPUT],
                dynamic_axes={INPUT: {0: "batch"}, OUTPUT: {0: "batch"}},
                dynamo=False,
            )
        except RuntimeError as err:  # torch.onnx's errors too: an operator ONNX lacks, a module of another width
            raise ValueError(f"the policy does not convert to ONNX: {str(err).splitlines()[0]}") from None
    model = onnx.load_from_string(exported.getvalue())
    onnx.helper.set_model_props(model, {META_KEY: json.dumps(policy.meta)})
    onnx.checker.check_model(model)
    return model.SerializeToString()


def export_policy(checkpoint: Path, fmt: str, out: Path) -> Path:
    """Write the policy of ``checkpoint`` to ``out`` as ONNX, or as TorchScript (the checkpoint file as is)."""
    check_format(fmt)
    out.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "torchscript":
        shutil.copyfile(checkpoint, out)
    else:
        out.write_bytes(to_onnx(load_policy(checkpoint)))
    return out


def record_observations(policy: Policy, episodes: int = 4, steps: int = 32, seed: int = 0) -> np.ndarray:
    """(episodes * steps, num_obs) float32 observations that ``policy`` met acting in the simulator from walking
    starts, falls and resets included: what a deployed export is fed, which random inputs of the right width are
    not (they leave the normaliser's range and the gait clock's circle)."""
    from trainer.sim.env import QuadrupedEnv

    seen = []
    with QuadrupedEnv(episodes, _action_space(policy.meta), steps, seed=seed) as env:
        obs = env.reset()
        for _ in range(steps):
            seen.append(obs.astype(np.float32))
            obs = env.step(policy(obs)).obs
    return np.concatenate(seen)


def onnx_difference(onnx_file: Path, policy: Policy, obs: np.ndarray) -> float:
    """The largest absolute difference between the actions of the ONNX file (run by onnxruntime, a test and
    ``--check`` dependency) and of the TorchScript policy on the observations ``obs``."""
    import onnxruntime

    session = onnxruntime.InferenceSession(str(onnx_file), providers=["CPUExecutionProvider"])
    (onnx_action,) = session.run([OUTPUT], {INPUT: obs.astype(np.float32)})
    return float(np.max(np.abs(onnx_action.astype(np.float64) - policy(obs))))
