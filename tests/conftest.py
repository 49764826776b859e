"""Shared fixtures. Physics runs for real everywhere; the tiny preset keeps it to seconds."""

from __future__ import annotations

import pytest
from live_platform import Platform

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
