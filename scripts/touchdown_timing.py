"""When the feet of a held gait command touch down, timed at the physics step (5 ms).

Prints how far RR's touchdowns fall from FL's (the FL-RR phase feature's error on a trot) and how late each
foot lands after the controller's clock puts it in stance, from 40 policy steps on. Usage:
    python scripts/touchdown_timing.py --command 0.193 -0.06 0.242 -0.013 -0.006 0.002 0 0 0 0
(the ten gait commands: height, incline, cycle, three phase offsets, vx, vy, yaw rate, swing height).
"""

from __future__ import annotations

import argparse

import numpy as np

from trainer.sim.env import QuadrupedEnv
from trainer.sim.gait import N_COMMANDS, N_GAIT_ACTIONS


def touchdowns(contacts: np.ndarray, min_air: int) -> list[int]:
    """Physics-step indices at which a foot lands after at least ``min_air`` physics steps in the air."""
    air, out = 0, []
    for k in range(1, len(contacts)):
        if contacts[k] and not contacts[k - 1] and air >= min_air:
            out.append(k)
        air = 0 if contacts[k] else air + 1
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--command", type=float, nargs=N_COMMANDS, default=[0.0] * N_COMMANDS)
    parser.add_argument("--episodes", type=int, default=64)
    parser.add_argument("--steps", type=int, default=128)
    parser.add_argument("--seed", type=int, default=10_000)
    args = parser.parse_args()
    action = np.zeros((args.episodes, N_GAIT_ACTIONS))
    action[:, :N_COMMANDS] = args.command
    with QuadrupedEnv(args.episodes, "gait", args.steps, seed=args.seed) as env:
        env.reset()
        contacts, phase, cycle = [], [], []
        for _ in range(args.steps):
            env.step(action)
            contacts.append(env.substep_contacts)
            phase.append(env.controller.phase.copy())
            cycle.append(env.controller.cycle.copy())
        sub = env.decimation
        dt = env.dt / sub
    touch = np.concatenate(contacts, axis=1)  # (E, steps * decimation, 4)
    phase, cycle = np.stack(phase, 1), np.stack(cycle, 1)
    start = 40 * sub
    gaps, late = [], {0: [], 1: [], 2: [], 3: []}
    for e in range(args.episodes):
        lands = {foot: [k for k in touchdowns(touch[e, :, foot], 2 * sub) if k >= start] for foot in (0, 1, 2, 3)}
        for k in lands[3]:
            if lands[0]:
                nearest = min(lands[0], key=lambda j: abs(j - k))
                if abs(nearest - k) * dt < 0.1:
                    gaps.append((k - nearest) * dt * 1000)
        for foot, ks in lands.items():
            for k in ks:
                step, within = divmod(k, sub)
                stance_for = ((phase[e, step, foot] + 0.5) % 1.0 - 0.5) * cycle[e, step] + within * dt
                late[foot].append(stance_for * 1000)
    g = np.array(gaps)
    print(
        f"RR - FL touchdown [ms] over {len(g)} pairs: mean {g.mean():.1f}, sd {g.std():.1f}, "
        f"mean |.| {np.abs(g).mean():.1f}, within 5 ms {np.mean(np.abs(g) <= 5):.2f}"
    )
    for foot, name in ((0, "FL"), (1, "FR"), (2, "RL"), (3, "RR")):
        v = np.array(late[foot])
        q = np.percentile(v, [5, 25, 50, 75, 95]).round(0)
        print(
            f"{name} lands after the clock's stance start [ms]: mean {v.mean():.1f}, sd {v.std():.1f}, "
            f"5/25/50/75/95 % {q.tolist()}"
        )


if __name__ == "__main__":
    main()
