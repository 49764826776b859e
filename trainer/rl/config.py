"""What one policy's training depends on, in one documented dataclass, and the presets tiny / fast / paper.

One dataclass for the environment batch (E, T, action space, threads), the learner (the command search or
Lagrangian PPO; SAC takes its own ``SACConfig`` beside it), the constraint budgets and the evaluation, because a
preset fixes them together and a policy is reproducible from this and a seed.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace


@dataclass(frozen=True)
class TrainingConfig:
    """Everything one policy's training depends on; a policy is reproducible from this and a seed."""

    preset: str = "fast"
    action_space: str = "gait"
    """"gait": the policy modulates the gait controller (``trainer.sim.gait``); "joint": raw joint targets."""
    learner: str = "command"
    """"command": one gait command held per episode, searched by CMA-ES (``trainer.rl.command``); "ppo":
    Lagrangian PPO on a state-dependent MLP (the only choice for the joint action space)."""
    num_envs: int = 256
    """E, parallel environments."""
    episode_length: int = 128
    """T, steps per episode (2.56 s at 50 Hz)."""
    num_steps_per_env: int = 32
    """Rollout length per PPO iteration and environment."""
    num_iterations: int = 45
    """J, iterations per policy: PPO updates, or CMA-ES generations of one episode per environment."""
    hidden_dims: tuple[int, ...] = (128, 64, 32)
    """Actor and critic MLP sizes (legged_gym's flat ANYmal uses [128, 64, 32])."""
    init_std: float = 0.3
    """Initial exploration noise of the most explored action; the environment scales the others."""
    init_output_scale: float = 0.01
    """Scale of the actor's initial last layer, so that a fresh policy starts near action 0 (as in cleanrl)."""
    num_learning_epochs: int = 3
    num_mini_batches: int = 2
    clip_param: float = 0.2
    gamma: float = 0.99
    lam: float = 0.95
    value_loss_coef: float = 1.0
    entropy_coef: float = 0.005
    learning_rate: float = 1e-3
    desired_kl: float = 0.02
    max_grad_norm: float = 1.0
    cost_limit: float = 10.0
    """d: allowed out-of-margin steps per episode and constraint (Table policy_constraint)."""
    lambda_lr: float = 0.005
    """Dual ascent step of the Lagrange multipliers per unit of episode cost above the limit."""
    lambda_init: float = 0.0
    lambda_max: float = 1.0
    """Cap of each multiplier: a violated step then costs at most as much as the task reward can vary in a step
    (order one). A much higher cap lets the multipliers, driven up by exploration noise early in training, drown
    the task reward (docs/benchmarks.md, evidence behind the code's defaults)."""
    alive_bonus: float = 1.0
    """Added to every step's reward so that a reward of the form -distance never makes falling attractive."""
    fall_penalty: float = 10.0
    excess_penalty: float = 1.0
    """Command search: price of each step an episode spends beyond a constraint's budget d, in units of the
    per-step reward (PPO prices violations with the Lagrange multipliers instead)."""
    violation_penalty: float = 0.1
    """Command search: fixed charge of an episode that breaks any budget, in units of the per-step reward. A
    smaller charge left some Posture seeds well short of the budgets; this one keeps them within budgets at no
    cost in d_pref (docs/benchmarks.md, `fast` preset)."""
    episodes_per_candidate: int = 8
    """Command search: episodes each sampled command is scored on, from starts that every candidate of the
    generation shares, so the population is ``num_envs / episodes_per_candidate`` commands."""
    eval_episodes: int = 64
    nthread: int | None = None
    """Physics threads; None uses every core."""
    torch_threads: int | None = None

    def __post_init__(self) -> None:
        if self.learner not in ("command", "ppo"):
            raise ValueError(f"unknown learner {self.learner!r}; choose one of: command, ppo")
        if self.learner == "command" and self.action_space != "gait":
            raise ValueError("the command learner drives the gait controller: use action_space 'gait' or learner 'ppo'")
        if self.learner == "command" and (
            self.episodes_per_candidate < 1
            or self.num_envs % self.episodes_per_candidate
            or self.num_envs // self.episodes_per_candidate < 2
        ):
            raise ValueError(
                f"episodes_per_candidate must divide num_envs ({self.num_envs}) and leave at least 2 candidates"
            )

    def to_dict(self) -> dict:
        return asdict(self)


TARGET_REWARDS = ("episode", "step")
"""Stand-ins for R_H when f* is known (``trainer.rl.rewards``): the episode's -d_pref(f(tau)) at its end, or each
step's -d_pref."""

PRESETS: dict[str, TrainingConfig] = {
    "tiny": TrainingConfig(
        preset="tiny",
        num_envs=16,
        num_steps_per_env=16,
        num_iterations=4,
        hidden_dims=(32, 32),
        eval_episodes=8,
        episode_length=64,
        episodes_per_candidate=2,
    ),
    "fast": TrainingConfig(),
    "paper": TrainingConfig(
        preset="paper",
        action_space="joint",
        learner="ppo",
        num_envs=128,
        num_steps_per_env=128,
        num_iterations=300,
        init_std=1.0,
        num_learning_epochs=5,
        num_mini_batches=4,
        entropy_coef=0.01,
    ),
}


def get_preset(name: str, **overrides: object) -> TrainingConfig:
    """The preset called ``name`` with field overrides; unknown names raise a ValueError listing the choices."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; choose one of: {', '.join(PRESETS)}")
    return replace(PRESETS[name], **{k: v for k, v in overrides.items() if v is not None})
