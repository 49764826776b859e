"""The pages in a real headless Chromium (Debian's package, driven by Playwright) against a live server and worker.

Screenshots land in ``tests/screenshots/`` (git-ignored) so that a person can look at what the browser saw."""

from __future__ import annotations

import time
from pathlib import Path

from live_platform import AUTH, TOKEN
from pages import SHOTS, clips_play, left_url, on_screen, query, wait_until

VIDEOS = "[...document.querySelectorAll('#query-screen video')]"
INSTRUCTIONS = "Pick the robot that walks most like the reference.\n\n<b>Skip</b> a pair whose clips do not load."


TOASTS = """window.toasts = [];
new MutationObserver(() => toasts.push(document.querySelector('#toast').textContent))
  .observe(document.querySelector('#toast'), {childList: true, characterData: true, subtree: true});"""
"""Record the page's toasts in ``window.toasts``."""


def unanswered(platform, eid: int) -> list[dict]:
    rows = platform.http.get(f"/api/v1/experiments/{eid}/queries", headers=AUTH).json()
    return [q for q in rows if q["status"] != "labelled"]


def leased_ids(platform, eid: int) -> list[int]:
    leased = platform.http.get(f"/api/v1/experiments/{eid}/queries", params={"status": "leased"}, headers=AUTH)
    return sorted(q["id"] for q in leased.json())


