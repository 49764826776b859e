"""`dapper campaign run | status | report | collect FILE`: the sub-commands, hooked into ``trainer.cli`` by two calls.

Light on purpose, like ``trainer.cli``: the training stack loads only in the processes that run experiments.
"""

from __future__ import annotations

import argparse
import sys
import uuid
from pathlib import Path

from trainer.campaign.spec import Campaign, load_campaign
from trainer.campaign.state import State
from trainer.campaign.status import read_states, status_table
from trainer.campaign.version import code_version


def add_campaign_parser(sub: argparse._SubParsersAction) -> None:
    campaign = sub.add_parser("campaign", help="the experiments of a campaign file: run what is left, status, report")
    actions = campaign.add_subparsers(dest="campaign", required=True)
    run = actions.add_parser("run", help="run the campaign's missing and unfinished runs (each resumes exactly)")
    status = actions.add_parser("status", help="per entry: runs done, running and left, and CPU hours left")
    report = actions.add_parser("report", help="the paper's figures and a table of its quantities, from the logs")
    collect = actions.add_parser("collect", help="copy the runs' logs (no models) to a folder to commit")
    for p in (run, status, report, collect):
        p.add_argument("file", type=Path, help="the campaign file (TOML), e.g. docs/results/campaign.toml")
        p.add_argument("--out", type=Path, default=None, help="the campaign's folder (default: the file's out)")
    run.add_argument("--only", default=None, help="comma-separated entry names (default: every entry)")
    run.add_argument("--jobs", type=int, default=None, help="runs at once locally (default: one per two cores)")
    run.add_argument(
        "--ray", default=None, metavar="auto|ADDRESS", help="run each run as a Ray task on this cluster (pip: [ray])"
    )
    run.add_argument("--retries", type=int, default=3, help="Ray: retries of a run whose worker died (default 3)")
    report.add_argument("--to", type=Path, default=None, help="where to write (default: the campaign's report/)")
    collect.add_argument(
        "--to", type=Path, default=None, help="where to copy (default: runs/ beside the campaign file)"
    )
    for p in (report, collect):
        p.add_argument(
            "--any-code", action="store_true", help="also runs of other code versions (default: this one's only)"
        )


def run_campaign_command(args: argparse.Namespace) -> None:
    """Carry out ``dapper campaign ...``; ValueError for bad input and for runs that failed."""
    campaign = load_campaign(args.file, args.out)
    code = code_version()
    if args.campaign == "status":
        print(status_table(campaign, read_states(campaign, list(campaign.plans), code)), end="")
    elif args.campaign == "report":
        from trainer.campaign.report import write_campaign_report

        report = write_campaign_report(campaign, None if args.any_code else code, args.to)
        for path in report.written:
            print(path)
        for name, why in sorted(report.skipped.items()):
            print(f"skipped {name}: {why}")
    elif args.campaign == "collect":
        from trainer.campaign.collect import collect_logs

        collected = collect_logs(campaign, args.to or args.file.parent / "runs", None if args.any_code else code)
        for name, why in sorted(collected.skipped.items()):
            print(f"skipped {name}: {why}")
        print(f"collected the logs of {len(collected.copied)} of {len(campaign.plans)} runs in {collected.to}")
    elif args.campaign == "run":
        _run(campaign, code, args)


def _run(campaign: Campaign, code: str, args: argparse.Namespace) -> None:
    if args.jobs is not None and args.jobs < 1:
        raise ValueError(f"--jobs must be at least 1, got {args.jobs}")
    if args.retries < 0:
        raise ValueError(f"--retries must be at least 0, got {args.retries}")
    only = [n.strip() for n in args.only.split(",") if n.strip()] if args.only else None
    states = read_states(campaign, campaign.select(only), code)
    for s in states.values():
        if s.state in (State.FOREIGN, State.RUNNING):
            print(f"{s.state}: {s.plan.name}{f': {s.why}' if s.why else ''}", file=sys.stderr)
    left = [s.plan for s in states.values() if s.left]
    print(f"{len(left)} of {len(states)} runs to run, code version {code}", file=sys.stderr)
    from trainer.campaign import engine

    owner = uuid.uuid4().hex
    if args.ray:
        outcome = engine.run_ray(left, campaign.folder, code, owner, args.ray, args.retries)
    else:
        outcome = engine.run_local(left, campaign.folder, code, owner, args.jobs)
    for name, why in outcome.skipped.items():
        print(f"skipped {name}: {why}", file=sys.stderr)
    print(status_table(campaign, read_states(campaign, list(campaign.plans), code)), end="")
    if outcome.failed:
        first, why = next(iter(outcome.failed.items()))
        raise ValueError(
            f"{len(outcome.failed)} of {len(left)} runs failed (first: {first}: {why}); run the same command again "
            "to resume them"
        )
