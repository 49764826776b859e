"""Alembic environment: the models' metadata, batch mode for SQLite's limited ALTER TABLE.

Batch mode changes a SQLite table by copying it and dropping the original, and with foreign keys enforced (as
the engine connects) dropping a table deletes the rows that reference it with ON DELETE CASCADE: a migration of
the queries table would take every label with it. So migrations run with foreign keys off, as SQLite's docs
prescribe for schema changes (https://www.sqlite.org/lang_altertable.html, "Making Other Kinds Of Table Schema
Changes"), and the references are checked before the new schema is committed.
"""

from __future__ import annotations

from alembic import context

from trainer.store.db import make_engine
from trainer.store.models import Base

config = context.config
target_metadata = Base.metadata


def run_offline() -> None:
    context.configure(
        url=config.get_main_option("sqlalchemy.url"),
        target_metadata=target_metadata,
        literal_binds=True,
        render_as_batch=True,
    )
    with context.begin_transaction():
        context.run_migrations()


def run_online() -> None:
    engine = make_engine(config.get_main_option("sqlalchemy.url"))
    with engine.connect() as connection:
        sqlite = connection.dialect.name == "sqlite"
        if sqlite:  # outside any transaction: SQLite ignores this pragma inside one
            connection.connection.driver_connection.execute("PRAGMA foreign_keys=OFF")
        context.configure(connection=connection, target_metadata=target_metadata, render_as_batch=True)
        with context.begin_transaction():
            context.run_migrations()
            if sqlite and (broken := connection.exec_driver_sql("PRAGMA foreign_key_check").all()):
                raise RuntimeError(f"the migration left rows whose references are gone: {broken[:5]}")
    engine.dispose()


if context.is_offline_mode():
    run_offline()
else:
    run_online()
