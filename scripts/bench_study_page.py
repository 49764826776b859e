"""Study benchmark: how long a person needs to answer a whole discriminability study on the label page.

    python scripts/bench_study_page.py [--preset fast --grid 5x5 --pairs 60 --think 0 --answers alternate]

It starts `dapper serve` and one `dapper worker` on a fresh SQLite file and media folder, creates a study
experiment (kind "study", docs/study.md "With people") through the REST API and opens its label page in headless
Chromium (Debian's, or ``DAPPER_CHROMIUM``) as a person would, right after the creation. It measures

* the time from the creation until the page is served its first pair and until that pair's clips can play (the
  worker measures the grid and renders every clip first), with the progress the API reports sampled every
  ``--sample`` seconds;
* per answer, the latency from the click on an answer button until the next pair's three clips can play
  (``readyState >= 3``; label.js itself starts them at 2), split into the label POST, the GET of the next query
  and the clips' loading (the page's resource timings);

answers every pair (the three answers in turn, or drawn with ``--seed``), pausing ``--think`` seconds on each pair
once its clips can play, and checks through GET .../study that every pair has its answer and a fit. It prints one
JSON object with the projected time for a person, answers x (think time + p50 latency), at 5 and 8 s of thought;
the goal is 60 pairs in under 10 minutes with no wait between two pairs.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np
from bench_platform import AUTH, TOKEN, free_port, percentiles, wait_healthy  # beside this file
from playwright.sync_api import Page, Response, sync_playwright
from playwright.sync_api import TimeoutError as PlaywrightTimeout

CHOICES = ("left", "cant_decide", "right")
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking"]
PROJECTED_THINK_S = (5.0, 8.0)
GOAL_S = 600.0

# The page's clock when all three clips of the query that shows `answered` answers so far can play, else false.
# label.js sets the progress text and the clips' src in one synchronous step, and a new src drops readyState to 0
# at once, so the old query's clips never pass for the new one's.
PLAYABLE = """(answered) => {
  const screen = document.querySelector('#query-screen');
  if (screen.hidden || !document.querySelector('#total-progress').textContent.startsWith(`All answers: ${answered} of`))
    return false;
  const clips = [...screen.querySelectorAll('video')].filter(v => !v.hidden && v.getAttribute('src'));
  return clips.length === 3 && clips.every(v => v.readyState >= 3) ? performance.now() : false;
}"""

# The click's time on the page's clock, and room for every request's resource timing.
INIT = """window.__clickAt = null;
performance.setResourceTimingBufferSize(100000);
document.addEventListener('click', e => { if (e.target.closest('.answer')) window.__clickAt = performance.now(); },
  true);"""

# What happened between the click and `ready`: the label POST, the last GET of the next query, the clips after it.
PARTS = """([ready]) => {
  const since = window.__clickAt;
  const after = performance.getEntriesByType('resource').filter(e => e.startTime >= since);
  const post = after.filter(e => e.name.includes('/label')).pop();
  const next = after.filter(e => e.name.includes('/queries/next')).pop();
  return {latency_ms: ready - since, post_ms: post ? post.duration : null, next_ms: next ? next.duration : null,
          clips_ms: next ? ready - next.responseEnd : null};
}"""

SOURCES = "[...document.querySelectorAll('#query-screen video')].map(v => v.getAttribute('src'))"


def log(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def chromium() -> str:
    path = os.environ.get("DAPPER_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        raise SystemExit("no chromium on this machine: apt-get install chromium (or set DAPPER_CHROMIUM)")
    return path


class Platform:
    """Server and worker as real processes on one data folder, their output in log files there."""

    def __init__(self, data: Path) -> None:
        port = free_port()
        env = {**os.environ, "DAPPER_DATA_DIR": str(data), "DAPPER_API_TOKEN": TOKEN, "DAPPER_PORT": str(port)}
        self.logs = {name: data / f"{name}.log" for name in ("server", "worker")}
        self.procs: list[subprocess.Popen] = []
        for name, module in (("server", "server.cli"), ("worker", "trainer.cli")):
            with self.logs[name].open("w") as out:
                cmd = [sys.executable, "-m", module, "serve" if name == "server" else "worker"]
                self.procs.append(subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT))
        self.base_url = f"http://127.0.0.1:{port}"
        self.http = httpx.Client(base_url=self.base_url, timeout=120, headers=AUTH)
        wait_healthy(self.http)

    def check_alive(self) -> None:
        for name, p in zip(self.logs, self.procs, strict=True):
            if p.poll() is not None:
                raise RuntimeError(f"the {name} exited with {p.returncode}")

    def tails(self) -> str:
        return "\n".join(f"--- {n} log (end) ---\n{p.read_text()[-3000:]}" for n, p in self.logs.items() if p.exists())

    def close(self) -> None:
        """Stop both processes; one that ignores TERM for 20 s is killed."""
        for p in self.procs:
            if p.poll() is None:
                p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        self.http.close()


def choices(kind: str, pairs: int, seed: int) -> list[str]:
    """The answers in turn (both kinds the fit needs, decided and not), or drawn with the seed."""
    if kind == "alternate":
        return [CHOICES[k % 3] for k in range(pairs)]
    rng = random.Random(seed)
    return [rng.choice(CHOICES) for _ in range(pairs)]


def create_study(http: httpx.Client, args: argparse.Namespace) -> int:
    body = {
        "kind": "study",
        "annotator": "human",
        "preset": args.preset,
        "study_grid": args.grid,
        "study_pairs": args.pairs,
        "seed": args.seed,
        "name": "bench study page",
    }
    r = http.post("/api/v1/experiments", json=body)
    if r.status_code != 201:
        raise SystemExit(f"the study was refused ({r.status_code}): {r.text}")
    eid = r.json()["id"]
    r = http.post(f"/api/v1/experiments/{eid}/start")
    if r.status_code != 200:
        raise SystemExit(f"the study did not start ({r.status_code}): {r.text}")
    return eid


def wait_first_query(
    platform: Platform, page: Page, eid: int, created: float, served: list[tuple[float, int]], args: argparse.Namespace
) -> dict[str, Any]:
    """Sample the API's progress until the page shows the first pair with playable clips."""
    samples: list[str] = []
    phases: dict[str, float] = {}
    deadline = created + args.timeout
    while True:
        p = platform.http.get(f"/api/v1/experiments/{eid}/progress").json()
        t = round(time.monotonic() - created, 1)
        phase = p["phase"] or "not claimed yet"
        eta = "" if p["eta_s"] is None else f", eta {p['eta_s']:.0f} s"
        samples.append(f"{t} s: {phase} {100 * p['progress']:.0f} %{eta}")
        phases.setdefault(phase, t)
        if p["status"] in ("failed", "stopped"):
            raise RuntimeError(f"the study {p['status']}: {p['message']}")
        platform.check_alive()
        try:
            page.wait_for_function(PLAYABLE, arg=0, polling="raf", timeout=1000 * args.sample)
            break
        except PlaywrightTimeout:
            if time.monotonic() > deadline:
                raise RuntimeError(f"no playable pair within {args.timeout} s") from None
    playable = time.monotonic() - created
    first_served = next(at for at, status in served if status == 200)
    log(f"first pair playable after {playable:.1f} s")
    return {
        "first_query_served_s": round(first_served - created, 1),
        "first_query_playable_s": round(playable, 1),
        "phase_first_seen_s": phases,
        "progress_samples": samples,
    }


