"""Engine, sessions and migrations. SQLite gets WAL, a busy timeout and BEGIN IMMEDIATE transactions.

BEGIN IMMEDIATE takes SQLite's write lock when a transaction starts rather than at its first write, so two
processes that both read "query 7 is pending" and then lease it cannot both succeed: the second waits (up to the
busy timeout) and then reads the first one's lease. WAL lets readers go on while one writer works. Other
databases (PostgreSQL) use their own defaults and row locks (``with_for_update``) through the same code.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from alembic import command
from alembic.config import Config
from sqlalchemy import Engine, create_engine, event
from sqlalchemy.orm import Session, sessionmaker

_PACKAGED = Path(__file__).resolve().parent / "migrations"
ALEMBIC_DIR = _PACKAGED if (_PACKAGED / "env.py").is_file() else Path(__file__).resolve().parents[2] / "alembic"
"""The migrations: the top-level ``alembic/`` folder of a checkout, which pyproject.toml ships in the wheel as
``trainer/store/migrations`` (an installed package has no checkout above it)."""


def make_engine(url: str) -> Engine:
    if url.startswith("sqlite"):
        path = url.split("///", 1)[-1]
        if path and path != ":memory:":
            Path(path).parent.mkdir(parents=True, exist_ok=True)
        engine = create_engine(url, connect_args={"timeout": 30, "check_same_thread": False})

        @event.listens_for(engine, "connect")
        def _on_connect(dbapi_connection, _record) -> None:
            dbapi_connection.isolation_level = None  # let the "begin" hook below issue BEGIN itself
            cursor = dbapi_connection.cursor()
            cursor.execute("PRAGMA journal_mode=WAL")
            cursor.execute("PRAGMA synchronous=FULL")  # a committed label survives a power cut, not only a crash
            cursor.execute("PRAGMA foreign_keys=ON")
            cursor.execute("PRAGMA busy_timeout=30000")
            cursor.close()

        @event.listens_for(engine, "begin")
        def _on_begin(conn) -> None:
            conn.exec_driver_sql("BEGIN IMMEDIATE")

        return engine
    return create_engine(url, pool_pre_ping=True)


def alembic_config(url: str) -> Config:
    """Alembic's configuration for the database at ``url`` with the project's migrations (no alembic.ini)."""
    cfg = Config()
    cfg.set_main_option("script_location", str(ALEMBIC_DIR))
    cfg.set_main_option("sqlalchemy.url", url)
    return cfg


def migrate(url: str) -> None:
    """Bring the database at ``url`` to the newest schema (creating it if needed)."""
    command.upgrade(alembic_config(url), "head")


class Database:
    """An engine and its session factory; ``with db.session() as s:`` commits on success, rolls back on error.

    On SQLite the threads of one process also take a lock around each transaction: SQLite's own busy handler
    retries a locked database after sleeps of up to 100 ms, which gave 20 concurrent annotators a label p95 of
    580 ms; a process lock hands the database from one request to the next at once. Other processes (the
    worker) still meet at SQLite's lock.
    """

    def __init__(self, url: str, apply_migrations: bool = True) -> None:
        if apply_migrations:
            migrate(url)
        self.url = url
        self.engine = make_engine(url)
        self.sessions = sessionmaker(self.engine, expire_on_commit=False)
        self._lock = threading.Lock() if url.startswith("sqlite") else contextlib.nullcontext()

    @contextmanager
    def session(self) -> Iterator[Session]:
        with self._lock, self.sessions() as s, s.begin():
            yield s

    def dispose(self) -> None:
        self.engine.dispose()
