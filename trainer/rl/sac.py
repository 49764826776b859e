"""PEBBLE's learner: soft actor-critic with a replay buffer whose rewards are recomputed from stored features.

PEBBLE (Lee et al. 2021; defaults from B-Pref's train_PEBBLE.yaml) pre-trains
without a reward by maximising a particle estimate of state entropy (distance to the k-th nearest neighbour,
k = 5, normalised by its running spread), then learns off-policy from the preference reward and relabels the
whole replay buffer after every reward update. Here the buffer stores each step's features and constraint
costs instead of rewards, so relabelling is exact and free: rewards are computed from the current R_H whenever
a batch is drawn. Constraints enter as in our PPO: Lagrange multipliers on the indicator costs, raised by
dual ascent on the episode costs the agent incurs.

One agent lives through a whole run (``SACAgent.state_dict`` / ``load_state_dict`` carry it between
iterations and processes); its replay buffer is capped at ``replay_capacity`` and saved with it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from trainer.features.tasks import N_FEATURES
from trainer.rl.config import TrainingConfig
from trainer.rl.constraints import CONSTRAINTS, LagrangeMultipliers, step_costs
from trainer.rl.policy import Policy
from trainer.sim.env import QuadrupedEnv

StepRewardFn = Callable[[np.ndarray], np.ndarray]
"""Per-step reward from per-step features (N, N_FEATURES) in table units, e.g. ``PreferenceRewardModel.step_reward``."""


@dataclass(frozen=True)
class SACConfig:
    num_envs: int = 64
    hidden_dims: tuple[int, int] = (256, 256)
    learning_rate: float = 3e-4
    batch_size: int = 512
    gamma: float = 0.99
    tau: float = 0.005
    init_temperature: float = 0.1
    seed_steps: int = 16
    """Batch steps of random actions (the initial exploration noise around action 0) before the first update
    (B-Pref: 1000 env steps of uniform actions)."""
    unsupervised_steps: int = 80
    """Batch steps of state-entropy pre-training before the first reward update (B-Pref: 5000 env steps)."""
    steps_per_iteration: int = 320
    """Batch steps of interaction per reward update (B-Pref's num_interact)."""
    updates_per_step: int = 2
    entropy_k: int = 5
    entropy_sample: int = 8192
    """Buffer states the k-NN entropy estimate compares a batch against (PEBBLE uses the whole buffer)."""
    replay_capacity: int = 100_000
    """Transitions kept (B-Pref keeps 1e6); the buffer is saved with the agent, about 60 MB at this size."""

    def to_dict(self) -> dict:
        return asdict(self)


SAC_PRESETS = {
    "tiny": SACConfig(
        num_envs=8,
        hidden_dims=(32, 32),
        batch_size=64,
        seed_steps=4,
        unsupervised_steps=4,
        steps_per_iteration=8,
        updates_per_step=1,
        entropy_sample=256,
        replay_capacity=4096,
    ),
    "fast": SACConfig(),
    "paper": SACConfig(num_envs=128, steps_per_iteration=1024, unsupervised_steps=256),
}


def _mlp(inputs: int, hidden: tuple[int, ...], outputs: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(inputs, width), nn.ReLU()]
        inputs = width
    return nn.Sequential(*layers, nn.Linear(inputs, outputs))


class _Actor(nn.Module):
    """Tanh-Gaussian policy on normalised observations."""

    def __init__(self, num_obs: int, num_actions: int, hidden: tuple[int, ...]) -> None:
        super().__init__()
        self.net = _mlp(num_obs, hidden, 2 * num_actions)
        self.register_buffer("obs_mean", torch.zeros(num_obs))
        self.register_buffer("obs_std", torch.ones(num_obs))

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std = self.net((obs - self.obs_mean) / self.obs_std).chunk(2, dim=-1)
        return mean, log_std.clamp(-5.0, 2.0)

    def sample(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std = self(obs)
        std = log_std.exp()
        u = mean + std * torch.randn_like(mean)
        action = torch.tanh(u)
        log_prob = (-0.5 * ((u - mean) / std) ** 2 - log_std - 0.5 * np.log(2 * np.pi)).sum(-1)
        log_prob = log_prob - torch.log(1 - action.pow(2) + 1e-6).sum(-1)
        return action, log_prob


class _DeterministicActor(nn.Module):
    """What a trained SAC policy exports: tanh of the Gaussian mean."""

    def __init__(self, actor: _Actor) -> None:
        super().__init__()
        self.actor = actor

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.actor(obs)[0])


class ReplayBuffer:
    """Transitions with per-step features and costs, so that rewards can be recomputed at any time."""

    def __init__(self, capacity: int, num_obs: int, num_actions: int) -> None:
        self.capacity = capacity
        self.obs = np.zeros((capacity, num_obs), np.float32)
        self.next_obs = np.zeros((capacity, num_obs), np.float32)
        self.action = np.zeros((capacity, num_actions), np.float32)
        self.features = np.zeros((capacity, N_FEATURES), np.float32)
        self.costs = np.zeros((capacity, len(CONSTRAINTS)), np.float32)
        self.fell = np.zeros(capacity, bool)
        self.size = 0
        self.cursor = 0

    def add(self, obs, action, features, next_obs, costs, fell) -> None:
        n = len(obs)
        idx = (self.cursor + np.arange(n)) % self.capacity
        self.obs[idx], self.action[idx], self.features[idx] = obs, action, features
        self.next_obs[idx], self.costs[idx], self.fell[idx] = next_obs, costs, fell
        self.cursor = (self.cursor + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def sample(self, n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        idx = rng.integers(self.size, size=n)
        return {k: getattr(self, k)[idx] for k in ("obs", "action", "features", "next_obs", "costs", "fell")}

    def state_dict(self) -> dict:
        keep = slice(0, self.size)
        return {
            k: getattr(self, k)[keep].copy() for k in ("obs", "next_obs", "action", "features", "costs", "fell")
        } | {"cursor": self.cursor}

    def load_state_dict(self, state: dict) -> None:
        n = len(state["obs"])
        for k in ("obs", "next_obs", "action", "features", "costs", "fell"):
            getattr(self, k)[:n] = state[k]
        self.size, self.cursor = n, state["cursor"]


class SACAgent:
    def __init__(self, training: TrainingConfig, cfg: SACConfig, seed: int) -> None:
        self.training, self.cfg, self.seed = training, cfg, seed
        torch.manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        self.env = QuadrupedEnv(
            cfg.num_envs, training.action_space, training.episode_length, seed=seed, nthread=training.nthread
        )
        n_obs, n_act = self.env.num_obs, self.env.num_actions
        self.actor = _Actor(n_obs, n_act, cfg.hidden_dims)
        # Start at the controller's nominal gait with the PPO presets' per-dimension noise: uniformly random
        # gait commands (SAC's usual start) make most pre-training episodes fall (docs/benchmarks.md, evidence
        # behind the code's defaults).
        self.exploration = training.init_std * self.env.exploration
        with torch.no_grad():
            last = self.actor.net[-1]
            last.weight.mul_(training.init_output_scale)
            last.bias.zero_()
            last.bias[n_act:] = torch.log(torch.as_tensor(self.exploration, dtype=torch.float32))
        self.critics = nn.ModuleList(_mlp(n_obs + n_act, cfg.hidden_dims, 1) for _ in range(2))
        self.targets = nn.ModuleList(_mlp(n_obs + n_act, cfg.hidden_dims, 1) for _ in range(2))
        self.targets.load_state_dict(self.critics.state_dict())
        self.log_alpha = torch.tensor(np.log(cfg.init_temperature), requires_grad=True)
        self.target_entropy = -float(n_act)
        self.opt_actor = torch.optim.Adam(self.actor.parameters(), lr=cfg.learning_rate)
        self.opt_critic = torch.optim.Adam(self.critics.parameters(), lr=cfg.learning_rate)
        self.opt_alpha = torch.optim.Adam([self.log_alpha], lr=cfg.learning_rate)
        self.buffer = ReplayBuffer(cfg.replay_capacity, n_obs, n_act)
        self.multipliers = LagrangeMultipliers(
            len(CONSTRAINTS), training.cost_limit, training.lambda_lr, training.lambda_init, training.lambda_max
        )
        self.obs = self.env.reset()
        self.batch_steps = 0
        self.entropy_scale = 1.0
        self._cost_sum = np.zeros(len(CONSTRAINTS))
        self._cost_steps = 0

    def close(self) -> None:
        self.env.close()

    # -- interaction ---------------------------------------------------------------------------------------
    def _collect(self, random_actions: bool) -> None:
        if random_actions:
            noise = self.rng.normal(0.0, 1.0, (self.env.num_envs, self.env.num_actions)) * self.exploration
            action = np.clip(noise, -1.0, 1.0)
        else:
            with torch.no_grad():
                action = self.actor.sample(torch.as_tensor(self.obs, dtype=torch.float32))[0].numpy()
        batch = self.env.step(action.astype(np.float64))
        costs = step_costs(batch, self.env.episode_length)
        self._cost_sum += costs.sum(axis=0)
        self._cost_steps += len(costs)
        # A time-out's next observation is already the reset one; those few transitions are left out rather
        # than bootstrapped from the wrong state.
        keep = ~batch.time_out
        self.buffer.add(
            self.obs[keep], action[keep], batch.features[keep], batch.obs[keep], costs[keep], batch.fell[keep]
        )
        self.obs = batch.obs
        self.batch_steps += 1

    def _normalise_observations(self) -> None:
        data = self.buffer.obs[: self.buffer.size]
        self.actor.obs_mean.copy_(torch.as_tensor(data.mean(0)))
        self.actor.obs_std.copy_(torch.as_tensor(data.std(0) + 1e-2))

    def _update_multipliers(self) -> None:
        episode_costs = self._cost_sum / max(self._cost_steps, 1) * self.env.episode_length
        self.multipliers.update(episode_costs)
        self._cost_sum[:] = 0.0
        self._cost_steps = 0

    # -- learning ------------------------------------------------------------------------------------------
    def _entropy_reward(self, obs: np.ndarray) -> np.ndarray:
        """PEBBLE's intrinsic reward: distance to the k-th nearest buffer state, over its running spread."""
        ref = self.buffer.obs[self.rng.integers(self.buffer.size, size=min(self.cfg.entropy_sample, self.buffer.size))]
        x = (torch.as_tensor(obs) - self.actor.obs_mean) / self.actor.obs_std
        r = (torch.as_tensor(ref) - self.actor.obs_mean) / self.actor.obs_std
        dist = torch.cdist(x, r).kthvalue(min(self.cfg.entropy_k + 1, len(ref)), dim=1).values.numpy()
        self.entropy_scale = 0.99 * self.entropy_scale + 0.01 * float(dist.std() + 1e-6)
        return dist / self.entropy_scale

    def _rewards(self, batch: dict[str, np.ndarray], reward_fn: StepRewardFn | None, scale: float) -> np.ndarray:
        if reward_fn is None:
            r = self._entropy_reward(batch["next_obs"])
        else:
            r = scale * reward_fn(batch["features"].astype(np.float64)) + self.training.alive_bonus
        r = np.where(batch["fell"], r - self.training.fall_penalty, r)
        return self.multipliers.penalise(r, batch["costs"].astype(np.float64))

    def _update(self, reward_fn: StepRewardFn | None, scale: float) -> None:
        b = self.buffer.sample(self.cfg.batch_size, self.rng)
        obs, act = torch.as_tensor(b["obs"]), torch.as_tensor(b["action"])
        nxt = torch.as_tensor(b["next_obs"])
        reward = torch.as_tensor(self._rewards(b, reward_fn, scale), dtype=torch.float32)
        not_done = torch.as_tensor(~b["fell"], dtype=torch.float32)
        alpha = self.log_alpha.exp().detach()
        with torch.no_grad():
            next_act, next_logp = self.actor.sample(nxt)
            q_next = torch.min(*(t(torch.cat([nxt, next_act], -1)).squeeze(-1) for t in self.targets))
            target = reward + self.cfg.gamma * not_done * (q_next - alpha * next_logp)
        q_loss = sum(((c(torch.cat([obs, act], -1)).squeeze(-1) - target) ** 2).mean() for c in self.critics)
        self.opt_critic.zero_grad()
        q_loss.backward()
        self.opt_critic.step()

        new_act, logp = self.actor.sample(obs)
        q_new = torch.min(*(c(torch.cat([obs, new_act], -1)).squeeze(-1) for c in self.critics))
        actor_loss = (alpha * logp - q_new).mean()
        self.opt_actor.zero_grad()
        actor_loss.backward()
        self.opt_actor.step()
        alpha_loss = -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()
        self.opt_alpha.zero_grad()
        alpha_loss.backward()
        self.opt_alpha.step()
        with torch.no_grad():
            for t, c in zip(self.targets.parameters(), self.critics.parameters(), strict=True):
                t.mul_(1 - self.cfg.tau).add_(self.cfg.tau * c)

    def _interact(self, steps: int, reward_fn: StepRewardFn | None, scale: float, progress) -> None:
        for k in range(steps):
            self._collect(random_actions=False)
            for _ in range(self.cfg.updates_per_step):
                self._update(reward_fn, scale)
            if (k + 1) % 32 == 0:
                self._update_multipliers()
            if progress is not None:
                progress(k + 1, steps)

    def pretrain(self, progress=None) -> None:
        """Random seed steps, then unsupervised state-entropy exploration (PEBBLE's first phase)."""
        for _ in range(self.cfg.seed_steps):
            self._collect(random_actions=True)
        self._normalise_observations()
        self._interact(self.cfg.unsupervised_steps, None, 1.0, progress)

    def relabel_and_train(self, reward_fn: StepRewardFn, scale: float, progress=None) -> None:
        """After a reward update: reset the critics (PEBBLE's reset_critic) and learn from the relabelled
        buffer (rewards recomputed by ``reward_fn`` at every draw) while interacting."""
        for c in self.critics:
            for m in c.modules():
                if isinstance(m, nn.Linear):
                    m.reset_parameters()
        self.targets.load_state_dict(self.critics.state_dict())
        self.opt_critic = torch.optim.Adam(self.critics.parameters(), lr=self.cfg.learning_rate)
        self._interact(self.cfg.steps_per_iteration, reward_fn, scale, progress)

    def policy(self) -> Policy:
        """The deterministic policy (mean action) as a TorchScript file, with the noise of its last states."""
        module = torch.jit.script(_DeterministicActor(self.actor).eval())
        with torch.no_grad():
            obs = torch.as_tensor(self.buffer.sample(1024, self.rng)["obs"])
            std = self.actor(obs)[1].exp().mean(0)
        meta = {
            "algorithm": "sac",
            "config": self.training.to_dict(),
            "sac": self.cfg.to_dict(),
            "seed": self.seed,
            "num_obs": self.env.num_obs,
            "num_actions": self.env.num_actions,
            "action_std": std.tolist(),
        }
        return Policy(module, meta)

    def state_dict(self) -> dict:
        return {
            "actor": self.actor.state_dict(),
            "critics": self.critics.state_dict(),
            "targets": self.targets.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "opt_actor": self.opt_actor.state_dict(),
            "opt_critic": self.opt_critic.state_dict(),
            "opt_alpha": self.opt_alpha.state_dict(),
            "buffer": self.buffer.state_dict(),
            "lambdas": self.multipliers.values.copy(),
            "entropy_scale": self.entropy_scale,
            "batch_steps": self.batch_steps,
        }

    def load_state_dict(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critics.load_state_dict(state["critics"])
        self.targets.load_state_dict(state["targets"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.opt_actor.load_state_dict(state["opt_actor"])
        self.opt_critic.load_state_dict(state["opt_critic"])
        self.opt_alpha.load_state_dict(state["opt_alpha"])
        self.buffer.load_state_dict(state["buffer"])
        self.multipliers.values = np.asarray(state["lambdas"], dtype=np.float64).copy()
        self.entropy_scale = state["entropy_scale"]
        self.batch_steps = state["batch_steps"]
