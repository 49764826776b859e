"""`dapper study ...`: the human query study as a scripted experiment, and its report."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from trainer.study.answering import ANNOTATORS
from trainer.study.grid import GRID_PRESETS


def add_study_parser(sub: argparse._SubParsersAction) -> None:
    """The ``study`` command and its sub-commands on the ``dapper`` parser."""
    study = sub.add_parser("study", help="the paper's query study: the d_disc at which answers become decided")
    study_sub = study.add_subparsers(dest="study", required=True)
    run = study_sub.add_parser(
        "discriminability",
        help="grid policies, pairs spread over d_disc, scripted answers, the logistic threshold (resumes)",
    )
    run.add_argument("--task", default="posture", help="a task of two features the controller varies (posture)")
    run.add_argument("--grid", default="5x5", help="ROWSxCOLUMNS: values of the task's first x second feature")
    run.add_argument("--pairs", type=int, default=60, help="pairs to ask about, spread evenly over d_disc")
    run.add_argument("--annotator", default="simulated", help=f"one of: {', '.join(ANNOTATORS)}")
    run.add_argument(
        "--threshold", default="medium", help="the annotator's d_disc threshold: small, medium, large or a number"
    )
    run.add_argument("--mistake", type=float, default=0.1, help="noisy annotator: chance a decided answer is flipped")
    run.add_argument("--participants", type=int, default=1, help="annotators, each answering every pair (default 1)")
    run.add_argument("--seed", type=int, default=0)
    run.add_argument("--preset", default="fast", help=f"rollout settings: {' or '.join(GRID_PRESETS)}")
    run.add_argument("--bootstrap", type=int, default=1000, help="resamples for the threshold's interval")
    run.add_argument("--out", type=Path, required=True, help="the study's folder (a rerun reuses its measured grid)")
    shown = study_sub.add_parser(
        "report",
        help="print the fit and draw the figure: of a study folder (DIR/study.json) or of a study experiment's "
        "stored labels (its id, in the database DAPPER_DATABASE_URL or DAPPER_DATA_DIR names)",
    )
    shown.add_argument("target", metavar="ID_OR_DIR", help="a study experiment's id, or a study folder")


def run_study_command(args: argparse.Namespace) -> None:
    """Carry out a ``study`` sub-command and print its one JSON object; ValueError for bad input."""
    from trainer.study.study import StudyConfig, report, run_discriminability

    if args.study == "discriminability":
        cfg = StudyConfig.checked(
            task=args.task,
            grid=args.grid,
            pairs=args.pairs,
            annotator=args.annotator,
            threshold=args.threshold,
            mistake=args.mistake,
            participants=args.participants,
            seed=args.seed,
            preset=args.preset,
            bootstrap=args.bootstrap,
        )
        result = run_discriminability(cfg, args.out)
    elif args.target.isdigit():
        result = stored_report(int(args.target))
    else:
        result = report(Path(args.target))
    print(json.dumps(result, indent=2))


def stored_report(experiment_id: int) -> dict:
    """A study experiment's report from the configured database's labels (as ``GET .../study`` gives it), with
    the path of its figure in the media folder."""
    from trainer.store.lookup import existing_database
    from trainer.store.media import MediaLayout
    from trainer.store.settings import Settings
    from trainer.study.stored import study_report

    settings = Settings()
    db = existing_database(settings)
    try:
        summary, figure = study_report(db, MediaLayout(settings.media.resolve()).experiment(experiment_id))
    finally:
        db.dispose()
    return summary | {"figure": str(figure)}
