"""What the campaign tests share: tiny runs' defaults and a run's logs without what differs between two runs."""

from __future__ import annotations

from pathlib import Path

from trainer.loop.config import read_jsonl

TIMINGS = ("policy_learning_s", "query_collection_s", "reward_update_s", "wall_s")
TINY = """
[defaults]
preset = "tiny"
method = "baseline"
queries_per_iteration = 5
max_queries = 10
nthread = 1
logger = "none"
"""


def logs(folder: Path) -> tuple[list[dict], list[dict]]:
    """A run's iterations (without their timings, which no two runs share) and queries."""
    iterations = [{k: v for k, v in it.items() if k not in TIMINGS} for it in read_jsonl(folder / "iterations.jsonl")]
    return iterations, read_jsonl(folder / "queries.jsonl")
