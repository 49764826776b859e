"""`dapper campaign report`: the paper's figures per report folder (``trainer.loop.report``) and one table of the
paper's quantities over the whole campaign, from the runs' logs alone.

Runs are grouped by their entries' ``report`` name, and a group of several tasks is drawn once per task (a
figure compares methods on one task). Only runs of one code version are reported: this code's by default, so
that a table never averages seeds made by two versions.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass
from itertools import combinations_with_replacement
from pathlib import Path

import numpy as np

from trainer.campaign.spec import Campaign
from trainer.campaign.state import finished, left_out, read_json
from trainer.loop.config import read_jsonl
from trainer.loop.report import write_report
from trainer.loop.runs import Run, by_key, load_runs, policy_kind, threshold_label

KINDS = ("seed", "learned", "probe")
"""The kinds of policy a query pairs (``trainer.loop.runs.policy_kind``), in the order the table lists them."""
PAIRS = (*combinations_with_replacement(KINDS[:2], 2), ("probe", "any"))
"""The table's columns: pairs of seed and learned policies, and every pair with a threshold probe."""
PAIRS_HEADER = (
    "\n## Decided labels by pair\n\nDecided of asked queries, summed over a group's runs, by the kinds of their two "
    "policies (the loop's seed policies, learned ones, or the threshold probes of `dapper-probes`), and the largest "
    "d_pref difference of a learned pair: a learned pair's decided label is what tells R_H about the region near "
    "f*.\n\n"
    "| report | task | method | threshold | runs | seed–seed | seed–learned | learned–learned | with a probe "
    "| largest learned Δd_pref |\n|---|---|---|---|---|---|---|---|---|---|\n"
)
HEADER = (
    "| report | task | method | threshold | runs | converged | queries to converge | discrimination rate "
    "| min d_pref | label accuracy |\n|---|---|---|---|---|---|---|---|---|---|\n"
)


@dataclass
class CampaignReport:
    written: list[Path]
    skipped: dict[str, str]
    """Runs left out, and why (no finished iteration yet, another code version), and figures left out (the
    landscape, without trajectory banks)."""


def write_campaign_report(campaign: Campaign, code: str | None, out: Path | None = None) -> CampaignReport:
    """Figures in ``out/<report>[_<task>]/`` and ``out/results.md`` (default ``out``: the campaign's
    ``report/``), of the runs of code version ``code`` (None: of any version)."""
    out = out or campaign.out / "report"
    plans = {p.name: p for p in campaign.plans}
    groups: dict[str, dict[tuple[str, str], list[Path]]] = defaultdict(lambda: defaultdict(list))
    skipped: dict[str, str] = {}
    for entry in campaign.entries:
        for name in entry.runs:
            folder, cfg = campaign.folder(plans[name]), plans[name].cfg
            why = left_out(folder, code)
            if why:
                skipped[name] = why
            elif folder not in groups[entry.report][cfg.task, cfg.preset]:
                groups[entry.report][cfg.task, cfg.preset].append(folder)
    if not groups:
        raise ValueError(f"{campaign.path}: no run in {campaign.out} to report ({len(skipped)} left out)")
    written, sections, pair_sections, figures_skipped = [], [], [], {}
    for report, by_task in groups.items():
        for (task, preset), folders in sorted(by_task.items()):
            name = report if len(by_task) == 1 else f"{report}_{task}" + (f"_{preset}" if preset != "fast" else "")
            drawn = write_report(folders, out / name)
            written += drawn.written
            figures_skipped |= {str(path): why for path, why in drawn.skipped.items()}
            runs = load_runs(folders)
            sections.append(_rows(name, task, runs))
            pair_sections.append(_pair_rows(name, task, runs))
    out.mkdir(parents=True, exist_ok=True)
    reported = [p for p in plans.values() if p.name not in skipped]
    done = sum(finished(read_json(campaign.folder(p) / "summary.json") or {}, p.cfg) for p in reported)
    counted = f"{len(reported)} of {len(plans)} runs ({done} finished)"
    intro = f"# {campaign.path.name}\n\n{counted}, code version {code or 'any'}; mean ± std over seeds.\n\n"
    tables = HEADER + "".join(sections) + PAIRS_HEADER + "".join(pair_sections)
    (out / "results.md").write_text(intro + tables + _notes(skipped))
    return CampaignReport([*written, out / "results.md"], skipped | figures_skipped)


