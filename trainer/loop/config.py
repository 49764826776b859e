"""The configuration of one run and the JSONL logs it writes (``iterations.jsonl``, ``queries.jsonl``)."""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import ClassVar

import numpy as np

from trainer.annotators import AGGREGATIONS, ANNOTATOR_KINDS, Query, parse_threshold
from trainer.features.extractor import d_pref, policy_features
from trainer.features.tasks import TASKS, Task, custom_task, get_task, named
from trainer.loop.methods import METHODS, Method, get_method
from trainer.loop.options import BASIC, RECORDED, RUN, option, options_of
from trainer.loop.tracking import LOGGERS
from trainer.preference.commands import SEED_DESIGNS
from trainer.rl.config import PRESETS, TrainingConfig, get_preset
from trainer.study.design import MIN_PAIRS
from trainer.study.settings import KINDS, study_settings

SEED_MAX = 2**31 - 1
"""Seeds are 31-bit: every draw's seed is derived from the run's (``run_seed``), and the database stores it."""


@dataclass(frozen=True)
class ExperimentConfig:
    """One run of a method: every setting a user can give on the command line, through the REST API or in the
    form (``OPTIONS``, derived from these fields)."""

    kind: str = option(
        "loop", "the DAPPER loop, or the query study that fits d_disc (docs/study.md)", choices=KINDS, group=BASIC
    )
    method: str = option(
        "dapper", "the method (the paper's, a baseline or an ablation)", choices=tuple(METHODS), group=BASIC
    )
    task: str = option(
        "posture",
        "the task, whose targets f* the simulated annotators judge by: one of the paper's, or the name of one's own "
        "with its targets (dapper run --task FILE.toml)",
        choices=tuple(TASKS),
        open_choices=True,
        group=BASIC,
    )
    targets: dict[str, float] | None = option(
        None,
        "the targets f* of a task of one's own, feature=value in table units (e.g. body_height=50, body_incline=2)",
        none_means="the paper's task's",
        kind="targets",
        group=BASIC,
    )
    annotator: str = option(
        "simulated",
        'who answers: a scripted annotator, or "human" through the label page',
        choices=(*ANNOTATOR_KINDS, "human"),
        group=BASIC,
    )
    threshold: float = option(
        0.3,
        "d_disc of the scripted annotators: small (0.2), medium (0.3), large (0.4), a number in [0, 1], or a "
        "study's fit, study:ID (an experiment) or study:DIR (a folder of dapper study)",
        kind="threshold",
        group=BASIC,
    )
    threshold_source: str | None = option(
        None, "the study the threshold was fitted by", none_means="given as a number", group=RECORDED
    )
    preset: str = option("fast", "training preset (tiny is for tests)", choices=tuple(PRESETS), group=BASIC)
    seed: int = option(0, "the run's seed; every draw derives from it", minimum=0, maximum=SEED_MAX, group=BASIC)
    max_queries: int = option(500, "stop after this many labels", minimum=1, maximum=100_000, group=BASIC)
    queries_per_iteration: int = option(10, "N, queries per iteration", minimum=1, maximum=1000, group=BASIC)
    labels_per_query: int = option(
        1, "labels each query needs from different people", minimum=1, maximum=20, group=BASIC
    )
    aggregation: str = option(
        "majority", "several labels as one: the most given (a tie: can't decide) or mean y", choices=AGGREGATIONS
    )
    check_share: float = option(0.0, "each batch's share of check queries (known answers)", minimum=0.0, maximum=0.5)
    study_grid: str = option("5x5", "study: ROWSxCOLUMNS values of the task's two features", group=BASIC)
    study_pairs: int = option(
        60, "study: pairs to ask, spread over d_disc", minimum=MIN_PAIRS, maximum=10_000, group=BASIC
    )
    alpha: float = option(
        5.0, "query-sampling temperature (the paper's 1e-3 samples uniformly)", minimum=0.0, maximum=1000.0
    )
    """Query-sampling temperature. The paper's 1e-3 makes sampling uniform (D is a probability, so the weights
    differ by at most 0.1 %), and the decided share falls as the archive fills with alike learned policies; at 5
    the partners D deems discriminable are asked again with each new policy, which decided more queries and
    converged on more seeds (docs/results/README.md, third extension)."""
    beta: float = option(0.6, "weight of R_D in the policy reward", minimum=0.0, maximum=1.0)
    seed_policies: int | None = option(
        None,
        "fixed gait commands seeding the archive",
        minimum=0,
        maximum=1000,
        none_means="10 with the gait action space, 0 with raw joints",
    )
    convergence: float = option(
        0.02, "d_pref below which a learned policy counts as converged", minimum=0.0, maximum=1.0
    )
    stop_at_convergence: bool = option(True, "stop the run at the first converged policy")
    deadlock_breaker: bool = option(True, "while D has not seen both kinds of label, R_D is the feature distance")
    """While D has not seen both kinds of label (all "can't decide" so far, or none), DAPPER's R_D falls back to
    Ours-DM's distance term: without labels of both kinds R_D is flat, and a label-free diversity push is what
    gets such a loop out of its deadlock (docs/benchmarks.md, evidence behind the code's defaults)."""
    ties: bool = option(
        True, 'R_H also fits "can\'t decide" labels, as equal returns (off: decided only, as the paper)'
    )
    """R_H also fits "can't decide" labels, as equal returns (y = 0.5, B-Pref's equal labels); False: decided
    labels only, as the paper. At a threshold a tie says two trajectories are close in preference, which decided
    labels alone never say: fitted on those only, R_H is a slope from the losers to the winners whose optimum
    lies on the edge of the box, and a learner that reaches R_H's optimum goes there every iteration
    (docs/results/README.md)."""
    reward_scale: float = option(0.15, "scale of the learned reward r", minimum=0.0, maximum=100.0)
    """r is scaled to the stand-in reward's size, which the PPO presets were tuned on: larger rewards outweigh
    the constraint multipliers (docs/benchmarks.md, evidence behind the code's defaults)."""
    rd_partners: int = option(24, "archived policies R_D averages D over", minimum=1, maximum=1000)
    """R_D averages D over at most this many archived policies (a seeded subset per iteration): D runs for
    every environment and step against each of them, so its cost grows with the partners (docs/benchmarks.md,
    evidence behind the code's defaults)."""
    rd_every: int = option(8, "R_D scores every rd_every-th step of an episode", minimum=1, maximum=1000)
    """R_D scores D against the partners on every rd_every-th step of an episode only, paying rd_every times its
    value there (``DiscriminabilityReward``): a fraction of the cost for nearly the same episode return
    (docs/benchmarks.md, R_D's cost)."""
    seed_queries: int | None = option(
        None,
        "queries between pairs of seed policies before iteration 1",
        minimum=0,
        maximum=100_000,
        none_means="one batch of N; 0: none",
    )
    """Queries between pairs of archive seeds before iteration 1 (iteration 0 in ``queries.jsonl``, counted like
    every other query); None: one batch of N (fewer if the seeds have fewer pairs), 0 for methods without an
    archive. The untrained R_H sends every from-scratch policy to one spot, often less than a threshold in d_pref
    from every seed; seeds spread over the box differ by more among themselves, so R_H and D start from labels
    of both kinds (docs/results/README.md)."""
    seed_design: str = option(
        "corners",
        "where the seed policies sit: the command box's corners then a Latin "
        "hypercube, a Latin hypercube, or uniform draws",
        choices=SEED_DESIGNS,
    )
    """How the archive's seed commands are drawn: "stratified" (a Latin hypercube on the task's features),
    "corners" (the command box's corners, then a Latin hypercube) or "uniform" (independent draws, the design of
    stored runs older than this field, ``ADDED_LATER``); ``seed_commands``."""
    standardise_diversity: bool = option(False, "standardise R_D over the feature box like R_H")
    """Standardise R_D over the feature box like R_H, so that beta weighs terms of the same spread (the paper's
    R_D is D's probability, in [0, 1])."""
    init_spread: float = option(
        0.5, "start each policy at a random command within +-this (0: the neutral gait)", minimum=0.0, maximum=1.0
    )
    """Each from-scratch policy starts at a command drawn uniformly in +-init_spread (action units) on the task's
    features instead of at the controller's neutral gait (0: always neutral; the baseline draws once). Random
    starts spread the learned policies, and every run that converged had them (docs/results/README.md, second
    and third extensions)."""
    ppo_iterations: int | None = option(
        None,
        "J, iterations per policy (PPO updates or CMA-ES generations)",
        minimum=1,
        maximum=100_000,
        none_means="the preset's",
    )
    """J override, e.g. the baseline's J in {300, 30, 10} of the paper's calculation-time study."""
    nthread: int | None = option(None, "physics threads", minimum=1, maximum=1024, none_means="every core", group=RUN)
    poll_interval: float = option(
        1.0, "seconds between checks for a later annotator's labels", minimum=0.01, maximum=60.0, group=RUN
    )
    """Seconds between checks for labels of an annotator that answers later (a human through the database)."""
    logger: str = option(
        "tensorboard",
        "where each policy's learning curves and the loop's metrics go besides the run's logs: TensorBoard event "
        "files in its tb/ folder, or nowhere",
        choices=LOGGERS,
        group=RUN,
    )

    RESUMABLE = ("max_queries", "stop_at_convergence", "nthread", "poll_interval", "logger")
    """Fields a resumed run may change."""
    ADDED_LATER: ClassVar[dict[str, object]] = {
        "rd_every": 1,
        "seed_queries": 0,
        "ties": False,
        "seed_design": "uniform",
        "init_spread": 0.0,
        "standardise_diversity": False,
    }
    """Fields newer than some stored runs, with the value those runs had."""

    @classmethod
    def from_stored(cls, stored: dict) -> ExperimentConfig:
        """The config of a stored run (``config.json``): fields newer than the run take their ``ADDED_LATER``
        value, fields it has that no longer exist are dropped."""
        known = {f.name for f in fields(cls)}
        return cls(**(cls.ADDED_LATER | {k: v for k, v in stored.items() if k in known}))

    def validated(self) -> ExperimentConfig:
        """Check every setting (a ValueError naming it, with the allowed values) and resolve the defaults that
        depend on others."""
        threshold = parse_threshold(self.threshold)
        for opt in OPTIONS:
            if opt.kind != "threshold":
                opt.check(getattr(self, opt.name))
        self.task_spec  # noqa: B018 (the check: an unknown task, or bad targets, raises)
        if self.labels_per_query > 1 and self.annotator != "human":
            raise ValueError("labels_per_query above 1 needs people to answer: use annotator human")
        if self.kind == "study":
            return replace(self, threshold=threshold, **study_settings(self))
        return replace(self, threshold=threshold, **_resolved_seeds(self, _training(self)))

    @property
    def task_spec(self) -> Task:
        """The task the run is judged by: one of the paper's by name, or one of one's own (``targets``)."""
        if self.targets is None:
            try:
                return get_task(self.task)
            except ValueError as err:
                raise ValueError(f"{err}, or give the targets of a task of one's own") from None
        if self.task.strip().lower() in TASKS:
            raise ValueError(f"task {self.task!r} is one of the paper's; give a task of one's own another name")
        return custom_task(self.task, self.targets)

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


