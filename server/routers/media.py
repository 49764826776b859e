"""Clips and other media from the media folder, with HTTP range requests and no way out of the folder; only the
clips an annotator watches are served without the researcher token."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, HTTPException, Request
from fastapi.responses import FileResponse
from fastapi.security import HTTPAuthorizationCredentials

from server.deps import BEARER, SettingsDep, require_token
from trainer.store.media import PUBLIC, MediaLayout

router = APIRouter(tags=["media"])

MEDIA_TYPES = {".webm": "video/webm", ".png": "image/png", ".json": "application/json"}


def media_url(relative: str) -> str:
    """Where this router serves a file the database names by its media-relative path."""
    return f"/media/{relative}"


@router.get(
    "/media/{path:path}",
    response_class=FileResponse,
    responses={200: {"content": {t: {} for t in MEDIA_TYPES.values()}, "description": "the file"}},
)
def media(
    path: str,
    settings: SettingsDep,
    request: Request,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(BEARER)] = None,
) -> FileResponse:
    """Clips for annotators; anything else in the folder (run logs, archives, checkpoints) for the researcher."""
    if not PUBLIC.fullmatch(path):
        require_token(request, credentials)
    target = MediaLayout(settings.media).served(path)
    if target is None or target.suffix not in MEDIA_TYPES:
        raise HTTPException(404, f"no media file {path!r}")
    return FileResponse(target, media_type=MEDIA_TYPES[target.suffix])
