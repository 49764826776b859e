"""`dapper report DIR...`: the paper's figures and a markdown table from run directories.

Figures: ``ex1a.png`` (discrimination rate, queries to converge, minimum d_pref per method and threshold),
``ex1b.png`` (features of the learned policies per query number), ``ex3.png`` (DAPPER by its query-sampling
temperature alpha and exploration weight beta), ``threshold.png`` (queries to converge
against the threshold), ``calculation_time.png`` (seconds per iteration by phase, and to convergence),
``d_pref_curve.png`` (minimum d_pref against queries), ``reward_landscape.png`` (R_H as each run last fitted
it, with its policies and its peak; only when a run kept its trajectory banks, see ``write_report``) and
``results.md``. A run that did not converge counts with the queries it made (the paper clips at its 2,000-query
budget); the table marks such a mean "≥".
"""

from __future__ import annotations

import json
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.colors import to_hex
from matplotlib.figure import Figure

from trainer.features.tasks import FEATURE_INDEX, FEATURES
from trainer.loop.config import ExperimentConfig, variant
from trainer.loop.landscape import figure_reward_landscape
from trainer.loop.methods import METHODS
from trainer.loop.runs import VARIANT_NAMES, Run, by_key, load_runs, named, threshold_label

PHASES = ("policy_learning_s", "query_collection_s", "reward_update_s")
LINE_STYLES = ("-", "--", ":", "-.")


PALETTE = colormaps["tab20"].colors
"""Ten hues in pairs of a dark and a light shade: a method's runs take the dark one, its variants the light one."""


def colour(label: str) -> str:
    """One colour per method in every figure, a lighter shade of it for its variants (distinct for up to ten
    methods; the default cycle's ten colours shared a variant's colour with another method)."""
    method, _, suffix = label.partition(" ")
    if method not in METHODS:
        return "grey"
    return to_hex(PALETTE[(2 * list(METHODS).index(method) + bool(suffix)) % len(PALETTE)])


def _stats(values: list[float]) -> tuple[float, float]:
    a = np.array([v for v in values if v is not None], dtype=float)
    return (float(a.mean()), float(a.std())) if len(a) else (float("nan"), float("nan"))


def _discriminable(run: Run) -> float | None:
    return run.iterations[-1].get("discriminable_rate_cumulative")


def _min_d_pref(run: Run) -> float:
    return min(it["d_pref"] for it in run.iterations)


def _code_versions(group: list[Run]) -> str:
    """The code versions that made a group's runs, from their summaries ("-" for logs from before runs recorded
    it): a row that names two versions mixes runs that are samples of different code (docs/results/README.md)."""
    versions = dict.fromkeys(v for r in group for v in r.summary.get("code_versions", []))
    return ", ".join(versions) or "-"