OPTIONS = options_of(ExperimentConfig)
"""Every setting of an experiment, in the order the command line's help, the REST schema and the form list them."""


def _training(cfg: ExperimentConfig) -> TrainingConfig:
    """The run's preset; a ValueError where its method needs another learner."""
    training = get_preset(cfg.preset)
    if get_method(cfg.method).probes and training.learner != "command":
        raise ValueError(
            f"method {cfg.method} moves a command policy's gait commands; preset {cfg.preset} trains with "
            f"{training.learner}: use preset fast or tiny"
        )
    return training


def _resolved_seeds(cfg: ExperimentConfig, training: TrainingConfig) -> dict[str, int]:
    """``seed_policies`` and ``seed_queries`` with their defaults resolved (they depend on the preset and the
    method); a ValueError for a number the preset or the seeds cannot give."""
    seeds = cfg.seed_policies
    if seeds is None:
        seeds = 10 if training.action_space == "gait" else 0
    if seeds and training.action_space != "gait":
        raise ValueError("seed_policies needs the gait action space (they are fixed gait commands); use 0")
    seed_queries = cfg.seed_queries
    if seed_queries is None:
        seed_queries = _default_seed_queries(cfg.method, seeds, cfg.queries_per_iteration)
    elif seed_queries > seeds * (seeds - 1) // 2 and get_method(cfg.method).policy_to_policy:
        raise ValueError(f"seed_queries {seed_queries} exceeds the {seeds * (seeds - 1) // 2} pairs of {seeds} seeds")
    return {"seed_policies": seeds, "seed_queries": seed_queries}


