"""The DAPPER loop and the baselines end to end on the tiny preset, resuming, and config errors."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from trainer.annotators import Query, SimulatedAnnotator
from trainer.campaign.version import code_version
from trainer.features.extractor import d_pref, policy_features
from trainer.features.tasks import FEATURE_NAMES, get_task
from trainer.loop.config import ExperimentConfig, is_check, json_safe, read_jsonl, run_summary
from trainer.loop.experiment import Experiment, run_experiment
from trainer.loop.methods import METHODS
from trainer.loop.queries import CHECK_MARGIN, check_queries
from trainer.loop.report import colour, parameter_curves, seconds_to_converge
from trainer.loop.runs import Run
from trainer.loop.sweep import sweep_specs
from trainer.preference.archive import PolicyArchive
from trainer.rl.config import get_preset

ITERATION_KEYS = {
    "iteration",
    "queries",
    "discriminable_rate",
    "d_pref",
    "min_d_pref",
    "features",
    "policy_learning_s",
    "query_collection_s",
    "reward_update_s",
}


def tiny(method: str, max_queries: int = 20, **kw) -> ExperimentConfig:
    """No seed queries unless a test asks for them: most tests count a policy-to-policy run's queries by
    iterations of 5."""
    return ExperimentConfig(
        method=method,
        preset="tiny",
        max_queries=max_queries,
        nthread=2,
        seed_policies=6,
        queries_per_iteration=5 if method.startswith("dapper") else 10,
        **({"seed_queries": 0} | kw),
    )


@pytest.mark.parametrize("method", sorted(METHODS))
def test_every_method_runs_two_iterations(method, tmp_path):
    logger = "none" if method == "pebble" else "tensorboard"
    cfg = tiny(method, max_queries=13 if method.startswith("dapper") else 20, seed_queries=None, logger=logger)
    summary = run_experiment(cfg, tmp_path)
    assert (tmp_path / "tb").is_dir() == (logger == "tensorboard")
    iterations = read_jsonl(tmp_path / "iterations.jsonl")
    queries = read_jsonl(tmp_path / "queries.jsonl")
    assert [it["iteration"] for it in iterations] == [1, 2]
    assert all(it.keys() >= ITERATION_KEYS for it in iterations)
    assert iterations[-1]["queries"] == len(queries) == summary["queries"]
    assert summary["min_d_pref"] == min(it["d_pref"] for it in iterations)
    assert [it["code"] for it in iterations] == [code_version()] * 2 and summary["code_versions"] == [code_version()]
    assert set(json.loads((tmp_path / "config.json").read_text())) >= {"method", "task", "threshold", "seed"}
    for q in queries:
        assert q["y"] in (0.0, 0.5, 1.0)
        assert set(q["features_x"]) == set(FEATURE_NAMES)  # the feature table, whatever its width
        # The label convention: y = 1 means x was preferred, i.e. had the smaller error (simulated annotator).
        if q["y"] != 0.5:
            assert (q["y"] == 1.0) == (q["d_pref_x"] < q["d_pref_i"])
            assert abs(q["d_pref_x"] - q["d_pref_i"]) > cfg.validated().threshold
    pairs = [frozenset((q["policy_x"], q["policy_i"])) for q in queries]
    if METHODS[method].policy_to_policy:
        assert len(set(pairs)) == len(pairs)  # no pair asked twice
        # Iteration 0: one batch of N (5) between seeds, before the first policy; its queries count.
        seed_rows = [q for q in queries if q["iteration"] == 0]
        assert len(seed_rows) == 5 and iterations[0]["queries_before"] == 5
        assert all(q["policy_x"].startswith("seed-") and q["policy_i"].startswith("seed-") for q in seed_rows)
        learned = [q for q in queries if q["iteration"] > 0]
        assert [len([q for q in learned if q["iteration"] == i]) for i in (1, 2)] == [5, 3]
        assert all(q["policy_i"] == f"it-{q['iteration']:04d}" != q["policy_x"] for q in learned)
    else:
        assert all(q["policy_x"] == q["policy_i"] and q["episode_x"] != q["episode_i"] for q in queries)
    for it in iterations:
        assert (tmp_path / "policies" / f"{it['policy_id']}.pt").exists()
    # Only methods that go on training one policy keep a training state; a from-scratch policy has none to load.
    kept = sorted(p.name for p in tmp_path.rglob("*.state.pt"))
    assert kept == ([] if METHODS[method].learner == "fresh-ppo" else ["it-0001.state.pt", "it-0002.state.pt"])
    for name in ("iterations.jsonl", "queries.jsonl"):  # strict JSON: browsers and PostgreSQL refuse NaN
        text = (tmp_path / name).read_text()
        assert all(bad not in text for bad in ("NaN", "Infinity")), name


def test_json_safe_turns_non_finite_numbers_into_none():
    value = {"a": float("nan"), "b": [1.5, float("inf"), {"c": -float("inf")}], "d": (2, np.float64("nan")), "e": "x"}
    assert json_safe(value) == {"a": None, "b": [1.5, None, {"c": None}], "d": [2, None], "e": "x"}


def test_interrupted_run_resumes_as_if_uninterrupted(tmp_path):
    whole = run_experiment(tiny("dapper", max_queries=18, seed_queries=3), tmp_path / "whole")
    part = tmp_path / "part"
    run_experiment(tiny("dapper", max_queries=2, seed_queries=3), part)  # stopped within the seed queries
    assert read_jsonl(part / "queries.jsonl") == read_jsonl(tmp_path / "whole" / "queries.jsonl")[:2]
    run_experiment(tiny("dapper", max_queries=8, seed_queries=3), part)
    # Fake a crash in the middle of iteration 2: half a line in each log and iteration 2's archive entry.
    with (part / "iterations.jsonl").open("a") as fh:
        fh.write('{"iteration": 2, "d_pr')
    with (part / "queries.jsonl").open("a") as fh:
        fh.write(json.dumps({"iteration": 2, "y": 1.0}) + "\n")
    exp = Experiment(tiny("dapper", max_queries=18, seed_queries=3), part)
    assert len(exp.iterations) == 1 and len(exp.queries) == 8
    resumed = exp.run()
    ours, theirs = read_jsonl(part / "iterations.jsonl"), read_jsonl(tmp_path / "whole" / "iterations.jsonl")
    assert [it["d_pref"] for it in ours] == [it["d_pref"] for it in theirs]
    assert read_jsonl(part / "queries.jsonl") == read_jsonl(tmp_path / "whole" / "queries.jsonl")
    assert resumed["queries"] == whole["queries"] == 18


def test_a_stored_run_opened_read_only_refits_the_same_r_h_and_writes_nothing(tmp_path):
    cfg = tiny("dapper", max_queries=10, threshold=0.0)  # threshold 0: every label decided, R_H is trained
    live = Experiment(cfg, tmp_path)
    live.run()
    model, _, _ = live.reward_models(2)
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    with (tmp_path / "queries.jsonl").open("a") as fh:  # an interrupted iteration's line stays where it is
        fh.write('{"iteration": 3, "y"')
    stored = Experiment(cfg, tmp_path, read_only=True)
    again, fit = stored.reward_model(2)
    assert fit["pairs"] == 10
    points = np.random.default_rng(0).uniform([25, -10, 0.2, 0, 0, 0], [65, 10, 0.8, 100, 100, 100], (50, 6))
    assert np.array_equal(again.step_reward(points), model.step_reward(points))
    after = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    assert after.keys() == before.keys()
    assert all(after[p] == before[p] for p in before if p.name != "queries.jsonl")
    assert after[tmp_path / "queries.jsonl"].endswith(b'{"iteration": 3, "y"')


def test_rerunning_a_finished_run_does_nothing(tmp_path):
    first = run_experiment(tiny("baseline", max_queries=10), tmp_path)
    again = run_experiment(tiny("baseline", max_queries=10), tmp_path)
    assert again["iterations"] == first["iterations"] == 1


def test_another_config_in_the_same_directory_is_refused(tmp_path):
    run_experiment(tiny("baseline", max_queries=10), tmp_path)
    with pytest.raises(ValueError, match="method: 'baseline' there, 'dapper' here"):
        Experiment(tiny("dapper", max_queries=10), tmp_path)


def test_runs_stored_before_a_field_existed_resume_with_its_old_value(tmp_path):
    run_experiment(tiny("baseline", max_queries=10, init_spread=0.0), tmp_path)
    path = tmp_path / "config.json"
    stored = json.loads(path.read_text())
    del stored["init_spread"]
    path.write_text(json.dumps(stored))
    assert Experiment(tiny("baseline", max_queries=20, init_spread=0.0), tmp_path).run()["iterations"] == 2
    with pytest.raises(ValueError, match=r"init_spread: 0\.0 there, 0\.5 here"):
        Experiment(tiny("baseline", max_queries=20), tmp_path)  # today's default


def test_init_spread_starts_each_policy_somewhere_else(tmp_path):
    run_experiment(tiny("dapper-no-rd", max_queries=15, init_spread=0.8), tmp_path)
    iterations = read_jsonl(tmp_path / "iterations.jsonl")
    heights = [it["features"]["body_height"] for it in iterations]
    assert len(heights) == 3 and max(heights) - min(heights) > 3.0
    # w/o R_D removes D from the reward only: D is still fitted, for the query sampling.
    assert all("discriminator" in it for it in iterations[1:])


@pytest.mark.parametrize("standardise", [False, True])
def test_the_run_standardises_r_d_when_asked(standardise, tmp_path):
    exp = Experiment(tiny("dapper-dm", standardise_diversity=standardise), tmp_path)
    exp.query_maker.seed_archive(exp.archive, exp.progress)
    reward, kind = exp.policy_reward(1, *exp.reward_models(0)[:2])
    assert kind == "distance"
    if standardise:  # distances to 6 seeds spread over the box: a mean and spread well inside (0, 1)
        assert 0.05 < reward.diversity_mean < 0.6 and 0.01 < reward.diversity_std < 0.3
    else:
        assert (reward.diversity_mean, reward.diversity_std) == (0.0, 1.0)


def test_variants_are_named_apart_from_their_method(tmp_path):
    specs = sweep_specs(ExperimentConfig(beta=0.9), ["dapper"], [0.3], [1], tmp_path)
    assert Path(specs[0].out).name == "dapper_medium_s1_beta0.9"
    base = {"method": "dapper", "threshold": 0.3, "task": "posture", "preset": "fast", "seed_policies": 10}
    stored_before = {"beta": 0.6, "alpha": 1e-3}  # stored before seed_design, seed_queries and init_spread
    before = "dapper (α=0.001, uniform seeds, 0 seed queries, R_H without ties, start ±0.0)"
    assert Run(tmp_path, base | stored_before, [], {}).label == before
    now = {"alpha": 5.0, "seed_design": "corners", "seed_queries": 10, "ties": True}
    today = Run(tmp_path, base | now | {"init_spread": 0.5}, [], {})
    neutral = Run(tmp_path, base | now | {"init_spread": 0.0}, [], {})
    assert (today.label, neutral.label) == ("dapper", "dapper (start ±0.0)")
    baseline = base | stored_before | {"method": "baseline"}  # it samples no partners from no seeds
    assert Run(tmp_path, baseline, [], {}).label == "baseline (R_H without ties, start ±0.0)"
    # Every method and every method's variants have a colour of their own in the figures.
    labels = [label for m in METHODS for label in (m, f"{m} (start ±0.0)")]
    assert len({colour(label) for label in labels}) == len(labels) and colour("other") == "grey"


def test_ex3_curves_group_dapper_runs_by_one_parameter(tmp_path):
    def run(**changes) -> Run:
        return Run(tmp_path, ExperimentConfig(init_spread=0.0, **changes).to_dict(), [], {})

    runs = [run(seed=0), run(seed=1), run(threshold=0.2), run(alpha=1e-3), run(method="baseline")]
    curves = parameter_curves(runs, "alpha")
    assert list(curves) == ["α=0.001 (start ±0.0)", "α=5.0 (start ±0.0)"]  # the baseline is not DAPPER
    assert {t: len(g) for t, g in curves["α=5.0 (start ±0.0)"].items()} == {0.3: 2, 0.2: 1}
    assert list(parameter_curves(runs, "beta")) == ["β=0.6 (start ±0.0)", "β=0.6 (α=0.001, start ±0.0)"]


def test_seconds_to_converge_sum_the_phases_not_the_wall_clock(tmp_path):
    def it(d: float, learn: float, wall: float) -> dict:
        return {
            "d_pref": d,
            "policy_learning_s": learn,
            "query_collection_s": 1.0,
            "reward_update_s": 2.0,
            "wall_s": wall,
        }

    # the run was paused for 1000 s during its second iteration: its wall clock says 1220 s at convergence
    iterations = [it(0.05, 100.0, 110.0), it(0.019, 90.0, 1220.0), it(0.01, 80.0, 1310.0)]
    run = Run(tmp_path, ExperimentConfig().to_dict(), iterations, {})
    assert seconds_to_converge(run) == 100.0 + 3.0 + 90.0 + 3.0
    strict = Run(tmp_path, ExperimentConfig(convergence=0.015).to_dict(), iterations, {})
    assert seconds_to_converge(strict) == 196.0 + 83.0
    assert seconds_to_converge(Run(tmp_path, ExperimentConfig().to_dict(), iterations[:1], {})) is None


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("method", "ppo", "choose one of: dapper, dapper-no-rd, dapper-dm, baseline, surf, pebble"),
        ("task", "gallop", "choose one of: posture, trot_only, normal, crawl"),
        ("threshold", "tiny", "small, medium, large"),
        ("preset", "huge", "choose one of: tiny, fast, paper"),
        ("annotator", "gpt", "simulated, noisy, overconfident"),
        ("max_queries", 0, r"max_queries must be in \[1, 100000\], got 0"),
        ("init_spread", 2.0, "init_spread must be in"),
        ("seed_design", "grid", "choose one of: stratified, uniform, corners"),
        ("seed_queries", 46, "exceeds the 45 pairs of 10 seeds"),
        ("seed_queries", -1, r"seed_queries must be in \[0, 100000\], got -1"),
        ("alpha", float("inf"), "alpha must be a finite number, got inf"),
        ("ties", "yes", "ties must be true or false, got 'yes'"),
        ("rd_every", 2.5, "rd_every must be an integer, got 2.5"),
        ("beta", None, "beta must be set"),
        ("check_share", 0.6, r"check_share must be in \[0(\.0)?, 0\.5\], got 0\.6"),
    ],
)
def test_bad_choices_are_named(field, value, message):
    with pytest.raises(ValueError, match=message):
        ExperimentConfig(**{field: value}).validated()


def test_threshold_probes_need_the_command_learner():
    assert ExperimentConfig(method="dapper-probes", preset="tiny").validated().method == "dapper-probes"
    with pytest.raises(ValueError, match="moves a command policy's gait commands; preset paper trains with ppo"):
        ExperimentConfig(method="dapper-probes", preset="paper").validated()


def test_paper_preset_cannot_be_seeded_with_gait_commands():
    assert ExperimentConfig(preset="paper").validated().seed_policies == 0
    with pytest.raises(ValueError, match="gait action space"):
        ExperimentConfig(preset="paper", seed_policies=4).validated()


def test_outputs_are_where_the_cli_documents_them(tmp_path: Path):
    run_experiment(tiny("dapper", max_queries=5), tmp_path)
    for name in ("config.json", "iterations.jsonl", "queries.jsonl", "summary.json", "policies/index.json"):
        assert (tmp_path / name).exists(), name
    # TensorBoard's own reader finds the loop's metrics and each policy's learning curve in the event files.
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(tmp_path / "tb")).Reload()
    tags = events.Tags()["scalars"]
    (line,) = read_jsonl(tmp_path / "iterations.jsonl")
    (d_pref,) = events.Scalars("loop/d_pref")
    assert (d_pref.step, d_pref.value) == (1, pytest.approx(line["d_pref"], rel=1e-6))
    curve = events.Scalars(next(t for t in tags if t.startswith("policy.") and t.endswith("/it-0001")))
    assert [e.step for e in curve] == list(range(1, len(curve) + 1)) and len(curve) == get_preset("tiny").num_iterations


def test_check_queries_take_their_share_of_each_batch_and_never_reach_r_h_or_d(tmp_path):
    """check_share 0.4 of batches of 5: two check queries each, whose known answer is Eq. d's (the simulated
    annotator gives it), and R_H and D are fitted on the other labels only."""
    cfg = tiny("dapper", max_queries=15, check_share=0.4, threshold=0.0, stop_at_convergence=False)
    run_experiment(cfg, tmp_path)
    queries, iterations = read_jsonl(tmp_path / "queries.jsonl"), read_jsonl(tmp_path / "iterations.jsonl")
    checks = [q for q in queries if is_check(q)]
    assert [sum(is_check(q) for q in queries if q["iteration"] == it) for it in (1, 2, 3)] == [2, 2, 2]
    task = get_task("posture")
    for q in checks:  # the known answer is Eq. d's at the run's threshold, which is what the simulated one gave
        ids = (q["policy_x"], q["episode_x"], q["policy_i"], q["episode_i"])
        query = Query(0, q["iteration"], *ids, *_steps(tmp_path, q))
        assert q["known_y"] == SimulatedAnnotator(task, cfg.threshold).label(query) == q["y"]
        assert q["known_y"] == (1.0 if q["d_pref_x"] < q["d_pref_i"] else 0.0)
    for it in iterations:
        own = sum(not is_check(q) for q in queries if q["iteration"] <= it["iteration"])
        assert it["reward_model"]["pairs"] == it["discriminator"]["pairs"] == own
        assert it["discriminable_rate"] == 1.0 and it["checks"] == 2  # threshold 0: every own query decided
    # A check's place in its batch tells nothing: they are not always last (ids run on in batch order).
    assert [q["query_id"] for q in queries] == list(range(len(queries)))
    places = {k for it in (1, 2, 3) for k, q in enumerate(q for q in queries if q["iteration"] == it) if is_check(q)}
    assert places != {3, 4}


def _steps(run: Path, row: dict) -> tuple[np.ndarray, np.ndarray]:
    archive = PolicyArchive(run / "policies")
    return archive.features(row["policy_x"])[row["episode_x"]], archive.features(row["policy_i"])[row["episode_i"]]


def test_check_queries_are_drawn_among_the_pairs_far_enough_apart_else_the_widest(tmp_path):
    run_experiment(tiny("baseline", max_queries=10), tmp_path)
    archive, task = PolicyArchive(tmp_path / "policies"), get_task("posture")
    refs = [(k, e) for k in archive.ids() for e in range(len(archive.features(k)))]
    errors = {ref: float(d_pref(policy_features(archive.features(ref[0])[ref[1]]), task)) for ref in refs}
    gaps = {frozenset(p): abs(errors[p[0]] - errors[p[1]]) for p in itertools.combinations(refs, 2)}

    def drawn(count: int, margin: float) -> list[frozenset]:
        checks = check_queries(archive, task, 2, count, np.random.default_rng(count), margin)
        for q in checks:  # the known answer: the side with the smaller d_pref
            x, i = (q.policy_x, q.episode_x), (q.policy_i, q.episode_i)
            assert q.known_y == (1.0 if errors[x] < errors[i] else 0.0) and errors[x] != errors[i]
        pairs = [frozenset(((q.policy_x, q.episode_x), (q.policy_i, q.episode_i))) for q in checks]
        assert len(set(pairs)) == len(pairs) == count
        return pairs

    wide = {p for p, gap in gaps.items() if gap > 0.1}
    assert 5 < len(wide) < len(gaps)
    assert set(drawn(len(wide), 0.1)) == wide  # every pair that far apart can be drawn, and only those
    assert set(drawn(5, 0.1)) <= wide
    far = sum(gap > CHECK_MARGIN for gap in gaps.values())
    widest = sorted(gaps.values(), reverse=True)[: far + 3]
    assert sorted((gaps[p] for p in drawn(far + 3, CHECK_MARGIN)), reverse=True) == pytest.approx(widest)


def test_the_summary_s_discrimination_rate_is_the_method_s_own_queries():
    """A check query answered "can't decide" says the annotator missed an obvious pair, not that the method asked
    an indiscriminable one."""
    own = [{"y": 1.0}, {"y": 0.0}, {"y": 0.5}, {"y": 1.0}]
    checks = [{"y": 0.5, "known_y": 1.0}, {"y": 0.5, "known_y": 0.0}]
    summary = run_summary(ExperimentConfig(), [], own + checks, 1.0)
    assert summary["discriminable_rate"] == 0.75 and summary["queries"] == 6


def test_the_summary_names_the_code_versions_of_a_resumed_run_in_order():
    """A run resumed under other code is a mix; its summary says which versions made it (lines written before
    iterations recorded their version name none)."""
    iterations = [{"d_pref": 0.5}] + [{"d_pref": 0.5, "code": code} for code in ("aaa", "aaa", "bbb")]
    assert run_summary(ExperimentConfig(), iterations, [], 1.0)["code_versions"] == ["aaa", "bbb"]
