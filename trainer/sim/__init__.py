"""The simulated quadruped: MJCF model, leg kinematics, gait controller, batched environment."""
