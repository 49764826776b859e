"""Features: the registry (the paper's six, dapper's own, plugins'), the per-step extractor, f(pi), d_pref, tasks."""

from trainer.features.extractor import FeatureExtractor, d_disc, d_pref, policy_features
from trainer.features.registry import FeatureSpec, StepState, feature, register
from trainer.features.tasks import FEATURE_NAMES, FEATURES, TASKS, Task, get_task, normalise

__all__ = [
    "FEATURES",
    "FEATURE_NAMES",
    "TASKS",
    "FeatureExtractor",
    "FeatureSpec",
    "StepState",
    "Task",
    "d_disc",
    "d_pref",
    "feature",
    "get_task",
    "normalise",
    "policy_features",
    "register",
]