def answer_all(
    page: Page, answers: list[str], think: float, served: list[Response], statuses: list[tuple[float, int]]
) -> dict[str, Any]:
    """Answer every pair as fast as its clips allow (plus ``think``); the parts of each answer's latency, and the
    GETs of the next query that found none between the first pair and the last (the page waited there)."""
    parts: list[dict[str, float | None]] = []
    mismatched = 0
    asked_before, waits = len(statuses), 0
    start = time.monotonic()
    for k, choice in enumerate(answers):
        ready = page.wait_for_function(PLAYABLE, arg=k, polling="raf", timeout=120_000).json_value()
        if k:
            parts.append(page.evaluate(PARTS, [ready]))
        shown = served[-1].json()
        urls = [shown["reference_url"], shown["left_url"], shown["right_url"]]
        mismatched += page.evaluate(SOURCES) != urls
        if think:
            page.wait_for_timeout(1000 * think)
        if k == len(answers) - 1:
            waits = sum(status != 200 for _, status in statuses[asked_before:])
        page.click(f".answer[data-choice='{choice}']")
        if k % 10 == 9:
            log(f"answered {k + 1} of {len(answers)}")
    page.wait_for_function(  # the last answer saved: the page leaves the query screen
        "document.querySelector('#query-screen').hidden", polling="raf", timeout=60_000
    )
    return {"wall_s": time.monotonic() - start, "parts": parts, "mismatched": mismatched, "waits": waits}


