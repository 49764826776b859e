"""A study of the gait controller at a few fixed commands (`dapper bench envelope` has the full per-feature map).

Each row holds one constant action (all other dimensions 0) for 64 episodes of 128 steps on each of two seeds
and prints the features, the constraint budgets it spends, the share of episodes within every budget, and the
share of steps outside the forward-velocity margin per 16-step block, so one can see whether violations are a
transient (a crouch) or a steady state (a long cycle's sway), and d_pref of the features to the gait tasks'
targets: the best a policy could do by holding one command. It also prints how late each foot lands on its
clock (the clock's phase at touchdown, 0 = stance start), which is what moves the measured phase differences
away from the commanded ones. Each command runs with the controller's defaults and without the inverted-pendulum
compensation of ``GaitControllerConfig.pendulum_compensation``. Last, the neutral command under a
fresh fast-preset policy's exploration noise (all of it, then one group of action dimensions at a time): the
constraint budgets a stochastic policy spends before it has learned anything.
Usage: python scripts/controller_envelope.py
"""

from __future__ import annotations

import numpy as np

from trainer.features.extractor import d_pref
from trainer.features.tasks import get_task
from trainer.rl.config import get_preset
from trainer.rl.constraints import CONSTRAINT_NAMES
from trainer.rl.evaluate import Rollout, generate_trajectories
from trainer.rl.policy import Policy
from trainer.sim.env import QuadrupedEnv
from trainer.sim.gait import GAIT_EXPLORATION, N_GAIT_ACTIONS

# (label, body-height action, cycle action): 0.52 m / 0.40 s neutral, 0.30 m is crawl's f*, 0.50 s the cycle f*.
COMMANDS = [
    ("neutral", 0.0, 0.0),
    ("cycle 0.44 s", 0.0, 0.1),
    ("cycle 0.48 s", 0.0, 0.2),
    ("cycle 0.5 s", 0.0, 0.25),
    ("height 0.30 m", -0.815, 0.0),
]
CONTROLLERS = [("defaults", {}), ("no pendulum compensation", {"pendulum_compensation": 0.0})]
CFG = get_preset("fast")
GAIT_TASKS = ("trot_only", "normal", "crawl")
LEGS = ("FL", "FR", "RL", "RR")
NOISE_GROUPS = {
    "all": range(N_GAIT_ACTIONS),
    "height": [0],
    "incline": [1],
    "cycle": [2],
    "phase offsets": [3, 4, 5],
    "speed, lateral, yaw rate, swing": [6, 7, 8, 9],
    "foot residuals": range(10, N_GAIT_ACTIONS),
}


def _action(height: float, cycle: float) -> np.ndarray:
    action = np.zeros(N_GAIT_ACTIONS)
    action[0], action[2] = height, cycle
    return action


def envelope(
    height: float, cycle: float, overrides: dict[str, float], seed: int, action_std: np.ndarray | None = None
) -> Rollout:
    policy = Policy.constant(_action(height, cycle), {"kind": "constant"})
    return generate_trajectories(policy, CFG, CFG.eval_episodes, seed, action_std=action_std, gait_overrides=overrides)


def touchdown_lateness(height: float, cycle: float, overrides: dict[str, float], seed: int) -> np.ndarray:
    """Mean clock phase of each leg (cycle fraction) at the steps where its foot touched down, after 20 steps.

    The clock advances at the start of a step and a touchdown happens somewhere within it, so the landing
    phase is estimated as the phase read before ``step`` plus half a step's advance; on time reads about 0.
    """
    action = np.broadcast_to(_action(height, cycle), (CFG.eval_episodes, N_GAIT_ACTIONS))
    late: list[list[float]] = [[] for _ in LEGS]
    with QuadrupedEnv(
        CFG.eval_episodes, CFG.action_space, CFG.episode_length, seed=seed, gait_overrides=overrides
    ) as env:
        env.reset()
        contact = np.ones((CFG.eval_episodes, 4), dtype=bool)
        for t in range(CFG.episode_length):
            ctl = env.controller
            phase = (ctl.phase + 0.5 * ctl.cfg.dt / ctl.cycle[:, None] + 0.5) % 1.0 - 0.5
            batch = env.step(action)
            landed = batch.foot_contact & ~contact & ~batch.done[:, None]
            contact = batch.foot_contact
            if t >= 20:
                for leg in range(4):
                    late[leg] += phase[landed[:, leg], leg].tolist()
    return np.array([np.mean(x) for x in late])


def main() -> None:
    for label, height, cycle in COMMANDS:
        for name, overrides in CONTROLLERS:
            runs = [envelope(height, cycle, overrides, seed) for seed in (1, 2)]
            sat = [float(r.within_budgets(CFG.cost_limit).mean()) for r in runs]
            f_pi = np.nanmean(np.concatenate([r.episode_features for r in runs]), axis=0)
            costs = np.concatenate([r.costs for r in runs]).mean(axis=0)
            outside = np.concatenate([np.abs(r.velocity_x - 1.0) > 0.2 for r in runs])
            blocks = outside.mean(axis=0).reshape(-1, 16).mean(axis=1)
            print(f"{label}, {name}: features {np.round(f_pi, 2).tolist()}")
            falls = np.mean([r.fell for r in runs])
            print(f"  satisfaction {sat[0]:.2f} / {sat[1]:.2f} (seeds 1 / 2), falls {falls:.2f}")
            print(f"  mean steps outside: {dict(zip(CONSTRAINT_NAMES, np.round(costs, 2).tolist(), strict=True))}")
            print(f"  share outside the vx margin per 16 steps: {np.round(blocks, 2).tolist()}")
            d = {task: round(float(d_pref(f_pi, get_task(task))), 3) for task in GAIT_TASKS}
            print(f"  d_pref of these features: {d}")
            late = touchdown_lateness(height, cycle, overrides, seed=1)
            print(f"  touchdown clock phase: {dict(zip(LEGS, np.round(late, 3).tolist(), strict=True))}")
    for group, dims in NOISE_GROUPS.items():
        std = np.zeros(N_GAIT_ACTIONS)
        std[list(dims)] = CFG.init_std * GAIT_EXPLORATION[list(dims)]
        runs = [envelope(0.0, 0.0, {}, seed, action_std=std) for seed in (1, 2)]
        costs = np.concatenate([r.costs for r in runs]).mean(axis=0)
        sat = np.mean([r.within_budgets(CFG.cost_limit).mean() for r in runs])
        print(f"neutral, defaults, exploration noise on {group}: satisfaction {sat:.2f}, mean steps outside:")
        print(f"  {dict(zip(CONSTRAINT_NAMES, np.round(costs, 2).tolist(), strict=True))}")


if __name__ == "__main__":
    main()
