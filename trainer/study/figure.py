"""The study's figure, after the paper's Fig. ex4 (c): the decided share and the wrong share against d_disc."""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from trainer.study.analysis import StudyFit, binned
from trainer.study.records import StudyPair

BINS = 8


def study_figure(
    pairs: Sequence[StudyPair], pooled: StudyFit, per_annotator: dict[str, StudyFit], title: str, path: Path
) -> Path:
    """Left: the decided share per d_disc bin (mean over annotators, bars their spread when there are several)
    with the fitted curve, its 95 % band and the threshold (grey: its interval); right: the share of decided
    answers per bin that were wrong (none where a bin has no decided answer)."""
    d_max = max(p.d_disc for p in pairs)
    edges = np.linspace(0.0, d_max, BINS + 1)
    centres = 0.5 * (edges[:-1] + edges[1:])
    names = list(per_annotator) or [None]  # no annotator's own fit: the bins of every answer together
    shares = np.stack([binned(pairs, edges, name)["decided_share"] for name in names])
    wrong = np.stack([binned(pairs, edges, name)["wrong_share"] for name in names])
    several = len(per_annotator) > 1
    fig = Figure(figsize=(10, 4), layout="constrained")
    ax_decided, ax_wrong = fig.subplots(1, 2)
    grid = np.linspace(0.0, d_max, 200)
    band = pooled.band(grid)
    if band is not None:
        ax_decided.fill_between(grid, *band, color="tab:blue", alpha=0.2, label="95 % band (bootstrap)")
    if several:
        for fit in per_annotator.values():
            ax_decided.plot(grid, fit.curve(grid), color="0.6", lw=0.8)
    ax_decided.plot(grid, pooled.curve(grid), color="tab:blue", label="logistic fit")
    with warnings.catch_warnings():  # a bin without decided answers has no wrong share: NaN, no bar
        warnings.simplefilter("ignore", RuntimeWarning)
        spread = np.nanstd(shares, axis=0) if several else None
        ax_decided.errorbar(centres, np.nanmean(shares, axis=0), yerr=spread, fmt="o", color="k", label="answers")
        wrong_spread = np.nanstd(wrong, axis=0) if several else None
        ax_wrong.errorbar(centres, np.nanmean(wrong, axis=0), yerr=wrong_spread, fmt="s", color="tab:red")
    t = pooled.curve.threshold
    for ax in (ax_decided, ax_wrong):
        ax.axvline(t, color="k", ls="--", lw=1)
        if pooled.interval is not None:
            ax.axvspan(*pooled.interval, color="0.85", zorder=0)
        ax.set_xlabel("d_disc = |d_pref(x) - d_pref(i)|")
        ax.set_xlim(0.0, d_max)
        ax.set_ylim(0.0, 1.05)
    ax_decided.set_ylabel("P(decided)")
    ax_decided.set_title(f"decided share; threshold t = {t:.3f}")
    ax_decided.legend(loc="upper left", fontsize=8)
    ax_wrong.set_ylabel("wrong share of decided answers")
    shown = "n/a" if pooled.wrong_share is None else f"{pooled.wrong_share:.3f}"
    ax_wrong.set_title(f"wrong answers; above t: {shown}")
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    return path
