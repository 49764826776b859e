"use strict";
/* The annotator's page: lease a query, play the three clips in sync, send the answer, undo, wait for the trainer. */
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
  let events = null;
  let fallback = null;

  const videos = { reference: $("video-reference"), left: $("video-left"), right: $("video-right") };

  function show(screen) {
    for (const id of ["name-screen", "status-screen", "query-screen"]) $(id).hidden = id !== screen;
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

  /* ---- clips in sync: they start together, and when every clip has ended all restart at once ---- */
  function active() {
    return Object.values(videos).filter((v) => !v.hidden && v.getAttribute("src"));
  }

  function restartAll() {
    for (const v of active()) {
      v.currentTime = 0;
      v.playbackRate = speed;
      v.play().catch(() => {});
    }
  }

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
      if (active().every((x) => x.ended)) restartAll();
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
    for (const b of document.querySelectorAll(".answer")) b.disabled = !enabled;
  }

  function showQuery(q) {
    stopListening();
    current = q;
    if (lastAnswered && lastAnswered.batch !== q.batch) {
      lastAnswered = null; // a new batch: the last one is closed and its answers are final
      $("undo").hidden = true;
    }
    show("query-screen");
    $("batch-progress").textContent = `This batch: ${q.batch_answered} of ${q.batch_total} answered`;
    $("total-progress").textContent = `All answers: ${q.answered_total} of ${q.max_queries}`;
    setAnswering(true);
    showClips(q);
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

  async function answer(choice) {
    if (!current || busy) return;
    const q = current;
    busy = true;
    setAnswering(false);
    const button = document.querySelector(`.answer[data-choice="${choice}"]`);
    button.classList.add("pressed");
    setTimeout(() => button.classList.remove("pressed"), 250);
    try {
      const r = await dapper.request("POST", `/api/v1/queries/${q.query_id}/label`, {
        choice,
        annotator: name,
        code: code || null,
      });
      if (r.status === 200 || r.status === 201) {
        lastAnswered = { id: q.query_id, batch: q.batch };
        $("undo").hidden = false;
        toast(`Saved: ${CHOICE_TEXT[choice]}`);
      } else {
        toast(`Not saved: ${dapper.detail(r)}`);
      }
    } catch {
      toast("Connection lost: the answer was not saved, please answer again.");
      busy = false;
      setAnswering(true);
      return;
    }
    current = null;
    busy = false;
    next();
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
  function renderState(state) {
    const waiting = state.status === "running";
    $("status-title").textContent = {
      created: "Not started yet",
      running: "Training the next policy",
      paused: "Paused",
      finished: "Finished: thank you!",
      stopped: "Stopped",
      failed: "Stopped with an error",
    }[state.status];
    let text = waiting
      ? "Your answers so far are training a new robot policy; its clips come next."
      : `${state.status_text[0].toUpperCase()}${state.status_text.slice(1)}.`;
    if (state.status === "created" || state.status === "paused") text += " This page goes on by itself.";
    $("status-text").textContent = text;
    $("waiting").hidden = !waiting;
    $("phase").textContent = state.phase || "—";
    $("wait-fill").style.width = dapper.percent(state.progress).replace(" ", "");
    $("wait-bar").setAttribute("aria-valuenow", String(Math.round(100 * (state.progress || 0))));
    $("wait-percent").textContent = dapper.percent(state.progress);
    $("eta").textContent = dapper.duration(state.eta_s);
    $("status-total").textContent = `All answers: ${state.answered_total} of ${state.max_queries}`;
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
    next();
  });
  $("change-name").addEventListener("click", () => askName());

  /* ---- controls ---- */
  for (const b of document.querySelectorAll(".answer")) b.addEventListener("click", () => answer(b.dataset.choice));
  $("undo").addEventListener("click", undo);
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

  document.addEventListener("keydown", (ev) => {
    if (!shortcuts || ev.altKey || ev.ctrlKey || ev.metaKey || ev.shiftKey) return;
    if (ev.target.matches("input:not([type=checkbox]), select, textarea")) return;
    const choice = KEYS[ev.key];
    if (!choice || $("query-screen").hidden) return;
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
    next();
  } else {
    askName();
  }
})();
