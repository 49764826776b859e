"""The REST API in process (FastAPI's TestClient) on a real database migrated by Alembic."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient
from rest_api import TOKEN

from server.main import create_app
from trainer.store.settings import Settings


@pytest.fixture
def client(tmp_path, database_url):
    settings = Settings(data_dir=tmp_path, api_token=TOKEN, lease_seconds=60, database_url=database_url)
    with TestClient(create_app(settings)) as c:
        yield c
