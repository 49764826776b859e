"""The DAPPER loop (Algorithm 1) and the baselines through it: policy learning, query collection, reward update.

A run lives in one directory: ``config.json``, ``iterations.jsonl`` (a line per finished iteration),
``queries.jsonl`` (a line per labelled query), ``summary.json`` and ``policies/`` (the archive). An iteration's
queries and its line are written only once its labels are in, each iteration draws its random numbers from
(seed, iteration), and R_H and D are refitted from fresh weights on the stored labels, so a run that is
interrupted anywhere and started again with the same directory continues exactly as if it had not stopped.

A method is the combination of parts that ``trainer.loop.parts`` builds from its ``Method``: a policy learner, a
query maker and a diversity term. Policy-to-policy methods seed the archive with fixed gait commands before
iteration 1 (iteration 1 needs partners, and without them every run deadlocked on "can't decide":
docs/benchmarks.md) and ask ``seed_queries`` pairs of seeds first (iteration 0 in ``queries.jsonl``), so that the
first policy already learns from labels.
"""

from __future__ import annotations

import json
import math
import time
from functools import partial
from pathlib import Path

import numpy as np

from trainer.annotators import Annotator, Query, collect_answers, make_annotator
from trainer.campaign.version import code_version
from trainer.features.extractor import d_pref
from trainer.features.tasks import Task, named
from trainer.loop.config import (
    ExperimentConfig,
    append_jsonl,
    checked_config,
    is_check,
    json_safe,
    query_row,
    read_jsonl,
    run_summary,
)
from trainer.loop.methods import Method, get_method
from trainer.loop.parts import build_parts
from trainer.loop.progress import Phase, ProgressFn
from trainer.loop.queries import WithChecks, known_answer
from trainer.loop.tracking import NoLogger, RunLogger, make_logger
from trainer.preference.archive import ArchiveEntry, PolicyArchive, write_json_atomic
from trainer.preference.discriminator import Discriminator
from trainer.preference.reward_model import PreferenceRewardModel
from trainer.preference.rewards import CombinedReward
from trainer.rl.config import TrainingConfig, get_preset
from trainer.rl.evaluate import Rollout, generate_trajectories
from trainer.rl.policy import Policy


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
        self._seed = partial(run_seed, self.cfg.seed)
        self.out = Path(out)
        if not read_only:
            self.out.mkdir(parents=True, exist_ok=True)
            write_json_atomic(self.out / "config.json", checked_config(self.out, self.cfg))
        self.task: Task = self.cfg.task_spec
        self.method: Method = get_method(self.cfg.method)
        self.training: TrainingConfig = get_preset(
            self.cfg.preset, num_iterations=self.cfg.ppo_iterations, nthread=self.cfg.nthread
        )
        if annotator is None and self.cfg.annotator != "human" and not read_only:
            annotator = make_annotator(self.cfg.annotator, self.task, self.cfg.threshold, seed=self._seed("annotator"))
        self.annotator = annotator
        """None for a human experiment until the platform's worker gives it its database annotator."""
        self.progress = progress or (lambda _event: None)
        self.logger: RunLogger = NoLogger() if read_only else make_logger(self.cfg.logger, self.out)
        self.archive = PolicyArchive(self.out / "policies")
        parts = build_parts(self.method, self.cfg, self.training, self.task, self.archive, self._seed)
        self.learner, self.query_maker = parts.learner, WithChecks(parts.query_maker, self.task, self.cfg.check_share)
        self.diversity, self.update = parts.diversity, parts.update
        self.iterations = read_jsonl(self.out / "iterations.jsonl")
        done = self.iterations[-1]["iteration"] if self.iterations else 0
        self.queries = [q for q in read_jsonl(self.out / "queries.jsonl") if q["iteration"] <= done]
        if not read_only:
            # Rewrite both logs without anything an interrupted iteration left behind.
            for name, rows in (("iterations.jsonl", self.iterations), ("queries.jsonl", self.queries)):
                path = self.out / name
                path.write_text("".join(json.dumps(r) + "\n" for r in rows))
            self.archive.remove_after(done)

    # -- bookkeeping -------------------------------------------------------------------------------------------
    @property
    def total_queries(self) -> int:
        return len(self.queries)

    def finished(self) -> bool:
        if self.total_queries >= self.cfg.max_queries:
            return True
        return self.cfg.stop_at_convergence and any(it["d_pref"] < self.cfg.convergence for it in self.iterations)

    def _wall(self) -> float:
        """Seconds this run has been working, summed over every process that worked on it."""
        return self._wall_before + time.perf_counter() - self._started

    # -- the loop (Algorithm 1) ----------------------------------------------------------------------------------
    def run(self) -> dict:
        if self.annotator is None:
            raise ValueError("a human annotator answers through the platform: start it with `dapper up`")
        self._wall_before = self.iterations[-1]["wall_s"] if self.iterations else 0.0
        self._started = time.perf_counter()
        self.query_maker.seed_archive(self.archive, self.progress)
        self._ask_seed_queries()
        try:
            while not self.finished():
                self.run_iteration(len(self.iterations) + 1)
        finally:
            self.logger.close()
        summary = run_summary(self.cfg, self.iterations, self.queries, self._wall())
        write_json_atomic(self.out / "summary.json", summary)
        return summary

    def run_iteration(self, i: int) -> dict:
        t0 = time.perf_counter()
        # Policy learning: pi_i on r = (1 - beta) R_H + beta R_D, with R_H and D fitted on the labels so far.
        reward_model, discriminator, _ = self.reward_models(i - 1)
        reward, diversity_kind = self.policy_reward(i, reward_model, discriminator)
        policy, train_info = self.learner.learn(i, reward, reward_model, self._on_step(i))
        # Evaluation: G(pi_i) and f(pi_i); pi_i joins the archive Pi with its query bank.
        evaluation, bank, f_pi = self._evaluate(i, policy)
        current = f"it-{i:04d}"
        error = float(d_pref(f_pi, self.task))
        self.archive.add(ArchiveEntry(current, "learned", i, named(f_pi), error), policy, bank)
        t1 = time.perf_counter()
        # Query collection: N queries, each with a label from the annotator.
        self.progress({"phase": Phase.QUERY_COLLECTION, "iteration": i, "queries": self.total_queries})
        n = min(self.cfg.queries_per_iteration, self.cfg.max_queries - self.total_queries)
        asked = {frozenset((q["policy_x"], q["policy_i"])) for q in self.queries if not is_check(q)}
        rng = np.random.default_rng(self._seed("queries", i))
        queries, sample_info = self.query_maker.make(
            self.archive, i, current, n, self.total_queries, rng, discriminator, asked, self.queries
        )
        rows = self._answer(queries)
        t2 = time.perf_counter()
        # Reward update: R_H and D refitted on every label so far.
        self.queries.extend(rows)
        _, _, fit_stats = self.reward_models(i)
        t3 = time.perf_counter()
        timing = {"policy_learning_s": t1 - t0, "query_collection_s": t2 - t1, "reward_update_s": t3 - t2}
        return self._log_iteration(
            i, rows, evaluation, f_pi, diversity_kind, timing, {**train_info, **sample_info, **fit_stats}
        )

    def _ask_seed_queries(self) -> None:
        """Iteration 0: the ``seed_queries`` seed pairs, as many as ``max_queries`` leaves."""
        have = sum(q["iteration"] == 0 for q in self.queries)
        n = min(self.cfg.seed_queries - have, self.cfg.max_queries - self.total_queries)
        if n <= 0:
            return
        self.progress({"phase": Phase.QUERY_COLLECTION, "iteration": 0, "queries": self.total_queries})
        rng = np.random.default_rng(self._seed("queries", 0))
        rows = self._answer(self.query_maker.seed_queries(self.archive, self.cfg.seed_queries, have, n, rng))
        append_jsonl(self.out / "queries.jsonl", rows)
        self.queries.extend(rows)

    def _on_step(self, i: int):
        def on_step(j: int, total: int, stats: dict | None = None) -> None:
            if stats is not None:
                self.logger.policy_step(i, j, stats)
            event = {"phase": Phase.POLICY_LEARNING, "iteration": i, "step": j, "steps": total}
            self.progress({**event, "queries": self.total_queries})

        return on_step

    # -- the reward models ---------------------------------------------------------------------------------------
    def reward_model(self, upto: int) -> tuple[PreferenceRewardModel, dict]:
        """R_H fitted on the labels of iterations 0..upto (0: between seeds), and its fit statistics."""
        return self.update.reward_model(self.update.labelled_pairs(self.queries, upto), upto)

    def reward_models(self, upto: int) -> tuple[PreferenceRewardModel, Discriminator, dict]:
        """R_H and D fitted on the labels of iterations 0..upto, from the run's initial weights."""
        return self.update.models(self.queries, upto)

    def policy_reward(
        self, i: int, reward_model: PreferenceRewardModel, discriminator: Discriminator
    ) -> tuple[CombinedReward, str]:
        """Iteration ``i``'s policy reward and the name of its diversity term."""
        diversity, kind = self.diversity.term(i, self.archive, discriminator)
        c = self.cfg
        return CombinedReward(reward_model, diversity, c.beta, c.reward_scale, c.standardise_diversity), kind

    # -- evaluation, answers and the logs ------------------------------------------------------------------------
    def _evaluate(self, i: int, policy: Policy) -> tuple[Rollout, Rollout, np.ndarray]:
        """(evaluation rollout, query bank, f(pi)); the query maker decides the bank."""
        self.progress({"phase": Phase.EVALUATION, "iteration": i, "queries": self.total_queries})
        evaluation = generate_trajectories(policy, self.training, self.training.eval_episodes, self._seed("eval", i))
        bank = self.query_maker.bank(i, policy, evaluation)
        return evaluation, bank, np.nanmean(evaluation.episode_features, axis=0)

    def _answer(self, queries: list[Query]) -> list[dict]:
        """The ``queries.jsonl`` rows of the queries, once the annotator has labelled them all."""
        answers = collect_answers(self.annotator, queries, self.cfg.poll_interval)
        return [query_row(q, answers[q.query_id], self.task) | known_answer(q) for q in queries]

    def _log_iteration(
        self,
        i: int,
        rows: list[dict],
        evaluation: Rollout,
        f_pi: np.ndarray,
        diversity_kind: str,
        timing: dict[str, float],
        extra: dict,
    ) -> dict:
        """Write the iteration's queries, its line and the summary, in that order (a line means it is done)."""
        error = float(d_pref(f_pi, self.task))
        previous_min = min((it["d_pref"] for it in self.iterations), default=math.inf)
        line = {
            "iteration": i,
            "policy_id": f"it-{i:04d}",
            "queries_before": self.total_queries - len(rows),
            "queries": self.total_queries,
            "discriminable_rate": _decided_share(rows),
            "discriminable_rate_cumulative": _decided_share(self.queries),
            "d_pref": error,
            "min_d_pref": min(previous_min, error),
            "features": named(f_pi),
            "constraint_satisfaction": float(evaluation.within_budgets(self.training.cost_limit).mean()),
            "fall_rate": float(evaluation.fell.mean()),
            "diversity_reward": diversity_kind,
            **timing,
            "wall_s": self._wall(),
            "code": code_version(),
            **extra,
        }
        line = json_safe(line)
        append_jsonl(self.out / "queries.jsonl", rows)
        append_jsonl(self.out / "iterations.jsonl", [line])
        self.iterations.append(line)
        self.logger.iteration(line)
        summary = run_summary(self.cfg, self.iterations, self.queries, line["wall_s"])
        write_json_atomic(self.out / "summary.json", summary)
        event = {"phase": Phase.ITERATION_DONE, "iteration": i, "queries": self.total_queries, "d_pref": error}
        self.progress({**event, "discriminable_rate": line["discriminable_rate"]})
        return line


def run_seed(seed: int, *keys: object) -> int:
    """The run's seed for one use (``run_seed(seed, "train", i)``): every draw has its own, so a resumed run
    repeats the draws of the one that stopped. Python's str hash is salted per process; words from the bytes
    keep seeds the same after a restart."""
    words = [seed] + [
        int.from_bytes(k.encode()[:8].ljust(8, b"\0"), "little") % 2**31 if isinstance(k, str) else int(k) for k in keys
    ]
    return int(np.random.SeedSequence(words).generate_state(1)[0] % 2**31)


def _decided_share(rows: list[dict]) -> float | None:
    """The share of labels that decided (y != 0.5), the paper's discrimination rate, over the method's own queries
    (check queries are decidable by construction); None without labels."""
    rows = [r for r in rows if not is_check(r)]
    return float(np.mean([r["y"] != 0.5 for r in rows])) if rows else None


def run_experiment(cfg: ExperimentConfig, out: Path | str, progress: ProgressFn | None = None) -> dict:
    return Experiment(cfg, out, progress=progress).run()


__all__ = ["Experiment", "run_experiment"]
