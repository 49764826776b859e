"""dapper trainer: MuJoCo quadruped, gait features, Lagrangian PPO, rendering. Never imports server/."""