def test_label_page_with_a_live_trainer(platform, page, browser):
    platform.start_worker()
    eid = platform.experiment(annotator="human", instructions=INSTRUCTIONS)  # tiny, 10 queries in batches of 5
    page.goto(f"{platform.http.base_url}/label/{eid}")

    page.fill("#name-input", "alice")
    page.click("#name-form button[type=submit]")
    # The researcher's instructions come first, as text (never as HTML), until the annotator presses Start.
    page.wait_for_selector("#instructions[open]", timeout=20_000)
    assert page.text_content("#instructions-text") == INSTRUCTIONS
    assert page.locator("#instructions-text b").count() == 0
    assert page.is_hidden("#query-screen")
    page.screenshot(path=SHOTS / "label_instructions.png")
    assert page.inner_text("#instructions-close") == "Start"
    page.click("#instructions-close")
    page.wait_for_selector("#query-screen", state="visible", timeout=240_000)
    clips_play(page)
    page.select_option("#speed", "0.5")
    rates = page.evaluate(f"{VIDEOS}.map(v => v.playbackRate)")
    assert rates == [0.5, 0.5, 0.5]
    clips_play(page)
    page.select_option("#speed", "1")
    page.screenshot(path=SHOTS / "label_query.png", full_page=True)
    assert page.inner_text("#batch-progress") == "This batch: 0 of 5 answered"

    # Space pauses all three clips together; the scrub bar seeks all three to one time; Space plays them again.
    page.locator("#speed").blur()  # a focused control keeps Space for itself
    page.keyboard.press("Space")
    page.wait_for_function(f"{VIDEOS}.every(v => v.paused)", timeout=5_000)
    assert page.inner_text("#play-text") == "Play"
    box = page.locator("#scrub").bounding_box()
    page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.wait_for_function(f"{VIDEOS}.every(v => !v.seeking && v.readyState >= 2)", timeout=5_000)
    times, durations = page.evaluate(f"[{VIDEOS}.map(v => v.currentTime), {VIDEOS}.map(v => v.duration)]")
    assert all(abs(t / d - 0.5) < 0.05 for t, d in zip(times, durations, strict=True)), (times, durations)
    if max(durations) - min(durations) < 0.1:
        assert max(times) - min(times) < 0.05, f"the scrub bar left the clips apart: {times}"
    assert page.evaluate(f"{VIDEOS}.every(v => v.paused)"), "seeking a paused clip played it"
    assert abs(int(page.input_value("#scrub")) - 500) < 30
    page.keyboard.press("Space")
    clips_play(page)
    assert page.inner_text("#play-text") == "Pause"

    # The instructions on demand (I): the clips wait meanwhile, and go on when the dialog is closed.
    page.keyboard.press("i")
    page.wait_for_selector("#instructions[open]")
    assert page.evaluate(f"{VIDEOS}.every(v => v.paused)")
    page.keyboard.press("Escape")
    page.wait_for_selector("#instructions", state="hidden")
    clips_play(page)

    # Skip (S) hands the query back unanswered: another one is shown; the skipped one is pending, not labelled.
    # (Another one: the worker adds a batch's queries as it renders their clips, so wait for a second one first.)
    wait_until(lambda: len(unanswered(platform, eid)) >= 2, timeout=120, what="a second query of the batch")
    skipped = on_screen(platform, eid)
    page.keyboard.press("s")
    wait_until(lambda: (ids := leased_ids(platform, eid)) and skipped["id"] not in ids, what="the next query")
    after_skip = query(platform, eid, skipped["id"])
    assert after_skip["status"] == "pending" and after_skip["y"] is None
    other = on_screen(platform, eid)
    page.wait_for_function(f"document.querySelector('#video-left').getAttribute('src') === {left_url(other)!r}")
    assert other["id"] != skipped["id"]

    # Leaving the page hands the query back at once; coming back leases it again.
    shown = on_screen(platform, eid)
    page.goto("about:blank")
    wait_until(lambda: query(platform, eid, shown["id"])["status"] == "pending", what="released lease")
    page.goto(f"{platform.http.base_url}/label/{eid}")
    page.wait_for_selector("#query-screen", state="visible", timeout=20_000)
    assert on_screen(platform, eid)["id"] == shown["id"]
    page.evaluate(TOASTS)

    # An answer by key: the stored y follows the side the server put pi_x on.
    q1 = on_screen(platform, eid)
    page.keyboard.press("ArrowLeft")
    q1 = wait_until(lambda: (r := query(platform, eid, q1["id"]))["status"] == "labelled" and r, what="key answer")
    assert q1["choice"] == "left" and q1["annotator"] == "alice"
    assert q1["y"] == (1.0 if q1["left_is_x"] else 0.0)
    page.wait_for_function("document.querySelector('#batch-progress')?.textContent.includes('1 of 5')")

    # An answer by mouse.
    q2 = on_screen(platform, eid)
    assert q2["id"] != q1["id"]
    page.click("#answer-right")
    q2 = wait_until(lambda: (r := query(platform, eid, q2["id"]))["status"] == "labelled" and r, what="click")
    assert q2["choice"] == "right" and q2["y"] == (0.0 if q2["left_is_x"] else 1.0)
    page.wait_for_function("document.querySelector('#batch-progress')?.textContent.includes('2 of 5')")

    # Undo: the answer is gone, the same query is on screen again, and a new answer replaces it.
    page.click("#undo")
    wait_until(lambda: query(platform, eid, q2["id"])["status"] == "leased", what="undo")
    assert query(platform, eid, q2["id"])["y"] is None
    page.wait_for_function(f"document.querySelector('#video-left').getAttribute('src') === {left_url(q2)!r}")
    assert page.is_hidden("#undo")

    # With single-key shortcuts off, arrows do nothing; back on, they answer.
    page.uncheck("#shortcuts")
    page.keyboard.press("ArrowDown")
    page.wait_for_timeout(600)
    assert query(platform, eid, q2["id"])["status"] == "leased"
    assert page.is_hidden("#answer-cant kbd")
    page.check("#shortcuts")
    page.keyboard.press("ArrowDown")
    wait_until(lambda: query(platform, eid, q2["id"])["y"] == 0.5, what="can't decide")

    # The rest of the batch by mouse, then the waiting screen with the trainer's live progress. The skipped query
    # came back to alice once nothing else was free (nobody else takes it, and the batch needs every answer).
    for _ in range(3):
        page.wait_for_selector("#answer-left:enabled", timeout=20_000)
        page.click("#answer-left")
        page.wait_for_timeout(300)
    page.wait_for_selector("#status-screen", state="visible", timeout=30_000)
    assert query(platform, eid, skipped["id"])["annotator"] == "alice"
    assert any("you skipped" in text for text in page.evaluate("window.toasts")), page.evaluate("window.toasts")
    page.wait_for_selector("#waiting", state="visible", timeout=30_000)
    assert page.inner_text("#status-title") == "Training the next policy"
    seen = set()
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(seen) < 2 and page.is_visible("#waiting"):
        seen.add((page.inner_text("#phase"), page.inner_text("#wait-percent")))
        page.wait_for_timeout(250)
    assert len(seen) >= 2, f"the waiting screen never changed: {seen}"
    page.screenshot(path=SHOTS / "label_waiting.png", full_page=True)

    # Meanwhile, the researcher's dashboard draws the first iteration.
    dashboard(platform, browser, eid)

    # The next batch arrives by itself, without a reload.
    page.wait_for_selector("#query-screen", state="visible", timeout=240_000)
    clips_play(page)
    assert page.inner_text("#batch-progress") == "This batch: 0 of 5 answered"
    assert page.inner_text("#total-progress") == "All answers: 5 of 10"
    assert page.is_hidden("#undo"), "undo offered for an answer of a closed batch"
    page.set_viewport_size({"width": 390, "height": 844})
    assert page.evaluate("document.documentElement.scrollWidth") <= 390, "wider than a phone"
    assert page.is_visible("#answer-left") and page.is_visible("#answer-right")
    page.screenshot(path=SHOTS / "label_phone_query.png", full_page=True)
    page.set_viewport_size({"width": 1200, "height": 900})

    # Paused: a clear message, and the page goes on by itself when resumed.
    assert platform.http.post(f"/api/v1/experiments/{eid}/pause", headers=AUTH).status_code == 200
    page.click("#answer-left")
    page.wait_for_function("document.querySelector('#status-title')?.textContent === 'Paused'", timeout=20_000)
    page.screenshot(path=SHOTS / "label_paused.png")
    assert platform.http.post(f"/api/v1/experiments/{eid}/resume", headers=AUTH).status_code == 200
    page.wait_for_selector("#query-screen", state="visible", timeout=60_000)
    assert platform.get(eid)["metrics"]["labels"] == 5, "an answer while paused was stored"
    for _ in range(5):
        page.wait_for_selector("#answer-right:enabled", timeout=60_000)
        page.click("#answer-right")
        page.wait_for_timeout(300)
    page.wait_for_function(
        "document.querySelector('#status-title')?.textContent === 'Finished: thank you!'", timeout=240_000
    )
    labels = platform.http.get(f"/api/v1/experiments/{eid}/queries", headers=AUTH).json()
    assert [q["annotator"] for q in labels] == ["alice"] * 10


