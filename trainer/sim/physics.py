"""E copies of one MuJoCo model stepped together by ``mujoco.rollout`` on a thread pool.

The full-physics state of every copy lives in one array, so resets, start pools and snapshots are row copies,
and one call advances all copies by a policy period of ``decimation`` physics steps.
"""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout


class BatchedPhysics:
    def __init__(self, model_path: Path | str, num_envs: int, decimation: int, nthread: int | None = None) -> None:
        self.model = mujoco.MjModel.from_xml_path(str(model_path))
        self.decimation = decimation
        self.nthread = nthread if nthread is not None else min(os.cpu_count() or 1, 8)
        self._pool = rollout.Rollout(nthread=self.nthread)
        self._datas = [mujoco.MjData(self.model) for _ in range(max(1, self.nthread))]
        self._models = [self.model] * num_envs
        self.nstate = mujoco.mj_stateSize(self.model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        nq, nv = self.model.nq, self.model.nv
        self.qpos = slice(1, 1 + nq)
        """Columns of ``state`` that hold the generalised positions (after the time column)."""
        self.qvel = slice(1 + nq, 1 + nq + nv)
        self.state = np.zeros((num_envs, self.nstate))
        """Full-physics states (E, nstate), updated in place."""
        self._out_state = np.zeros((num_envs, decimation, self.nstate))
        self.sensordata = np.zeros((num_envs, decimation, self.model.nsensordata))
        """Sensor readings at each physics step of the last policy period (E, decimation, nsensordata)."""
        self._ctrl = np.zeros((num_envs, decimation, self.model.nu))

    @property
    def dt(self) -> float:
        """The policy period: ``decimation`` physics steps."""
        return float(self.model.opt.timestep) * self.decimation

    def step(self, ctrl: np.ndarray) -> None:
        """Advance every copy by one policy period holding the controls ``ctrl`` (E, nu)."""
        self._ctrl[:] = ctrl[:, None, :]
        self._pool.rollout(
            self._models,
            self._datas,
            self.state,
            self._ctrl,
            nstep=self.decimation,
            state=self._out_state,
            sensordata=self.sensordata,
            skip_checks=True,
        )
        self.state[:] = self._out_state[:, -1]

    def close(self) -> None:
        self._pool.close()
