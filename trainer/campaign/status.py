"""`dapper campaign status`: per entry its runs done, running and left, and the CPU hours left, from the folders."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trainer.campaign.spec import Campaign, RunPlan
from trainer.campaign.state import RunState, State, read_state

DEFAULT_CPU_S_PER_QUERY = {"tiny": 1.0, "fast": 40.0}
"""CPU seconds per label until a run of the campaign has finished: fast, 116-250 s per iteration of 10 labels on
2 cores (docs/results/README.md, the sweep at these defaults); tiny, the tests' runs, about 1 s per label on one
core. Other presets have none: their hours stay unknown until one of their runs has finished."""


@dataclass(frozen=True)
class Rate:
    cpu_s_per_query: float | None
    source: str
    """"measured" (the entry's finished runs), "campaign" (the campaign's, same preset) or "default"."""


def read_states(campaign: Campaign, plans: list[RunPlan], code: str) -> dict[str, RunState]:
    return {p.name: read_state(p, campaign.folder(p), code) for p in plans}


def rate(states: list[RunState], everything: list[RunState], preset: str) -> Rate:
    """CPU seconds per label of the finished runs of ``preset`` among ``states`` (an entry's), else among
    ``everything``, else ``DEFAULT_CPU_S_PER_QUERY``."""
    for pool, source in ((states, "measured"), (everything, "campaign")):
        done = [
            s.cpu_s / s.queries
            for s in pool
            if s.state == State.DONE and s.plan.cfg.preset == preset and s.cpu_s and s.queries
        ]
        if done:
            return Rate(float(np.mean(done)), source)
    return Rate(DEFAULT_CPU_S_PER_QUERY.get(preset), "default")


def hours_left(state: RunState, per_query: Rate) -> float | None:
    """CPU hours for the labels a run still lacks to its ``max_queries``: an upper bound, since a run that
    converges stops earlier."""
    if state.state in (State.DONE, State.FOREIGN):
        return 0.0
    if per_query.cpu_s_per_query is None:
        return None
    return max(0, state.plan.cfg.max_queries - state.queries) * per_query.cpu_s_per_query / 3600


def status_table(campaign: Campaign, states: dict[str, RunState]) -> str:
    """Per entry: runs, done, running, left (of which started), left alone, CPU hours left; then the total over
    distinct runs and what each left-alone run is. A * marks hours from ``DEFAULT_CPU_S_PER_QUERY``."""
    everything = list(states.values())
    rows, distinct, defaulted = [], {}, False
    for entry in campaign.entries:
        mine = [states[n] for n in entry.runs if n in states]
        if not mine:
            continue
        hours, starred = [], False
        for s in mine:
            per_query = rate(mine, everything, s.plan.cfg.preset)
            hours.append(distinct.setdefault(s.plan.name, hours_left(s, per_query)))
            starred |= per_query.source == "default" and bool(hours[-1])
        defaulted |= starred
        rows.append([entry.name, *_counts(mine), _hours(hours, starred)])
    rows.append(["all (distinct runs)", *_counts(everything), _hours(list(distinct.values()), defaulted)])
    header = ["entry", "runs", "done", "running", "left (started)", "left alone", "CPU h left"]
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in [header, *rows]]
    lines.append(
        "CPU h left: the labels each unfinished run lacks to its max_queries (an upper bound: a converged run stops "
        "earlier) times the CPU seconds per label of the entry's finished runs (else the campaign's)"
        + (f"; *: none finished yet, the stated default ({_per_label()})" if defaulted else "")
    )
    lines += [f"left alone: {s.plan.name}: {s.why}" for s in everything if s.state == State.FOREIGN]
    return "\n".join(lines) + "\n"


def _counts(states: list[RunState]) -> list[object]:
    by = {kind: sum(s.state == kind for s in states) for kind in State}
    left = by[State.UNFINISHED] + by[State.MISSING]
    return [len(states), by[State.DONE], by[State.RUNNING], f"{left} ({by[State.UNFINISHED]})", by[State.FOREIGN]]


def _per_label() -> str:
    return ", ".join(f"{preset} {s:g} s" for preset, s in DEFAULT_CPU_S_PER_QUERY.items()) + " per label"


def _hours(hours: list[float | None], from_default: bool) -> str:
    if any(h is None for h in hours):
        return "unknown"
    total = sum(hours)
    return (f"{total:.1f}" if total >= 0.1 or not total else f"{total:.2g}") + ("*" if from_default else "")
