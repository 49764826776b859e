"""Clips and other media from the media folder, with HTTP range requests and no way out of the folder."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException
from fastapi.responses import FileResponse

from server.deps import SettingsDep
from trainer.store.media import MediaLayout

router = APIRouter(tags=["media"])

MEDIA_TYPES = {".webm": "video/webm", ".png": "image/png", ".json": "application/json"}


def media_url(relative: str) -> str:
    """Where this router serves a file the database names by its media-relative path."""
    return f"/media/{relative}"


@router.get("/media/{path:path}")
def media(path: str, settings: SettingsDep) -> FileResponse:
    target = MediaLayout(settings.media).served(path)
    if target is None or target.suffix not in MEDIA_TYPES:
        raise HTTPException(404, f"no media file {path!r}")
    return FileResponse(target, media_type=MEDIA_TYPES[target.suffix])
