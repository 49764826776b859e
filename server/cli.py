"""The `dapper` command: the trainer's commands plus `serve` (the web service) and `up` (service + worker)."""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys

from sqlalchemy import select

from trainer.cli import add_experiment_options, build_parser, experiment_config, guarded, run_command
from trainer.store.db import Database
from trainer.store.models import ExperimentRow, experiment_row
from trainer.store.settings import Settings


def _serve_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--host", default=None, help="default DAPPER_HOST or 127.0.0.1")
    p.add_argument("--port", type=int, default=None, help="default DAPPER_PORT or 8000")


def parser() -> argparse.ArgumentParser:
    root, sub = build_parser()
    _serve_args(sub.add_parser("serve", help="the web service: REST API and media"))
    up = sub.add_parser("up", help="server and worker on the embedded SQLite, with a default experiment")
    _serve_args(up)
    up.add_argument(
        "--simulated",
        default=None,
        metavar="THRESHOLD",
        help="run headless: the default experiment is answered by the simulated annotator at this "
        "threshold (small, medium, large, a number, or study:ID, a study experiment's fit) through the database",
    )
    add_experiment_options(up, skip=("annotator", "threshold"))
    return root


def default_experiment(settings: Settings, args: argparse.Namespace) -> tuple[int, bool]:
    """The experiment `dapper up` works on: the newest one, or a new running one (id, created). A threshold
    ``study:ID`` is read from this database before the new row's transaction takes its write lock."""
    db = Database(settings.url)
    try:
        with db.session() as s:
            newest = s.scalar(select(ExperimentRow.id).order_by(ExperimentRow.id.desc()).limit(1))
        if newest is not None and args.simulated is None:
            return newest, False
        human = args.simulated is None
        cfg = experiment_config(
            args,
            annotator="human" if human else "simulated",
            threshold="medium" if human else args.simulated,
        )
        label = "human" if human else f"simulated {cfg.threshold:g}"
        kind = "study, " if cfg.kind == "study" else ""
        with db.session() as s:
            row = experiment_row(cfg, name=f"{args.task} ({kind}{label})", status="running")
            s.add(row)
            s.flush()
            return row.id, True
    finally:
        db.dispose()


def serve(settings: Settings, announce: bool = True) -> None:
    import uvicorn

    from server.auth import ensure_token
    from server.main import create_app

    token, generated = ensure_token(settings)
    if announce:
        base = f"http://{settings.host}:{settings.port}"
        print(f"dapper serve: {base} (dashboard {base}/experiments, API docs {base}/docs)", flush=True)
        if generated:
            print(f"  researcher token (generated, kept in {settings.data_dir / 'api_token'}): {token}", flush=True)
    # Open event streams (waiting label pages) would hold a shutdown forever: give them a few seconds.
    uvicorn.run(
        create_app(settings),
        host=settings.host,
        port=settings.port,
        log_level="warning",
        timeout_graceful_shutdown=3,
    )


def up(args: argparse.Namespace, settings: Settings) -> None:
    from server.auth import ensure_token

    token, generated = ensure_token(settings)
    experiment_id, created = default_experiment(settings, args)
    worker = subprocess.Popen([sys.executable, "-m", "trainer.cli", "worker"], env=os.environ.copy())
    base = f"http://{settings.host}:{settings.port}"
    print(f"dapper is up: {base}  (API docs {base}/docs)", flush=True)
    state = "created" if created else "resumed"
    print(f"  experiment {experiment_id} {state}")
    print(f"  annotators label at: {base}/label/{experiment_id}")
    print(f"  dashboard:           {base}/experiments/{experiment_id}#token={token}")
    kept = f" (generated, kept in {settings.data_dir / 'api_token'})" if generated else ""
    print(f"  researcher token{kept}: {token}", flush=True)
    try:
        serve(settings, announce=False)
    finally:
        worker.send_signal(signal.SIGINT)
        try:
            worker.wait(timeout=15)
        except subprocess.TimeoutExpired:
            worker.kill()


def dispatch(args: argparse.Namespace) -> None:
    if args.command in ("serve", "up"):
        settings = Settings()
        overrides = {k: v for k, v in (("host", args.host), ("port", args.port)) if v is not None}
        settings = settings.model_copy(update=overrides)
        if args.command == "serve":
            serve(settings)
        else:
            up(args, settings)
    else:
        run_command(args)


def main(argv: list[str] | None = None) -> int:
    return guarded(dispatch, parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
