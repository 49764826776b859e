"use strict";
/* The annotator's page: the researcher's instructions, lease a query, play, pause and scrub the three clips in sync,
   send the answer, skip, undo, wait for the trainer. */
(() => {
  const $ = (id) => document.getElementById(id);
  const EID = Number($("label-app").dataset.experiment);
  const api = `/api/v1/experiments/${EID}`;
  const KEYS = { ArrowLeft: "left", ArrowRight: "right", ArrowDown: "cant_decide" };
  const CHOICE_TEXT = { left: "Left is better", right: "Right is better", cant_decide: "Can't decide" };
  const WAITABLE = new Set(["created", "paused", "running"]);

  const params = new URLSearchParams(location.search);
  if (params.get("code")) localStorage.setItem(`dapper.code.${EID}`, params.get("code"));
  let code = localStorage.getItem(`dapper.code.${EID}`) || "";
  let name = localStorage.getItem("dapper.annotator") || "";
  let speed = Number(localStorage.getItem("dapper.speed") || 1);
  let shortcuts = localStorage.getItem("dapper.shortcuts") !== "off";

  let current = null; // the query on screen (NextQuery of the API)
  let lastAnswered = null; // {id, batch} of the answer that can still be undone
  let busy = false;
  let playing = false; // the clips play unless the annotator paused them
  let dragging = false; // the scrub bar is held: it follows the pointer, not the clips
  let instructions = ""; // the researcher's, as plain text
  const READ_KEY = `dapper.instructions.${EID}`; // who has read them (their name), in this browser
  const SKIPPED_KEY = `dapper.skipped.${EID}`;
  const skipped = new Set(JSON.parse(sessionStorage.getItem(SKIPPED_KEY) || "[]"));
  let events = null;
  let fallback = null;

  const videos = { reference: $("video-reference"), left: $("video-left"), right: $("video-right") };

  function show(screen) {
    for (const id of ["name-screen", "status-screen", "query-screen"]) $(id).hidden = id !== screen;
    if (screen !== "query-screen") setPlaying(false);
  }

  function toast(text) {
    const el = $("toast");
    el.textContent = text;
    el.hidden = false;
    clearTimeout(toast.timer);
    toast.timer = setTimeout(() => (el.hidden = true), 4000);
  }

  function query(extra = {}) {
    const p = new URLSearchParams({ annotator: name, ...extra });
    if (code) p.set("code", code);
    return p.toString();
  }

  /* ---- clips in sync: they start, pause and seek together, and when every clip has ended all restart at once ---- */
  function active() {
    return Object.values(videos).filter((v) => !v.hidden && v.getAttribute("src"));
  }

  function restartAll() {
    setPlaying(true, true);
  }

  function setPlaying(on, fromStart = false) {
    playing = on;
    const clips = active();
    const restart = on && (fromStart || (clips.length > 0 && clips.every((v) => v.ended)));
    for (const v of clips) {
      if (!on) {
        v.pause();
        continue;
      }
      if (restart) v.currentTime = 0;
      else if (v.ended) continue; // a shorter clip that has ended waits at its end for the others
      v.playbackRate = speed;
      v.play().catch(() => {});
    }
    $("play-text").textContent = on ? "Pause" : "Play";
  }

  function timed(v) {
    return Number.isFinite(v.duration) && v.duration > 0;
  }

  /* The longest clip keeps the time the scrub bar shows. */
  function leader() {
    return active()
      .filter(timed)
      .reduce((a, b) => (a && a.duration >= b.duration ? a : b), null);
  }

  /* Every clip to the same fraction of its length: the same time for clips of one length. */
  function seekAll(fraction) {
    for (const v of active().filter(timed)) v.currentTime = Math.min(fraction, 0.999) * v.duration;
    if (playing) for (const v of active()) if (v.paused) v.play().catch(() => {});
    follow();
  }

  /* The scrub bar and clock follow playback; a clip of the leader's length that drifted is put back in step. */
  function follow() {
    const lead = leader();
    const t = lead ? lead.currentTime : 0;
    const d = lead ? lead.duration : 0;
    if (!dragging) $("scrub").value = String(d ? Math.round((1000 * t) / d) : 0);
    const text = `${t.toFixed(1)} / ${d.toFixed(1)} s`;
    if ($("clock").textContent !== text) {
      $("clock").textContent = text;
      $("scrub").setAttribute("aria-valuetext", `${t.toFixed(1)} of ${d.toFixed(1)} seconds`);
    }
    if (!lead || !playing || lead.paused || lead.seeking) return;
    for (const v of active()) {
      if (v === lead || v.paused || v.seeking || !timed(v) || Math.abs(v.duration - d) > 0.1) continue;
      if (Math.abs(v.currentTime - t) > 0.3) v.currentTime = t;
    }
  }

  function frame() {
    if (!$("query-screen").hidden) follow();
    requestAnimationFrame(frame);
  }
  requestAnimationFrame(frame);

  function loaded(v) {
    return new Promise((resolve) => {
      if (v.readyState >= 2) return resolve();
      const done = () => resolve();
      v.addEventListener("loadeddata", done, { once: true });
      v.addEventListener("error", done, { once: true });
      setTimeout(done, 8000);
    });
  }

  for (const v of Object.values(videos)) {
    v.addEventListener("ended", () => {
      if (playing && active().every((x) => x.ended)) restartAll();
    });
  }

  async function showClips(q) {
    const urls = { reference: q.reference_url, left: q.left_url, right: q.right_url };
    for (const [side, v] of Object.entries(videos)) {
      v.pause();
      if (urls[side]) {
        v.hidden = false;
        if (v.getAttribute("src") !== urls[side]) v.src = urls[side];
      } else {
        v.hidden = true;
        v.removeAttribute("src");
      }
    }
    $("no-reference").hidden = Boolean(q.reference_url);
    await Promise.all(active().map(loaded));
    if (current === q) restartAll();
  }

  /* ---- the query on screen ---- */
  function setAnswering(enabled) {
    for (const b of document.querySelectorAll(".answer, #skip")) b.disabled = !enabled;
  }

  function showQuery(q) {
    stopListening();
    current = q;
    if (lastAnswered && lastAnswered.batch !== q.batch) {
      lastAnswered = null; // a new batch: the last one is closed and its answers are final
      $("undo").hidden = true;
    }
    show("query-screen");
    // Labels, not queries: with several labels per query, yours of what is yours to answer, and everyone's of all.
    $("batch-progress").textContent = `This batch: ${q.batch_answered} of ${q.batch_total} answered`;
    $("total-progress").textContent = `All answers: ${q.answered_total} of ${q.max_labels}`;
    setAnswering(true);
    showClips(q);
    if (skipped.has(q.query_id)) toast("Only clips you skipped are left: here is one of them again.");
  }

  async function next() {
    if (busy) return;
    busy = true;
    try {
      const r = await dapper.request("GET", `${api}/queries/next?${query()}`);
      if (r.status === 200) showQuery(r.data);
      else if (r.status === 204 || r.status === 409) await waitFor(); // nothing pending, or not running
      else if (r.status === 403) askName(dapper.detail(r), true);
      else if (r.status === 404) fatal("Unknown experiment", dapper.detail(r));
      else fatal("Something went wrong", dapper.detail(r));
    } catch {
      fatal("Connection lost", "Retrying in a few seconds…");
      setTimeout(next, 3000);
    } finally {
      busy = false;
    }
  }

  /* Send what the annotator did with the query on screen (an answer, a skip) and show the next query; a lost
     connection leaves this one on screen to try again. */
  async function settle(action, body, done, refused, lost) {
    if (!current || busy) return;
    const q = current;
    busy = true;
    setAnswering(false);
    try {
      const r = await dapper.request("POST", `/api/v1/queries/${q.query_id}/${action}`, {
        ...body,
        annotator: name,
        code: code || null,
      });
      if (r.status === 200 || r.status === 201) done(q);
      else toast(`${refused}: ${dapper.detail(r)}`);
    } catch {
      toast(lost);
      busy = false;
      setAnswering(true);
      return;
    }
    current = null;
    busy = false;
    next();
  }

  function answer(choice) {
    if (!current || busy) return;
    const button = document.querySelector(`.answer[data-choice="${choice}"]`);
    button.classList.add("pressed");
    setTimeout(() => button.classList.remove("pressed"), 250);
    const saved = (q) => {
      lastAnswered = { id: q.query_id, batch: q.batch };
      $("undo").hidden = false;
      toast(`Saved: ${CHOICE_TEXT[choice]}`);
    };
    return settle("label", { choice }, saved, "Not saved",
      "Connection lost: the answer was not saved, please answer again.");
  }

  /* Skip: the query goes back unanswered (not "Can't decide", which is an answer); others come first for us. */
  function skip() {
    const handedBack = (q) => {
      skipped.add(q.query_id);
      sessionStorage.setItem(SKIPPED_KEY, JSON.stringify([...skipped]));
      toast("Skipped: handed back unanswered.");
    };
    return settle("skip", {}, handedBack, "Not skipped", "Connection lost: nothing was skipped.");
  }

  async function undo() {
    if (!lastAnswered || busy) return;
    const r = await dapper
      .request("DELETE", `/api/v1/queries/${lastAnswered.id}/label?${query()}`)
      .catch(() => ({ status: 0, data: { detail: "connection lost: nothing was undone" } }));
    lastAnswered = null;
    $("undo").hidden = true;
    if (r.status === 200) {
      toast("Answer undone: please answer this one again.");
      current = null;
      next();
    } else {
      toast(dapper.detail(r));
    }
  }

  /* ---- nothing to answer: the trainer's progress, live ---- */
  /* A study trains nothing: it prepares its clips, then waits for everyone's answers. */
  function runningText(state) {
    if (state.kind !== "study") {
      return ["Training the next policy", "Your answers so far are training a new robot policy; its clips come next."];
    }
    if (state.phase === "waiting for labels") {
      return ["Nothing to answer now", "Thank you: the study waits for the others' answers; a pair that comes free " +
        "appears here by itself."];
    }
    return ["Preparing the study", "The study's clips are being prepared; the first pair comes next."];
  }

  function renderState(state) {
    const waiting = state.status === "running";
    const [runningTitle, runningBody] = runningText(state);
    $("status-title").textContent = {
      created: "Not started yet",
      running: runningTitle,
      paused: "Paused",
      finished: "Finished: thank you!",
      stopped: "Stopped",
      failed: "Stopped with an error",
    }[state.status];
    let text = waiting ? runningBody : `${state.status_text[0].toUpperCase()}${state.status_text.slice(1)}.`;
    if (state.status === "created" || state.status === "paused") text += " This page goes on by itself.";
    $("status-text").textContent = text;
    $("waiting").hidden = !waiting;
    $("phase").textContent = state.phase || "—";
    $("wait-fill").style.width = dapper.percent(state.progress).replace(" ", "");
    $("wait-bar").setAttribute("aria-valuenow", String(Math.round(100 * (state.progress || 0))));
    $("wait-percent").textContent = dapper.percent(state.progress);
    $("eta").textContent = dapper.duration(state.eta_s);
    $("status-total").textContent = `All answers: ${state.answered_total} of ${state.max_labels}`;
  }

  async function waitFor() {
    current = null;
    show("status-screen");
    const r = await dapper.request("GET", `${api}/annotation?${query()}`);
    if (r.status !== 200) return fatal("Unavailable", dapper.detail(r));
    onState(r.data);
    if (WAITABLE.has(r.data.status)) listen();
  }

  function onState(state) {
    setInstructions(state.instructions);
    if (!state.human) {
      const text = state.scripted_text;
      return fatal("Nothing to label here", `${text[0].toUpperCase()}${text.slice(1)}.`);
    }
    renderState(state);
    if (!WAITABLE.has(state.status)) stopListening();
    else if (state.status === "running" && state.available > 0 && !current) next();
  }

  function listen() {
    if (events) return;
    events = new EventSource(`${api}/annotation/events?${query()}`);
    events.onmessage = (ev) => onState(JSON.parse(ev.data));
    events.addEventListener("gone", () => fatal("Unknown experiment", "This experiment was deleted."));
    // A lease another annotator dropped frees a query without any visible change: look again now and then.
    fallback = setInterval(() => !current && next(), 15000);
  }

  function stopListening() {
    if (events) events.close();
    clearInterval(fallback);
    events = null;
  }

  function fatal(title, text) {
    stopListening();
    show("status-screen");
    $("status-title").textContent = title;
    $("status-text").textContent = text;
    $("waiting").hidden = true;
  }

  /* ---- the researcher's instructions: before the first query, and on demand (I or ?) ---- */
  let resumeAfter = false;
  let startAfter = false;

  function setInstructions(text) {
    instructions = text || "";
    $("instructions-text").textContent = instructions; // plain text, never HTML
    $("instructions-button").hidden = !instructions;
  }

  function openInstructions(first = false) {
    if (!instructions || $("instructions").open) return;
    startAfter = first;
    resumeAfter = !first && playing;
    if (resumeAfter) setPlaying(false);
    $("instructions-close").textContent = first ? "Start" : "Back to the clips";
    $("instructions").showModal();
  }

  $("instructions").addEventListener("close", () => {
    if (startAfter) {
      startAfter = false;
      localStorage.setItem(READ_KEY, name);
      next();
    } else if (resumeAfter && !$("query-screen").hidden) {
      setPlaying(true);
    }
  });
  $("instructions-button").addEventListener("click", () => openInstructions());

  /* The instructions come first, once per annotator and experiment in this browser; then the clips. */
  async function begin() {
    const r = await dapper.request("GET", `${api}/annotation?${query()}`).catch(() => null);
    if (r && r.status === 200) {
      setInstructions(r.data.instructions);
      if (instructions && localStorage.getItem(READ_KEY) !== name) {
        show("status-screen");
        $("status-title").textContent = "Welcome";
        $("status-text").textContent = "Please read the instructions first.";
        $("waiting").hidden = true;
        return openInstructions(true);
      }
    }
    next();
  }

  /* ---- who is answering ---- */
  function askName(message = "", needCode = false) {
    stopListening();
    show("name-screen");
    $("name-input").value = name;
    $("code-row").hidden = !needCode && !code;
    $("code-input").value = code;
    $("name-error").textContent = message;
    (name ? $("code-input") : $("name-input")).focus();
  }

  $("name-form").addEventListener("submit", (ev) => {
    ev.preventDefault();
    name = $("name-input").value.trim();
    code = $("code-input").value.trim();
    if (!name) return;
    localStorage.setItem("dapper.annotator", name);
    localStorage.setItem(`dapper.code.${EID}`, code);
    $("who").textContent = `Answering as ${name}`;
    begin();
  });
  $("change-name").addEventListener("click", () => askName());

  /* ---- controls ---- */
  for (const b of document.querySelectorAll(".answer")) b.addEventListener("click", () => answer(b.dataset.choice));
  $("undo").addEventListener("click", undo);
  $("skip").addEventListener("click", skip);
  $("play").addEventListener("click", () => setPlaying(!playing));
  $("scrub").addEventListener("input", () => seekAll(Number($("scrub").value) / 1000));
  $("scrub").addEventListener("pointerdown", () => {
    dragging = true;
    // Once the pointer lets go, the keys answer again instead of moving the bar (keyboard users keep its focus).
    window.addEventListener("pointerup", () => ((dragging = false), $("scrub").blur()), { once: true });
  });
  // A button pressed with the mouse gives its focus back, so that Space plays and pauses instead of pressing it again.
  $("query-screen").addEventListener("click", (ev) => {
    const b = ev.target.closest("button");
    if (b && ev.detail > 0) b.blur();
  });
  $("replay").addEventListener("click", restartAll);
  $("speed").value = String(speed);
  $("speed").addEventListener("change", () => {
    speed = Number($("speed").value);
    localStorage.setItem("dapper.speed", String(speed));
    restartAll();
  });

  function setShortcuts(on) {
    shortcuts = on;
    localStorage.setItem("dapper.shortcuts", on ? "on" : "off");
    document.body.classList.toggle("no-shortcuts", !on);
    $("shortcuts").checked = on;
  }
  $("shortcuts").addEventListener("change", () => setShortcuts($("shortcuts").checked));
  setShortcuts(shortcuts);

  // Space belongs to a focused control that uses it; the scrub bar does not.
  const OWNS_SPACE = "button, a[href], input:not([type=range]), select, textarea, summary, [contenteditable]";

  document.addEventListener("keydown", (ev) => {
    if ($("instructions").open) return; // the dialog's own keys: Escape or Enter closes it
    if (!shortcuts || ev.altKey || ev.ctrlKey || ev.metaKey) return;
    if (ev.key === " " && !ev.shiftKey && !$("query-screen").hidden && !ev.target.matches(OWNS_SPACE)) {
      ev.preventDefault(); // not a page scroll
      if (!ev.repeat) setPlaying(!playing);
      return;
    }
    if (ev.target.matches("input:not([type=checkbox]), select, textarea")) return;
    const key = ev.key.length === 1 ? ev.key.toLowerCase() : ev.key;
    if (key === "?" || (key === "i" && !ev.shiftKey)) {
      if (!instructions || ev.repeat) return;
      ev.preventDefault();
      return openInstructions();
    }
    if (ev.shiftKey || $("query-screen").hidden) return;
    if (key === "s") {
      ev.preventDefault();
      if (!ev.repeat) skip();
      return;
    }
    const choice = KEYS[ev.key];
    if (!choice) return;
    ev.preventDefault();
    answer(choice);
  });

  // A closed or abandoned tab hands its query back at once, so that another annotator need not wait for the lease.
  window.addEventListener("pagehide", () => {
    if (!current) return;
    const body = JSON.stringify({ annotator: name, code: code || null });
    navigator.sendBeacon(`/api/v1/queries/${current.query_id}/release`, new Blob([body], { type: "application/json" }));
  });

  if (name) {
    $("who").textContent = `Answering as ${name}`;
    begin();
  } else {
    askName();
  }
})();
