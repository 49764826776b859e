"""Run a tiny experiment through dapper's REST API with the Python client, and look at its labels.

Against a running platform (``dapper up``, or ``dapper serve`` with a ``dapper worker``):

    python docs/examples/client_example.py --url http://127.0.0.1:8000 --token "$(cat data/api_token)"

It creates a ``tiny`` experiment answered by the simulated annotator, starts it, follows it to its end with a
progress bar (about a minute on 2 cores; the worker serves it by turns with any other running experiment), then
prints the first labels and the share of "can't decide" (most of them on ``tiny``, whose policies barely train).
"""

from __future__ import annotations

import argparse

from dapper_client import DapperClient, DapperError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--url", default="http://127.0.0.1:8000", help="the server's root (default: %(default)s)")
    parser.add_argument("--token", help="the researcher token (default: DAPPER_API_TOKEN)")
    parser.add_argument("--max-queries", type=int, default=10, help="labels to collect, 5 per iteration")
    parser.add_argument("--timeout", type=float, default=900, help="seconds to wait for the end (default: %(default)s)")
    args = parser.parse_args(argv)

    with DapperClient(args.url, token=args.token) as dapper:
        experiment = dapper.create_experiment(
            name="client example",
            preset="tiny",
            annotator="simulated",
            max_queries=args.max_queries,
            queries_per_iteration=5,
            seed_queries=0,
        )
        dapper.start(experiment.id)
        done = dapper.wait(experiment.id, timeout=args.timeout, progress_bar=True)
        labels = dapper.labels(experiment.id)

    print(f"experiment {done.id} {done.status}: {done.labels} labels over {done.metrics['iterations']} iterations")
    print(labels[["query_id", "iteration", "policy_x", "policy_i", "y", "choice", "answered_at"]].head().to_string())
    print(f"can't decide: {(labels['y'] == 0.5).mean():.0%} of {len(labels)} labels")
    return 0


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except DapperError as err:
        raise SystemExit(f"dapper: {err}") from None
