"""A study's fitted threshold as an experiment's d_disc: ``threshold = "study:ID"`` (a study experiment in the
database) or ``"study:DIR"`` (the folder of a ``dapper study discriminability`` run).

The reference is read once, when the experiment is created: the config holds the number, as the summary rounds
it, and ``threshold_source`` where it came from, so a run does not change when the study gets more answers later.
A sweep takes three levels around a study's threshold in the paper's proportions (``SWEEP_LEVELS``).
"""

from __future__ import annotations

from pathlib import Path

from sqlalchemy.orm import Session

from trainer.annotators.simulated import STUDY_PREFIX
from trainer.store.settings import Settings
from trainer.study.analysis import DIGITS, NoFit, fitted_threshold

SWEEP_LEVELS = ((2, 3, " x 2/3"), (1, 1, ""), (4, 3, " x 4/3"))
"""The paper's small, medium and large (0.2, 0.3, 0.4) as shares of its medium: t x 2/3, t, t x 4/3 (numerator,
denominator, how ``threshold_source`` writes it)."""


def study_reference(value: object) -> str | None:
    """What follows ``study:`` in a threshold (an experiment id or a folder), or None for any other value."""
    if isinstance(value, str) and value.strip().lower().startswith(STUDY_PREFIX):
        return value.strip()[len(STUDY_PREFIX) :].strip()
    return None


def resolve_threshold(
    value: str | float, settings: Settings | None = None, session: Session | None = None, folders: bool = True
) -> tuple[str | float, str | None]:
    """(threshold, threshold_source): a study's fitted number and ``study:REF`` for a study reference, else the
    value as given and None. An id is read through ``session`` when given (the server's own), else from the
    database of ``settings``; ``folders`` False refuses a folder (the REST API reads no folder of its host).
    A ValueError for a reference that names no study, ``NoFit`` for a study whose answers place no threshold."""
    reference = study_reference(value)
    if reference is None:
        return value, None
    if not reference:
        raise ValueError("threshold study: needs a study, study:ID (an experiment) or study:DIR (a folder)")
    if reference.isdigit():
        number = _database_threshold(int(reference), settings, session)
    elif not folders:
        raise ValueError(
            f"threshold study:{reference} names a folder; through the API give study:ID, the id of a study "
            "experiment (folders are for dapper run and dapper sweep)"
        )
    else:
        number = _folder_threshold(Path(reference))
    return number, f"{STUDY_PREFIX}{reference}"


def sweep_levels(value: str, settings: Settings | None = None) -> list[tuple[str | float, str | None]]:
    """A sweep's thresholds for one ``--thresholds`` item: itself, or for a study the three levels around its
    fitted threshold, each with its source."""
    number, source = resolve_threshold(value, settings)
    if source is None:
        return [(value, None)]
    return [(round(number * up / down, DIGITS), f"{source}{text}") for up, down, text in SWEEP_LEVELS]


def _folder_threshold(folder: Path) -> float:
    from trainer.study.study import load_study, study_pairs  # the figure's matplotlib, only where it is needed

    try:
        pairs = study_pairs(load_study(folder))
    except ValueError as err:
        raise ValueError(f"threshold study:{folder}: {err}") from None
    try:
        return fitted_threshold(pairs)
    except NoFit as err:
        raise NoFit(f"threshold study:{folder}: the study has no fit yet: {err}") from None


def _database_threshold(experiment_id: int, settings: Settings | None, session: Session | None) -> float:
    from trainer.store.lookup import existing_database
    from trainer.study.stored import stored_threshold

    try:
        if session is not None:
            return stored_threshold(session, experiment_id)
        db = existing_database(settings or Settings())
        try:
            with db.session() as s:
                return stored_threshold(s, experiment_id)
        finally:
            db.dispose()
    except ValueError as err:  # NoFit stays NoFit: the API answers it as a conflict, not as bad input
        raise type(err)(f"threshold study:{experiment_id}: {err}") from None
