"""Threshold probes, the ``dapper-probes`` variant: probe policies about one annotator threshold away from the
new policy along each task feature, asked against it.

Why: once the learner is precise, DAPPER's queries near f* pair two learned policies that lie closer together
than the threshold, and the annotator cannot tell them apart; every decided label near f* says "this learned
policy beats that far seed policy", so R_H is a bowl whose peak lands where those losses leave room, not
necessarily at f* (docs/results/README.md, where DAPPER stalls). A probe one threshold away on the far side of
f* is decided against, one on the near side is a tie (or, far from f*, decided for): the labels between a policy
and its probes say on which side of it f* lies, at the one distance where the answer carries that information.
An idealised offline check (``scripts/threshold_probes.py``) found probes at 1.05 times the threshold's
distance moved R_H's peak to d_pref 0.013 where always-decided (2x) and always-tied (0.5x) ones left it at 0.075
and 0.049.

The distance is found the way psychophysics finds a threshold, by an up-down staircase (Levitt, "Transformed up-down
methods in psychoacoustics", JASA 1971). The first probes stand as far from their policy as the ``FIRST_RANK``-th
closest pair the annotator has told apart (a pair told apart is at least one threshold apart in feature distance,
and a rank above 1 keeps one careless answer from setting it); each later iteration's shift is the last one times
``STEP`` if any of the last probes was told apart, and divided by it (up to 1, a feature's whole range) if none was,
with a coarser ``COARSE`` down until the first all-tie iteration (the first shift, set by pairs of far seed
policies, is often three times the threshold's). Near f* that keeps the probes within a step of the threshold. D's
own estimate (the shift at which D calls a copy of the policy's trajectories discriminable from them) was tried
first and is no guide: fitted on the seed pairs, D called any shift discriminable, and fitted on 400 uniform pairs
it placed the threshold 1.2-2.4 times too far (docs/results/README.md).

A probe is the new policy's gait command with one feature's commands moved so that the measured feature moves
by the shift, the command step found by the secant through one short trial rollout. Probes are fixed commands
like the seed policies: nothing is trained, and the new policy stays trained from scratch.

``dapper-ideal-probes`` places its probes from R_H's own estimate instead (``FittedMargin``): the ideal point's
indifference margin is a fitted threshold in d_pref, so no staircase is needed, and each probe moves every task
feature at once by an equal share of the shift. Why: a probe has to differ from its policy by more than the
threshold in d_pref to be decided at all, and one feature alone cannot get there from near a mid-box f* at the
large threshold (Posture: moving the height from 45 cm to the box's end changes d_pref by 0.35 < 0.4), so every
one-feature probe is a tie that says nothing; a diagonal move gets there within the box (the offline check,
``scripts/threshold_probes.py --moves diagonal``, and the loop's runs: docs/results/README.md).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from trainer.annotators import Query
from trainer.features.extractor import d_pref
from trainer.features.tasks import FEATURE_NAMES, Task, named, normalise, unnamed
from trainer.loop.config import is_check
from trainer.loop.queries import AroundMaker, QueryMaker, pair_queries
from trainer.preference.archive import ArchiveEntry, PolicyArchive, seed_policy
from trainer.preference.commands import FEATURE_ACTIONS
from trainer.preference.discriminator import Discriminator
from trainer.rl.config import TrainingConfig
from trainer.rl.evaluate import Rollout, generate_trajectories
from trainer.rl.policy import Policy

FIRST_RANK = 3
"""The first probes' shift is the feature distance of the FIRST_RANK-th closest pair told apart so far."""
COARSE = 0.6
"""Staircase factor of the shift after probes told apart, until the first iteration whose probes were all ties."""
STEP = 0.85
"""Staircase factor of the shift from one iteration's probes to the next after that (and up after ties)."""
TRIAL_STEP = 0.1
"""Command step [action units] of the trial rollout that measures how far a feature moves per unit of command."""
TRIAL_EPISODES = 16
MIN_SLOPE = 0.02
"""Least normalised feature change per action unit for a command to count as moving its feature (a command at
the end of its range moves it less, or not at all: that direction is skipped)."""
OVERSHOOT = 1.05
"""``FittedMargin``'s probes stand this many fitted margins from their policy in d_pref: just past the threshold,
so a probe on the far side of f* is decided and one toward it a tie (the offline check's 1.05)."""

