"""Live state of an experiment for pages and scripts: the trainer's phase, progress and ETA, polled or streamed."""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator, Callable

from fastapi import Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import StreamingResponse
from sqlalchemy.orm import Session

from trainer.store.db import Database
from trainer.store.models import ExperimentRow

EVENT_STREAM = {200: {"content": {"text/event-stream": {}}, "description": "server-sent events"}}
"""How the spec describes an ``event_stream`` response."""


def progress_payload(experiment: ExperimentRow) -> dict:
    return {
        "id": experiment.id,
        "status": experiment.status,
        "phase": experiment.phase,
        "progress": experiment.progress,
        "eta_s": experiment.eta_s,
        "iteration": experiment.iteration,
        "message": experiment.message,
    }


def event_stream(
    request: Request, db: Database, experiment_id: int, payload: Callable[[Session, ExperimentRow], dict]
) -> StreamingResponse:
    """Server-sent events: ``payload`` whenever it changes, checked every second, and a comment every 15 s so
    that proxies keep the connection open."""

    def poll() -> str | None:
        with db.session() as s:
            experiment = s.get(ExperimentRow, experiment_id)
            return json.dumps(payload(s, experiment)) if experiment is not None else None

    async def stream() -> AsyncIterator[str]:
        last, quiet = None, 0
        while not await request.is_disconnected():
            # In a worker thread: the database lock must never be awaited on the event loop, or a request that
            # holds it while its response is being sent waits for the loop, which waits for the lock.
            data = await run_in_threadpool(poll)
            if data is None:
                yield "event: gone\ndata: {}\n\n"
                return
            if data != last:
                yield f"data: {data}\n\n"
                last, quiet = data, 0
            elif (quiet := quiet + 1) >= 15:
                yield ": keep-alive\n\n"
                quiet = 0
            await asyncio.sleep(1.0)

    return StreamingResponse(stream(), media_type="text/event-stream", headers={"Cache-Control": "no-cache"})
