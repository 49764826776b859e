"""R_H, D, R_D, the query sampler and the policy archive Pi."""

from trainer.preference.archive import ArchiveEntry, PolicyArchive
from trainer.preference.discriminator import Discriminator, DiscriminatorConfig
from trainer.preference.reward_model import PreferencePairs, PreferenceRewardConfig, PreferenceRewardModel
from trainer.preference.rewards import CombinedReward, DiscriminabilityReward, DistanceReward
from trainer.preference.sampler import QuerySampler

__all__ = [
    "ArchiveEntry",
    "CombinedReward",
    "DiscriminabilityReward",
    "Discriminator",
    "DiscriminatorConfig",
    "DistanceReward",
    "PolicyArchive",
    "PreferencePairs",
    "PreferenceRewardConfig",
    "PreferenceRewardModel",
    "QuerySampler",
]