Moves = tuple[tuple[int, int], ...]
"""A probe direction: (table column, sign) of every feature it moves, each by an equal share of the shift."""


@dataclass(frozen=True)
class Placement:
    """Where a probe stands: ``shift`` (L1 in normalised task features, shared equally by the table ``columns``,
    each in its ``signs``' direction) from the learned policy ``of``."""

    of: str
    columns: list[int]
    signs: list[int]
    shift: float


def directions(task: Task) -> list[Moves]:
    """The staircase's probe directions: both ways along each task feature."""
    return [((int(c), s),) for c in task.indices for s in (1, -1)]


def diagonals(task: Task) -> list[Moves]:
    """``FittedMargin``'s probe directions: every task feature at once, one direction per combination of signs."""
    return [
        tuple(zip(map(int, task.indices), signs, strict=True))
        for signs in itertools.product((1, -1), repeat=len(task.indices))
    ]


def label_distance(row: dict, task: Task) -> float:
    """L1 distance between a labelled query's two trajectories, f(tau), in normalised task features."""
    fx, fi = (normalise(unnamed(row[side]))[task.indices] for side in ("features_x", "features_i"))
    return float(np.nansum(np.abs(fx - fi)))


def next_shift(archive: PolicyArchive, labels: Sequence[dict], task: Task) -> float | None:
    """The staircase: the shift of the next probes from the labels so far; None before FIRST_RANK pairs have
    been told apart."""
    placed = [e for e in archive.entries.values() if e.kind == "probe"]
    if placed:
        shifts = dict(sorted((e.iteration, e.probe["shift"]) for e in placed))
        last = max(shifts)
        ids = {e.policy_id for e in placed if e.iteration == last}
        told_apart = any(r["y"] != 0.5 for r in labels if r["policy_x"] in ids)
        risen = any(b > a for a, b in itertools.pairwise(shifts.values()))
        return shifts[last] * (STEP if risen else COARSE) if told_apart else min(shifts[last] / STEP, 1.0)
    distances = sorted(label_distance(r, task) for r in labels if r["y"] != 0.5 and not is_check(r))
    return distances[FIRST_RANK - 1] if len(distances) >= FIRST_RANK else None


class Staircase:
    """``dapper-probes``: one feature per probe, at the staircase's shift (``next_shift``)."""

    def __init__(self, task: Task) -> None:
        self.task = task
        self.directions = directions(task)

    def shift(self, archive: PolicyArchive, labels: Sequence[dict], iteration: int) -> float | None:
        return next_shift(archive, labels, self.task)


class FittedMargin:
    """``dapper-ideal-probes``: every task feature per probe, ``OVERSHOOT`` fitted margins away in d_pref.

    ``margin(labels, upto)`` is R_H's indifference margin (d_pref units) fitted on the labels of iterations
    0..upto, None when R_H has none; the shift is its L1 counterpart, sqrt k times it on k task features."""

    def __init__(self, task: Task, margin: Callable[[Sequence[dict], int], float | None]) -> None:
        self.task, self.margin = task, margin
        self.directions = diagonals(task)

    def shift(self, archive: PolicyArchive, labels: Sequence[dict], iteration: int) -> float | None:
        margin = self.margin(labels, iteration - 1)
        return None if margin is None else OVERSHOOT * margin * float(np.sqrt(len(self.task.indices)))


ProbePlacement = Staircase | FittedMargin


