"""A feature of one's own: the trunk's forward speed, registered when this module is imported.

    DAPPER_FEATURES=speed_feature PYTHONPATH=docs/examples \
        dapper run --task docs/examples/brisk_posture.toml --preset tiny --out runs/brisk

A feature is a per-step function of the environment's ``StepState`` returning one value per robot (NaN while
there is nothing to measure yet), with the range that normalises it to [0, 1], a default target, and the gait
commands that move it (what the command search moves for a task that judges it). docs/tasks.md has the rest.
"""

import numpy as np

from trainer.features.registry import StepState, feature


@feature(
    "forward_speed",
    unit="m/s",
    low=0.5,
    high=1.5,
    target=1.0,
    commands=("vx",),
    description="trunk speed along its heading",
)
def forward_speed(state: StepState) -> np.ndarray:
    return state.velocity[:, 0]
