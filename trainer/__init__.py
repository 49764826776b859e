"""dapper trainer: MuJoCo quadruped, gait features, the learners, the DAPPER loop, rendering. Never imports server/.

Two process settings are chosen here, before MuJoCo and torch load, unless the caller chose otherwise:

* ``MUJOCO_GL=egl``: MuJoCo picks its OpenGL backend on import, and offscreen EGL is the one that works on
  headless machines.
* ``OMP_WAIT_POLICY=PASSIVE``: torch's OpenMP threads otherwise spin after every small inference call and take
  the cores from MuJoCo's rollout threads; passive waiting made the fast preset's rollouts 20 % faster
  (0.51 s -> 0.41 s per iteration on 2 cores).
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
