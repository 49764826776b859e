"""Running a campaign's left runs: in a local process pool (what `dapper sweep` uses) or as Ray tasks.

Either engine calls ``run_plan`` once per run, in whatever process it has: the run resumes from its folder
(``Experiment``'s exact resume), so a pool that is stopped, or a Ray worker that dies and whose task Ray retries,
goes on where the run stopped. Nothing but the folder passes between runs, so Ray needs a directory that every
node sees at the same path.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import socket
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from pathlib import Path

from tqdm import tqdm

from trainer.campaign.spec import RunPlan
from trainer.campaign.state import HEARTBEAT, STAMP, heartbeat_fresh, read_json
from trainer.campaign.version import code_version

RAY_THREADS = 2
"""Physics threads of a run on Ray whose config leaves ``nthread`` unset: the two cores that the fast preset's
timings in docs/results were measured on."""
BEAT_EVERY_S = 30.0
FolderOf = Callable[[RunPlan], Path]
"""Where a run's folder is (``Campaign.folder``)."""


class Busy(RuntimeError):
    """Another process runs this run now (its heartbeat is fresh)."""


@dataclass(frozen=True)
class Job:
    """One run to run: its plan, its folder (absolute, as every process and node sees it) and its threads."""

    plan: RunPlan
    folder: str
    threads: int


@dataclass
class Outcome:
    summaries: dict[str, dict] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    """Runs another process took meanwhile."""
    failed: dict[str, str] = field(default_factory=dict)


class Heartbeat:
    """The run's ``heartbeat.json``, rewritten on a progress event at most every ``BEAT_EVERY_S``; the
    ``Experiment``'s progress callback. Taking it is a read then a write, not a lock: a campaign submits each run
    once, so only two `campaign run`s started at the same moment on one folder could both pass."""

    def __init__(self, folder: Path, owner: str) -> None:
        self.path = folder / HEARTBEAT
        self.owner = owner
        theirs = read_json(self.path)
        if heartbeat_fresh(theirs) and theirs.get("owner") != owner:
            raise Busy(f"{folder} is run by {theirs.get('host')} (pid {theirs.get('pid')})")
        self.last = 0.0
        self({})

    def __call__(self, _event: dict) -> None:
        if time.time() - self.last < BEAT_EVERY_S:
            return
        self.last = time.time()
        beat = {"owner": self.owner, "host": socket.gethostname(), "pid": os.getpid(), "time": self.last}
        _write_json(self.path, beat)

    def release(self) -> None:
        release(self.path.parent, self.owner)


def release(folder: Path, owner: str) -> None:
    """Remove the run's heartbeat if ``owner`` wrote it: the run no longer runs (it ended, or its process died
    and its last retry failed)."""
    if (read_json(folder / HEARTBEAT) or {}).get("owner") == owner:
        (folder / HEARTBEAT).unlink(missing_ok=True)


def run_plan(job: Job, code: str, owner: str) -> dict:
    """Run (or resume) one run to its end in this process; refused where this process has other code than the
    campaign (``code``), or where another owner's process runs it now. ``owner`` names the `campaign run` that
    submitted it, so that a retry of its own task may take the run back at once."""
    from trainer.loop.experiment import run_experiment

    mine = code_version()
    if mine != code:
        raise RuntimeError(f"{socket.gethostname()} has code version {mine}, the campaign {code}: install the same")
    folder = Path(job.folder)
    folder.mkdir(parents=True, exist_ok=True)
    beat = Heartbeat(folder, owner)
    try:
        stamp = read_json(folder / STAMP) or {"code": code, "starts": 0}
        if stamp["code"] != code:
            raise RuntimeError(f"{folder} was made by code version {stamp['code']}; it is left alone")
        _write_json(folder / STAMP, stamp | {"threads": job.threads, "starts": stamp["starts"] + 1})
        cfg = replace(job.plan.cfg, nthread=job.threads)
        return run_experiment(cfg, folder, progress=beat) | {"run": job.plan.name}
    finally:
        beat.release()


def jobs_for(plans: list[RunPlan], folder_of: FolderOf, threads: int | None) -> list[Job]:
    """Each plan with its absolute folder and its threads (the run's ``nthread`` first)."""
    return [Job(p, str(Path(folder_of(p)).resolve()), p.cfg.nthread or threads or 1) for p in plans]


def run_local(plans: list[RunPlan], folder_of: FolderOf, code: str, owner: str, jobs: int | None = None) -> Outcome:
    """The runs in ``jobs`` processes at once, each with its share of the cores: `dapper sweep`'s pool and rule
    (default one process per two cores), around ``run_plan`` instead of a bare run."""
    cores = os.cpu_count() or 1
    jobs = max(1, min(jobs or max(1, cores // 2), len(plans) or 1))
    work = jobs_for(plans, folder_of, max(1, cores // jobs))
    outcome = Outcome()
    bar = tqdm(total=len(work), desc="campaign", unit="run")
    if jobs == 1:
        for job in work:
            _collect(outcome, job, lambda j=job: run_plan(j, code, owner))
            bar.update(1)
    else:
        with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = {pool.submit(run_plan, job, code, owner): job for job in work}
            for future in as_completed(futures):
                _collect(outcome, futures[future], future.result)
                bar.update(1)
    bar.close()
    return outcome


def run_ray(
    plans: list[RunPlan], folder_of: FolderOf, code: str, owner: str, address: str, retries: int = 3
) -> Outcome:
    """Each run as a Ray task asking for its threads as CPUs; a task whose worker dies is retried up to
    ``retries`` times and resumes the run. Connects to ``address`` ("auto": the cluster this node belongs to)
    unless Ray is already initialised in this process."""
    try:
        import ray
    except ImportError:
        raise ValueError("--ray needs Ray: pip install 'dapper-pbrl[ray]' (or pip install 'ray>=2.9')") from None
    if not ray.is_initialized():
        ray.init(address=address)
    task = ray.remote(run_plan)
    work = jobs_for(plans, folder_of, RAY_THREADS)
    refs = {
        task.options(num_cpus=job.threads, max_retries=retries, name=job.plan.name).remote(job, code, owner): job
        for job in work
    }
    outcome = Outcome()
    pending = list(refs)
    with tqdm(total=len(work), desc="campaign (ray)", unit="run") as bar:
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for ref in ready:
                _collect(outcome, refs[ref], lambda r=ref: ray.get(r))
                bar.update(1)
    for job in work:  # a worker killed on its last try leaves its heartbeat behind
        if job.plan.name in outcome.failed:
            release(Path(job.folder), owner)
    return outcome


def _collect(outcome: Outcome, job: Job, result: Callable[[], dict]) -> None:
    """One run's result into ``outcome``: a failed run is reported, and the others go on."""
    try:
        outcome.summaries[job.plan.name] = result()
    except Busy as err:
        outcome.skipped[job.plan.name] = str(err)
    except Exception as err:  # any error of one run: the campaign goes on with the others
        cause = getattr(err, "cause", None) or err  # a Ray task's error wraps the run's
        lines = str(cause).strip().splitlines() or [""]
        outcome.failed[job.plan.name] = f"{type(cause).__name__}: {lines[-1]}"


def _write_json(path: Path, payload: dict) -> None:
    """Written whole or not at all, so that a reader never sees half of it."""
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(json.dumps(payload, indent=1))
    os.replace(tmp, path)
