"""A campaign file (TOML) as the runs it names: entries of ``ExperimentConfig`` fields, lists expanded.

```toml
out = "runs/campaign"              # where the runs go (relative to the working directory; --out overrides)
[defaults]                         # every entry's settings unless it sets them
preset = "fast"
seeds = [0, 1, 2, 3, 4]
[[entry]]
name = "ex1"                       # what --only and the status table call it
report = "ex1"                     # the report folder its runs are drawn in (default: its name)
methods = ["dapper", "baseline"]   # a field's name with an s: one run per value (product over such lists)
thresholds = ["small", "medium", "large"]
```

A run's folder is ``<out>/<task>[_<annotator>][_<preset>]/<method>_<threshold>_s<seed>[_<variant>...]``, the
names of `dapper sweep`, so two entries that name the same run (ex3's alpha = 5 is ex1's DAPPER at medium) share
it and it runs once; two that give one folder different settings are an error. Every run's config is validated
before anything runs, and errors name the file, the entry and the field.
"""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass, fields, replace
from pathlib import Path

from trainer.annotators import parse_threshold
from trainer.features.tasks import load_toml
from trainer.loop.config import OPTIONS, ExperimentConfig, variant
from trainer.loop.runs import threshold_label

FIELDS = {opt.name: opt for opt in OPTIONS}
LISTS = {f"{name}s": name for name in FIELDS if f"{name}s" not in FIELDS}
"""``seeds = [...]`` expands ``seed``: every field has its list form, a field's name with an s."""
ENTRY_KEYS = ("name", "report", "description")
TOP_KEYS = ("name", "description", "out", "defaults", "entry")
RUN_CHOICES = ("nthread", "poll_interval", "logger")
"""Fields that say how a run uses its machine: two entries may give one run different values (the first wins)."""
NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")


@dataclass(frozen=True)
class RunPlan:
    """One run of the campaign: its validated config, its folder under the campaign's ``out`` and the entries
    that name it."""

    cfg: ExperimentConfig
    name: str
    entries: tuple[str, ...]


@dataclass(frozen=True)
class Entry:
    """One experiment of the file, e.g. Fig. ex1: what --only and the status table call it, and the report folder
    its runs are drawn in."""

    name: str
    report: str
    runs: tuple[str, ...]
    """The names of its runs (``RunPlan.name``)."""


@dataclass(frozen=True)
class Campaign:
    path: Path
    out: Path
    entries: tuple[Entry, ...]
    plans: tuple[RunPlan, ...]
    """Every run once, seeds slowest: a campaign cut short has each entry's every combination at its first seeds."""

    def folder(self, plan: RunPlan) -> Path:
        return self.out / plan.name

    def select(self, only: list[str] | None = None) -> list[RunPlan]:
        """The runs of the entries named in ``only`` (all without it); a ValueError for an unknown entry."""
        if not only:
            return list(self.plans)
        known = {e.name for e in self.entries}
        unknown = [n for n in only if n not in known]
        if unknown:
            raise ValueError(f"{self.path}: no entry {unknown[0]!r}; the entries are: {', '.join(sorted(known))}")
        return [p for p in self.plans if set(p.entries) & set(only)]


def load_campaign(path: Path, out: Path | None = None) -> Campaign:
    """The campaign in ``path``, its runs in ``out`` (default: the file's ``out``, else ``runs/<file stem>``)."""
    data = load_toml(path, "campaign")
    unknown = sorted(set(data) - set(TOP_KEYS))
    if unknown:
        raise ValueError(f"{path}: unknown key {unknown[0]!r}; a campaign file has {', '.join(TOP_KEYS)}")
    defaults = data.get("defaults", {})
    if not isinstance(defaults, dict):
        raise ValueError(f"{path}: defaults must be a table ([defaults])")
    common = _values(defaults, f"{path}: [defaults]")
    tables = data.get("entry", [])
    if not isinstance(tables, list) or not tables or not all(isinstance(t, dict) for t in tables):
        raise ValueError(f"{path}: no [[entry]] tables; a campaign lists its experiments as [[entry]]")
    entries, plans = [], {}
    for number, table in enumerate(tables, 1):
        entry, configs = _entry(table, number, common, path, {e.name for e in entries})
        for cfg in configs:
            name = run_name(cfg)
            if name in plans:
                _same_run(plans[name], cfg, entry.name, path)
                if entry.name not in plans[name].entries:
                    plans[name] = replace(plans[name], entries=(*plans[name].entries, entry.name))
            else:
                plans[name] = RunPlan(cfg, name, (entry.name,))
        entries.append(replace(entry, runs=tuple(dict.fromkeys(run_name(c) for c in configs))))
    if not isinstance(data.get("out", ""), str):
        raise ValueError(f"{path}: out must be a folder's path, got {data['out']!r}")
    root = out or Path(data.get("out", f"runs/{path.stem}"))
    ordered = sorted(plans.values(), key=lambda p: p.cfg.seed)
    return Campaign(path, root, tuple(entries), tuple(ordered))


