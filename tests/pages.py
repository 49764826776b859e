"""What the page tests share: where screenshots go, how Chromium is found and started, and reading the live
platform's queries while the page works on them."""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

from live_platform import AUTH

SHOTS = Path(__file__).parent / "screenshots"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def chromium_path() -> str | None:
    return os.environ.get("DAPPER_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")


def on_screen(platform, eid: int) -> dict:
    """The query the page shows: one annotator, so the one leased query (an undo hands back the one shown after
    the undone answer). Right after an answer the page may not have asked for its next query yet: wait for its
    lease."""

    def leased() -> list[dict]:
        url = f"/api/v1/experiments/{eid}/queries"
        return platform.http.get(url, params={"status": "leased"}, headers=AUTH).json()

    held = wait_until(leased, timeout=10, what=f"a query leased in experiment {eid}")
    assert len(held) == 1, f"one annotator holds {len(held)} queries: {[q['id'] for q in held]}"
    return held[0]


def query(platform, eid: int, qid: int) -> dict:
    rows = platform.http.get(f"/api/v1/experiments/{eid}/queries", headers=AUTH).json()
    return next(q for q in rows if q["id"] == qid)


def wait_until(check, timeout: float = 20.0, what: str = "condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = check()
        if value:
            return value
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}")


def clips_play(pg) -> None:
    """All three clips have data and their clocks advance."""
    pg.wait_for_function(
        "[...document.querySelectorAll('#query-screen video')].every(v => v.readyState >= 2 && !v.paused)",
        timeout=20_000,
    )
    before = pg.evaluate("[...document.querySelectorAll('#query-screen video')].map(v => v.currentTime)")
    pg.wait_for_timeout(700)
    after = pg.evaluate("[...document.querySelectorAll('#query-screen video')].map(v => v.currentTime)")
    assert len(after) == 3
    assert all(a != b for a, b in zip(after, before, strict=True)), (before, after)
    assert max(after) - min(after) < 0.25, f"the clips are not in sync: {after}"


def left_url(q: dict) -> str:
    return q["clip_x_url"] if q["left_is_x"] else q["clip_i_url"]
