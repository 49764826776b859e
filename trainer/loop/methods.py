"""The methods compared in the paper, as data: each names its policy learner, its query maker and its diversity
term, plus SURF's extras to R_H's fit. Light on purpose (no torch): configurations and reports read it."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Method:
    """A method as the parts it is made of; the loop builds each part from its name."""

    name: str
    learner: str
    """How pi_i comes to be (``trainer.loop.learners.LEARNERS``): "fresh-ppo" (a new policy after every reward
    update), "continued-ppo" (one policy whose training goes on) or "sac" (PEBBLE's relabelled replay buffer)."""
    queries: str
    """Where query pairs come from (``trainer.loop.experiment``): "policy-to-policy" (the new policy against
    an archived one, DAPPER) or "within-policy" (two episodes of one policy)."""
    diversity: str | None
    """R_D: "discriminator" (D), "distance" (Ours-DM's feature distance) or None (beta = 0)."""
    pseudo_labels: bool = False
    """SURF: confident predictions on unlabelled pairs become labels."""
    crop: bool = False
    """SURF: temporal cropping of both sides of every training pair."""
    reward_form: str = "mlp"
    """R_H's form (``trainer.preference.reward_model``): the paper's MLP or an ideal point."""
    probes: str | None = None
    """Up to half of every iteration's queries ask the new policy against probe policies placed about one annotator
    threshold away from it (``trainer.loop.probes``): "staircase" (along each task feature, the distance a
    staircase on their answers) or "margin" (along every task feature at once, the distance R_H's fitted
    indifference margin; an ideal-point R_H only); None for no probes."""
    description: str = ""

    @property
    def policy_to_policy(self) -> bool:
        return self.queries == "policy-to-policy"


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method(
            "dapper",
            "fresh-ppo",
            "policy-to-policy",
            "discriminator",
            description="DAPPER: policy-to-policy queries, R_D from D",
        ),
        Method("dapper-no-rd", "fresh-ppo", "policy-to-policy", None, description="Ours w/o R_D (beta = 0)"),
        Method(
            "dapper-dm",
            "fresh-ppo",
            "policy-to-policy",
            "distance",
            description="Ours-DM: R_D = mean feature distance, maximised",
        ),
        Method(
            "baseline", "continued-ppo", "within-policy", None, description="PbRL baseline: one policy, episode pairs"
        ),
        Method(
            "surf",
            "continued-ppo",
            "within-policy",
            None,
            pseudo_labels=True,
            crop=True,
            description="SURF: baseline + pseudo-labels (tau 0.95) + temporal cropping",
        ),
        Method(
            "pebble",
            "sac",
            "within-policy",
            None,
            description="PEBBLE: state-entropy pre-training, SAC, buffer relabelled after each reward update",
        ),
        Method(
            "dapper-probes",
            "fresh-ppo",
            "policy-to-policy",
            "discriminator",
            probes="staircase",
            description="DAPPER + threshold probes: probes one staircase threshold either side of the new policy",
        ),
        Method(
            "dapper-ideal",
            "fresh-ppo",
            "policy-to-policy",
            "discriminator",
            reward_form="ideal-point",
            description="DAPPER with R_H an ideal point: minus a weighted L1 distance from a learned target",
        ),
        Method(
            "dapper-ideal-probes",
            "fresh-ppo",
            "policy-to-policy",
            "discriminator",
            reward_form="ideal-point",
            probes="margin",
            description="dapper-ideal + probes just past R_H's fitted margin, every task feature moved at once",
        ),
    )
}


def get_method(name: str) -> Method:
    key = name.strip().lower()
    if key in METHODS:
        return METHODS[key]
    raise ValueError(f"unknown method {name!r}; choose one of: {', '.join(METHODS)}")
