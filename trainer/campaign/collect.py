"""`dapper campaign collect FILE`: a campaign's logs without its models, in a folder one can commit.

A run's folder also holds its policies, trajectory banks, learner checkpoints and TensorBoard events, hundreds of
megabytes a run; the report reads the logs alone. Collected into the campaign file's ``runs/`` (the repository's
``docs/results/runs``), `dapper campaign report FILE --out docs/results/runs` redraws every figure and table from
the repository. Unfinished runs are collected too (the report marks their figures as lower bounds), so a
campaign that takes many sittings can be committed as it goes.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, field
from pathlib import Path

from trainer.campaign.spec import Campaign
from trainer.campaign.state import STAMP, left_out

LOGS = ("config.json", "iterations.jsonl", "queries.jsonl", "summary.json", STAMP)
"""What the report reads of a run: its configuration, iterations, queries and labels, summary and code version."""


@dataclass
class Collected:
    to: Path
    copied: list[str] = field(default_factory=list)
    skipped: dict[str, str] = field(default_factory=dict)


def collect_logs(campaign: Campaign, to: Path, code: str | None) -> Collected:
    """Copy the logs of every run with a finished iteration (of code version ``code``; None: any) to
    ``to/<run name>/``, replacing what an earlier collect copied there."""
    if to.resolve() == campaign.out.resolve():
        raise ValueError(f"--to {to} is the campaign's own folder; collect copies its logs elsewhere")
    out = Collected(to)
    for plan in campaign.plans:
        source = campaign.folder(plan)
        why = left_out(source, code)
        if why:
            out.skipped[plan.name] = why
            continue
        target = to / plan.name
        target.mkdir(parents=True, exist_ok=True)
        for name in LOGS:
            if (source / name).exists():
                shutil.copy2(source / name, target / name)
        out.copied.append(plan.name)
    return out
