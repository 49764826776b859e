"""Clips and other media from the media folder, with HTTP range requests and no way out of the folder."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException
from fastapi.responses import FileResponse

from server.deps import SettingsDep

router = APIRouter(tags=["media"])

MEDIA_TYPES = {".webm": "video/webm", ".png": "image/png", ".json": "application/json"}


@router.get("/media/{path:path}")
def media(path: str, settings: SettingsDep) -> FileResponse:
    root = settings.media.resolve()
    target = (root / path).resolve()
    if not target.is_relative_to(root) or not target.is_file() or target.suffix not in MEDIA_TYPES:
        raise HTTPException(404, f"no media file {path!r}")
    return FileResponse(target, media_type=MEDIA_TYPES[target.suffix])