def _groups(report: str, task: str, runs: list[Run]) -> Iterator[tuple[str, list[Run]]]:
    """Each row's group of runs (one method label and threshold) with the row's first cells."""
    for (label, threshold), group in by_key(runs).items():
        yield f"| {report} | {task} | {label} | {threshold_label(threshold)} | {len(group)} ", group


def _rows(report: str, task: str, runs: list[Run]) -> str:
    lines = []
    for first, group in _groups(report, task, runs):
        converged = sum(bool(r.summary.get("converged")) for r in group)
        censored = "≥ " if converged < len(group) else ""
        rate = [r.iterations[-1].get("discriminable_rate_cumulative") for r in group]
        lines.append(
            f"{first}| {converged}/{len(group)} | {censored}{_mean_std([r.convergence_queries for r in group], '.0f')} "
            f"| {_mean_std(rate, '.2f')} | {_mean_std([min(it['d_pref'] for it in r.iterations) for r in group])} "
            f"| {_mean_std([label_accuracy(r.path) for r in group], '.2f')} |"
        )
    return "".join(line + "\n" for line in lines)


def _pair_rows(report: str, task: str, runs: list[Run]) -> str:
    lines = []
    for first, group in _groups(report, task, runs):
        labels = {pair: [] for pair in PAIRS}
        for run in group:
            for pair, queries in pair_labels(run.path).items():
                labels[pair] += queries
        cells = " | ".join(f"{sum(d for d, _ in queries)}/{len(queries)}" for queries in labels.values())
        gaps = [gap for _, gap in labels["learned", "learned"]]
        largest = f"{max(gaps):.3f}" if gaps else "–"
        lines.append(f"{first}| {cells} | {largest} |")
    return "".join(line + "\n" for line in lines)


def pair_labels(folder: Path) -> dict[tuple[str, str], list[tuple[bool, float]]]:
    """Each query's (decided, |d_pref_x - d_pref_i|), by the kinds of its two policies (``PAIRS``)."""
    out: dict[tuple[str, str], list[tuple[bool, float]]] = {pair: [] for pair in PAIRS}
    for q in read_jsonl(folder / "queries.jsonl"):
        kinds = tuple(sorted((policy_kind(q["policy_x"]), policy_kind(q["policy_i"])), key=KINDS.index))
        out[("probe", "any") if "probe" in kinds else kinds].append((q["y"] != 0.5, abs(q["d_pref_x"] - q["d_pref_i"])))
    return out


def label_accuracy(folder: Path) -> float | None:
    """The share of decided labels that prefer the trajectory with the smaller d_pref (Table GPT's label
    accuracy; 1 for the simulated annotator by construction); None without decided labels."""
    decided = [q for q in read_jsonl(folder / "queries.jsonl") if q["y"] != 0.5]
    if not decided:
        return None
    return float(np.mean([(q["y"] == 1.0) == (q["d_pref_x"] < q["d_pref_i"]) for q in decided]))


def _mean_std(values: list[float | None], fmt: str = ".3f") -> str:
    a = np.array([v for v in values if v is not None], dtype=float)
    return f"{a.mean():{fmt}} ± {a.std():{fmt}}" if len(a) else "–"


def _notes(skipped: dict[str, str]) -> str:
    if not skipped:
        return ""
    return "\nLeft out:\n\n" + "".join(f"- {name}: {why}\n" for name, why in sorted(skipped.items()))
