"""Reading finished run directories: their logs, how figures and run names call them, whether they kept their banks.

Light on purpose (no torch, no MuJoCo), so that `dapper report` over committed logs needs none of the training
stack. ``report`` and ``landscape`` read runs through it; ``sweep`` names run directories with its thresholds.
"""

from __future__ import annotations

import json
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

from trainer.annotators import THRESHOLDS
from trainer.loop.config import read_jsonl, variant

VARIANT_NAMES = {
    "alpha": "α={}",
    "beta": "β={}",
    "seed_design": "{} seeds",
    "seed_queries": "{} seed queries",
    "ties": "R_H without ties",
    "standardise_diversity": "R_D standardised",
    "init_spread": "start ±{}",
    "ppo_iterations": "J={}",
}
"""How a figure's legend names the hyper-parameters of a variant (``trainer.loop.config.VARIANT_FIELDS``)."""


def policy_kind(policy_id: str) -> str:
    """The kind of a policy by its id: "seed" for the loop's seed policies (``seed-NN``), "probe" for threshold
    probes (``probe-IIII-NN``), else "learned"."""
    if policy_id.startswith("seed-"):
        return "seed"
    return "probe" if policy_id.startswith("probe-") else "learned"


def threshold_label(value: float) -> str:
    """A threshold by its name (small, medium, large) where it has one, so that run names and legends agree."""
    names = {v: k for k, v in THRESHOLDS.items()}
    return names.get(value, f"{value:g}")


def named(name: str, changed: dict[str, object]) -> str:
    """``name``, followed by the hyper-parameters in ``changed`` as the legends write them."""
    parts = [VARIANT_NAMES[k].format(v) for k, v in changed.items()]
    return f"{name} ({', '.join(parts)})" if parts else name


@dataclass
class Run:
    """One run directory as its logs left it: what the report reads, without loading the run's models."""

    path: Path
    config: dict
    iterations: list[dict]
    summary: dict

    @property
    def label(self) -> str:
        """The method's name, with the hyper-parameters that differ from the defaults."""
        return named(self.config["method"], variant(self.config))

    @property
    def key(self) -> tuple[str, float]:
        """The group a run counts in: seeds of one label and threshold are averaged together."""
        return self.label, self.config["threshold"]

    @property
    def convergence_queries(self) -> float:
        """Queries before the first policy under the criterion; the queries made when none got there (the
        budget if the run used it all, fewer if it was stopped early)."""
        q = self.summary.get("convergence_queries")
        return float(q) if q is not None else float(self.iterations[-1]["queries"])

    @property
    def has_banks(self) -> bool:
        """Whether the run kept its trajectory banks (``policies/*.npz``), which refitting its R_H needs; runs
        kept as logs only (as in docs/results) have none."""
        return any((self.path / "policies").glob("*.npz"))


def by_key(runs: list[Run]) -> dict[tuple[str, float], list[Run]]:
    """Runs by method label and threshold (``Run.key``), sorted: one table row, or one curve, each."""
    groups: dict[tuple[str, float], list[Run]] = defaultdict(list)
    for run in runs:
        groups[run.key].append(run)
    return dict(sorted(groups.items()))


def load_runs(paths: list[Path]) -> list[Run]:
    """Every run directory under the given paths (a run directory holds config.json and iterations.jsonl)."""
    runs = []
    for root in paths:
        if not root.exists():
            raise ValueError(f"{root} does not exist")
        for config in sorted([root / "config.json", *root.glob("**/config.json")]):
            if not config.exists() or not (config.parent / "iterations.jsonl").exists():
                continue
            iterations = read_jsonl(config.parent / "iterations.jsonl")
            if not iterations:
                continue
            summary_path = config.parent / "summary.json"
            summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
            runs.append(Run(config.parent, json.loads(config.read_text()), iterations, summary))
    unique = {r.path.resolve(): r for r in runs}
    if not unique:
        raise ValueError(f"no runs with finished iterations under {', '.join(map(str, paths))}")
    kinds = {(r.config["task"], r.config["preset"]) for r in unique.values()}
    if len(kinds) > 1:
        found = ", ".join(f"{t}/{p}" for t, p in sorted(kinds))
        raise ValueError(f"runs of several tasks/presets ({found}): report one task and preset at a time")
    return list(unique.values())
