"""A gait controller with balance feedback that a from-scratch PPO policy modulates (the `fast` action space).

Why it exists: PPO on raw joint targets learns to stand still and an open-loop trot generator falls most of the
time, while with foot placement and attitude feedback under the policy the walking criteria are met within
minutes on two cores (docs/benchmarks.md, evidence behind the code's defaults). The policy
sets what the paper's features measure (body height, incline, gait cycle, phase offsets) plus speed commands and
per-foot residuals; this controller turns those into joint position targets every policy step:

* a clock per leg (stance while its phase is below the duty factor) coupled to the front-left leg's clock with
  the commanded phase offsets, so offsets can change without phase jumps;
* foot targets expressed from each hip in a yaw-aligned, gravity-levelled frame, so each stance leg holds its
  own hip at the height that the commanded body height and incline ask for (attitude feedback);
* stance feet sweep back at a speed that a PI loop on the measured forward speed sets (plus the turning term of
  a heading loop with integral action), swing feet land at a Raibert point with a low 8 cm lift;
* stance-force feed-forward (weight share, height PD, pitch PID, roll PD, and lateral foot forces for a yaw
  moment; optionally a horizontal share against the stance legs' inverted-pendulum push) mapped through each
  leg's Jacobian to joint torques and added to the position target as tau / Kp.

Whether the policy's commands become the measured features is decided by the physics: the features are computed
from contacts and trunk pose (``trainer.features``), never from this controller's clock.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trainer.sim.kinematics import (
    GEOMETRY,
    leg_fk,
    leg_ik,
    leg_jacobian,
    quat_to_mat,
    rot_z,
    rotate,
    rotate_back,
    yaw_pitch_roll,
)


@dataclass(frozen=True)
class GaitControllerConfig:
    """Gains and ranges of the gait controller. The first four fields are facts of the model: ``QuadrupedEnv``
    reads them from the MJCF. The speed, Raibert, roll, pitch, height-damping, swing, phase-coupling and yaw-moment
    gains were tuned offline by ``scripts/tune_controller.py`` (CMA-ES on the share of episodes within every
    constraint budget at the four tasks' commanded gaits; docs/benchmarks.md); the other fields say why they are
    what they are."""

    dt: float
    """Policy/controller period [s] (50 Hz)."""
    mass: float
    """Total robot mass [kg], carried by the stance legs' force feed-forward."""
    gravity: float
    kp: float
    """Actuator stiffness [N m/rad], so that tau / Kp is the position offset that produces tau."""
    duty: float = 0.5
    swing_height: float = 0.078
    """Swing apex [m]: higher swings fell, lower ones scuffed and capped the speed (docs/benchmarks.md, evidence
    behind the code's defaults)."""
    height_range: tuple[float, float, float] = (0.25, 0.52, 0.65)
    """Body height command [m]: (action -1, action 0, action +1). Neutral is not a task target on purpose."""
    height_rate: float = 0.5
    """Fastest change of the body height command [m/s]: a crouch within a few steps makes the robot stumble out of
    the velocity margin (docs/benchmarks.md, evidence behind the code's defaults)."""
    incline_range_deg: float = 12.0
    cycle_range: tuple[float, float, float] = (0.2, 0.4, 0.8)
    """Gait cycle command [s]: (action -1, action 0, action +1)."""
    neutral_offsets: tuple[float, float, float] = (0.5, 0.5, 0.0)
    """Phase offsets of FR, RL, RR after FL (cycle fraction) at action 0: a trot."""
    speed: float = 1.0
    """Forward speed command [m/s] at action 0 (the paper's velocity constraint target)."""
    speed_range: float = 0.3
    lateral_range: float = 0.2
    yaw_rate_range: float = 0.6
    swing_height_range: float = 0.03
    residual_range: float = 0.04
    """Per-foot position residual [m] at action +-1."""
    smoothing: float = 0.5
    """First-order filter gain per step on the height, incline and cycle commands (time constant ~1.5 steps)."""
    phase_coupling: float = 0.19
    """Share of a leg's phase error to its commanded offset removed per step."""
    heading_gain: float = 2.0
    """Yaw-rate command per radian of heading error."""
    heading_integral_gain: float = 4.0
    """Yaw-rate command per radian-second of accumulated heading error: a deterministic policy's commands can
    turn the robot steadily, which only integral action removes (docs/benchmarks.md, evidence behind the code's
    defaults)."""

    yaw_rate_gain: float = 21.0
    """Yaw moment per rad/s of yaw-rate error, from lateral foot forces [N m s/rad]."""
    speed_integral: float = 5.0
    """Integral gain [1/s] from forward-speed error to the stance sweep speed. Position-controlled legs lag
    their targets, so sweeping at the commanded speed walks slower than commanded; the integrator finds the
    sweep speed that walks at the command, per robot and gait."""
    sweep_bias_max: float = 1.0
    """Cap of the integrator's sweep-speed excess [m/s] at the nominal cycle and longer, scaled up by nominal /
    commanded cycle below it: shorter strides lag their targets more, and at a 0.3 s cycle a fixed cap of 1.0 held
    the robot at 0.87 m/s (constraint satisfaction 0.48; 0.92 with the scaled cap, ``dapper bench envelope``). A
    higher cap at the nominal and longer cycles lowered their satisfaction (0.5 s: 0.97 to 0.88)."""
    speed_proportional: float = 0.6
    """Proportional gain from forward-speed error to the stance sweep speed."""
    sweep_bias_init: float = 0.4
    """Sweep-speed excess [m/s] each episode starts with: the integrator's typical value at 1 m/s."""
    friction_share: float = 0.5
    """Lateral feed-forward forces are capped at this share of each foot's normal force."""
    raibert_gain: tuple[float, float] = (0.06, 0.19)
    height_pd: tuple[float, float] = (3000.0, 235.0)
    pitch_pd: tuple[float, float] = (195.0, 51.0)
    pitch_integral: float = 600.0
    """Integral gain of the incline loop [N m/(rad s)]: without it the walking trunk settles nose-up
    (docs/benchmarks.md, evidence behind the code's defaults)."""
    roll_pd: tuple[float, float] = (115.0, 11.0)
    pendulum_compensation: float = 0.55
    """Share of the inverted-pendulum force that a horizontal stance-force feed-forward cancels: a stiff stance
    leg acts as a strut, so a foot ahead of its hip brakes the trunk and one behind it pushes, by about
    f_z x_foot / h_hip. It removes most of a trot's lateral sway and widens the range of commands that walk
    within the velocity budgets."""
    touchdown_share: tuple[float, float] = (1.0, 1.3)
    """Least normal force of a front and a hind clock-stance leg whose foot is still above the ground, as a share
    of the stance legs' weight share. Until it lands, that force only stretches the leg toward the ground, and the
    pitch and roll terms took it from the foot on the diagonal's high side, which then landed later still; the
    hind share above the front's centres the diagonal pair's touchdowns (docs/benchmarks.md, what the target asks
    of a trot)."""
    touchdown_clearance: float = 0.005
    """A foot centre higher than this above the foot radius counts as not yet on the ground [m]."""


COMMAND_NAMES = (
    "height",
    "incline",
    "cycle",
    "offset_fr",
    "offset_rl",
    "offset_rr",
    "vx",
    "vy",
    "yaw_rate",
    "swing_height",
)
"""The gait commands, the first actions of the gait action space in this order."""
N_COMMANDS = len(COMMAND_NAMES)
N_GAIT_ACTIONS = N_COMMANDS + 12
"""The gait commands, then 4 x (x, y, z) foot residuals."""
GAIT_EXPLORATION = np.array([1.0, 1.0, 0.7, 0.3, 0.3, 0.3, 0.7, 0.7, 0.7, 0.5] + [0.3] * 12)
"""Relative exploration noise per action (the command search's initial spread per command, PPO's initial noise).
A phase offset or foot residual that moves as far as a body-height command shakes the gait apart and spends the
velocity budget (docs/benchmarks.md, evidence behind the code's defaults)."""


def _piecewise(a: np.ndarray, lo_mid_hi: tuple[float, float, float]) -> np.ndarray:
    lo, mid, hi = lo_mid_hi
    return np.where(a < 0, mid + a * (mid - lo), mid + a * (hi - mid))


class GaitController:
    """Per-environment controller state (clocks, filtered commands) and the 50 Hz control law."""

    def __init__(self, num_envs: int, cfg: GaitControllerConfig) -> None:
        self.cfg = cfg
        self.num_envs = num_envs
        self.phase = np.zeros((num_envs, 4))
        """Leg clock phases in [0, 1): stance while below the duty factor."""
        self.height = np.zeros(num_envs)
        self.incline = np.zeros(num_envs)
        self.cycle = np.zeros(num_envs)
        self.offsets = np.zeros((num_envs, 3))
        self.sweep_bias = np.zeros(num_envs)
        self.incline_integral = np.zeros(num_envs)
        self.heading_integral = np.zeros(num_envs)
        self.reset(np.arange(num_envs), np.full(num_envs, self.cfg.height_range[1]), np.zeros(num_envs))

    def reset(self, idx: np.ndarray, height: np.ndarray, clock: np.ndarray) -> None:
        """Restart the given environments' controllers at a body height and FL clock phase."""
        c = self.cfg
        self.height[idx] = height
        self.incline[idx] = 0.0
        self.cycle[idx] = c.cycle_range[1]
        self.offsets[idx] = c.neutral_offsets
        self.sweep_bias[idx] = c.sweep_bias_init
        self.incline_integral[idx] = 0.0
        self.heading_integral[idx] = 0.0
        off = np.concatenate([np.zeros((len(idx), 1)), self.offsets[idx]], axis=1)
        self.phase[idx] = (clock[:, None] - off) % 1.0

    _STATE = ("phase", "height", "incline", "cycle", "offsets", "sweep_bias", "incline_integral", "heading_integral")

    def snapshot(self, idx: np.ndarray) -> dict[str, np.ndarray]:
        """Copies of the given environments' controller state (clocks and filtered commands)."""
        return {name: getattr(self, name)[idx].copy() for name in self._STATE}

    def restore(self, idx: np.ndarray, snap: dict[str, np.ndarray]) -> None:
        """Put a snapshot's rows into the given environments."""
        for name in self._STATE:
            getattr(self, name)[idx] = snap[name]

    def targets(self, action: np.ndarray) -> dict[str, np.ndarray]:
        """Commanded quantities for one step from a raw policy action of shape (N, N_GAIT_ACTIONS)."""
        c = self.cfg
        a = np.clip(action, -1.0, 1.0)
        s = c.smoothing
        max_step = c.height_rate * c.dt
        self.height += np.clip(s * (_piecewise(a[:, 0], c.height_range) - self.height), -max_step, max_step)
        self.incline += s * (np.deg2rad(c.incline_range_deg) * a[:, 1] - self.incline)
        self.cycle += s * (_piecewise(a[:, 2], c.cycle_range) - self.cycle)
        self.offsets = (np.asarray(c.neutral_offsets) + 0.5 * a[:, 3:6]) % 1.0
        return {
            "vx": c.speed + c.speed_range * a[:, 6],
            "vy": c.lateral_range * a[:, 7],
            "yaw_rate": c.yaw_rate_range * a[:, 8],
            "swing_height": c.swing_height + c.swing_height_range * a[:, 9],
            "residual": c.residual_range * a[:, 10:22].reshape(-1, 4, 3),
        }

    def advance_clock(self) -> None:
        """Move every leg's phase by one step and pull it toward FL's phase minus the commanded offset."""
        c = self.cfg
        self.phase += c.dt / self.cycle[:, None]
        desired = (self.phase[:, :1] - self.offsets) % 1.0
        err = (desired - self.phase[:, 1:] + 0.5) % 1.0 - 0.5
        self.phase[:, 1:] += c.phase_coupling * err
        self.phase %= 1.0

    def stance(self) -> np.ndarray:
        """Which legs the clock puts in stance, shape (N, 4)."""
        return self.phase < self.cfg.duty

    def step(
        self,
        action: np.ndarray,
        quat: np.ndarray,
        lin_vel_world: np.ndarray,
        ang_vel_body: np.ndarray,
        height: np.ndarray,
        q: np.ndarray,
    ) -> np.ndarray:
        """Joint position targets (N, 12) for the next control period."""
        c, geo = self.cfg, GEOMETRY
        cmd = self.targets(action)
        self.advance_clock()
        n = self.num_envs

        rot = quat_to_mat(quat)
        yaw, pitch, roll = yaw_pitch_roll(rot)
        r_yaw = rot_z(yaw)
        r_pr = np.matmul(r_yaw.transpose(0, 2, 1), rot)
        v_head = rotate_back(r_yaw, lin_vel_world)
        omega_world = rotate(rot, ang_vel_body)

        self.heading_integral = np.clip(self.heading_integral + c.dt * yaw, -0.3, 0.3)
        yaw_rate = -c.heading_gain * yaw - c.heading_integral_gain * self.heading_integral + cmd["yaw_rate"]
        cap = c.sweep_bias_max * np.maximum(1.0, c.cycle_range[1] / self.cycle)
        self.sweep_bias = np.clip(self.sweep_bias + c.speed_integral * c.dt * (cmd["vx"] - v_head[:, 0]), -0.5, cap)
        # Hip positions in the levelled frame decide each leg's share of the turning sweep.
        hip_lev = rotate(r_pr, np.broadcast_to(geo.haa, (n, 4, 3)))
        sweep = cmd["vx"] + self.sweep_bias + c.speed_proportional * (cmd["vx"] - v_head[:, 0])
        v_leg_x = sweep[:, None] - yaw_rate[:, None] * hip_lev[..., 1]
        v_leg_y = cmd["vy"][:, None] + yaw_rate[:, None] * hip_lev[..., 0]
        v_act_x = v_head[:, 0:1] - omega_world[:, 2:3] * hip_lev[..., 1]
        v_act_y = v_head[:, 1:2] + omega_world[:, 2:3] * hip_lev[..., 0]

        t_stance = c.duty * self.cycle[:, None]
        stance = self.stance()
        s = np.where(stance, self.phase / c.duty, 0.0)
        u = np.where(stance, 0.0, (self.phase - c.duty) / (1.0 - c.duty))
        smooth = u * u * (3.0 - 2.0 * u)

        x_lift = -v_leg_x * t_stance / 2
        y_lift = -v_leg_y * t_stance / 2
        x_land = v_leg_x * t_stance / 2 + c.raibert_gain[0] * (v_act_x - v_leg_x)
        y_land = v_leg_y * t_stance / 2 + c.raibert_gain[1] * (v_act_y - v_leg_y)
        foot_x = np.where(stance, v_leg_x * t_stance * (0.5 - s), x_lift + (x_land - x_lift) * smooth)
        foot_y = np.where(stance, v_leg_y * t_stance * (0.5 - s), y_lift + (y_land - y_lift) * smooth)
        foot_y = foot_y + geo.side * geo.hfe_lateral
        lift = np.where(stance, 0.0, cmd["swing_height"][:, None] * np.sin(np.pi * u))

        # Desired height of each HAA joint above the ground from the commanded body height and incline.
        hip_height = (
            self.height[:, None]
            + geo.haa[None, :, 0] * np.sin(self.incline)[:, None]
            + geo.haa[None, :, 2] * np.cos(self.incline)[:, None]
        )
        foot_z = -(hip_height - geo.foot_radius) + lift
        foot_lev = np.stack([foot_x, foot_y, foot_z], axis=-1) + cmd["residual"]
        foot_body = rotate_back(r_pr, foot_lev)
        q_leg = leg_ik(foot_body)

        # Stance-force feed-forward: weight share plus height, pitch and roll PD, as ground reaction forces.
        # The clock's stance legs carry the feed-forward even before they touch down: loading only the feet
        # measured on the ground made most robots fall (docs/benchmarks.md, evidence behind the code's defaults).
        share = np.where(stance, 1.0 / np.maximum(stance.sum(axis=1, keepdims=True), 1), 0.0)
        vz = lin_vel_world[:, 2]
        f_total = c.mass * c.gravity + c.height_pd[0] * (self.height - height) - c.height_pd[1] * vz
        incline = -pitch
        self.incline_integral = np.clip(self.incline_integral + c.dt * (self.incline - incline), -0.2, 0.2)
        m_pitch = (
            c.pitch_pd[0] * (self.incline - incline)
            + c.pitch_integral * self.incline_integral
            + c.pitch_pd[1] * ang_vel_body[:, 1]
        )
        m_roll = -c.roll_pd[0] * roll - c.roll_pd[1] * ang_vel_body[:, 0]
        # Stance hips relative to their centroid: the lever arms that turn moments into per-foot forces.
        hx_c = np.where(stance, hip_lev[..., 0] - (hip_lev[..., 0] * share).sum(axis=1, keepdims=True), 0.0)
        hy_c = np.where(stance, hip_lev[..., 1] - (hip_lev[..., 1] * share).sum(axis=1, keepdims=True), 0.0)
        hx_norm = np.maximum((hx_c**2).sum(axis=1, keepdims=True), 1e-3)
        hy_norm = np.maximum((hy_c**2).sum(axis=1, keepdims=True), 1e-3)
        fz = share * f_total[:, None]
        fz += m_pitch[:, None] * hx_c / hx_norm
        fz += m_roll[:, None] * hy_c / hy_norm
        foot_height = height[:, None] + rotate(rot, geo.haa + leg_fk(q.reshape(n, 4, 3)))[..., 2]
        airborne = stance & (foot_height > geo.foot_radius + c.touchdown_clearance)
        floor = np.repeat(np.asarray(c.touchdown_share), 2) * share * c.mass * c.gravity
        fz = np.where(airborne, np.maximum(fz, floor), fz)
        fz = np.clip(fz, 0.0, 2.0 * c.mass * c.gravity) * stance
        # A yaw moment from opposite lateral pushes of front and hind feet drives the yaw rate to the heading
        # loop's; position sweeps alone turn the robot well short of the commanded rate (docs/benchmarks.md).
        m_yaw = c.yaw_rate_gain * (yaw_rate - omega_world[:, 2])
        fy = m_yaw[:, None] * hx_c / hx_norm
        fy = np.clip(fy, -c.friction_share * fz, c.friction_share * fz)
        fx = c.pendulum_compensation * fz * foot_lev[..., 0] / hip_height
        f_head = np.stack([fx, fy, fz], axis=-1)
        # The foot pushes the ground with -f: tau = J^T (-f) with f rotated into the trunk frame.
        f_body = -rotate_back(rot, rotate(r_yaw, f_head))
        tau = np.matmul(f_body[..., None, :], leg_jacobian(q.reshape(n, 4, 3)))[..., 0, :]
        return (q_leg + tau / c.kp).reshape(n, 12)
