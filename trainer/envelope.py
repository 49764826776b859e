"""`dapper bench envelope`: what the gait controller reaches, feature by feature, while walking.

For each feature of the paper's table, a sweep of commanded values with every other command at the nominal gait;
each value is held for one episode by each of E robots (the same start states as training), and the row reports
the achieved feature (mean and spread over episodes), the other features, the share of episodes within every
constraint budget without a fall, and the fall rate. This is the space a policy's command can reach: a value the
controller cannot walk within the budgets is a value no policy of the ``fast`` preset reaches either.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from trainer.features.tasks import FEATURE_INDEX, FEATURE_NAMES, FEATURES
from trainer.rl.config import get_preset
from trainer.rl.evaluate import generate_trajectories
from trainer.rl.policy import Policy
from trainer.sim.gait import N_GAIT_ACTIONS, GaitControllerConfig

SWEEPS: dict[str, tuple[float, ...]] = {
    "body_height": (25.0, 30.0, 35.0, 40.0, 45.0, 50.0, 55.0, 60.0, 65.0),
    "body_incline": (-10.0, -7.5, -5.0, -2.5, 0.0, 2.5, 5.0, 7.5, 10.0),
    "gait_cycle_fl": (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8),
    "phase_fl_fr": (0.0, 12.5, 25.0, 37.5, 50.0, 62.5, 75.0, 87.5, 100.0),
    "phase_fl_rl": (0.0, 12.5, 25.0, 37.5, 50.0, 62.5, 75.0, 87.5, 100.0),
    "phase_fl_rr": (0.0, 12.5, 25.0, 37.5, 50.0, 62.5, 75.0, 87.5, 100.0),
}
"""Commanded values in table units, spanning each feature's [min, max]: the paper's table (dapper's own features
are commanded by the swing height and speed, which the constraints fix)."""
SWEPT = tuple(FEATURES[FEATURE_INDEX[name]] for name in SWEEPS)
REACHED = 0.9
"""Constraint satisfaction at which a commanded value counts as reachable while walking within the constraints."""


def _inverse_piecewise(value: float, lo_mid_hi: tuple[float, float, float]) -> float:
    lo, mid, hi = lo_mid_hi
    return (value - mid) / (mid - lo) if value < mid else (value - mid) / (hi - mid)


def command_action(feature: str, value: float) -> np.ndarray:
    """The gait action that commands ``value`` (table units) of ``feature``, every other command nominal (the
    controller's default command ranges)."""
    cfg = GaitControllerConfig
    action = np.zeros(N_GAIT_ACTIONS)
    if feature == "body_height":
        action[0] = _inverse_piecewise(value / 100.0, cfg.height_range)
    elif feature == "body_incline":
        action[1] = value / cfg.incline_range_deg
    elif feature == "gait_cycle_fl":
        action[2] = _inverse_piecewise(value, cfg.cycle_range)
    else:
        k = FEATURE_INDEX[feature] - FEATURE_INDEX["phase_fl_fr"]
        # offsets = (nominal + 0.5 a) mod 1, so a in [-1, 1) covers every offset once
        action[3 + k] = 2.0 * ((value / 100.0 - cfg.neutral_offsets[k] + 0.5) % 1.0 - 0.5)
    return np.clip(action, -1.0, 1.0)


def envelope(preset: str = "fast", episodes: int = 64, seed: int = 1) -> list[dict]:
    """One row per (feature, commanded value), all rows rolled out in one batch of environments."""
    cfg = get_preset(preset)
    rows = [(f, v) for f, values in SWEEPS.items() for v in values]
    actions = np.repeat(np.stack([command_action(f, v) for f, v in rows]), episodes, axis=0)
    roll = generate_trajectories(Policy.constant(actions, {"kind": "envelope"}), cfg, len(actions), seed)
    features = roll.episode_features.reshape(len(rows), episodes, len(FEATURES))
    within = roll.within_budgets(cfg.cost_limit).reshape(len(rows), episodes)
    fell = roll.fell.reshape(len(rows), episodes)
    out = []
    for r, (feature, value) in enumerate(rows):
        achieved = features[r, :, FEATURE_INDEX[feature]]
        means = np.round(np.nanmean(features[r], axis=0), 3).tolist()
        out.append(
            {
                "feature": feature,
                "commanded": value,
                "action": round(float(actions[r * episodes, :6][np.abs(actions[r * episodes, :6]).argmax()]), 4),
                "achieved_mean": round(float(np.nanmean(achieved)), 3),
                "achieved_std": round(float(np.nanstd(achieved)), 3),
                "features": dict(zip(FEATURE_NAMES, means, strict=True)),
                "constraint_satisfaction": round(float(within[r].mean()), 3),
                "fall_rate": round(float(fell[r].mean()), 3),
            }
        )
    return out


def reachable_ranges(rows: list[dict]) -> dict[str, dict]:
    """Per feature: the table's range and the span of achieved means over rows within the budgets (>= REACHED)."""
    spans = {}
    for spec in SWEPT:
        ok = [r["achieved_mean"] for r in rows if r["feature"] == spec.name and r["constraint_satisfaction"] >= REACHED]
        spans[spec.name] = {
            "table": [spec.low, spec.high],
            "reached_within_budgets": [min(ok), max(ok)] if ok else None,
        }
    return spans


def envelope_markdown(rows: list[dict], spans: dict[str, dict]) -> str:
    lines = [
        "# Controller envelope",
        "",
        "Written by `dapper bench envelope`: each commanded value held by the gait controller for one episode per "
        "robot, every other command nominal. Reachable = achieved mean of rows with constraint satisfaction "
        f">= {REACHED}.",
        "",
        "| feature | table range | reached within the budgets |",
        "|---|---|---|",
    ]
    for spec in SWEPT:
        span = spans[spec.name]["reached_within_budgets"]
        text = "nothing" if span is None else f"{span[0]:g} to {span[1]:g}"
        lines.append(f"| {spec.name} | {spec.low:g} to {spec.high:g} {spec.unit} | {text} {spec.unit} |")
    lines += [
        "",
        "| feature | commanded | action | achieved (mean +- std) | satisfaction | falls | other features |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        others = ", ".join(f"{k} {v}" for k, v in r["features"].items() if k != r["feature"])
        lines.append(
            f"| {r['feature']} | {r['commanded']:g} | {r['action']:+.3f} | {r['achieved_mean']:g} +- "
            f"{r['achieved_std']:g} | {r['constraint_satisfaction']:.2f} | {r['fall_rate']:.2f} | {others} |"
        )
    return "\n".join(lines) + "\n"


def envelope_figure(rows: list[dict], path: Path) -> Path:
    """Achieved against commanded value per feature, coloured by constraint satisfaction."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13, 7.5), layout="constrained")
    axes = fig.subplots(2, 3).ravel()
    for ax, spec in zip(axes, SWEPT, strict=True):
        sel = [r for r in rows if r["feature"] == spec.name]
        x = np.array([r["commanded"] for r in sel])
        y = np.array([r["achieved_mean"] for r in sel])
        err = np.array([r["achieved_std"] for r in sel])
        sat = np.array([r["constraint_satisfaction"] for r in sel])
        ref = np.linspace(spec.low, spec.high, 101)
        folded = spec.unit == "%" and spec.target == 0.0  # reported as the distance to 0 %: folded at 50 %
        ref_y = np.minimum(ref, 100.0 - ref) if folded else ref
        ax.plot(ref, ref_y, color="0.7", lw=1, ls="--", label="achieved = commanded")
        ax.errorbar(x, y, yerr=err, fmt="none", ecolor="0.4", lw=1)
        points = ax.scatter(x, y, c=sat, cmap="RdYlGn", vmin=0, vmax=1, s=45, edgecolors="k", zorder=3)
        ax.axhspan(spec.low, spec.high, color="tab:blue", alpha=0.05)
        ax.set_title(f"{spec.name} [{spec.unit}]")
        ax.set_xlabel("commanded")
        ax.set_ylabel("achieved (mean, std over episodes)")
    axes[0].legend(loc="upper left", fontsize=8)
    fig.colorbar(points, ax=axes.tolist(), label="constraint satisfaction", shrink=0.8)
    fig.savefig(path, dpi=110)
    return path


def bench_envelope(preset: str, out_dir: Path, episodes: int = 64, seed: int = 1) -> dict:
    """Run the sweep and write envelope.json, envelope.md and envelope.png to ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = envelope(preset, episodes, seed)
    spans = reachable_ranges(rows)
    payload = {"preset": preset, "episodes": episodes, "seed": seed, "reachable": spans, "rows": rows}
    (out_dir / "envelope.json").write_text(json.dumps(payload, indent=2) + "\n")
    (out_dir / "envelope.md").write_text(envelope_markdown(rows, spans))
    figure = envelope_figure(rows, out_dir / "envelope.png")
    return {"reachable": spans, "files": [str(out_dir / n) for n in ("envelope.json", "envelope.md")] + [str(figure)]}
