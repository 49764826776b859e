"""Shared fixtures. Physics runs for real everywhere; the tiny preset keeps it to seconds."""

from __future__ import annotations

import pytest

from trainer.rl.config import get_preset


@pytest.fixture(scope="session")
def tiny_cfg():
    return get_preset("tiny", nthread=2)
