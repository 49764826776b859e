"""`dapper sweep`: methods x thresholds x seeds as independent runs, in parallel up to the cores.

Each run is a plain, picklable ``RunSpec`` executed by ``run_spec``; nothing here depends on the process pool,
so a distributed engine can take the same list (with Ray: ``ray.get([ray.remote(run_spec).remote(s) for s in
specs])``). Runs resume, so a sweep that is interrupted is finished by starting it again.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, replace
from pathlib import Path

from tqdm import tqdm

from trainer.loop.config import ExperimentConfig, variant
from trainer.loop.experiment import run_experiment
from trainer.loop.runs import threshold_label


@dataclass(frozen=True)
class RunSpec:
    cfg: ExperimentConfig
    out: str


Threshold = float | str | tuple[float | str, str | None]
"""A sweep's threshold: a number or a named level, or (number, ``threshold_source``) for one a study gave
(``trainer.study.threshold.sweep_levels``)."""


def sweep_specs(
    base: ExperimentConfig, methods: Iterable[str], thresholds: Iterable[Threshold], seeds: Iterable[int], root: Path
) -> list[RunSpec]:
    """One run per combination, each in ``root/<method>_<threshold>_s<seed>`` (then ``_<field><value>`` for each
    hyper-parameter off its default, e.g. ``_beta0.9``); every config is validated first.

    Seeds vary slowest, so a sweep cut short has every method and threshold at its first seeds.
    """
    specs = []
    methods = list(methods)
    levels = [t if isinstance(t, tuple) else (t, None) for t in thresholds]
    for seed in seeds:
        for threshold, source in levels:
            for method in methods:
                cfg = replace(base, method=method, threshold=threshold, threshold_source=source, seed=seed)
                cfg = cfg.validated()
                name = "_".join(
                    [method, threshold_label(cfg.threshold), f"s{seed}"]
                    + [
                        k if v is True else f"no-{k}" if v is False else f"{k}{v}"
                        for k, v in variant(cfg.to_dict()).items()
                    ]
                )
                specs.append(RunSpec(cfg, str(root / name)))
    return specs


def run_spec(spec: RunSpec) -> dict:
    return run_experiment(spec.cfg, spec.out)


def run_sweep(specs: list[RunSpec], jobs: int | None = None) -> list[dict]:
    """Run every spec; ``jobs`` processes at once (default: one per two cores), each with its share of cores."""
    cores = os.cpu_count() or 1
    jobs = max(1, min(jobs or max(1, cores // 2), len(specs)))
    threads = max(1, cores // jobs)
    specs = [replace(s, cfg=replace(s.cfg, nthread=s.cfg.nthread or threads)) for s in specs]
    results: list[dict] = []
    bar = tqdm(total=len(specs), desc="sweep", unit="run")
    if jobs == 1:
        for spec in specs:
            results.append(run_spec(spec))
            bar.update(1)
    else:
        with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
            for future in as_completed([pool.submit(run_spec, s) for s in specs]):
                results.append(future.result())
                bar.update(1)
    bar.close()
    return results
