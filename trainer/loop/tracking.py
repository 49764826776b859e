"""Run tracking: each policy's learning curves and the loop's metrics per iteration, as TensorBoard event files
in the run's ``tb/`` folder, so that ``tensorboard --logdir runs/`` shows every run of a sweep side by side.

Tags: ``loop/<metric>`` at step = iteration (d_pref, decided share, fit statistics, timings: every number of the
iteration's ``iterations.jsonl`` line), and ``policy.<metric>/it-0007`` (iteration 7's policy) at step = the
learner's iteration j, one curve per policy in each metric's group (return, task reward, constraint costs,
Lagrange multipliers, losses, entropy and KL where the learner reports them). A resumed run appends a new event
file; the steps of an iteration that was interrupted are written again, and TensorBoard shows the later values.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Protocol

LOGGERS = ("tensorboard", "none")


class RunLogger(Protocol):
    def policy_step(self, iteration: int, step: int, stats: dict) -> None: ...

    def iteration(self, line: dict) -> None: ...

    def close(self) -> None: ...


class NoLogger:
    """``--logger none``: the logs in the run directory only."""

    def policy_step(self, iteration: int, step: int, stats: dict) -> None:
        pass

    def iteration(self, line: dict) -> None:
        pass

    def close(self) -> None:
        pass


class TensorBoardLogger:
    """Event files in ``out/tb`` (written by torch's ``SummaryWriter``, read by TensorBoard)."""

    def __init__(self, out: Path) -> None:
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(log_dir=str(out / "tb"), flush_secs=10)

    def policy_step(self, iteration: int, step: int, stats: dict) -> None:
        for tag, value in scalars(stats):
            self.writer.add_scalar(f"policy.{tag}/it-{iteration:04d}", value, step)

    def iteration(self, line: dict) -> None:
        for tag, value in scalars(line):
            self.writer.add_scalar(f"loop/{tag}", value, line["iteration"])
        self.writer.flush()

    def close(self) -> None:
        self.writer.close()


def scalars(record: dict, prefix: str = "") -> Iterator[tuple[str, float]]:
    """Every finite number of a (nested) record as (dotted name, value); booleans as 0/1, the rest skipped."""
    for key, value in record.items():
        name = f"{prefix}{key}"
        if key == "iteration":
            continue
        if isinstance(value, dict):
            yield from scalars(value, f"{name}.")
        elif isinstance(value, bool | int | float) and math.isfinite(value):
            yield name, float(value)


def make_logger(kind: str, out: Path) -> RunLogger:
    return TensorBoardLogger(out) if kind == "tensorboard" else NoLogger()
