"""The `dapper` command line: benchmarks, one experiment, sweeps and reports."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from trainer.campaign.cli import add_campaign_parser, run_campaign_command
from trainer.features.tasks import TASKS, load_task_file
from trainer.loop.config import OPTIONS, ExperimentConfig
from trainer.loop.options import ADVANCED, BASIC, RECORDED, RUN, parse_targets
from trainer.rl.config import PRESETS, TARGET_REWARDS
from trainer.study.cli import add_study_parser, run_study_command
from trainer.study.threshold import resolve_threshold

GROUP_TITLES = {
    BASIC: "experiment",
    ADVANCED: "method hyper-parameters",
    RUN: "this machine",
}


def add_experiment_options(p: argparse.ArgumentParser, skip: tuple[str, ...] = ()) -> None:
    """One flag per ``ExperimentConfig`` setting (``OPTIONS``), with its default and help. Allowed values are
    checked by ``ExperimentConfig.validated``, as for the REST API, so that both say the same thing."""
    groups = {key: p.add_argument_group(title) for key, title in GROUP_TITLES.items()}
    for opt in OPTIONS:
        if opt.name in skip or opt.group == RECORDED:
            continue
        text = opt.help + (
            f"; {'e.g.' if opt.open_choices else 'one of:'} {', '.join(opt.choices)}" if opt.choices else ""
        )
        shown = ("on" if opt.default else "off") if opt.kind == "bool" else (opt.none_means or opt.default)
        kwargs: dict = {"default": opt.default, "help": f"{text} (default: {shown})"}
        if opt.kind == "bool":
            kwargs["action"] = argparse.BooleanOptionalAction
        elif opt.kind in ("int", "float", "targets"):
            kwargs["type"] = {"int": int, "float": float, "targets": parse_targets}[opt.kind]
        groups[opt.group].add_argument(opt.flag, **kwargs)


def experiment_config(args: argparse.Namespace, **fields: object) -> ExperimentConfig:
    """The validated config the flags of ``add_experiment_options`` name, with ``fields`` on top; a threshold
    ``study:ID`` (the configured database's study experiment) or ``study:DIR`` (a study folder) is resolved to its
    fitted number, recorded as ``threshold_source``."""
    given = {opt.name: getattr(args, opt.name) for opt in OPTIONS if hasattr(args, opt.name)} | fields
    if str(given.get("task", "")).endswith(".toml"):  # a task file: its name and targets (docs/tasks.md)
        if given.get("targets") is not None:
            raise ValueError("give the targets in the task file or with --targets, not both")
        task = load_task_file(Path(given["task"]))
        given |= {"task": task.name, "targets": task.targets}
    if "threshold" in given:
        given["threshold"], given["threshold_source"] = resolve_threshold(given["threshold"])
    return ExperimentConfig(**given).validated()


def _experiment_args(p: argparse.ArgumentParser, many: bool) -> None:
    p.add_argument("--out", type=Path, required=True, help="the run's folder (an unfinished run there resumes)")
    if many:
        add_experiment_options(p, skip=("method", "threshold", "seed"))
        p.add_argument("--methods", default="dapper,baseline,dapper-no-rd", help="comma-separated")
        p.add_argument(
            "--thresholds",
            default="medium",
            help="comma-separated: small, medium, large, numbers, or study:DIR / study:ID, which stands for three: "
            "2/3, 1 and 4/3 of the study's fitted threshold, as the paper's 0.2, 0.3 and 0.4",
        )
        p.add_argument("--seeds", default="0,1", help="comma-separated")
        p.add_argument("--jobs", type=int, default=None, help="runs at once (default: one per two cores)")
    else:
        add_experiment_options(p)


def build_parser() -> tuple[argparse.ArgumentParser, argparse._SubParsersAction]:
    """The parser of the trainer's commands and its sub-command group, which ``server.cli`` extends."""
    parser = argparse.ArgumentParser(prog="dapper", description="DAPPER preference-based RL for a quadruped.")
    sub = parser.add_subparsers(dest="command", required=True)
    bench = sub.add_parser("bench", help="benchmarks that print one JSON object")
    bench_sub = bench.add_subparsers(dest="bench", required=True)
    train = bench_sub.add_parser("train", help="train one policy from scratch on the stand-in reward -d_pref")
    train.add_argument("--preset", default="fast", choices=list(PRESETS))
    train.add_argument("--task", default="posture", help=f"one of {', '.join(TASKS)}, or a task file (.toml)")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--iterations", type=int, default=None, help="override the preset's iterations per policy")
    train.add_argument("--video", type=Path, default=None, help="also render an evaluation episode to this .webm")
    reward_help = "stand-in reward: the episode's -d_pref(f(tau)) or each step's -d_pref (default: the learner's own)"
    train.add_argument("--reward", default=None, choices=TARGET_REWARDS, help=reward_help)
    precision = bench_sub.add_parser(
        "precision", help="tasks x seeds on the perfect reward; writes precision.json and precision.md (resumes)"
    )
    precision.add_argument("--preset", default="fast", choices=list(PRESETS))
    precision.add_argument("--tasks", default=",".join(TASKS), help="comma-separated (default: all four)")
    precision.add_argument("--seeds", default="0,1,2,3,4", help="comma-separated (default 0-4)")
    precision.add_argument("--iterations", type=int, default=None, help="override the preset's iterations per policy")
    precision.add_argument("--reward", default=None, choices=TARGET_REWARDS, help=reward_help)
    precision.add_argument("--out", type=Path, default=Path("docs/benchmarks"), help="default docs/benchmarks")
    env = bench_sub.add_parser(
        "envelope", help="the gait controller's reach per feature; writes envelope.json, .md and .png"
    )
    env.add_argument("--preset", default="fast", choices=list(PRESETS))
    env.add_argument("--episodes", type=int, default=64, help="episodes per commanded value (default 64)")
    env.add_argument("--seed", type=int, default=1)
    env.add_argument("--out", type=Path, default=Path("docs/benchmarks"), help="default docs/benchmarks")
    run = sub.add_parser("run", help="one experiment with a scripted annotator; rerun with the same --out resumes")
    _experiment_args(run, many=False)
    sweep = sub.add_parser("sweep", help="methods x thresholds x seeds, each a resumable run under --out")
    _experiment_args(sweep, many=True)
    report = sub.add_parser("report", help="figures (PNG) and a markdown table from run directories")
    report.add_argument("dirs", nargs="+", type=Path)
    report.add_argument("--out", type=Path, default=None, help="where to write (default: the first directory)")
    worker = sub.add_parser("worker", help="run the experiments of the database (DAPPER_DATABASE_URL)")
    worker.add_argument("--once", action="store_true", help="return when no experiment is waiting")
    view = sub.add_parser("view", help="replay a policy's episode in 3D in the browser (viser), until Ctrl-C")
    view.add_argument("--experiment", type=int, required=True, help="experiment id")
    view.add_argument("--policy", type=int, required=True, help="policy id, as /api/v1/experiments/ID/policies lists")
    view.add_argument("--episode", type=int, default=0, help="episode of the policy's trajectory bank (default 0)")
    view.add_argument("--host", default="127.0.0.1")
    view.add_argument("--port", type=int, default=8080, help="default 8080; 0 picks a free port, a busy one the next")
    export = sub.add_parser("export", help="write a policy of the database as ONNX or as its TorchScript file")
    export.add_argument("--experiment", type=int, required=True, help="experiment id")
    export.add_argument("--policy", type=int, required=True, help="policy id, as /api/v1/experiments/ID/policies lists")
    export.add_argument("--format", default="onnx", help="onnx or torchscript (default onnx)")
    export.add_argument("--out", type=Path, default=None, help="file to write (default: experiment_ID_KEY.onnx or .pt)")
    export.add_argument(
        "--check",
        action="store_true",
        help="print how far the ONNX file's actions are from the policy's on recorded observations (needs onnxruntime)",
    )
    add_campaign_parser(sub)
    add_study_parser(sub)
    return parser, sub


def _run(args: argparse.Namespace) -> dict:
    from tqdm import tqdm

    from trainer.loop.experiment import Experiment

    cfg = loop_only(experiment_config(args))
    bar = tqdm(total=cfg.max_queries, desc=f"{cfg.method} {cfg.task}", unit="query")

    def progress(event: dict) -> None:
        bar.n = event.get("queries", bar.n)
        post = {"it": event["iteration"], "phase": event["phase"]}
        if "step" in event:
            post["step"] = f"{event['step']}/{event['steps']}"
        if "d_pref" in event:
            post["d_pref"] = f"{event['d_pref']:.3f}"
        bar.set_postfix(post)
        bar.refresh()

    summary = Experiment(cfg, args.out, progress=progress).run()
    bar.close()
    return summary


def _sweep(args: argparse.Namespace) -> list[dict]:
    from trainer.loop.sweep import run_sweep, sweep_specs
    from trainer.study.threshold import sweep_levels

    base = loop_only(experiment_config(args))
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    thresholds = [level for t in args.thresholds.split(",") if t.strip() for level in sweep_levels(t.strip())]
    return run_sweep(sweep_specs(base, methods, thresholds, _seeds(args.seeds), args.out), args.jobs)


def loop_only(cfg: ExperimentConfig) -> ExperimentConfig:
    """``cfg`` if it is the loop's: these commands run the loop, and a study runs on the platform or as
    `dapper study discriminability`."""
    if cfg.kind != "loop":
        raise ValueError(
            f"kind {cfg.kind} runs on the platform (dapper up --kind study, or the REST API), or headless as "
            "dapper study discriminability; this command runs the loop"
        )
    return cfg


def _seeds(text: str) -> list[int]:
    try:
        seeds = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise ValueError(f"--seeds must be comma-separated integers, got {text!r}") from None
    if not seeds:
        raise ValueError("--seeds names no seed")
    return seeds


def _export(args: argparse.Namespace) -> None:
    from importlib.util import find_spec

    from trainer.export import (
        check_format,
        export_policy,
        load_policy,
        onnx_difference,
        record_observations,
        stored_policy,
    )
    from trainer.store.settings import Settings

    fmt = check_format(args.format)
    if args.check and fmt != "onnx":
        raise ValueError("--check compares an ONNX file with its policy: use --format onnx")
    if args.check and find_spec("onnxruntime") is None:
        raise ValueError("--check runs the ONNX file with onnxruntime: pip install onnxruntime")
    stored = stored_policy(Settings(), args.experiment, args.policy)
    out = export_policy(stored.checkpoint, fmt, args.out or Path(stored.filename(fmt)))
    print(out)
    if args.check:
        policy = load_policy(stored.checkpoint)
        obs = record_observations(policy)
        print(f"max |ONNX - TorchScript| = {onnx_difference(out, policy, obs):.3g} on {len(obs)} recorded observations")


def run_command(args: argparse.Namespace) -> None:
    """Carry out one of the trainer's commands; ValueError for bad input."""
    if args.command == "bench" and args.bench == "train":
        if args.video is not None and args.video.suffix.lower() != ".webm":
            raise ValueError(f"--video must end in .webm, got {args.video}")
        from trainer.bench import bench_train

        result = bench_train(args.preset, args.task, args.seed, args.video, args.iterations, args.reward)
        print(json.dumps(result, indent=2))
    elif args.command == "bench" and args.bench == "precision":
        from trainer.bench import bench_precision

        tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
        result = bench_precision(args.preset, tasks, _seeds(args.seeds), args.out, args.iterations, args.reward)
        print(json.dumps(result, indent=2))
    elif args.command == "bench" and args.bench == "envelope":
        if args.episodes < 1:
            raise ValueError(f"--episodes must be at least 1, got {args.episodes}")
        from trainer.envelope import bench_envelope

        print(json.dumps(bench_envelope(args.preset, args.out, args.episodes, args.seed), indent=2))
    elif args.command == "run":
        print(json.dumps(_run(args), indent=2))
    elif args.command == "sweep":
        print(json.dumps(_sweep(args), indent=2))
    elif args.command == "report":
        from trainer.loop.report import write_report

        report = write_report(args.dirs, args.out or args.dirs[0])
        for path in report.written:
            print(path)
        for path, why in report.skipped.items():
            print(f"skipped {path}: {why}")
    elif args.command == "worker":
        from trainer.worker import Worker

        worker = Worker()
        print(f"dapper worker {worker.id} on {worker.settings.url}", file=sys.stderr)
        worker.run_forever(once=args.once)
    elif args.command == "view":
        from trainer.viewer import view

        view(args.experiment, args.policy, args.episode, args.host, args.port)
    elif args.command == "export":
        _export(args)
    elif args.command == "campaign":
        run_campaign_command(args)
    elif args.command == "study":
        run_study_command(args)


def guarded(action, args: argparse.Namespace) -> int:
    """Run ``action(args)`` with bad input as a one-line error (exit 2), never a traceback."""
    try:
        action(args)
    except ValueError as err:
        print(f"dapper: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("dapper: interrupted; run the same command again to resume", file=sys.stderr)
        return 130
    return 0


def main(argv: list[str] | None = None) -> int:
    parser, _ = build_parser()
    return guarded(run_command, parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
