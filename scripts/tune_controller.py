"""Tune the gait controller's gains for walking within the constraint budgets across the tasks' commands.

The controller is part of the environment (every policy is trained from scratch on top of it), so its gains are
chosen once, offline, by CMA-ES: each candidate walks one episode per robot at five commanded gaits (Posture's
45 cm; Normal's 55 cm at a 0.5 s cycle; Crawl's 30 cm at 0.5 s; Trot Only's 0.5 s at the nominal 52 cm; the
nominal gait), 64 robots each, and scores the mean share of episodes within every constraint budget without a
fall (the benchmark's constraint satisfaction), less a small charge per step outside the velocity margins.
Every candidate sees the same start states and seeds (common random numbers); the best is then checked on a
second seed. Writes the progress and the best gains as JSON lines to ``--out``.
Usage: python scripts/tune_controller.py --generations 25 --out /tmp/tune.jsonl
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cma
import numpy as np

from trainer.envelope import command_action
from trainer.rl.constraints import step_costs
from trainer.sim.env import QuadrupedEnv
from trainer.sim.gait import GaitControllerConfig

GAITS = {
    "posture": (0.45, 0.40),
    "normal": (0.55, 0.50),
    "crawl": (0.30, 0.50),
    "trot": (0.52, 0.50),
    "nominal": (0.52, 0.40),
}
"""Commanded (body height [m], gait cycle [s]) of each scored gait."""
ROBOTS = 64
# name -> (how the search coordinate x in [-1, 1] maps to the field); log2 factors of the default unless noted.
SEARCH = {
    "speed_integral": 1.0,
    "speed_proportional": 1.0,
    "raibert_x": 1.5,
    "raibert_y": 1.0,
    "pendulum_compensation": "linear",
    "roll_p": 1.0,
    "roll_d": 1.0,
    "pitch_p": 1.0,
    "pitch_d": 1.0,
    "height_d": 1.0,
    "swing_height": 0.5,
    "phase_coupling": 1.0,
    "smoothing": 0.8,
    "yaw_rate_gain": 1.0,
}


def overrides(x: np.ndarray) -> dict:
    """Controller fields for a search point (0 = the defaults)."""
    f = dict(zip(SEARCH, x, strict=True))
    d = GaitControllerConfig  # the class holds the field defaults

    def scale(name: str, default: float) -> float:
        return float(default * 2.0 ** (SEARCH[name] * f[name]))

    return {
        "speed_integral": scale("speed_integral", d.speed_integral),
        "speed_proportional": scale("speed_proportional", d.speed_proportional),
        "raibert_gain": (scale("raibert_x", d.raibert_gain[0]), scale("raibert_y", d.raibert_gain[1])),
        "pendulum_compensation": float(np.clip(d.pendulum_compensation + 0.5 * f["pendulum_compensation"], 0, 1)),
        "roll_pd": (scale("roll_p", d.roll_pd[0]), scale("roll_d", d.roll_pd[1])),
        "pitch_pd": (scale("pitch_p", d.pitch_pd[0]), scale("pitch_d", d.pitch_pd[1])),
        "height_pd": (d.height_pd[0], scale("height_d", d.height_pd[1])),
        "swing_height": scale("swing_height", d.swing_height),
        "phase_coupling": float(min(scale("phase_coupling", d.phase_coupling), 1.0)),
        "smoothing": float(min(scale("smoothing", d.smoothing), 1.0)),
        "yaw_rate_gain": scale("yaw_rate_gain", d.yaw_rate_gain),
    }


def score(over: dict, seed: int) -> tuple[float, dict]:
    """Mean constraint satisfaction over the gaits, less 0.002 per velocity step outside its margin."""
    n = ROBOTS * len(GAITS)
    try:
        env = QuadrupedEnv(n, "gait", 128, seed=seed, gait_overrides=over)
    except ValueError:
        return -1.0, {}
    with env:
        gaits = [command_action("body_height", 100 * h) + command_action("gait_cycle_fl", c) for h, c in GAITS.values()]
        action = np.repeat(np.stack(gaits), ROBOTS, axis=0)
        env.reset()
        costs = np.zeros((n, 4))
        fell = np.zeros(n, dtype=bool)
        running = np.ones(n, dtype=bool)
        for _ in range(128):
            batch = env.step(action)
            costs += np.where(running[:, None], step_costs(batch, 128), 0.0)
            fell |= batch.fell & running
            running &= ~batch.done
    within = ((costs <= 10).all(axis=1) & ~fell).reshape(len(GAITS), ROBOTS).mean(axis=1)
    steps = costs[:, :3].sum(axis=1).reshape(len(GAITS), ROBOTS).mean(axis=1)
    per_gait = {g: (round(float(w), 3), round(float(s), 1)) for g, w, s in zip(GAITS, within, steps, strict=True)}
    return float(within.mean() - 0.002 * steps.mean()), per_gait


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--generations", type=int, default=25)
    parser.add_argument("--popsize", type=int, default=12)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    start = time.perf_counter()
    es = cma.CMAEvolutionStrategy(
        np.zeros(len(SEARCH)),
        0.4,
        {"popsize": args.popsize, "seed": args.seed, "bounds": [-1, 1], "verbose": -9, "verb_log": 0},
    )
    base, per_gait = score(overrides(np.zeros(len(SEARCH))), args.seed)
    best = (base, np.zeros(len(SEARCH)), per_gait)
    with args.out.open("a") as log:
        log.write(json.dumps({"generation": -1, "score": base, "per_gait": per_gait}) + "\n")
        for g in range(args.generations):
            xs = es.ask()
            results = [score(overrides(np.asarray(x)), args.seed) for x in xs]
            es.tell(xs, [-r[0] for r in results])
            k = int(np.argmax([r[0] for r in results]))
            if results[k][0] > best[0]:
                best = (results[k][0], np.asarray(xs[k]), results[k][1])
            row = {
                "generation": g,
                "wall_s": round(time.perf_counter() - start, 1),
                "best_score": round(best[0], 4),
                "best_per_gait": best[2],
                "best_overrides": overrides(best[1]),
                "mean_overrides": overrides(es.result.xfavorite),
            }
            log.write(json.dumps(row) + "\n")
            log.flush()
        for name, x in (("best", best[1]), ("mean", es.result.xfavorite)):
            for check in (args.seed, args.seed + 100):
                s, per = score(overrides(np.asarray(x)), check)
                log.write(json.dumps({"check": name, "seed": check, "score": s, "per_gait": per}) + "\n")
        log.flush()


if __name__ == "__main__":
    main()
