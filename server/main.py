"""The FastAPI application: REST under /api/v1 (OpenAPI at /docs), media, JSON errors for everything."""

from __future__ import annotations

import time
from contextlib import asynccontextmanager

from fastapi import FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles

from labeling_ui import STATIC
from server.auth import ensure_token
from server.routers import annotate, experiments, export, media, pages
from server.schemas import HealthOut
from trainer.store.db import Database
from trainer.store.errors import Conflict, Forbidden, InvalidInput, NotFound, StoreError
from trainer.store.settings import Settings

STORE_ERROR_STATUS: dict[type[StoreError], int] = {NotFound: 404, Forbidden: 403, Conflict: 409, InvalidInput: 422}
"""The HTTP status of each refusal of the store; the one place where the trainer's errors meet HTTP."""


def _validation_message(err: RequestValidationError) -> str:
    parts = []
    for e in err.errors():
        where = ".".join(str(p) for p in e.get("loc", ()) if p != "body")
        parts.append(f"{where}: {e.get('msg')}" if where else str(e.get("msg")))
    return "; ".join(parts)


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        app.state.db = Database(settings.url)
        yield
        app.state.db.dispose()

    app = FastAPI(
        title="dapper",
        version="0.1",
        lifespan=lifespan,
        description="DAPPER preference-based RL: experiments, queries and labels.",
    )
    app.state.settings = settings
    app.state.token, _ = ensure_token(settings)

    @app.exception_handler(RequestValidationError)
    async def _invalid(_request: Request, err: RequestValidationError) -> JSONResponse:
        return JSONResponse({"detail": _validation_message(err)}, status_code=422)

    @app.exception_handler(StoreError)
    async def _refused(_request: Request, err: StoreError) -> JSONResponse:
        status = next(code for kind, code in STORE_ERROR_STATUS.items() if isinstance(err, kind))
        return JSONResponse({"detail": err.message}, status_code=status)

    @app.exception_handler(HTTPException)
    async def _http(_request: Request, err: HTTPException) -> JSONResponse:
        return JSONResponse({"detail": err.detail}, status_code=err.status_code, headers=err.headers)

    @app.exception_handler(Exception)
    async def _unexpected(_request: Request, err: Exception) -> JSONResponse:
        return JSONResponse({"detail": f"internal error: {type(err).__name__}"}, status_code=500)

    @app.middleware("http")
    async def _server_timing(request: Request, call_next):
        """Time spent in the app, for browsers' network panels and the latency benchmark (`Server-Timing`)."""
        t0 = time.perf_counter()
        response = await call_next(request)
        response.headers["Server-Timing"] = f"app;dur={1000 * (time.perf_counter() - t0):.2f}"
        return response

    @app.get("/api/v1/health", tags=["health"])
    def health() -> HealthOut:
        return HealthOut(status="ok")

    app.include_router(experiments.router)
    app.include_router(export.router)
    app.include_router(annotate.router)
    app.include_router(media.router)
    app.include_router(pages.router)
    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    return app
