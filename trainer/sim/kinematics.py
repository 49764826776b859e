"""Analytic kinematics of the quadruped's legs and of the trunk orientation, batched over environments.

The gait controller runs at 50 Hz for hundreds of environments at once; calling MuJoCo's per-model kinematics
in a Python loop would cost more than the physics itself, so the three-joint leg (HAA about x, HFE and KFE
about y) is solved in closed form with numpy. The numbers are those of ``assets/quadruped.xml``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

LEG_NAMES = ("LF", "RF", "LH", "RH")
"""Leg order everywhere in dapper; the paper's FL, FR, RL, RR are the same legs in the same order."""
JOINT_NAMES = tuple(f"{leg}_{j}" for leg in LEG_NAMES for j in ("HAA", "HFE", "KFE"))


@dataclass(frozen=True)
class LegGeometry:
    """Where the legs attach and how long they are, in the trunk frame (x forward, y left, z up)."""

    haa: np.ndarray = field(
        default_factory=lambda: np.array(
            [[0.30, 0.10, -0.04], [0.30, -0.10, -0.04], [-0.30, 0.10, -0.04], [-0.30, -0.10, -0.04]]
        )
    )
    """HAA joint positions [m], shape (4, 3)."""
    hfe_lateral: float = 0.08
    """Lateral offset from HAA to HFE [m]; its sign is the leg's side."""
    thigh: float = 0.285
    shank: float = 0.33
    """HFE-KFE and KFE-foot-centre lengths [m]."""
    foot_radius: float = 0.03
    side: np.ndarray = field(default_factory=lambda: np.array([1.0, -1.0, 1.0, -1.0]))
    """+1 for left legs, -1 for right legs."""
    knee: np.ndarray = field(default_factory=lambda: np.array([-1.0, -1.0, 1.0, 1.0]))
    """Sign of the KFE angle: front knees point backward (KFE < 0), hind knees forward (KFE > 0)."""


GEOMETRY = LegGeometry()


def leg_fk(q: np.ndarray, geo: LegGeometry = GEOMETRY) -> np.ndarray:
    """Foot-centre positions relative to each HAA joint in the trunk frame; q has shape (..., 4, 3)."""
    q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2]
    x = -geo.thigh * np.sin(q2) - geo.shank * np.sin(q2 + q3)
    z = -geo.thigh * np.cos(q2) - geo.shank * np.cos(q2 + q3)
    y = geo.side * geo.hfe_lateral
    c1, s1 = np.cos(q1), np.sin(q1)
    return np.stack([x, y * c1 - z * s1, y * s1 + z * c1], axis=-1)


def leg_ik(p: np.ndarray, geo: LegGeometry = GEOMETRY) -> np.ndarray:
    """Joint angles that put each foot centre at p (relative to its HAA, trunk frame), shape (..., 4, 3).

    Targets out of reach are pulled onto the workspace boundary instead of producing NaNs, because a policy's
    residuals can always ask for too much.
    """
    px, py, pz = p[..., 0], p[..., 1], p[..., 2]
    lat = geo.side * geo.hfe_lateral
    r_yz2 = np.maximum(py**2 + pz**2, geo.hfe_lateral**2 + 1e-6)
    z = -np.sqrt(r_yz2 - geo.hfe_lateral**2)
    q1 = np.arctan2(pz, py) - np.arctan2(z, lat)
    q1 = (q1 + np.pi) % (2 * np.pi) - np.pi
    l1, l2 = geo.thigh, geo.shank
    r2 = np.clip(px**2 + z**2, (l2 - l1) ** 2 + 1e-4, (l1 + l2 - 1e-3) ** 2)
    cos_knee = np.clip((r2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0)
    q3 = geo.knee * np.arccos(cos_knee)
    psi = np.arctan2(-px, -z)
    q2 = psi - np.arctan2(l2 * np.sin(q3), l1 + l2 * np.cos(q3))
    return np.stack([q1, q2, q3], axis=-1)


def leg_jacobian(q: np.ndarray, geo: LegGeometry = GEOMETRY) -> np.ndarray:
    """d(foot position)/d(joint angles) in the trunk frame, shape (..., 4, 3, 3) with [..., xyz, joint]."""
    q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2]
    s2, c2, s23, c23 = np.sin(q2), np.cos(q2), np.sin(q2 + q3), np.cos(q2 + q3)
    z = -geo.thigh * c2 - geo.shank * c23
    y = geo.side * geo.hfe_lateral
    c1, s1 = np.cos(q1), np.sin(q1)
    jac = np.zeros((*q.shape[:-1], 3, 3))
    jac[..., 1, 0] = -y * s1 - z * c1
    jac[..., 2, 0] = y * c1 - z * s1
    for col, (dx, dz) in enumerate(
        ((-geo.thigh * c2 - geo.shank * c23, geo.thigh * s2 + geo.shank * s23), (-geo.shank * c23, geo.shank * s23)),
        start=1,
    ):
        jac[..., 0, col] = dx
        jac[..., 1, col] = -dz * s1
        jac[..., 2, col] = dz * c1
    return jac


