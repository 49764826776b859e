"""The database both the worker and the server use: settings, schema, migrations, leases and labels."""

from trainer.store.db import Database, migrate
from trainer.store.models import Annotator, Base, Clip, Experiment, Iteration, Label, PolicyRecord, QueryRecord
from trainer.store.settings import Settings

__all__ = [
    "Annotator",
    "Base",
    "Clip",
    "Database",
    "Experiment",
    "Iteration",
    "Label",
    "PolicyRecord",
    "QueryRecord",
    "Settings",
    "migrate",
]
