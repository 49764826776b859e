"""The reference clip the label page shows above the candidates, when the researcher has not given one: a
stand-in policy trained toward the task's f* on the perfect reward (a study's: the gait command that holds f*),
kept beside the run like an archived one."""

from __future__ import annotations

from sqlalchemy import select

from trainer.features.extractor import policy_features
from trainer.features.tasks import named
from trainer.loop.config import ExperimentConfig
from trainer.loop.progress import Phase
from trainer.preference.archive import save_bank
from trainer.rl.config import get_preset
from trainer.rl.policy import Policy
from trainer.rl.standin import render_episode, train_standin
from trainer.store.db import Database
from trainer.store.media import CLIP_SIZE, ExperimentMedia
from trainer.store.models import ClipRow, PolicyRow
from trainer.worker.progress import ProgressReporter

REFERENCE_SEED_OFFSET = 7919
"""The reference trains on the experiment's seed plus this fixed offset: one experiment, one reference."""


def has_reference(db: Database, experiment_id: int) -> bool:
    with db.session() as s:
        clip = s.scalar(select(ClipRow).where(ClipRow.experiment_id == experiment_id, ClipRow.kind == "reference"))
        return clip is not None


def ensure_reference(
    db: Database,
    files: ExperimentMedia,
    cfg: ExperimentConfig,
    reporter: ProgressReporter,
    policy: Policy | None = None,
) -> None:
    """Train, roll out and render the reference policy unless the experiment has a reference clip already;
    ``policy``: render this one instead of training one (a study's reference holds f*'s command)."""
    if has_reference(db, files.experiment_id):
        return
    training = get_preset(cfg.preset, nthread=cfg.nthread)
    seed = cfg.seed + REFERENCE_SEED_OFFSET
    if policy is None:
        reporter.report(Phase.TRAINING_REFERENCE, 0.0, force=True)

        def on_step(j: int, total: int, _stats: dict) -> None:
            reporter.report(Phase.TRAINING_REFERENCE, j / total)

        policy = train_standin(training, cfg.task_spec, seed, on_step).policy
    rollout = render_episode(policy, training, files.reference_clip, seed, size=CLIP_SIZE)
    policy.save(files.reference_checkpoint)
    save_bank(files.reference_bank, rollout)
    with db.session() as s:
        row = PolicyRow(
            experiment_id=files.experiment_id,
            key="reference",
            kind="reference",
            iteration=0,
            checkpoint=files.relative(files.reference_checkpoint),
            features=named(policy_features(rollout.features[0])),
        )
        s.add(row)
        s.flush()
        s.add(
            ClipRow(
                experiment_id=files.experiment_id,
                policy_id=row.id,
                kind="reference",
                path=files.relative(files.reference_clip),
            )
        )
