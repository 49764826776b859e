"""A study experiment on the platform (kind "study", docs/study.md "With people"): the grid, its clips and its
pairs as queries, then the labels; no loop, no reward learning.

The worker measures the grid (``trainer.study.measure``, from the run folder's grid.json onwards after a kill),
keeps each grid policy in the run's archive with one episode of it, which the mirror copies into the policy table
(kind "grid", with the features and d_pref measured), renders one clip per grid policy and the reference at f*
(the gait command that holds it), and only then stores the pairs as queries, so that a person never waits
between two. The queries go through the loop's ``PlatformAnnotator``: sides drawn per query and clips under keyed
names as for every query, answered there by a scripted annotator when the experiment has one. Then it waits, as
the loop does, until every query has its ``labels_per_query`` labels. Cells, archive entries, clips and queries
that are there already are kept, so each step resumes where a killed worker left it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from trainer.annotators import collect_answers
from trainer.loop.config import ExperimentConfig
from trainer.loop.progress import Phase
from trainer.preference.archive import ArchiveEntry, PolicyArchive, seed_policy
from trainer.rl.config import TrainingConfig, get_preset
from trainer.rl.evaluate import generate_trajectories
from trainer.store.db import Database
from trainer.store.media import ExperimentMedia
from trainer.study.answering import study_query
from trainer.study.design import choose_pairs
from trainer.study.grid import parse_grid
from trainer.study.measure import cell_command, measure_grid
from trainer.study.records import GridPolicy
from trainer.worker.annotator import PlatformAnnotator
from trainer.worker.mirror import mirror_run
from trainer.worker.progress import ProgressReporter
from trainer.worker.reference import ensure_reference

GRID_KIND = "grid"
"""The archive's and the policy table's kind of a study's grid policies."""


@dataclass
class GridRun:
    """What the mirror reads of a study: the archive of its grid policies, and no iterations."""

    archive: PolicyArchive
    iterations: list[dict] = field(default_factory=list)


def archive_cell(archive: PolicyArchive, policy: GridPolicy, training: TrainingConfig, seed: int) -> None:
    """A grid policy in the archive: its held command, and one episode of it for its clip, from the start state
    every cell shares (as its measurement did)."""
    held = seed_policy(cell_command(policy.command))
    rollout = generate_trajectories(held, training, episodes=1, seed=seed)
    archive.add(ArchiveEntry(policy.policy_id, GRID_KIND, 0, dict(policy.features), policy.d_pref), held, rollout)


def run_study(db: Database, files: ExperimentMedia, cfg: ExperimentConfig, reporter: ProgressReporter) -> None:
    """Work on a study until every pair has its labels (``Interrupted`` when paused, stopped or handed over)."""
    task = cfg.task_spec
    training = get_preset(cfg.preset, nthread=cfg.nthread)

    def report(phase: Phase, done: int, total: int) -> None:
        reporter.report(phase, *reporter.estimate(phase, done, total))

    shape = parse_grid(cfg.study_grid)
    grid = measure_grid(
        task, shape, cfg.preset, cfg.seed, files.run_dir, cfg.nthread, lambda k, n: report(Phase.EVALUATION, k, n)
    )
    archive = PolicyArchive(files.policies_dir)
    for policy in grid:
        if policy.policy_id not in archive:
            archive_cell(archive, policy, training, cfg.seed)
    mirror_run(db, files, GridRun(archive))
    annotator = PlatformAnnotator(db, files, cfg, archive.bank, reporter.report)
    for k, policy in enumerate(grid):
        report(Phase.RENDERING_CLIPS, k, len(grid) + 1)
        annotator.render(policy.policy_id, 0)
    ensure_reference(db, files, cfg, reporter, seed_policy(cell_command(task.targets)))
    queries = [study_query(pair) for pair in choose_pairs(grid, cfg.study_pairs, cfg.seed)]
    collect_answers(annotator, queries, cfg.poll_interval)
