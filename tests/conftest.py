"""Shared fixtures. Physics runs for real everywhere; the tiny preset keeps it to seconds."""

from __future__ import annotations

import os

import pytest
from live_platform import Platform
from sqlalchemy import create_engine, text

from trainer.rl.config import get_preset


@pytest.fixture(scope="session")
def tiny_cfg():
    return get_preset("tiny", nthread=2)


@pytest.fixture
def platform(tmp_path):
    """`dapper serve` on a fresh data folder (start the worker with ``platform.start_worker()``)."""
    p = Platform(tmp_path)
    yield p
    p.close()


POSTGRES = os.environ.get("DAPPER_TEST_POSTGRES_URL")
"""A PostgreSQL database the tests may wipe, e.g. ``postgresql+psycopg://dapper:dapper@localhost/dapper_test``
(driver: ``pip install 'psycopg[binary]'``). When set, the store and API tests run on it as well as on SQLite;
CI runs them on SQLite only."""


@pytest.fixture(params=["sqlite", *(["postgresql"] if POSTGRES else [])])
def database_url(request, tmp_path) -> str:
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'dapper.db'}"
    engine = create_engine(POSTGRES)
    with engine.begin() as conn:
        conn.execute(text("DROP SCHEMA public CASCADE; CREATE SCHEMA public"))
    engine.dispose()
    return POSTGRES