class WithProbes(AroundMaker):
    """A policy-to-policy query maker whose every iteration asks up to half its batch as threshold probes: the
    new policy against probe policies placed at the ``placement``'s shift from it, one per direction (a random
    subset of its directions when there are more than half a batch of them); the rest of the batch is the inner
    maker's."""

    def __init__(
        self,
        inner: QueryMaker,
        training: TrainingConfig,
        task: Task,
        seed: Callable[..., int],
        placement: ProbePlacement,
    ) -> None:
        """``training`` uses the command learner (``ExperimentConfig.validated`` refuses other presets)."""
        super().__init__(inner)
        self.training, self.task, self.seed, self.placement = training, task, seed, placement

    def make(
        self,
        archive: PolicyArchive,
        iteration: int,
        current: str,
        n: int,
        first_id: int,
        rng: np.random.Generator,
        discriminator: Discriminator,
        asked: set[frozenset[str]],
        labels: Sequence[dict],
    ) -> tuple[list[Query], dict]:
        shift = self.placement.shift(archive, labels, iteration)
        made = self.probes(archive, iteration, current, shift, n // 2, rng) if shift is not None else []
        episodes = len(archive.features(current))
        pairs = [(p, int(rng.integers(len(archive.features(p)))), int(rng.integers(episodes))) for p in made]
        probes = pair_queries(archive, iteration, current, first_id, pairs)
        taken = asked | {frozenset((p, current)) for p in made}
        own, info = self.inner.make(
            archive, iteration, current, n - len(probes), first_id + len(probes), rng, discriminator, taken, labels
        )
        return probes + own, info | {"probes": len(probes), "probe_shift": shift}

    def probes(
        self, archive: PolicyArchive, iteration: int, current: str, shift: float, count: int, rng: np.random.Generator
    ) -> list[str]:
        """Up to ``count`` probe policies of ``current`` at ``shift``, added to the archive (ids
        ``probe-IIII-NN``). Each direction's command steps come from the secant through one trial rollout that
        moves all of its features' commands by ``TRIAL_STEP``; a direction in which a feature hardly moves is
        skipped."""
        options = self.placement.directions
        if len(options) > count:
            options = [options[k] for k in sorted(rng.choice(len(options), count, replace=False))]
        policy = archive.policy(current)
        command = policy(np.zeros((1, policy.meta["num_obs"])))[0]
        base = normalise(unnamed(archive.entries[current].features))
        trials = min(TRIAL_EPISODES, self.training.eval_episodes)
        made = []
        for k, moves in enumerate(options):
            trial = command.copy()
            for column, sign in moves:
                dims = FEATURE_ACTIONS[FEATURE_NAMES[column]]
                trial[dims] = np.clip(trial[dims] + sign * TRIAL_STEP, -1.0, 1.0)
            moved = normalise(self._features(seed_policy(trial), trials, ("probe-trial", iteration, k))[0])
            probe = probe_command(command, trial, base, moved, moves, shift)
            if probe is None:
                continue
            probe_policy = seed_policy(probe)
            f_probe, rollout = self._features(probe_policy, self.training.eval_episodes, ("probe", iteration, k))
            columns, signs = (list(side) for side in zip(*moves, strict=True))
            placement = asdict(Placement(current, columns, signs, shift))
            probe_id = f"probe-{iteration:04d}-{k:02d}"
            error = float(d_pref(f_probe, self.task))
            archive.add(
                ArchiveEntry(probe_id, "probe", iteration, named(f_probe), error, placement),
                probe_policy,
                rollout,
            )
            made.append(probe_id)
        return made

    def _features(self, policy: Policy, episodes: int, key: tuple) -> tuple[np.ndarray, Rollout]:
        """f(pi) of a fixed-command policy over fresh episodes, and their rollout."""
        rollout = generate_trajectories(policy, self.training, episodes, self.seed(*key))
        return np.nanmean(rollout.episode_features, axis=0), rollout


def probe_command(
    command: np.ndarray, trial: np.ndarray, base: np.ndarray, moved: np.ndarray, moves: Moves, shift: float
) -> np.ndarray | None:
    """The probe's command: each moved feature's commands stepped by its share of ``shift`` over the secant slope
    from ``command`` (normalised features ``base``) to ``trial`` (``moved``); None where a feature hardly moves."""
    probe = command.copy()
    for column, sign in moves:
        dims = FEATURE_ACTIONS[FEATURE_NAMES[column]]
        step = trial[dims[0]] - command[dims[0]]
        slope = (moved[column] - base[column]) / step if step else 0.0
        if not abs(slope) >= MIN_SLOPE:
            return None
        probe[dims] = np.clip(command[dims] + sign * shift / len(moves) / slope, -1.0, 1.0)
    return probe
