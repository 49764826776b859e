"""A batch of E quadrupeds stepped together on all cores with ``mujoco.rollout``.

The environment is numpy-only: it knows the robot, the gait controller, resets, observations and what a step
measured (features, constraint quantities, contacts). Rewards and costs are the learner's business
(``trainer.rl``), so that R_H and R_D plug in without touching the simulation.

How an episode starts, and why: the paper's velocity constraint allows 10 out-of-margin steps in a 128-step
episode (0.2 s), less than a standing robot needs to reach 1 m/s. Episodes therefore start *walking*. When the
policy drives the gait controller, the environment first lets every robot walk for ``warmup_steps`` from a
planted start (trunk at a random height in ``init_height`` moving at ``init_speed`` m/s, feet under the hips, the
gait clock at a random phase) with random constant height, incline and cycle commands, and keeps the states of
the robots still up as a pool of start states (with the controller's clock and filters); each episode starts
from one of them, turned to heading 0 at the origin. A planted start alone spends the velocity budget, because
the robot first brakes (docs/benchmarks.md, evidence behind the code's defaults). Joint-space policies start
planted.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trainer.features.extractor import FeatureExtractor
from trainer.features.tasks import normalise
from trainer.sim.gait import GAIT_EXPLORATION, N_GAIT_ACTIONS, GaitController, GaitControllerConfig
from trainer.sim.kinematics import (
    GEOMETRY,
    facing_forward,
    leg_fk,
    quat_to_mat,
    rot_z,
    rotate,
    rotate_back,
    stand_pose,
    yaw_pitch_roll,
)
from trainer.sim.physics import BatchedPhysics

MODEL_PATH = Path(__file__).parent / "assets" / "quadruped.xml"
ACTION_SPACES = ("gait", "joint")
WARMUP_SPREAD = 0.2
"""Largest |action| of the random constant height, incline and cycle commands that start states walk with."""


@dataclass
class StepBatch:
    """What one batched step measured. Per-step quantities describe the step just taken (before any reset)."""

    obs: np.ndarray
    """Policy observations (N, obs_dim) for the *next* action; rows of finished episodes are already reset."""
    privileged: np.ndarray
    """Critic-only observations (N, priv_dim): body height and normalised features with a validity mask."""
    features: np.ndarray
    """Per-step features (N, N_FEATURES) in table units; NaN where a gait feature has no measurement yet."""
    velocity: np.ndarray
    """Trunk velocity in the yaw-aligned frame (N, 2): forward x and lateral y [m/s]."""
    yaw_deg: np.ndarray
    """Heading relative to the episode's start [deg] (N,)."""
    collisions: np.ndarray
    """Number of trunk/thigh/shank bodies touching the ground (N,)."""
    foot_contact: np.ndarray
    """Foot contacts LF, RF, LH, RH (N, 4)."""
    fell: np.ndarray
    """Episode ended by a fall: trunk on the ground, tilt past 60 deg, too low, or a diverged state."""
    time_out: np.ndarray
    """Episode ended by reaching its length."""
    episode_step: np.ndarray
    """Index of the step just taken within its episode (N,)."""

    @property
    def done(self) -> np.ndarray:
        return self.fell | self.time_out