def table(runs: list[Run]) -> str:
    lines = [
        "| method | threshold | runs | converged | queries to converge | discrimination rate | min d_pref "
        "| iterations | s / iteration | code |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (method, threshold), group in by_key(runs).items():
        conv = [r for r in group if r.summary.get("converged")]
        q_mean, q_std = _stats([r.convergence_queries for r in group])
        d_mean, d_std = _stats([_discriminable(r) for r in group])
        m_mean, m_std = _stats([_min_d_pref(r) for r in group])
        per_it = _stats([np.mean([sum(it[p] for p in PHASES) for it in r.iterations]) for r in group])[0]
        iters = _stats([len(r.iterations) for r in group])[0]
        censored = "≥ " if len(conv) < len(group) else ""
        lines.append(
            f"| {method} | {threshold_label(threshold)} | {len(group)} | {len(conv)}/{len(group)} "
            f"| {censored}{q_mean:.0f} ± {q_std:.0f} | {d_mean:.2f} ± {d_std:.2f} "
            f"| {m_mean:.3f} ± {m_std:.3f} | {iters:.1f} | {per_it:.0f} | {_code_versions(group)} |"
        )
    return "\n".join(lines) + "\n"


def _by_method(runs: list[Run]) -> dict[str, dict[float, list[Run]]]:
    out: dict[str, dict[float, list[Run]]] = defaultdict(dict)
    for (method, threshold), group in by_key(runs).items():
        out[method][threshold] = group
    return out


def _errorbar(ax, method: str, by_threshold: dict[float, list[Run]], value, color: str | None = None) -> None:
    """Mean and spread over seeds of ``value(run)`` against the threshold, for one method."""
    thresholds = sorted(by_threshold)
    stats = [_stats([value(r) for r in by_threshold[t]]) for t in thresholds]
    ax.errorbar(
        thresholds,
        [s[0] for s in stats],
        yerr=[s[1] for s in stats],
        marker="o",
        capsize=3,
        label=method,
        color=color or colour(method),
    )


def _threshold_axis(ax, runs: list[Run]) -> None:
    ticks = sorted({r.config["threshold"] for r in runs})
    ax.set_xticks(ticks, [threshold_label(t) for t in ticks])
    ax.set_xlabel("discriminability threshold (d_disc)")


def figure_ex1a(runs: list[Run], path: Path) -> None:
    fig = Figure(figsize=(6, 8))
    axes = fig.subplots(3, 1, sharex=True)
    panels = (
        ("discrimination rate", _discriminable),
        ("queries to converge", lambda r: r.convergence_queries),
        ("min d_pref", _min_d_pref),
    )
    for method, by_threshold in _by_method(runs).items():
        for ax, (label, value) in zip(axes, panels, strict=True):
            _errorbar(ax, method, by_threshold, value)
            ax.set_ylabel(label)
    axes[2].axhline(0.02, color="red", linestyle="--", linewidth=1)
    _threshold_axis(axes[2], runs)
    axes[0].legend(fontsize=8)
    fig.suptitle("Query efficiency (mean ± std over seeds)")
    fig.set_layout_engine("tight")
    fig.savefig(path, dpi=120)


def parameter_curves(runs: list[Run], field: str) -> dict[str, dict[float, list[Run]]]:
    """DAPPER's runs by the value of one hyper-parameter (named with whatever else they vary), then by
    threshold: the curves of the paper's ex3."""
    curves: dict[str, dict[float, list[Run]]] = defaultdict(lambda: defaultdict(list))
    for r in runs:
        if r.config["method"] != "dapper":
            continue
        value = getattr(ExperimentConfig.from_stored(r.config), field)
        others = {k: v for k, v in variant(r.config).items() if k != field}
        curves[named(VARIANT_NAMES[field].format(value), others)][r.config["threshold"]].append(r)
    return {name: dict(by_threshold) for name, by_threshold in sorted(curves.items())}


def figure_ex3(runs: list[Run], path: Path) -> None:
    """The paper's ex3: DAPPER's discrimination rate and minimum d_pref against the threshold, one curve per
    query-sampling temperature alpha (left) and per exploration weight beta (right)."""
    fig = Figure(figsize=(10, 6))
    axes = fig.subplots(2, 2, sharex=True, squeeze=False)
    for col, field in enumerate(("alpha", "beta")):
        for k, (name, by_threshold) in enumerate(parameter_curves(runs, field).items()):
            for ax, value in zip(axes[:, col], (_discriminable, _min_d_pref), strict=True):
                _errorbar(ax, name, by_threshold, value, color=f"C{k % 10}")
        axes[0, col].set_ylabel("discrimination rate")
        axes[1, col].set_ylabel("min d_pref")
        axes[1, col].axhline(0.02, color="red", linestyle="--", linewidth=1)
        axes[0, col].set_title(f"DAPPER by {'α (query sampling)' if field == 'alpha' else 'β (exploration)'}")
        axes[0, col].legend(fontsize=7)
        _threshold_axis(axes[1, col], runs)
    fig.set_layout_engine("tight")
    fig.savefig(path, dpi=120)


def figure_ex1b(runs: list[Run], path: Path) -> None:
    """Learned policies in the plane of the task's first two features, coloured by the queries behind them;
    grey crosses are the archive's seed policies."""
    methods = sorted({r.label for r in runs})
    fig = Figure(figsize=(4 * len(methods) + 1, 4), layout="constrained")
    axes = fig.subplots(1, len(methods), squeeze=False)
    for ax, method in zip(axes[0], methods, strict=True):
        group = [r for r in runs if r.label == method]
        task = ExperimentConfig.from_stored(group[0].config).task_spec
        a, b = task.feature_names[:2] if len(task.feature_names) > 1 else (task.feature_names[0],) * 2
        for r in group:
            index = r.path / "policies" / "index.json"
            seeds = (
                [e["features"] for e in json.loads(index.read_text()) if e["kind"] == "seed"] if index.exists() else []
            )
            ax.scatter([f[a] for f in seeds], [f[b] for f in seeds], marker="x", color="grey", s=18)
            its = r.iterations
            sc = ax.scatter(
                [it["features"][a] for it in its],
                [it["features"][b] for it in its],
                c=[it["queries_before"] for it in its],
                cmap="viridis",
                s=18,
                vmin=0,
                vmax=max(g.config["max_queries"] for g in group),
            )
        ax.axvline(task.targets[a], color="red", linestyle="--", linewidth=1)
        ax.axhline(task.targets[b], color="red", linestyle="--", linewidth=1)
        for name, setter in ((a, ax.set_xlim), (b, ax.set_ylim)):
            spec = FEATURES[FEATURE_INDEX[name]]
            setter(spec.low, spec.high)
        ax.set_xlabel(f"{a} [{FEATURES[FEATURE_INDEX[a]].unit}]")
        ax.set_ylabel(f"{b} [{FEATURES[FEATURE_INDEX[b]].unit}]")
        ax.set_title(method)
    fig.colorbar(sc, ax=axes[0].tolist(), label="queries")
    fig.savefig(path, dpi=120)


def figure_threshold(runs: list[Run], path: Path) -> None:
    fig = Figure(figsize=(6, 4))
    ax = fig.subplots()
    for method, by_threshold in _by_method(runs).items():
        _errorbar(ax, method, by_threshold, lambda r: r.convergence_queries)
    ax.set_xlabel("discriminability threshold (d_disc)")
    ax.set_ylabel("queries to converge (or made, if not converged)")
    ax.legend(fontsize=8)
    fig.set_layout_engine("tight")
    fig.savefig(path, dpi=120)


def seconds_to_converge(run: Run) -> float | None:
    """The phases' seconds summed over the iterations up to the first policy under the run's convergence
    criterion (None if none got there).
    Summed phase times, not the logged wall clock: a run paused (SIGSTOP) or stopped and resumed between
    iterations counts the pause in its wall clock, and the paper's figure stacks the phases too."""
    total, criterion = 0.0, run.config.get("convergence", 0.02)
    for it in run.iterations:
        total += sum(it[p] for p in PHASES)
        if it["d_pref"] < criterion:
            return total
    return None


def figure_calculation_time(runs: list[Run], path: Path) -> None:
    groups = by_key(runs)
    labels = [f"{m}\n{threshold_label(t)}" for m, t in groups]
    fig = Figure(figsize=(max(8, 1.6 * len(labels)), 4))
    left, right = fig.subplots(1, 2)
    bottom = np.zeros(len(groups))
    for phase in PHASES:
        mean = np.array([np.mean([np.mean([it[phase] for it in r.iterations]) for r in g]) for g in groups.values()])
        left.bar(labels, mean, bottom=bottom, label=phase.removesuffix("_s").replace("_", " "))
        bottom += mean
    left.set_ylabel("seconds per iteration")
    left.legend(fontsize=8)
    to_converge = [_stats([t for t in map(seconds_to_converge, g) if t is not None]) for g in groups.values()]
    right.bar(labels, [s[0] for s in to_converge], yerr=[s[1] for s in to_converge], capsize=3)
    right.set_ylabel("seconds to converge (converged runs)")
    if all(np.isnan(s[0]) for s in to_converge):
        right.text(0.5, 0.5, "no run converged", transform=right.transAxes, ha="center", va="center")
    fig.set_layout_engine("tight")
    fig.savefig(path, dpi=120)


def figure_d_pref_curve(runs: list[Run], path: Path) -> None:
    fig = Figure(figsize=(6, 4))
    ax = fig.subplots()
    thresholds = sorted({r.config["threshold"] for r in runs})
    labelled = set()
    for r in runs:
        key = f"{r.label}, {threshold_label(r.config['threshold'])}"
        ax.plot(
            [it["queries"] for it in r.iterations],
            [it["min_d_pref"] for it in r.iterations],
            color=colour(r.label),
            linestyle=LINE_STYLES[thresholds.index(r.config["threshold"]) % len(LINE_STYLES)],
            alpha=0.8,
            label=None if key in labelled else key,
        )
        labelled.add(key)
    ax.axhline(0.02, color="red", linestyle="--", linewidth=1)
    ax.set_yscale("log")
    ax.set_xlabel("queries")
    ax.set_ylabel("minimum d_pref so far")
    ax.legend(fontsize=8)
    fig.set_layout_engine("tight")
    fig.savefig(path, dpi=120)


@dataclass
class Report:
    """What `write_report` wrote, and each figure it left out with the reason, so that none goes missing silently."""

    written: list[Path]
    skipped: dict[Path, str]


def write_report(paths: list[Path], out: Path) -> Report:
    """The figures and the table of the runs under ``paths``, in ``out``. The landscape is drawn only when a run
    kept its trajectory banks: refitting R_H loads the training stack, which a report over logs alone never needs."""
    runs = load_runs(paths)
    out.mkdir(parents=True, exist_ok=True)
    figures = [
        ("ex1a.png", figure_ex1a),
        ("ex1b.png", figure_ex1b),
        ("ex3.png", figure_ex3),
        ("threshold.png", figure_threshold),
        ("calculation_time.png", figure_calculation_time),
        ("d_pref_curve.png", figure_d_pref_curve),
    ]
    skipped: dict[Path, str] = {}
    if any(r.has_banks for r in runs):
        figures.append(("reward_landscape.png", figure_reward_landscape))
    else:
        skipped[out / "reward_landscape.png"] = "no run kept its trajectory banks (policies/*.npz) to refit R_H from"
    written = []
    for name, draw in figures:
        draw(runs, out / name)
        written.append(out / name)
    (out / "results.md").write_text(table(runs))
    written.append(out / "results.md")
    return Report(written, skipped)
