"""The `dapper` command line."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from trainer.features.tasks import TASKS
from trainer.rl.config import PRESETS


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dapper", description="DAPPER preference-based RL for a quadruped.")
    sub = parser.add_subparsers(dest="command", required=True)
    bench = sub.add_parser("bench", help="benchmarks that print one JSON object")
    bench_sub = bench.add_subparsers(dest="bench", required=True)
    train = bench_sub.add_parser("train", help="train one policy from scratch on the stand-in reward -d_pref")
    train.add_argument("--preset", default="fast", choices=list(PRESETS))
    train.add_argument("--task", default="posture", choices=list(TASKS))
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--iterations", type=int, default=None, help="override the preset's PPO iterations")
    train.add_argument("--video", type=Path, default=None, help="also render an evaluation episode to this .webm")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.command == "bench" and args.bench == "train":
        if args.video is not None and args.video.suffix.lower() != ".webm":
            print(f"dapper: error: --video must end in .webm, got {args.video}", file=sys.stderr)
            return 2
        from trainer.bench import bench_train

        print(json.dumps(bench_train(args.preset, args.task, args.seed, args.video, args.iterations), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
