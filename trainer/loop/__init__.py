"""The DAPPER loop, the compared methods, sweeps and reports."""

from trainer.loop.experiment import Experiment, ExperimentConfig, read_jsonl, run_experiment
from trainer.loop.methods import METHODS, Method, get_method

__all__ = ["METHODS", "Experiment", "ExperimentConfig", "Method", "get_method", "read_jsonl", "run_experiment"]
