"""The methods compared in the paper, as data: what differs between them is where query pairs come from,
whether each policy starts from scratch, what R_D is, and SURF's extras."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Method:
    name: str
    policy_to_policy: bool
    """Queries pair the new policy with an archived one (DAPPER); otherwise two episodes of one policy."""
    from_scratch: bool
    """A fresh policy after every reward update; otherwise one policy whose training continues."""
    diversity: str | None
    """R_D: "discriminator" (D), "distance" (Ours-DM's feature distance) or None (beta = 0)."""
    pseudo_labels: bool = False
    """SURF: confident predictions on unlabelled pairs become labels."""
    crop: bool = False
    """SURF: temporal cropping of both sides of every training pair."""
    off_policy: bool = False
    """PEBBLE: state-entropy pre-training, then SAC on a replay buffer relabelled after each reward update."""
    description: str = ""


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method("dapper", True, True, "discriminator", description="DAPPER: policy-to-policy queries, R_D from D"),
        Method("dapper-no-rd", True, True, None, description="Ours w/o R_D (beta = 0)"),
        Method("dapper-dm", True, True, "distance", description="Ours-DM: R_D = mean feature distance, maximised"),
        Method("baseline", False, False, None, description="PbRL baseline: one policy, episode pairs"),
        Method(
            "surf",
            False,
            False,
            None,
            pseudo_labels=True,
            crop=True,
            description="SURF: baseline + pseudo-labels (tau 0.95) + temporal cropping",
        ),
        Method(
            "pebble",
            False,
            False,
            None,
            off_policy=True,
            description="PEBBLE: state-entropy pre-training, SAC, buffer relabelled after each reward update",
        ),
    )
}


def get_method(name: str) -> Method:
    key = name.strip().lower()
    if key in METHODS:
        return METHODS[key]
    raise ValueError(f"unknown method {name!r}; choose one of: {', '.join(METHODS)}")
