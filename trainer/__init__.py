"""dapper trainer: MuJoCo quadruped, gait features, Lagrangian PPO, rendering. Never imports server/.

MuJoCo picks its OpenGL backend when it is imported; offscreen EGL is the one that works on headless machines,
so it is the default here unless the caller chose another.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
