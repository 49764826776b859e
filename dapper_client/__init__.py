"""A small typed Python client for dapper's REST API: create and start experiments, follow their progress, read
their iterations, policies, queries and labels (as a pandas DataFrame), download policies.

    from dapper_client import DapperClient

    with DapperClient("http://127.0.0.1:8000", token="...") as dapper:
        experiment = dapper.create_experiment(preset="tiny", annotator="simulated", max_queries=10)
        dapper.start(experiment.id)
        dapper.wait(experiment.id, progress_bar=True)
        labels = dapper.labels(experiment.id)
"""

from dapper_client.client import DapperClient, DapperError
from dapper_client.models import Experiment, Iteration, Policy, Progress, Query

__all__ = ["DapperClient", "DapperError", "Experiment", "Iteration", "Policy", "Progress", "Query"]