def dashboard(platform, browser, eid: int) -> None:
    platform.wait(eid, lambda e: e["metrics"]["iterations"] >= 1, timeout=60)
    context = browser.new_context(viewport={"width": 1280, "height": 1000})
    pg = context.new_page()
    pg.goto(f"{platform.http.base_url}/experiments/{eid}#token={TOKEN}")
    pg.wait_for_function("document.querySelectorAll('#plot-dpref circle').length >= 1", timeout=20_000)
    assert pg.inner_text("#exp-status") == "running"
    assert pg.locator("#plot-features circle").count() >= 1, "no learned policy in the feature plane"
    assert pg.locator("#plot-features path").count() >= 10, "the seed policies are missing"
    assert pg.locator("#policies tbody tr").count() >= 11
    assert "alice" in pg.inner_text("#queries")
    (annotator,) = pg.locator("#annotators tbody tr").all()  # the one person, with how she answered
    assert annotator.locator("td").first.inner_text() == "alice" and annotator.locator("td").nth(1).inner_text() == "5"
    pg.wait_for_function("[...document.querySelectorAll('#latest video')].every(v => v.readyState >= 2)")
    with pg.expect_download() as download:
        pg.click("#export")
    lines = Path(download.value.path()).read_text().splitlines()
    assert len(lines) >= 5 and all('"annotator":"alice"' in line for line in lines)  # one record per label
    with pg.expect_download() as download:
        pg.click("#policies tbody tr:last-child button:text('checkpoint')")
    assert Path(download.value.path()).stat().st_size > 1000
    pg.screenshot(path=SHOTS / "dashboard.png", full_page=True)
    context.close()