class QuadrupedEnv:
    """E copies of the quadruped, a 50 Hz policy interface, and MuJoCo physics at 200 Hz on a thread pool."""

    def __init__(
        self,
        num_envs: int,
        action_space: str = "gait",
        episode_length: int = 128,
        seed: int = 0,
        nthread: int | None = None,
        decimation: int = 4,
        init_speed: tuple[float, float] = (0.9, 1.1),
        init_height: tuple[float, float] = (0.40, 0.55),
        contact_threshold: float = 5.0,
        warmup_steps: int = 150,
        model_path: Path | str = MODEL_PATH,
        gait_overrides: dict[str, float] | None = None,
    ) -> None:
        if action_space not in ACTION_SPACES:
            raise ValueError(f"unknown action space {action_space!r}; choose one of: {', '.join(ACTION_SPACES)}")
        self.num_envs = num_envs
        self.action_space = action_space
        self.episode_length = episode_length
        self.decimation = decimation
        self.init_speed = init_speed
        self.init_height = init_height
        self.contact_threshold = contact_threshold
        self.physics = BatchedPhysics(model_path, num_envs, decimation, nthread)
        self.model, self.dt, self.nthread = self.physics.model, self.physics.dt, self.physics.nthread
        self.state = self.physics.state
        self._qpos, self._qvel = self.physics.qpos, self.physics.qvel

        gait_config = GaitControllerConfig(
            dt=self.dt,
            mass=float(self.model.body_subtreemass[self.model.body("trunk").id]),
            gravity=float(-self.model.opt.gravity[2]),
            kp=float(self.model.actuator_gainprm[0, 0]),
            **(gait_overrides or {}),
        )
        self.controller = GaitController(num_envs, gait_config)
        self.extractor = FeatureExtractor(num_envs, self.dt, GEOMETRY.foot_radius)
        self.num_actions = N_GAIT_ACTIONS if action_space == "gait" else self.model.nu
        self.exploration = GAIT_EXPLORATION if action_space == "gait" else np.ones(self.num_actions)
        """Relative initial exploration noise of each action dimension (the largest is 1)."""
        self.q_default = stand_pose(0.50)
        self.last_action = np.zeros((num_envs, self.num_actions))
        self.episode_step = np.zeros(num_envs, dtype=np.int64)
        self.last_qpos = np.zeros((num_envs, self.model.nq))
        """Generalised positions at the end of the last step, before finished episodes were reset."""
        self.rng = np.random.default_rng(seed)
        self._starts: tuple[np.ndarray, dict[str, np.ndarray]] | None = None
        if action_space == "gait" and warmup_steps > 0:
            self._starts = walking_starts(self, warmup_steps)
        self.reset()
        self.num_obs = self._observe().shape[1]

    # ------------------------------------------------------------------ resets
    def reset(self, seed: int | None = None, start_rows: np.ndarray | None = None) -> np.ndarray:
        """Start a new episode in every environment; returns the policy observations.

        ``start_rows`` (N,) picks each environment's start from the pool of walking states (``num_starts`` of
        them) instead of at random, so that several environments can share a start.
        """
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self._reset_idx(np.arange(self.num_envs), start_rows)
        return self._observe()

    @property
    def num_starts(self) -> int:
        """Size of the pool of walking start states (0: episodes start planted, at random)."""
        return 0 if self._starts is None else len(self._starts[0])

    def stagger_episodes(self) -> None:
        """Spread the episode clocks uniformly over the episode length (first episodes end early).

        Training batches are a few dozen steps of every environment; with all episodes started together, each
        batch sees one stretch of the episode only and its costs swing from one PPO iteration to the next
        (docs/benchmarks.md, Notes: staggered episodes). rsl_rl's runner offers the same spread
        (``init_at_random_ep_len``) for the same reason.
        """
        self.episode_step[:] = self.rng.integers(0, self.episode_length, size=self.num_envs)

    def _reset_idx(self, idx: np.ndarray, rows: np.ndarray | None = None) -> None:
        if len(idx) == 0:
            return
        if self._starts is None:
            self._planted_reset(idx)
        else:
            states, clocks = self._starts
            if rows is None:
                rows = self.rng.integers(len(states), size=len(idx))
            s = states[rows].copy()
            s[:, self._qpos], s[:, self._qvel] = facing_forward(s[:, self._qpos], s[:, self._qvel])
            self.state[idx] = s
            self.controller.restore(idx, {k: v[rows] for k, v in clocks.items()})
        self.extractor.reset(idx, contact=np.ones((len(idx), 4), dtype=bool))
        self.last_action[idx] = 0.0
        self.episode_step[idx] = 0

    def _planted_reset(self, idx: np.ndarray) -> None:
        n = len(idx)
        height = self.rng.uniform(*self.init_height, size=n)
        speed = self.rng.uniform(*self.init_speed, size=n)
        s = np.zeros((n, self.physics.nstate))
        qpos = np.zeros((n, self.model.nq))
        qpos[:, 2] = height
        qpos[:, 3] = 1.0
        qpos[:, 7:] = stand_pose(height)
        qvel = np.zeros((n, self.model.nv))
        qvel[:, 0] = speed
        s[:, self._qpos] = qpos
        s[:, self._qvel] = qvel
        self.state[idx] = s
        self.controller.reset(idx, height, self.rng.uniform(0.0, 1.0, size=n))

    # ------------------------------------------------------------------ stepping
    def _joint_targets(self, action: np.ndarray) -> np.ndarray:
        if self.action_space == "joint":
            return self.q_default + 0.5 * np.clip(action, -10.0, 10.0)
        qpos, qvel = self.state[:, self._qpos], self.state[:, self._qvel]
        return self.controller.step(action, qpos[:, 3:7], qvel[:, 0:3], qvel[:, 3:6], qpos[:, 2], qpos[:, 7:])

    def physics_step(self, ctrl: np.ndarray) -> None:
        """Advance every environment by one policy period holding joint targets ``ctrl`` (N, 12)."""
        self.physics.step(ctrl)

    def step(self, action: np.ndarray) -> StepBatch:
        """Apply a batch of actions (N, num_actions) for one 50 Hz step; finished episodes restart."""
        action = np.asarray(action, dtype=np.float64)
        self.physics_step(self._joint_targets(action))
        self.last_action[:] = action
        self.episode_step += 1

        qpos, qvel = self.state[:, self._qpos], self.state[:, self._qvel]
        finite = np.isfinite(self.state).all(axis=1) & (np.abs(qvel).max(axis=1) < 1e3)
        rot = quat_to_mat(np.where(finite[:, None], qpos[:, 3:7], np.array([1.0, 0, 0, 0])))
        yaw, pitch, _ = yaw_pitch_roll(rot)
        height = np.where(finite, qpos[:, 2], 0.0)
        v_head = rotate_back(rot_z(yaw), np.where(finite[:, None], qvel[:, 0:3], 0.0))

        touch = self.physics.sensordata.max(axis=1)
        substeps = self.substep_contacts
        foot_contact = substeps.any(axis=1)
        body_touch = touch[:, 4:] > 1.0
        step_time = self.episode_step * self.dt
        feet = np.where(finite[:, None], qpos[:, 7:19], 0.0).reshape(-1, 4, 3)
        foot_pos = np.where(finite[:, None], qpos[:, 0:3], 0.0)[:, None, :] + rotate(rot, GEOMETRY.haa + leg_fk(feet))
        features = self.extractor.update(step_time, substeps, height, np.degrees(-pitch), foot_pos, v_head[:, :2])

        fell = ~finite | body_touch[:, 0] | (height < 0.12) | (rot[:, 2, 2] < 0.5)
        time_out = ~fell & (self.episode_step >= self.episode_length)
        batch_step = self.episode_step - 1
        self.last_qpos = qpos.copy()
        done_idx = np.flatnonzero(fell | time_out)
        self._reset_idx(done_idx)
        return StepBatch(
            obs=self._observe(),
            # For a row that just restarted, the critic still sees the finished episode's last features: the
            # features the policy just produced help the value estimate of its next episode, and blanking them (the
            # tidier choice) made posture policies settle too low (docs/benchmarks.md, Notes).
            privileged=self.privileged(features),
            features=features,
            velocity=v_head[:, :2],
            yaw_deg=np.degrees(yaw),
            collisions=body_touch.sum(axis=1),
            foot_contact=foot_contact,
            fell=fell,
            time_out=time_out,
            episode_step=batch_step,
        )

    # ------------------------------------------------------------------ observations
    def _observe(self) -> np.ndarray:
        qpos, qvel = self.state[:, self._qpos], self.state[:, self._qvel]
        clock = self.controller.phase if self.action_space == "gait" else None
        return proprioception(qpos, qvel, self.q_default, self.last_action, clock)

    @property
    def substep_contacts(self) -> np.ndarray:
        """Foot contacts LF, RF, LH, RH at each physics step of the last policy step (N, decimation, 4)."""
        return self.physics.sensordata[:, :, 0:4] > self.contact_threshold

    def privileged(self, features: np.ndarray) -> np.ndarray:
        valid = ~np.isnan(features)
        norm = np.where(valid, normalise(np.nan_to_num(features)), 0.0)
        height = np.nan_to_num(self.state[:, self._qpos][:, 2:3])
        return np.concatenate([height, norm, valid.astype(float)], axis=1)

    def close(self) -> None:
        self.physics.close()

    def __enter__(self) -> QuadrupedEnv:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def walking_starts(env: QuadrupedEnv, steps: int) -> tuple[np.ndarray, dict[str, np.ndarray]] | None:
    """States of robots that walked ``steps`` steps from a planted start without falling, and their clocks (the
    pool episodes start from); None if no robot kept walking."""
    everyone = np.arange(env.num_envs)
    env._planted_reset(everyone)
    action = np.zeros((env.num_envs, env.num_actions))
    action[:, :3] = env.rng.uniform(-WARMUP_SPREAD, WARMUP_SPREAD, size=(env.num_envs, 3))
    up = np.ones(env.num_envs, dtype=bool)
    for _ in range(steps):
        env.physics_step(env._joint_targets(action))
        qpos = env.state[:, env._qpos]
        up &= np.isfinite(env.state).all(axis=1) & (qpos[:, 2] > 0.2) & (quat_to_mat(qpos[:, 3:7])[:, 2, 2] > 0.7)
    # Keep only robots that are walking well at the end, not ones about to fall: level within 15 deg, at
    # 0.6-1.4 m/s and turning slower than 30 deg/s.
    qpos, qvel = env.state[:, env._qpos], env.state[:, env._qvel]
    rot = quat_to_mat(qpos[:, 3:7])
    v_forward = rotate_back(rot, qvel[:, 0:3])[:, 0]
    up &= (rot[:, 2, 2] > np.cos(np.deg2rad(15.0))) & (np.abs(v_forward - 1.0) < 0.4) & (np.abs(qvel[:, 5]) < 0.5)
    keep = np.flatnonzero(up)
    if len(keep) == 0:
        return None
    return env.state[keep].copy(), env.controller.snapshot(keep)


def proprioception(
    qpos: np.ndarray, qvel: np.ndarray, q_default: np.ndarray, last_action: np.ndarray, clock: np.ndarray | None
) -> np.ndarray:
    """legged_gym-style policy observations, plus the gait clock (sin, cos per leg) when the policy drives the
    gait controller; clipped and NaN-free, so that a diverged robot cannot poison the policy's normaliser."""
    n = len(qpos)
    rot = quat_to_mat(qpos[:, 3:7])
    yaw, _, _ = yaw_pitch_roll(rot)
    command = np.column_stack([np.full(n, 1.0), np.zeros(n), -yaw])
    parts = [
        2.0 * rotate_back(rot, qvel[:, 0:3]),
        0.25 * qvel[:, 3:6],
        -rot[:, 2, :],
        command * np.array([2.0, 2.0, 0.25]),
        qpos[:, 7:] - q_default,
        0.05 * qvel[:, 6:],
        last_action,
    ]
    if clock is not None:
        parts += [np.sin(2 * np.pi * clock), np.cos(2 * np.pi * clock)]
    return np.nan_to_num(np.clip(np.concatenate(parts, axis=1), -100.0, 100.0), nan=0.0)
