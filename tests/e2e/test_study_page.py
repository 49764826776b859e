"""A discriminability study answered on the label page in a real headless Chromium, against a live server and
worker; then its dashboard and the form that takes its threshold."""

from __future__ import annotations

import json

from live_platform import AUTH, TOKEN
from pages import SHOTS, clips_play, left_url, on_screen, query, wait_until


def test_a_study_answered_on_the_label_page(platform, page, browser):
    """A study experiment with the live server and worker: its pairs are served once the grid is measured and
    every clip is rendered; two answers from the label page (the pair farther apart told apart, the nearer one
    not) are kept with their response times, and the study's fit puts the threshold between the two."""
    platform.start_worker()
    eid = platform.experiment(annotator="human", kind="study", study_grid="2x2", study_pairs=4)
    page.goto(f"{platform.http.base_url}/label/{eid}")
    page.fill("#name-input", "alice")
    page.click("#name-form button[type=submit]")
    page.wait_for_function("document.querySelector('#status-title')?.textContent === 'Preparing the study'")
    page.wait_for_selector("#query-screen", state="visible", timeout=240_000)
    clips_play(page)
    assert page.inner_text("#batch-progress") == "This batch: 0 of 4 answered"
    # The worker stores the pairs one after the other once every clip is rendered, each with both clips.
    queries = wait_until(
        lambda: len(rows := platform.http.get(f"/api/v1/experiments/{eid}/queries", headers=AUTH).json()) == 4 and rows,
        timeout=10,
        what="every pair",
    )
    assert all(q["clip_x_url"] and q["clip_i_url"] for q in queries)
    policies = platform.http.get(f"/api/v1/experiments/{eid}/policies", headers=AUTH).json()
    d_pref = {p["key"]: p["d_pref"] for p in policies if p["kind"] == "grid"}
    assert len(d_pref) == 4 and {p["kind"] for p in policies} == {"grid", "reference"}

    def d_disc(q: dict) -> float:
        return abs(d_pref[q["policy_x"]] - d_pref[q["policy_i"]])

    first, second = sorted(queries, key=lambda q: q["id"])[:2]  # served oldest first
    assert d_disc(first) != d_disc(second)
    wide = max(first, second, key=d_disc)
    for _ in range(2):
        shown = on_screen(platform, eid)
        page.wait_for_function(f"document.querySelector('#video-left').getAttribute('src') === {left_url(shown)!r}")
        if shown["id"] == wide["id"]:  # the side nearer f*
            x_nearer = d_pref[shown["policy_x"]] < d_pref[shown["policy_i"]]
            page.keyboard.press("ArrowLeft" if x_nearer == shown["left_is_x"] else "ArrowRight")
        else:
            page.keyboard.press("ArrowDown")
        wait_until(lambda s=shown: query(platform, eid, s["id"])["status"] == "labelled", what="the answer")

    export = platform.http.get(f"/api/v1/experiments/{eid}/export", headers=AUTH).text.splitlines()
    records = [json.loads(line) for line in export]
    assert [r["annotator"] for r in records] == ["alice", "alice"]
    assert all(r["response_ms"] is not None and r["response_ms"] > 0 for r in records)
    study = platform.http.get(f"/api/v1/experiments/{eid}/study", headers=AUTH).json()
    assert (study["answers"], study["decided"], study["wrong_share"], list(study["annotators"])) == (
        2,
        1,
        0.0,
        ["alice"],
    )
    assert min(d_disc(first), d_disc(second)) < study["threshold"] < d_disc(wide)

    # The dashboard shows the study's figure and numbers, and none of the loop's curves.
    context = browser.new_context(viewport={"width": 1280, "height": 1000})
    pg = context.new_page()
    pg.goto(f"{platform.http.base_url}/experiments/{eid}#token={TOKEN}")
    pg.wait_for_function("document.querySelector('#study-figure')?.naturalWidth > 0", timeout=20_000)
    assert f"{study['threshold']:.3f}" in pg.inner_text("#study-facts")
    assert pg.is_hidden("#plot-dpref") and pg.is_hidden("#plot-disc")
    assert pg.locator("#study-annotators tbody tr").count() == 1
    pg.screenshot(path=SHOTS / "dashboard_study.png", full_page=True)

    # The form takes the study's threshold for a new experiment.
    pg.goto(f"{platform.http.base_url}/experiments/new")
    pg.select_option("#f-annotator", "simulated")
    pg.fill("#f-threshold", f"study:{eid}")
    pg.uncheck("#f-start")
    pg.click("#new-experiment button[type=submit]")
    pg.wait_for_url(f"{platform.http.base_url}/experiments/{eid + 1}")
    made = platform.get(eid + 1)
    assert (made["threshold"], made["config"]["threshold_source"]) == (study["threshold"], f"study:{eid}")
    context.close()