def final_check(http: httpx.Client, eid: int, pairs: int) -> dict[str, Any]:
    """Every pair labelled once, the study fitted and the experiment finished (waited for up to a minute)."""
    deadline = time.monotonic() + 60
    while (status := http.get(f"/api/v1/experiments/{eid}").json()["status"]) == "running":
        if time.monotonic() > deadline:
            break
        time.sleep(1)
    rows = http.get(f"/api/v1/experiments/{eid}/queries").json()
    r = http.get(f"/api/v1/experiments/{eid}/study")
    study = r.json() if r.status_code == 200 else {}
    return {
        "experiment_status": status,
        "queries": len(rows),
        "queries_labelled": sum(q["status"] == "labelled" for q in rows),
        "study_status": r.status_code,
        "study_answers": study.get("answers"),
        "study_pairs": study.get("pairs"),
        "study_decided": study.get("decided"),
        "threshold": study.get("threshold"),
        "interval": study.get("interval"),
        "ok": r.status_code == 200
        and len(rows) == pairs
        and all(q["status"] == "labelled" for q in rows)
        and study.get("answers") == pairs
        and study.get("pairs") == pairs
        and study.get("threshold") is not None,
    }


def clip_sizes_kb(http: httpx.Client, served: list[Response]) -> dict[str, float]:
    keys = ("reference_url", "left_url", "right_url")
    urls = {r.json()[k] for r in served for k in keys}
    sizes = [len(http.get(u).content) / 1024 for u in urls]
    return {"clips": len(sizes), "median_kb": round(float(np.median(sizes)), 1), "max_kb": round(max(sizes), 1)}


def run(args: argparse.Namespace) -> dict[str, Any]:
    answers = choices(args.answers, args.pairs, args.seed)
    with tempfile.TemporaryDirectory(prefix="bench-study-page-") as tmp:
        platform = Platform(Path(tmp))
        try:
            with sync_playwright() as pw:
                browser = pw.chromium.launch(executable_path=chromium(), headless=True, args=CHROMIUM_ARGS)
                page = browser.new_context(viewport={"width": 1200, "height": 900}).new_page()
                errors: list[str] = []
                page.on("pageerror", lambda e: errors.append(str(e)))
                page.add_init_script(INIT)
                nexts: list[Response] = []
                statuses: list[tuple[float, int]] = []

                def on_response(r: Response) -> None:
                    if "/queries/next" in r.url:
                        statuses.append((time.monotonic(), r.status))
                        if r.status == 200:
                            nexts.append(r)

                page.on("response", on_response)
                created = time.monotonic()
                eid = create_study(platform.http, args)
                page.goto(f"{platform.base_url}/label/{eid}")
                page.fill("#name-input", "bench")
                page.click("#name-form button[type=submit]")
                first = wait_first_query(platform, page, eid, created, statuses, args)
                done = answer_all(page, answers, args.think, nexts, statuses)
                sizes = clip_sizes_kb(platform.http, nexts)
                browser.close()
            check = final_check(platform.http, eid, args.pairs)
        except Exception:
            log(platform.tails())
            raise
        finally:
            platform.close()
    latency = [p["latency_ms"] for p in done["parts"]]
    p50_s = float(np.percentile(latency, 50)) / 1000 if latency else 0.0
    projected = {f"think_{t:g}s": round(len(answers) * (t + p50_s), 1) for t in PROJECTED_THINK_S}
    return {
        "preset": args.preset,
        "grid": args.grid,
        "pairs": args.pairs,
        "think_s": args.think,
        "answers_mode": args.answers,
        **first,
        "answered": len(answers),
        "latency_click_to_playable": percentiles(latency),
        "latency_parts": {
            part: percentiles([p[part] for p in done["parts"] if p[part] is not None])
            for part in ("post_ms", "next_ms", "clips_ms")
        },
        "answering_wall_s": round(done["wall_s"], 1),
        "projected_person_s": projected,
        "goal_under_s": GOAL_S,
        "goal_met": all(v < GOAL_S for v in projected.values()) and not done["waits"],
        "waits_between_queries": done["waits"],
        "page_showed_other_clips": done["mismatched"],
        "page_errors": errors,
        "clip_sizes": sizes,
        "check": check,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="fast", choices=("fast", "tiny"))
    parser.add_argument("--grid", default="5x5", help="ROWSxCOLUMNS of the study's grid")
    parser.add_argument("--pairs", type=int, default=60)
    parser.add_argument("--think", type=float, default=0.0, help="seconds on each pair once its clips can play")
    parser.add_argument("--answers", default="alternate", choices=("alternate", "random"))
    parser.add_argument("--seed", type=int, default=0, help="the study's seed and that of random answers")
    parser.add_argument("--sample", type=float, default=5.0, help="seconds between two samples of the progress")
    parser.add_argument("--timeout", type=float, default=1800, help="seconds the first pair may take")
    args = parser.parse_args()
    # Ctrl-C (also where the shell started us with SIGINT ignored) and a kill run the same clean-up.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    print(json.dumps(run(args), indent=2))


if __name__ == "__main__":
    main()
