"""Table feature_extractor: per-step gait and posture features, f(pi), d_pref and the four tasks."""

from trainer.features.extractor import FeatureExtractor, d_disc, d_pref, policy_features
from trainer.features.tasks import FEATURE_NAMES, FEATURES, TASKS, FeatureSpec, Task, get_task, normalise

__all__ = [
    "FEATURES",
    "FEATURE_NAMES",
    "TASKS",
    "FeatureExtractor",
    "FeatureSpec",
    "Task",
    "d_disc",
    "d_pref",
    "get_task",
    "normalise",
    "policy_features",
]
