"""The DAPPER loop (Algorithm 1) and the baselines through it: policy learning, query collection, reward update.

A run lives in one directory: ``config.json``, ``iterations.jsonl`` (a line per finished iteration),
``queries.jsonl`` (a line per labelled query), ``summary.json`` and ``policies/`` (the archive). An iteration's
queries and its line are written only once its labels are in, each iteration draws its random numbers from
(seed, iteration), and R_H and D are refitted from fresh weights on the stored labels, so a run that is
interrupted anywhere and started again with the same directory continues exactly as if it had not stopped.

Iteration 1 needs partners: the archive is seeded with ``seed_policies`` fixed gait commands spread over the
controller's range on the task's features (by default its corners, then a Latin hypercube; ``seed_commands``
and ``seed_design``; no training, only their rollouts are stored). Without a seeded archive the simulated annotator
answered "can't decide" to everything and every run deadlocked (in a feature-space model of the loop); a seeded archive
also lets iteration 1 ask N distinct pairs. Before iteration 1, ``seed_queries`` pairs of seeds are asked
(iteration 0 in ``queries.jsonl``, no line in ``iterations.jsonl``), so that the first policy already learns
from labels.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from trainer.annotators import Annotator, Query, make_annotator
from trainer.features.extractor import d_pref
from trainer.features.tasks import Task, get_task, named
from trainer.loop.config import ExperimentConfig, append_jsonl, json_safe, query_row, read_jsonl, run_summary
from trainer.loop.methods import Method, get_method
from trainer.loop.queries import policy_queries, seed_pair_queries
from trainer.preference.archive import ArchiveEntry, PolicyArchive, seed_policy, write_json_atomic
from trainer.preference.commands import feature_commands, random_command, seed_commands
from trainer.preference.discriminator import Discriminator
from trainer.preference.reward_model import PreferencePairs, PreferenceRewardConfig, PreferenceRewardModel
from trainer.preference.rewards import CombinedReward, DiscriminabilityReward, DistanceReward
from trainer.preference.sampler import QuerySampler
from trainer.rl.config import LagrangianPPOConfig, get_preset
from trainer.rl.constraints import CONSTRAINTS
from trainer.rl.evaluate import Rollout, generate_trajectories
from trainer.rl.policy import Policy
from trainer.rl.runner import train_policy
from trainer.rl.sac import SAC_PRESETS, SACAgent

ProgressFn = Callable[[dict], None]
"""Called with {"phase", "iteration", "queries", ...} as the run moves on (the CLI's bar, the worker's ETA)."""


class Experiment:
    """One run of one method; ``run()`` goes on from wherever ``out`` says the run stopped."""

    def __init__(
        self,
        cfg: ExperimentConfig,
        out: Path | str,
        annotator: Annotator | None = None,
        progress: ProgressFn | None = None,
        read_only: bool = False,
    ) -> None:
        """``read_only`` opens a stored run to look at it (``reward_model`` for a report) and writes nothing."""
        self.cfg = cfg.validated()
        self.out = Path(out)
        if not read_only:
            self.out.mkdir(parents=True, exist_ok=True)
            self._check_config()
        self.task: Task = get_task(self.cfg.task)
        self.method: Method = get_method(self.cfg.method)
        self.ppo: LagrangianPPOConfig = get_preset(
            self.cfg.preset, num_iterations=self.cfg.ppo_iterations, nthread=self.cfg.nthread
        )
        if annotator is None and self.cfg.annotator != "human" and not read_only:
            annotator = make_annotator(self.cfg.annotator, self.task, self.cfg.threshold, seed=self._seed("annotator"))
        self.annotator = annotator
        """None for a human experiment until the platform's worker gives it its database annotator."""
        self.progress = progress or (lambda _event: None)
        self.sampler = QuerySampler(self.cfg.alpha)
        self.archive = PolicyArchive(self.out / "policies")
        self.iterations = read_jsonl(self.out / "iterations.jsonl")
        done = self.iterations[-1]["iteration"] if self.iterations else 0
        self.queries = [q for q in read_jsonl(self.out / "queries.jsonl") if q["iteration"] <= done]
        if not read_only:
            # Rewrite both logs without anything an interrupted iteration left behind.
            for name, rows in (("iterations.jsonl", self.iterations), ("queries.jsonl", self.queries)):
                path = self.out / name
                path.write_text("".join(json.dumps(r) + "\n" for r in rows))
            self.archive.remove_after(done)
        self._models: tuple[int, PreferenceRewardModel, Discriminator, dict] | None = None

    # -- bookkeeping -------------------------------------------------------------------------------------------
    def _check_config(self) -> None:
        path = self.out / "config.json"
        mine = self.cfg.to_dict()
        if path.exists():
            theirs = ExperimentConfig.from_stored(json.loads(path.read_text())).to_dict()
            diff = [k for k in mine if k not in ExperimentConfig.RESUMABLE and theirs.get(k) != mine[k]]
            if diff:
                detail = ", ".join(f"{k}: {theirs.get(k)!r} there, {mine[k]!r} here" for k in diff)
                raise ValueError(f"{self.out} holds a different run ({detail}); use another --out")
        write_json_atomic(path, mine)

    def _seed(self, *keys: object) -> int:
        # Python's str hash is salted per process; words from the bytes keep seeds the same after a restart.
        words = [self.cfg.seed] + [
            int.from_bytes(k.encode()[:8].ljust(8, b"\0"), "little") % 2**31 if isinstance(k, str) else int(k)
            for k in keys
        ]
        return int(np.random.SeedSequence(words).generate_state(1)[0] % 2**31)

    @property
    def total_queries(self) -> int:
        return len(self.queries)

    def finished(self) -> bool:
        if self.total_queries >= self.cfg.max_queries:
            return True
        return self.cfg.stop_at_convergence and any(it["d_pref"] < self.cfg.convergence for it in self.iterations)

    # -- the loop ------------------------------------------------------------------------------------------------
    def _wall(self) -> float:
        """Seconds this run has been working, summed over every process that worked on it."""
        return self._wall_before + time.perf_counter() - self._started

    def run(self) -> dict:
        if self.annotator is None:
            raise ValueError("a human annotator answers through the platform: start it with `dapper up`")
        self._wall_before = self.iterations[-1]["wall_s"] if self.iterations else 0.0
        self._started = time.perf_counter()
        if self.method.policy_to_policy:
            self._seed_archive()
            self._ask_seed_queries()
        while not self.finished():
            self.run_iteration(len(self.iterations) + 1)
        summary = run_summary(self.cfg, self.iterations, self.queries, self._wall())
        write_json_atomic(self.out / "summary.json", summary)
        return summary

    def _seed_archive(self) -> None:
        seeds = self.archive.ids("seed")
        if len(seeds) >= self.cfg.seed_policies:
            return
        commands = seed_commands(self.task, self.cfg.seed_policies, self.cfg.seed_design, self._seed)
        for k in range(len(seeds), self.cfg.seed_policies):
            self.progress({"phase": "seeding archive", "iteration": 0, "step": k, "steps": self.cfg.seed_policies})
            policy = seed_policy(commands[k])
            rollout = generate_trajectories(policy, self.ppo, self.ppo.eval_episodes, self._seed("seed-rollout", k))
            f_pi = np.nanmean(rollout.episode_features, axis=0)
            entry = ArchiveEntry(f"seed-{k:02d}", "seed", 0, named(f_pi), float(d_pref(f_pi, self.task)))
            self.archive.add(entry, policy, rollout)

    def _ask_seed_queries(self) -> None:
        """Iteration 0: the ``seed_queries`` seed pairs, as many as ``max_queries`` leaves."""
        have = sum(q["iteration"] == 0 for q in self.queries)
        n = min(self.cfg.seed_queries - have, self.cfg.max_queries - self.total_queries)
        if n <= 0:
            return
        self.progress({"phase": "query collection", "iteration": 0, "queries": self.total_queries})
        rng = np.random.default_rng(self._seed("queries", 0))
        rows = self._answer(seed_pair_queries(self.archive, self.cfg.seed_queries, have, n, rng))
        append_jsonl(self.out / "queries.jsonl", rows)
        self.queries.extend(rows)

    def _labelled_pairs(self, upto: int) -> PreferencePairs:
        rows = [q for q in self.queries if q["iteration"] <= upto]
        if not rows:
            empty = np.zeros((0, self.ppo.episode_length, 6))
            return PreferencePairs(empty, empty, np.zeros(0))
        fx = np.stack([self.archive.features(q["policy_x"])[q["episode_x"]] for q in rows])
        fi = np.stack([self.archive.features(q["policy_i"])[q["episode_i"]] for q in rows])
        return PreferencePairs(fx, fi, np.array([q["y"] for q in rows], dtype=np.float64))

    def _unlabelled_pairs(self, upto: int) -> PreferencePairs:
        """SURF's unlabelled pool: 10 x N random episode pairs from each iteration's policy."""
        fx, fi = [], []
        for it in range(1, upto + 1):
            bank = self.archive.features(f"it-{it:04d}")
            rng = np.random.default_rng(self._seed("unlabelled", it))
            a = rng.integers(len(bank), size=10 * self.cfg.queries_per_iteration)
            b = (a + rng.integers(1, len(bank), size=len(a))) % len(bank)
            fx.append(bank[a])
            fi.append(bank[b])
        return PreferencePairs(np.concatenate(fx), np.concatenate(fi), np.full(sum(len(f) for f in fx), np.nan))

    def reward_model(self, upto: int) -> tuple[PreferenceRewardModel, dict]:
        """R_H fitted on the labels of iterations 0..upto (0: between seeds), and its fit statistics.

        The same initial weights at every update: before any label R_H stays one fixed random function,
        rather than a new one each iteration that a continued policy (baseline) would chase.
        """
        return self._fit_reward_model(self._labelled_pairs(upto), upto)

    def _fit_reward_model(self, pairs: PreferencePairs, upto: int) -> tuple[PreferenceRewardModel, dict]:
        reward_model = PreferenceRewardModel(
            self.task, self._seed("reward-model"), PreferenceRewardConfig(ties=self.cfg.ties)
        )
        if not len(pairs.y):
            return reward_model, {}
        unlabelled = self._unlabelled_pairs(upto) if self.method.pseudo_labels else None
        return reward_model, reward_model.fit(pairs, unlabelled, crop=self.method.crop)

    def reward_models(self, upto: int) -> tuple[PreferenceRewardModel, Discriminator, dict]:
        """R_H and D fitted on the labels of iterations 0..upto, from the run's initial weights."""
        if self._models is not None and self._models[0] == upto:
            return self._models[1:]
        pairs = self._labelled_pairs(upto)
        reward_model, fit = self._fit_reward_model(pairs, upto)
        discriminator = Discriminator(self.task, self._seed("discriminator"))
        stats: dict = {"reward_model": fit} if fit else {}
        # Every policy-to-policy method samples partners with D; only DAPPER also rewards with it (w/o R_D and
        # Ours-DM remove R_D from the reward, not D from the query sampling).
        if fit and self.method.policy_to_policy:
            stats["discriminator"] = discriminator.fit(pairs.features_x, pairs.features_i, pairs.y)
        self._models = (upto, reward_model, discriminator, stats)
        return reward_model, discriminator, stats

    def _reward(self, i: int, reward_model: PreferenceRewardModel, discriminator: Discriminator) -> tuple[object, str]:
        diversity, kind = None, "none"
        if self.method.diversity == "discriminator":
            if discriminator.trained:
                ids = self.archive.ids()
                if len(ids) > self.cfg.rd_partners:
                    rng = np.random.default_rng(self._seed("rd-partners", i))
                    ids = [ids[k] for k in sorted(rng.choice(len(ids), self.cfg.rd_partners, replace=False))]
                trajectories = np.stack([self.archive.features(k)[0] for k in ids])
                diversity = DiscriminabilityReward(discriminator, trajectories, every=self.cfg.rd_every)
                kind = "discriminator"
            elif self.cfg.deadlock_breaker:
                diversity, kind = DistanceReward(self.task, self.archive.policy_features()), "distance (fallback)"
        elif self.method.diversity == "distance":
            diversity, kind = DistanceReward(self.task, self.archive.policy_features()), "distance"
        reward = CombinedReward(
            reward_model, diversity, self.cfg.beta, self.cfg.reward_scale, self.cfg.standardise_diversity
        )
        return reward, kind

    def _learn_policy(self, i: int, reward_fn, reward_model: PreferenceRewardModel) -> tuple[Policy, dict]:
        def on_step(j: int, total: int, _stats: dict | None = None) -> None:
            self.progress(
                {"phase": "policy learning", "iteration": i, "step": j, "steps": total, "queries": self.total_queries}
            )

        if self.method.off_policy:
            return self._learn_off_policy(i, reward_model, on_step)
        resume = None
        if not self.method.from_scratch and i > 1:
            resume = torch.load(self.archive.root / f"it-{i - 1:04d}.state.pt", weights_only=False)
        start = None
        if self.cfg.init_spread > 0 and resume is None and self.ppo.action_space == "gait":
            start = random_command(self.task, np.random.default_rng(self._seed("init", i)), self.cfg.init_spread)
        searched = feature_commands(self.task)
        result = train_policy(self.ppo, reward_fn, self._seed("train", i), on_step, resume, start, searched)
        if not self.method.from_scratch:
            torch.save(result.state, self.archive.root / f"it-{i:04d}.state.pt")
            stale = self.archive.root / f"it-{i - 2:04d}.state.pt"
            stale.unlink(missing_ok=True)
        last = result.history[-1]
        return result.policy, {
            "env_steps": result.env_steps,
            "episode_costs": last["episode_costs"],
            "lambdas": last["lambdas"],
        }

    def _learn_off_policy(self, i: int, reward_model: PreferenceRewardModel, on_step) -> tuple[Policy, dict]:
        """PEBBLE: iteration 1 is the unsupervised pre-training, whose policy gives the first queries; every
        later iteration relabels the buffer with the new R_H and goes on learning with SAC."""
        agent = SACAgent(self.ppo, SAC_PRESETS[self.cfg.preset], self._seed("sac", i))
        try:
            if i == 1:
                agent.pretrain(on_step)
            else:
                state = torch.load(self.archive.root / f"it-{i - 1:04d}.state.pt", weights_only=False)
                agent.load_state_dict(state)
                agent.relabel_and_train(reward_model.step_reward, self.cfg.reward_scale, on_step)
            torch.save(agent.state_dict(), self.archive.root / f"it-{i:04d}.state.pt")
            (self.archive.root / f"it-{i - 2:04d}.state.pt").unlink(missing_ok=True)
            lambdas = agent.multipliers.values.round(4).tolist()
            info = {
                "env_steps": agent.batch_steps * agent.env.num_envs,
                "lambdas": dict(zip([c.name for c in CONSTRAINTS], lambdas, strict=True)),
            }
            return agent.policy(), info
        finally:
            agent.close()

    def _evaluate(self, i: int, policy: Policy) -> tuple[Rollout, Rollout, np.ndarray]:
        """(evaluation rollout, query bank, f(pi)). The baseline's bank is its stochastic policy's episodes, as
        PbRL queries come from the experience the policy collects; DAPPER's is the evaluation itself."""
        self.progress({"phase": "evaluation", "iteration": i, "queries": self.total_queries})
        evaluation = generate_trajectories(policy, self.ppo, self.ppo.eval_episodes, self._seed("eval", i))
        bank = evaluation
        if not self.method.policy_to_policy:
            bank = generate_trajectories(
                policy,
                self.ppo,
                self.ppo.eval_episodes,
                self._seed("bank", i),
                action_std=np.asarray(policy.meta["action_std"]),
            )
        return evaluation, bank, np.nanmean(evaluation.episode_features, axis=0)

    def _answer(self, queries: list[Query]) -> list[dict]:
        """The ``queries.jsonl`` rows of the queries, once the annotator has labelled them all."""
        answers = self._collect(queries)
        return [query_row(q, answers[q.query_id], self.task) for q in queries]

    def _collect(self, queries: list[Query]) -> dict[int, float]:
        self.annotator.request(queries)
        answers: dict[int, float] = {}
        while len(answers) < len(queries):
            answers.update(self.annotator.collect())
            if len(answers) < len(queries):
                time.sleep(self.cfg.poll_interval)
        return answers

    def run_iteration(self, i: int) -> dict:
        t0 = time.perf_counter()
        reward_model, discriminator, _ = self.reward_models(i - 1)
        reward_fn, diversity_kind = self._reward(i, reward_model, discriminator)
        policy, train_info = self._learn_policy(i, reward_fn, reward_model)
        evaluation, bank, f_pi = self._evaluate(i, policy)
        current = f"it-{i:04d}"
        error = float(d_pref(f_pi, self.task))
        self.archive.add(ArchiveEntry(current, "learned", i, named(f_pi), error), policy, bank)
        t1 = time.perf_counter()

        self.progress({"phase": "query collection", "iteration": i, "queries": self.total_queries})
        n = min(self.cfg.queries_per_iteration, self.cfg.max_queries - self.total_queries)
        partners = None
        if self.method.policy_to_policy:
            taken = {frozenset((q["policy_x"], q["policy_i"])) for q in self.queries}
            partners = (self.sampler, discriminator, taken)
        rng = np.random.default_rng(self._seed("queries", i))
        queries, sample_info = policy_queries(self.archive, i, current, n, self.total_queries, rng, partners)
        rows = self._answer(queries)
        t2 = time.perf_counter()

        queries_before = self.total_queries
        self.queries.extend(rows)
        _, _, fit_stats = self.reward_models(i)
        t3 = time.perf_counter()

        labels = [r["y"] for r in rows]
        all_labels = [q["y"] for q in self.queries]
        previous_min = min((it["d_pref"] for it in self.iterations), default=math.inf)
        within = evaluation.within_budgets(self.ppo.cost_limit)
        line = {
            "iteration": i,
            "policy_id": current,
            "queries_before": queries_before,
            "queries": self.total_queries,
            "discriminable_rate": float(np.mean([y != 0.5 for y in labels])) if labels else None,
            "discriminable_rate_cumulative": float(np.mean([y != 0.5 for y in all_labels])) if all_labels else None,
            "d_pref": error,
            "min_d_pref": min(previous_min, error),
            "features": named(f_pi),
            "constraint_satisfaction": float(within.mean()),
            "fall_rate": float(evaluation.fell.mean()),
            "diversity_reward": diversity_kind,
            "policy_learning_s": t1 - t0,
            "query_collection_s": t2 - t1,
            "reward_update_s": t3 - t2,
            "wall_s": self._wall(),
            **train_info,
            **sample_info,
            **fit_stats,
        }
        line = json_safe(line)
        append_jsonl(self.out / "queries.jsonl", rows)
        append_jsonl(self.out / "iterations.jsonl", [line])
        self.iterations.append(line)
        summary = run_summary(self.cfg, self.iterations, self.queries, line["wall_s"])
        write_json_atomic(self.out / "summary.json", summary)
        self.progress(
            {
                "phase": "iteration done",
                "iteration": i,
                "queries": self.total_queries,
                "d_pref": error,
                "discriminable_rate": line["discriminable_rate"],
            }
        )
        return line


def run_experiment(cfg: ExperimentConfig, out: Path | str, progress: ProgressFn | None = None) -> dict:
    return Experiment(cfg, out, progress=progress).run()


__all__ = ["Experiment", "run_experiment"]
