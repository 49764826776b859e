"""`dapper study discriminability` and `dapper study report`: one study folder, DIR/study.json and its figure.

study.json holds everything the analysis needs (the settings, the measured grid, the pairs with every answer),
so the report redraws from it alone and a server can fill the same records with people's answers. The grid's
rollouts are the slow part and resume from DIR/grid.json; pairs and scripted answers are redrawn from the seed.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

from trainer.annotators.simulated import parse_threshold
from trainer.features.tasks import get_task
from trainer.study.analysis import analyse
from trainer.study.answering import check_annotators
from trainer.study.design import check_pair_count
from trainer.study.figure import study_figure
from trainer.study.grid import GRID_PRESETS, check_grid_task, grid_span, parse_grid
from trainer.study.records import GridPolicy, StudyPair

STUDY_FILE = "study.json"
FIGURE_FILE = "study.png"
MIN_BOOTSTRAP = 20


@dataclass(frozen=True)
class StudyConfig:
    task: str
    grid: tuple[int, int]
    pairs: int
    annotator: str
    threshold: float
    mistake: float
    participants: int
    seed: int
    preset: str
    bootstrap: int

    @classmethod
    def checked(
        cls,
        task: str,
        grid: str,
        pairs: int,
        annotator: str,
        threshold: str | float,
        mistake: float,
        participants: int,
        seed: int,
        preset: str,
        bootstrap: int,
    ) -> StudyConfig:
        """The settings with every value checked before any rollout; a ValueError naming the bad one."""
        study_task = get_task(task)
        check_grid_task(study_task)
        shape = parse_grid(grid)
        check_pair_count(pairs, shape[0] * shape[1])
        check_annotators(annotator, mistake, participants)
        if preset not in GRID_PRESETS:
            raise ValueError(f"--preset must be one of: {', '.join(GRID_PRESETS)}; got {preset!r}")
        if bootstrap < MIN_BOOTSTRAP:
            raise ValueError(f"--bootstrap must be at least {MIN_BOOTSTRAP} resamples, got {bootstrap}")
        return cls(
            task=study_task.name,
            grid=shape,
            pairs=pairs,
            annotator=annotator,
            threshold=parse_threshold(threshold),
            mistake=mistake,
            participants=participants,
            seed=seed,
            preset=preset,
            bootstrap=bootstrap,
        )


def run_discriminability(cfg: StudyConfig, out: Path) -> dict:
    """Measure the grid (resuming), draw and answer the pairs, write study.json and the figure; the summary."""
    from trainer.study.answering import answer_pairs, make_annotators
    from trainer.study.design import choose_pairs
    from trainer.study.measure import measure_grid

    task = get_task(cfg.task)
    grid = measure_grid(task, cfg.grid, cfg.preset, cfg.seed, out)
    pairs = choose_pairs(grid, cfg.pairs, cfg.seed)
    answer_pairs(pairs, make_annotators(cfg.annotator, task, cfg.threshold, cfg.mistake, cfg.participants, cfg.seed))
    return summarise(write_study(out, cfg, grid, pairs), out)


def write_study(out: Path, cfg: StudyConfig, grid: list[GridPolicy], pairs: list[StudyPair]) -> dict:
    """The study's record (settings, reference, span, grid, answered pairs) as ``out``/study.json."""
    from trainer.preference.archive import write_json_atomic

    task = get_task(cfg.task)
    study = {
        "config": asdict(cfg),
        "reference": task.targets,
        "span": grid_span(task),
        "grid": [asdict(p) for p in grid],
        "pairs": [p.to_dict() for p in pairs],
    }
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / STUDY_FILE, study)
    return study


def load_study(out: Path) -> dict:
    """A study folder's study.json; a ValueError saying what to run when there is none."""
    path = out / STUDY_FILE
    if not path.is_file():
        raise ValueError(f"{out} has no {STUDY_FILE}; run `dapper study discriminability --out {out}` first")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{path} is not valid JSON: {err}") from None


def study_pairs(study: dict) -> list[StudyPair]:
    return [StudyPair.from_dict(row) for row in study["pairs"]]


def report(out: Path) -> dict:
    """The summary and figure of a study folder, from its study.json alone."""
    return summarise(load_study(out), out)


def summarise(study: dict, out: Path) -> dict:
    """Fit the answers, draw the figure, and the one JSON object the command prints."""
    cfg = study["config"]
    pairs = study_pairs(study)
    pooled, per_annotator = analyse(pairs, cfg["bootstrap"], cfg["seed"])
    title = f"{cfg['task']}: {len(pairs)} pairs of a {'x'.join(map(str, cfg['grid']))} grid, {cfg['annotator']}"
    figure = study_figure(pairs, pooled, per_annotator, title, out / FIGURE_FILE)
    return pooled.summary() | {
        "annotators": {name: fit.summary() for name, fit in per_annotator.items()},
        "study": str(out / STUDY_FILE),
        "figure": str(figure),
    }
