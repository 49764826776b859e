"""Dependencies shared by the routers: settings, a database session per request, the researcher's token."""

from __future__ import annotations

import secrets
from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, HTTPException, Path, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session

from trainer.store.db import Database
from trainer.store.models import ExperimentRow
from trainer.store.settings import Settings


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_db(request: Request) -> Database:
    return request.app.state.db


def get_session(db: Annotated[Database, Depends(get_db)]) -> Iterator[Session]:
    with db.session() as session:
        yield session


BEARER = HTTPBearer(
    auto_error=False,
    scheme_name="researcher token",
    description="DAPPER_API_TOKEN (printed by `dapper serve` on first start and kept in the data folder)",
)
"""The researcher's token as OpenAPI's bearer scheme, so that /docs has an Authorize button that works."""


def require_token(
    request: Request, credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(BEARER)] = None
) -> None:
    expected = request.app.state.token
    if credentials is None or not secrets.compare_digest(credentials.credentials.strip(), expected):
        raise HTTPException(
            401,
            "missing or wrong token: send 'Authorization: Bearer <DAPPER_API_TOKEN>'",
            headers={"WWW-Authenticate": "Bearer"},
        )


ROW_ID_MAX = 2**63 - 1
"""The largest id a row can have (SQLite's integer, PostgreSQL's bigint): a larger one names no row, and turning it
into a database parameter overflowed into a 500."""
ExperimentId = Annotated[int, Path(ge=1, le=ROW_ID_MAX, description="an experiment's id")]
QueryId = Annotated[int, Path(ge=1, le=ROW_ID_MAX, description="a query's id")]
PolicyId = Annotated[int, Path(ge=1, le=ROW_ID_MAX, description="a policy's id (the REST API's policy listing)")]

SettingsDep = Annotated[Settings, Depends(get_settings)]
SessionDep = Annotated[Session, Depends(get_session)]
DatabaseDep = Annotated[Database, Depends(get_db)]
Researcher = Depends(require_token)


def get_experiment(session: Session, experiment_id: int) -> ExperimentRow:
    experiment = session.get(ExperimentRow, experiment_id)
    if experiment is None:
        raise HTTPException(404, f"no experiment {experiment_id}")
    return experiment
