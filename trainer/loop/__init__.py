"""The DAPPER loop, the compared methods, sweeps and reports."""

from trainer.loop.config import ExperimentConfig, read_jsonl
from trainer.loop.experiment import Experiment, run_experiment
from trainer.loop.methods import METHODS, Method, get_method

__all__ = ["METHODS", "Experiment", "ExperimentConfig", "Method", "get_method", "read_jsonl", "run_experiment"]