def test_pages_without_a_trainer(platform, page):
    base = platform.http.base_url
    created = platform.http.post(
        "/api/v1/experiments", json={"preset": "tiny", "annotator": "human", "access_code": "s3cret"}, headers=AUTH
    ).json()

    page.goto(f"{base}/label/999")
    assert page.inner_text("h1") == "Unknown experiment"

    # An experiment with an access code that has not started: the code is asked for, then a clear message.
    page.goto(f"{base}/label/{created['id']}")
    page.fill("#name-input", "bob")
    page.click("#name-form button[type=submit]")
    page.wait_for_selector("#code-row", state="visible")
    assert "access code" in page.inner_text("#name-error")
    page.fill("#code-input", "s3cret")
    page.click("#name-form button[type=submit]")
    page.wait_for_function("document.querySelector('#status-title')?.textContent === 'Not started yet'")
    # A reload remembers the name and the code.
    page.reload()
    page.wait_for_function("document.querySelector('#status-title')?.textContent === 'Not started yet'")
    assert page.inner_text("#who") == "Answering as bob"

    # Phone width: nothing wider than the screen.
    page.set_viewport_size({"width": 390, "height": 844})
    assert page.evaluate("document.documentElement.scrollWidth") <= 390
    page.screenshot(path=SHOTS / "label_phone_waiting.png")

    # The researcher creates an experiment with the form; the dashboard opens on it.
    page.set_viewport_size({"width": 1200, "height": 900})
    page.goto(f"{base}/experiments/new#token={TOKEN}")
    page.fill("#f-name", "from the form")
    page.select_option("#f-preset", "tiny")
    page.select_option("#f-annotator", "simulated")
    page.fill("#f-threshold", "0.25")
    page.fill("#f-task", "low_stand")  # a task of one's own: a name and its targets
    page.fill("#f-targets", "body_height=35, body_incline=-2")
    page.click("#new-experiment summary")  # the method's hyper-parameters, folded away by default
    page.fill("#f-alpha", "2")
    page.uncheck("#f-ties")
    page.fill("#f-ppo_iterations", "3")
    page.uncheck("#f-start")
    page.click("#new-experiment button[type=submit]")
    page.wait_for_url(f"{base}/experiments/*")
    page.wait_for_function("document.querySelector('#exp-status')?.textContent === 'created'")
    made = platform.http.get("/api/v1/experiments", headers=AUTH).json()[-1]
    assert (made["name"], made["threshold"], made["preset"]) == ("from the form", 0.25, "tiny")
    cfg = made["config"]
    assert (made["task"], cfg["targets"]) == ("low_stand", {"body_height": 35.0, "body_incline": -2.0})
    assert (cfg["alpha"], cfg["ties"], cfg["ppo_iterations"], cfg["seed_queries"]) == (2.0, False, 3, 10)
    assert made["status"] == "created"
    page.click("button[data-action=start]")
    page.wait_for_function("document.querySelector('#exp-status')?.textContent === 'running'")
    assert platform.get(made["id"])["status"] == "running"

    # A bad value in the form: the API's message, no navigation.
    page.goto(f"{base}/experiments/new")
    page.fill("#f-threshold", "medium")
    page.click("#new-experiment summary")
    page.fill("#f-beta", "2")
    page.click("#new-experiment button[type=submit]")
    page.wait_for_function("document.querySelector('#form-error')?.textContent.length > 0")
    assert page.inner_text("#form-error") == "beta must be in [0, 1], got 2.0"  # the command line's words

    # The list shows both, with links to their pages.
    page.goto(f"{base}/experiments")
    page.wait_for_function("document.querySelectorAll('#experiments tbody tr').length === 2")
    page.click(f"a[href='/label/{made['id']}']")
    page.wait_for_url(f"{base}/label/{made['id']}")
    page.wait_for_function("document.querySelector('#status-title')?.textContent === 'Nothing to label here'")
    assert "scripted 'simulated' annotator" in page.inner_text("#status-text")
    page.goto(f"{base}/experiments")
    page.wait_for_function("document.querySelectorAll('#experiments tbody tr').length === 2")
    page.screenshot(path=SHOTS / "experiments.png")