def quat_to_mat(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from MuJoCo quaternions (w, x, y, z)."""
    w, x, y, z = (quat[..., i] for i in range(4))
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=-2,
    )


def yaw_pitch_roll(rot: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Z-Y-X Euler angles of trunk rotations (..., 3, 3); pitch > 0 is nose *down* (rotation about +y)."""
    yaw = np.arctan2(rot[..., 1, 0], rot[..., 0, 0])
    pitch = -np.arcsin(np.clip(rot[..., 2, 0], -1.0, 1.0))
    roll = np.arctan2(rot[..., 2, 1], rot[..., 2, 2])
    return yaw, pitch, roll


def rot_z(angle: np.ndarray) -> np.ndarray:
    """Rotations about the world z axis, shape (..., 3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    zero, one = np.zeros_like(angle), np.ones_like(angle)
    return np.stack([np.stack([c, -s, zero], -1), np.stack([s, c, zero], -1), np.stack([zero, zero, one], -1)], axis=-2)


def rotate(rot: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R v for batches of rotations (N, 3, 3) and vectors (N, 3) or (N, L, 3); matmul, not einsum, which is several
    times slower here (docs/benchmarks.md, evidence behind the code's defaults)."""
    if v.ndim == 2:
        return np.matmul(rot, v[:, :, None])[:, :, 0]
    return np.matmul(v, rot.transpose(0, 2, 1))


def rotate_back(rot: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R^T v for batches of rotations (N, 3, 3) and vectors (N, 3) or (N, L, 3)."""
    if v.ndim == 2:
        return np.matmul(v[:, None, :], rot)[:, 0, :]
    return np.matmul(v, rot)


def stand_pose(height: float | np.ndarray) -> np.ndarray:
    """Joint angles (..., 12) with every foot on the ground under its HFE joint at a trunk height [m]."""
    h = np.asarray(height, dtype=float)[..., None]
    foot = np.zeros((*h.shape[:-1], 4, 3))
    foot[..., 1] = GEOMETRY.side * GEOMETRY.hfe_lateral
    foot[..., 2] = -(h + GEOMETRY.haa[:, 2] - GEOMETRY.foot_radius)
    return leg_ik(foot).reshape(*h.shape[:-1], 12)


def facing_forward(qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Free-floating states (N, nq), (N, nv) turned to heading 0 at the origin, velocities turned with them, so
    that every episode starts facing the commanded direction: q <- q_z(-yaw) * q."""
    qpos, qvel = qpos.copy(), qvel.copy()
    yaw, _, _ = yaw_pitch_roll(quat_to_mat(qpos[:, 3:7]))
    w, x, y, z = qpos[:, 3], qpos[:, 4], qpos[:, 5], qpos[:, 6]
    c, sn = np.cos(-yaw / 2), np.sin(-yaw / 2)
    qpos[:, 3:7] = np.column_stack([c * w - sn * z, c * x - sn * y, c * y + sn * x, c * z + sn * w])
    qvel[:, 0:3] = rotate(rot_z(-yaw), qvel[:, 0:3])
    qpos[:, 0:2] = 0.0
    return qpos, qvel
