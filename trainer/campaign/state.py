"""What a run folder of a campaign holds, read from its files alone: done, running, unfinished, missing, or left
alone because another code version (or no campaign, or another configuration) made it.

Besides the run's own logs a campaign keeps two files in each folder: ``campaign.json`` (the code version that
made the run, the physics threads of its last start, how often it was started) and ``heartbeat.json`` (who runs it
now: owner, host, pid, time), which the running process rewrites as it goes and removes when it stops. A
heartbeat older than ``STALE_S``, or one whose process is gone from this host, is a process that died without
removing it (a `campaign run` stopped with Ctrl-C or kill leaves its run's heartbeat behind, and waiting five
minutes before that run can be resumed here helps no one).
"""

from __future__ import annotations

import json
import os
import socket
import time
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path

from trainer.campaign.spec import RunPlan
from trainer.loop.config import ExperimentConfig, read_jsonl

STAMP = "campaign.json"
HEARTBEAT = "heartbeat.json"
STALE_S = 300.0
"""Seconds after which a heartbeat no longer means running: a run reports on every policy-learning step, and no
phase of a fast-preset iteration is silent for more than a minute."""


class State(StrEnum):
    DONE = "done"
    RUNNING = "running"
    UNFINISHED = "unfinished"
    MISSING = "missing"
    FOREIGN = "left alone"


@dataclass(frozen=True)
class RunState:
    plan: RunPlan
    folder: Path
    state: State
    queries: int
    """Labels the run has so far (its last finished iteration's count)."""
    cpu_s: float | None
    """CPU seconds it has used: its wall time times the threads of its last start; None before its first
    iteration."""
    why: str = ""
    """Why a run is left alone."""

    @property
    def left(self) -> bool:
        return self.state in (State.UNFINISHED, State.MISSING)


def read_json(path: Path) -> dict | None:
    """A JSON file's object; None if there is none (or it is cut short: it is written by replace, so only a copy
    from elsewhere can be)."""
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def left_out(folder: Path, code: str | None) -> str:
    """Why a run folder's logs are not reported (or collected): none yet, or another code version's ("" if they
    are; ``code`` None takes every version)."""
    if not read_jsonl(folder / "iterations.jsonl"):
        return "no finished iteration"
    made_by = (read_json(folder / STAMP) or {}).get("code")
    if code is not None and made_by != code:
        return f"made by code version {made_by}, this is {code}"
    return ""


def finished(summary: dict, cfg: ExperimentConfig) -> bool:
    """Whether the run has nothing left to do: its queries are in, or it converged and stops there."""
    if summary.get("queries", 0) >= cfg.max_queries:
        return True
    return cfg.stop_at_convergence and bool(summary.get("converged"))


def heartbeat_fresh(beat: dict | None, now: float | None = None) -> bool:
    if beat is None or (now if now is not None else time.time()) - beat.get("time", 0.0) >= STALE_S:
        return False
    return beat.get("host") != socket.gethostname() or _alive(beat.get("pid"))


def _alive(pid: object) -> bool:
    """Whether this host has a process with that pid (one this user may not signal counts: it may be the run's)."""
    if not isinstance(pid, int) or pid <= 0:
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process has it
        pass
    return True


def read_state(plan: RunPlan, folder: Path, code: str, now: float | None = None) -> RunState:
    """The state of ``plan``'s run in ``folder``, for the campaign of code version ``code``."""
    stamp = read_json(folder / STAMP)
    summary = read_json(folder / "summary.json") or {}
    queries = int(summary.get("queries", 0))
    cpu_s = summary["wall_s"] * stamp.get("threads", 1) if stamp and "wall_s" in summary else None

    def state(kind: State, why: str = "") -> RunState:
        return RunState(plan, folder, kind, queries, cpu_s, why)

    config = read_json(folder / "config.json")
    if stamp is None:
        if config is None:
            return state(State.MISSING)
        return state(State.FOREIGN, f"no {STAMP}: made outside a campaign")
    if stamp.get("code") != code:
        return state(State.FOREIGN, f"made by code version {stamp.get('code')}, this is {code}")
    if config is not None:
        theirs = ExperimentConfig.from_stored(config).to_dict()
        mine = plan.cfg.to_dict()
        diff = [k for k in mine if k not in ExperimentConfig.RESUMABLE and theirs.get(k) != mine[k]]
        if diff:
            return state(State.FOREIGN, f"holds another configuration ({diff[0]} {theirs.get(diff[0])!r} there)")
    if finished(summary, plan.cfg):
        return state(State.DONE)
    if heartbeat_fresh(read_json(folder / HEARTBEAT), now):
        return state(State.RUNNING)
    return state(State.UNFINISHED if config is not None else State.MISSING)
