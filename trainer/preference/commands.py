"""Gait commands on a task's features: where the archive's seed policies sit and where from-scratch policies start.

Numpy only, apart from the policies that send them (``archive.seed_policy``), so that the configuration, the
command line and the server can validate a seed design without importing torch.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from trainer.features.tasks import FEATURES, Task
from trainer.sim.gait import COMMAND_NAMES, N_GAIT_ACTIONS

FEATURE_ACTIONS = {f.name: [COMMAND_NAMES.index(c) for c in f.commands] for f in FEATURES}
"""Gait action dimensions that command each feature (its spec's ``commands``)."""
PHASE_ACTIONS = COMMAND_NAMES.index("offset_fr")
"""Gait action dimensions from here to the speed commands command the phase offsets."""
SPEED_ACTIONS = COMMAND_NAMES.index("vx")
SEED_DESIGNS = ("stratified", "uniform", "corners")
SEED_COMMAND_RANGE = 0.8
"""Seed policies' commands are uniform in +-0.8 of the action range: the extremes trip the controller."""


def feature_commands(task: Task) -> list[int]:
    """The gait action dimensions that command the task's features (what the command search moves), in order."""
    return sorted({d for name in task.feature_names for d in FEATURE_ACTIONS[name]})


def random_command(task: Task, rng: np.random.Generator, spread: float) -> np.ndarray:
    """A gait action that is 0 except on the dimensions commanding the task's features, drawn uniformly in
    +-``spread`` there."""
    action = np.zeros(N_GAIT_ACTIONS)
    dims = feature_commands(task)
    action[dims] = rng.uniform(-spread, spread, len(dims))
    return action


def seed_commands(task: Task, n: int, design: str, seed_of: Callable[..., int]) -> np.ndarray:
    """n gait commands (n, N_GAIT_ACTIONS) for the archive's seed policies on the task's features.

    "stratified": a Latin hypercube in +-0.8, i.e. each feature's range cut into n equal strata with one seed in
    each, from the generator ``seed_of("seed-design")``. Independent uniform draws ("uniform", one generator
    ``seed_of("seed-policy", k)`` per seed, kept so that stored runs of that design replay) can put every extreme
    seed on the same side of a feature, and then R_H only learns "away from that side" and its optimum sits in a
    corner of the box; stratified seeds put partners far out on both sides of every feature
    (docs/results/README.md, second extension).

    "corners": the corners of that box (+-0.8 on every task feature; all of them when there are at most n,
    else n distinct ones drawn from ``seed_of("seed-design")``), the rest a stratified fill. A pair is decided
    only when the two d_pref differ by more than the threshold, and the corners are the commands farthest from f*
    that the robot walks without falling, so a learned policy far from f* still has a partner the threshold can
    tell apart, which a Latin hypercube's seeds need not give (docs/results/README.md).
    """
    if design == "uniform":
        rngs = [np.random.default_rng(seed_of("seed-policy", k)) for k in range(n)]
        return np.stack([random_command(task, rng, SEED_COMMAND_RANGE) for rng in rngs])
    rng = np.random.default_rng(seed_of("seed-design"))
    dims = feature_commands(task)
    commands = np.zeros((n, N_GAIT_ACTIONS))
    corners = 0
    if design == "corners":
        # A phase offset's two signs lead and lag its partner's touchdown by the same share of a cycle, equally
        # far from the table's target on the circle: one sign each, so that corners differ where it matters.
        sided = [d for d in dims if not PHASE_ACTIONS <= d < SPEED_ACTIONS]
        k = len(sided)
        signs = np.ones((2**k, len(dims)))
        signs[:, [dims.index(d) for d in sided]] = 2.0 * ((np.arange(2**k)[:, None] >> np.arange(k)) & 1) - 1.0
        if len(signs) > n:
            signs = signs[np.sort(rng.choice(len(signs), n, replace=False))]
        corners = len(signs)
        commands[:corners, dims] = SEED_COMMAND_RANGE * signs
    fill = n - corners
    strata = np.stack([rng.permutation(fill) for _ in dims], axis=1)
    unit = (strata + rng.uniform(size=strata.shape)) / max(fill, 1)
    commands[corners:, dims] = SEED_COMMAND_RANGE * (2.0 * unit - 1.0)
    return commands
