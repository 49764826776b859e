"""A study experiment's analysis from the database alone (docs/study.md, "With people").

The experiment's queries are the study's pairs (``loop_query_id`` its pair id), its grid policies (``PolicyRow``
of kind "grid", with the features and d_pref the worker measured) their two sides, and every label an answer by
its annotator's name with its response time; the pairs then go through the headless study's analysis and figure
unchanged, so the same answers give the same fit wherever they were stored.

A fit takes seconds (the bootstrap refits every annotator's curve a thousand times), and the dashboard asks for
it every time an answer arrives, so the report and its figure are kept in the experiment's media folder with the
answers they were fitted to, and fitted again only when an answer was given or undone since.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session, selectinload

from trainer.store.db import Database
from trainer.store.media import ExperimentMedia
from trainer.store.models import AnnotatorRow, ExperimentRow, PolicyRow, QueryRow
from trainer.study.analysis import NoFit, Observations, StudyFit, annotators, fit_study, fitted_threshold
from trainer.study.records import Answer, StudyPair

REPORT_RESAMPLES = 1000
"""Bootstrap resamples of a stored study's interval, as ``dapper study discriminability`` draws by default."""
REPORT_FILE = "report.json"
FIGURE_FILE = "study.png"


def study_row(session: Session, experiment_id: int) -> ExperimentRow:
    """The experiment, if it is a study; a ValueError naming what it is otherwise."""
    row = session.get(ExperimentRow, experiment_id)
    if row is None:
        raise ValueError(f"no experiment {experiment_id} in the database")
    kind = row.config.get("kind", "loop")
    if kind != "study":
        raise ValueError(f"experiment {experiment_id} is not a study (its kind is {kind!r})")
    return row


def stored_pairs(session: Session, experiment_id: int) -> list[StudyPair]:
    """Every pair of the study, in pair order, with every label given so far as an answer."""
    study_row(session, experiment_id)
    policies = {p.id: p for p in session.scalars(select(PolicyRow).where(PolicyRow.experiment_id == experiment_id))}
    names = dict(session.execute(select(AnnotatorRow.id, AnnotatorRow.name)).all())
    queries = session.scalars(
        select(QueryRow)
        .where(QueryRow.experiment_id == experiment_id)
        .options(selectinload(QueryRow.labels))
        .order_by(QueryRow.loop_query_id)
    )
    pairs = []
    for q in queries:
        x, i = policies[q.policy_x_id], policies[q.policy_i_id]
        answers = [
            Answer(names[label.annotator_id], label.y, None if label.response_ms is None else label.response_ms / 1000)
            for label in q.labels
        ]
        sides = (x.key, i.key, dict(x.features), dict(i.features), x.d_pref, i.d_pref)
        pairs.append(StudyPair(q.loop_query_id, *sides, abs(x.d_pref - i.d_pref), answers))
    return pairs


def stored_threshold(session: Session, experiment_id: int) -> float:
    """The study's fitted threshold (no bootstrap); ``NoFit`` while its answers place none."""
    pairs = stored_pairs(session, experiment_id)
    try:
        return fitted_threshold(pairs)
    except NoFit as err:
        raise NoFit(f"study {experiment_id} has no fit yet ({_answered(pairs)}): {err}") from None


def study_report(db: Database, files: ExperimentMedia, resamples: int = REPORT_RESAMPLES) -> tuple[dict, Path]:
    """The study's summary (as ``dapper study report DIR`` prints it, with the pairs and answers asked for) and
    its figure, fitted again only when its answers changed; ``NoFit`` while too few are in."""
    with db.session() as s:
        config = dict(study_row(s, files.experiment_id).config)
        pairs = stored_pairs(s, files.experiment_id)
    answers = [(p.pair_id, a.annotator, a.y) for p in pairs for a in p.answers]
    key = hashlib.sha256(json.dumps([resamples, answers]).encode()).hexdigest()
    cached, figure = files.study_dir / REPORT_FILE, files.study_dir / FIGURE_FILE
    if cached.is_file() and figure.is_file():
        stored = json.loads(cached.read_text())
        if stored["answers"] == key:
            return stored["report"], figure
    report = _fit(pairs, config, files.experiment_id, resamples, figure)
    _write_atomic(cached, json.dumps({"answers": key, "report": report}).encode())
    return report, figure


def _fit(pairs: list[StudyPair], config: dict, experiment_id: int, resamples: int, figure: Path) -> dict:
    """Fit every answer and each annotator's (one whose answers place no curve of their own is reported without
    one), and draw the figure."""
    from trainer.study.figure import study_figure

    answered = [p for p in pairs if p.answers]
    try:
        pooled = fit_study(answered, resamples, config["seed"])
    except NoFit as err:
        raise NoFit(f"study {experiment_id} has no fit yet ({_answered(pairs)}): {err}") from None
    fits: dict[str, StudyFit] = {}
    per_annotator: dict[str, dict] = {}
    for name in annotators(answered):
        try:
            fits[name] = fit_study(answered, resamples, config["seed"], name)
            per_annotator[name] = fits[name].summary() | {"unfitted": None}
        except NoFit as err:
            obs = Observations.of(answered, name)
            counts = {"answers": int(obs.d_disc.size), "decided": int(obs.decided.sum())}
            per_annotator[name] = {"threshold": None} | counts | {"unfitted": str(err)}
    title = (
        f"{config['task']}: {len(answered)} of {len(pairs)} pairs of a {config['study_grid']} grid, "
        f"experiment {experiment_id}"
    )
    with tempfile.TemporaryDirectory(dir=_folder(figure)) as tmp:
        drawn = study_figure(answered, pooled, fits, title, Path(tmp) / figure.name)
        os.replace(drawn, figure)
    asked = len(pairs) * int(config.get("labels_per_query", 1))
    return pooled.summary() | {"annotators": per_annotator, "pairs_asked": len(pairs), "answers_asked": asked}


def _answered(pairs: list[StudyPair]) -> str:
    given = sum(len(p.answers) for p in pairs)
    return f"{given} answer{'s' if given != 1 else ''} to {sum(bool(p.answers) for p in pairs)} of {len(pairs)} pairs"


def _folder(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    return path.parent


def _write_atomic(path: Path, data: bytes) -> None:
    """Write under a name of this writer's own, then replace: two requests fitting at once never mix files."""
    with tempfile.NamedTemporaryFile(dir=_folder(path), delete=False, suffix=".tmp") as fh:
        fh.write(data)
    os.replace(fh.name, path)
