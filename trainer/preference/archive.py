"""Pi, the policy archive: every policy a run has produced, with its checkpoint and a bank of its trajectories.

Each entry keeps the evaluation rollouts it was judged on (per-step features and joint positions, float32):
queries are drawn from these banks, D compares them, and the worker renders clips from the stored positions,
so a query's clip shows exactly the trajectory that was labelled. Files are written before the index that
names them, and the index is replaced atomically, so a crash never leaves an entry without its data.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from trainer.features.tasks import N_FEATURES, unnamed
from trainer.rl.evaluate import Rollout
from trainer.rl.policy import Policy


@dataclass
class ArchiveEntry:
    policy_id: str
    kind: str
    """"seed" (a fixed gait command that seeds the archive), "learned", or "probe" (a fixed command placed near
    a learned policy to probe the annotator's threshold, ``trainer.loop.probes``)."""
    iteration: int
    features: dict[str, float]
    """f(pi): the mean over its bank's episodes, table units."""
    d_pref: float | None = None
    """Its error to the task's f* when the run knows f* (simulated annotators), else None."""
    probe: dict | None = None
    """A probe's placement (``trainer.loop.probes.Placement`` as a dict); None for every other kind."""


def seed_policy(command: np.ndarray) -> Policy:
    """A policy that always sends one fixed gait command: a partner for the first queries."""
    return Policy.constant(command, {"kind": "seed", "action": command.tolist()})


def write_json_atomic(path: Path, payload: object) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(payload, indent=1))
    os.replace(tmp, path)


def save_bank(path: Path, rollout: Rollout) -> None:
    """A policy's evaluation rollouts beside its checkpoint: what its clips and the 3D viewer replay."""
    np.savez_compressed(
        path,
        features=rollout.features.astype(np.float32),
        qpos=rollout.qpos.astype(np.float32),
        length=rollout.length,
        fell=rollout.fell,
    )


class PolicyArchive:
    def __init__(self, root: Path | str) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self._index = self.root / "index.json"
        self.entries: dict[str, ArchiveEntry] = {}
        if self._index.exists():
            for row in json.loads(self._index.read_text()):
                self.entries[row["policy_id"]] = ArchiveEntry(**row)
        self._banks: dict[str, dict[str, np.ndarray]] = {}

    def __contains__(self, policy_id: str) -> bool:
        return policy_id in self.entries

    def __len__(self) -> int:
        return len(self.entries)

    def ids(self, kind: str | None = None) -> list[str]:
        return [k for k, e in self.entries.items() if kind is None or e.kind == kind]

    def add(self, entry: ArchiveEntry, policy: Policy, rollout: Rollout) -> None:
        policy.save(self.root / f"{entry.policy_id}.pt")
        save_bank(self.root / f"{entry.policy_id}.npz", rollout)
        self.entries[entry.policy_id] = entry
        write_json_atomic(self._index, [asdict(e) for e in self.entries.values()])

    def remove_after(self, iteration: int) -> None:
        """Forget the entries that iterations after ``iteration`` made (an interrupted iteration being redone)."""
        stale = [k for k, e in self.entries.items() if e.kind != "seed" and e.iteration > iteration]
        for k in stale:
            del self.entries[k]
            self._banks.pop(k, None)
        if stale:
            write_json_atomic(self._index, [asdict(e) for e in self.entries.values()])

    def bank(self, policy_id: str) -> dict[str, np.ndarray]:
        if policy_id not in self._banks:
            with np.load(self.root / f"{policy_id}.npz") as data:
                self._banks[policy_id] = {k: data[k] for k in data.files}
            # Queries, R_H and D read single episodes of it over and over; convert once. A bank recorded before
            # later columns joined the feature table (dapper's own, a plugin's) reads them as unmeasured.
            recorded = self._banks[policy_id]["features"].astype(np.float64)
            missing = np.full((*recorded.shape[:-1], N_FEATURES - recorded.shape[-1]), np.nan)
            self._banks[policy_id]["features64"] = np.concatenate([recorded, missing], axis=-1)
        return self._banks[policy_id]

    def features(self, policy_id: str) -> np.ndarray:
        """(episodes, T, N_FEATURES) per-step features of the entry's bank; float64 with NaN where unmeasured."""
        return self.bank(policy_id)["features64"]

    def policy(self, policy_id: str) -> Policy:
        return Policy.load(self.root / f"{policy_id}.pt")

    def policy_features(self) -> np.ndarray:
        """f(pi) of every entry, (M, N_FEATURES), in index order."""
        return np.array([unnamed(e.features) for e in self.entries.values()])