def run_name(cfg: ExperimentConfig) -> str:
    """``<task>[_<annotator>][_<preset>]/<method>_<threshold>_s<seed>``, then ``_<field><value>`` for each
    hyper-parameter off its default (``_beta0.9``), as `dapper sweep` names its folders."""
    group = "_".join(
        [cfg.task]
        + ([cfg.annotator] if cfg.annotator != ExperimentConfig.annotator else [])
        + ([cfg.preset] if cfg.preset != ExperimentConfig.preset else [])
    )
    parts = [cfg.method, threshold_label(cfg.threshold), f"s{cfg.seed}"] + [
        k if v is True else f"no-{k}" if v is False else f"{k}{v}" for k, v in variant(cfg.to_dict()).items()
    ]
    return f"{group}/{'_'.join(parts)}"


def _entry(
    table: dict, number: int, common: dict[str, list], path: Path, taken: set[str]
) -> tuple[Entry, list[ExperimentConfig]]:
    name = table.get("name")
    if not isinstance(name, str) or not NAME.match(name):
        raise ValueError(f"{path}: entry {number} needs a name (letters, digits, _ . -), got {name!r}")
    if name in taken:
        raise ValueError(f"{path}: two entries are called {name!r}")
    where = f"{path}: entry {name!r}"
    report = table.get("report", name)
    if not isinstance(report, str) or not NAME.match(report):
        raise ValueError(f"{where}: report must be a folder name (letters, digits, _ . -), got {report!r}")
    given = common | _values({k: v for k, v in table.items() if k not in ENTRY_KEYS}, where)
    configs = []
    for combination in itertools.product(*given.values()):
        settings = dict(zip(given, combination, strict=True))
        try:
            cfg = ExperimentConfig(**settings).validated()
            if cfg.kind != "loop":
                raise ValueError(
                    f"kind {cfg.kind}: a campaign runs the loop; a study runs as dapper study discriminability"
                )
            configs.append(cfg)
        except ValueError as err:
            listed = ", ".join(f"{k}={v!r}" for k, v in settings.items() if len(given[k]) > 1)
            raise ValueError(f"{where}{f' ({listed})' if listed else ''}: {err}") from None
    return Entry(name, report, ()), configs


def _values(table: dict, where: str) -> dict[str, list]:
    """{field: its values} of a table's keys (``seed = 1`` or ``seeds = [0, 1]``), each value checked."""
    out: dict[str, list] = {}
    for key, value in table.items():
        if key in FIELDS:
            if isinstance(value, list):
                raise ValueError(f"{where}: {key} is one value; a list of them is {key}s = [...]")
            field, values = key, [value]
        elif key in LISTS:
            field, values = LISTS[key], value
            if not isinstance(values, list) or not values:
                raise ValueError(f"{where}: {key} must be a non-empty list, got {value!r}")
        else:
            raise ValueError(
                f"{where}: unknown field {key!r}; an entry sets ExperimentConfig's fields (dapper run --help lists "
                "them, with _ for -), or lists of values as the field's name with an s (seeds = [0, 1])"
            )
        if field in out:
            raise ValueError(f"{where}: {field} is given twice, as {field} and as {field}s")
        out[field] = [_checked(field, v, where) for v in values]
    return out


def _checked(field: str, value: object, where: str) -> object:
    """One value of a field, checked as ``ExperimentConfig.validated`` checks it; TOML integers of float fields
    as floats, so that ``alpha = 5`` names its run as the default 5.0 does."""
    opt = FIELDS[field]
    if opt.kind in ("float", "threshold") and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    try:
        if opt.kind == "threshold":
            if isinstance(value, bool) or not isinstance(value, str | int | float):
                raise ValueError(f"threshold must be small, medium, large or a number, got {value!r}")
            parse_threshold(value)
        else:
            opt.check(value)
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from None
    return value


def _same_run(plan: RunPlan, cfg: ExperimentConfig, entry: str, path: Path) -> None:
    """A ValueError if ``cfg`` gives ``plan``'s folder other settings than the entries before."""
    theirs = plan.cfg.to_dict()
    diff = [f.name for f in fields(cfg) if f.name not in RUN_CHOICES and getattr(cfg, f.name) != theirs[f.name]]
    if diff:
        field = diff[0]
        first = plan.entries[0]
        who = f"entry {entry!r} names" if entry in plan.entries else f"entries {first!r} and {entry!r} both name"
        raise ValueError(
            f"{path}: {who} run {plan.name} but with {field} "
            f"{theirs[field]!r} and {getattr(cfg, field)!r}; give them the same {field}, or differ in what a run's "
            "name shows (task, annotator, preset, method, threshold, seed or a hyper-parameter)"
        )