def _default_seed_queries(method: str, seed_policies: int, queries_per_iteration: int) -> int:
    if not get_method(method).policy_to_policy:
        return 0
    return min(queries_per_iteration, seed_policies * (seed_policies - 1) // 2)


VARIANT_FIELDS = (
    "alpha",
    "beta",
    "seed_design",
    "seed_queries",
    "ties",
    "standardise_diversity",
    "init_spread",
    "ppo_iterations",
)
"""Hyper-parameters that make a run a variant of its method when they differ from the defaults."""


def uses(method: Method, field: str) -> bool:
    """Whether a method's runs depend on a ``VARIANT_FIELDS`` hyper-parameter: only policy-to-policy methods
    sample partners (alpha) from seeded archives (seed_design), only methods with an R_D weigh it (beta)."""
    if field in ("alpha", "seed_design", "seed_queries"):
        return method.policy_to_policy
    if field in ("beta", "standardise_diversity"):
        return method.diversity is not None
    return True


def variant(config: dict) -> dict[str, object]:
    """The ``VARIANT_FIELDS`` of a run's config (a stored run's included) that differ from the defaults and
    that its method uses."""
    cfg = ExperimentConfig.from_stored(config)
    method = get_method(cfg.method)
    defaults = {k: getattr(ExperimentConfig, k) for k in VARIANT_FIELDS}
    if cfg.seed_policies is not None:  # stored configs hold the resolved number
        defaults["seed_queries"] = _default_seed_queries(cfg.method, cfg.seed_policies, cfg.queries_per_iteration)
    return {k: getattr(cfg, k) for k in VARIANT_FIELDS if uses(method, k) and getattr(cfg, k) != defaults[k]}


def checked_config(out: Path, cfg: ExperimentConfig) -> dict:
    """``cfg`` as stored in ``out/config.json``; a ValueError if ``out`` holds a run of another configuration
    (fields a resumed run may change, ``RESUMABLE``, aside)."""
    mine = cfg.to_dict()
    path = out / "config.json"
    if path.exists():
        theirs = ExperimentConfig.from_stored(json.loads(path.read_text())).to_dict()
        diff = [k for k in mine if k not in ExperimentConfig.RESUMABLE and theirs.get(k) != mine[k]]
        if diff:
            detail = ", ".join(f"{k}: {theirs.get(k)!r} there, {mine[k]!r} here" for k in diff)
            raise ValueError(f"{out} holds a different run ({detail}); use another --out")
    return mine


def json_safe(value):
    """``value`` with every NaN or infinity replaced by None: "not measured" in strict JSON, which browsers and
    PostgreSQL's JSON columns require (Python's json writes a bare NaN that neither accepts)."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def query_row(query: Query, y: float, task: Task) -> dict:
    """The ``queries.jsonl`` line of a labelled query: both sides' f in table units and, as the simulated
    annotator judged them, their d_pref."""
    fx, fi = policy_features(query.features_x), policy_features(query.features_i)
    return {
        "query_id": query.query_id,
        "iteration": query.iteration,
        "policy_x": query.policy_x,
        "episode_x": query.episode_x,
        "policy_i": query.policy_i,
        "episode_i": query.episode_i,
        "features_x": named(fx),
        "features_i": named(fi),
        "d_pref_x": float(d_pref(fx, task)),
        "d_pref_i": float(d_pref(fi, task)),
        "y": y,
    }


def is_check(row: dict) -> bool:
    """Whether a ``queries.jsonl`` row is a check query's (the loop trains on every other row)."""
    return row.get("known_y") is not None


def run_summary(cfg: ExperimentConfig, iterations: list[dict], queries: list[dict], wall_s: float) -> dict:
    """``summary.json``: whether and when a learned policy met the convergence criterion, and the run's totals.
    The discrimination rate is the method's own queries' (check queries measure the annotator); ``code_versions``
    lists the code versions that made its iterations, in order, so that a run resumed under other code shows it."""
    d = [it["d_pref"] for it in iterations]
    converged = [it for it in iterations if it["d_pref"] < cfg.convergence]
    labels = [q["y"] for q in queries if not is_check(q)]
    return {
        "method": cfg.method,
        "task": cfg.task,
        "threshold": cfg.threshold,
        "seed": cfg.seed,
        "iterations": len(iterations),
        "queries": len(queries),
        "converged": bool(converged),
        "convergence_queries": converged[0]["queries_before"] if converged else None,
        "convergence_iteration": converged[0]["iteration"] if converged else None,
        "min_d_pref": min(d) if d else None,
        "final_d_pref": d[-1] if d else None,
        "discriminable_rate": float(np.mean([y != 0.5 for y in labels])) if labels else None,
        "wall_s": wall_s,
        "code_versions": list(dict.fromkeys(it["code"] for it in iterations if "code" in it)),
    }


def append_jsonl(path: Path, rows: list[dict]) -> None:
    with path.open("a") as fh:
        for row in rows:
            fh.write(json.dumps(json_safe(row), allow_nan=False) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def read_jsonl(path: Path) -> list[dict]:
    """The complete lines of a JSONL file (a line cut short by a crash is dropped)."""
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines():
        try:
            rows.append(json_safe(json.loads(line)))
        except json.JSONDecodeError:
            break
    return rows
