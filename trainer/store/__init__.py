"""The database both the worker and the server use: settings, schema, migrations, leases and labels."""

from trainer.store.db import Database, migrate
from trainer.store.models import AnnotatorRow, Base, ClipRow, ExperimentRow, IterationRow, LabelRow, PolicyRow, QueryRow
from trainer.store.settings import Settings

__all__ = [
    "AnnotatorRow",
    "Base",
    "ClipRow",
    "Database",
    "ExperimentRow",
    "IterationRow",
    "LabelRow",
    "PolicyRow",
    "QueryRow",
    "Settings",
    "migrate",
]
