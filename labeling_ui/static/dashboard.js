"use strict";
/* The researcher's dashboard: state and controls, plots that follow the iterations, clips, queries, policies. */
(() => {
  const $ = (id) => document.getElementById(id);
  const EID = Number($("dashboard").dataset.experiment);
  const api = `/api/v1/experiments/${EID}`;
  const CATALOGUE = JSON.parse($("catalogue").textContent);
  const ALLOWED = {
    start: ["created"],
    pause: ["running"],
    resume: ["paused", "failed"],
    stop: ["created", "running", "paused"],
  };
  let experiment = null;
  let seen = null; // what the plots were drawn from: iterations, labels, status

  function cell(row, text) {
    const td = document.createElement("td");
    td.textContent = text;
    row.append(td);
    return td;
  }

  function featureText(features, names) {
    return names.map((n) => `${n} ${dapper.num(features[n], 2)}`).join(", ");
  }

  const isStudy = (e) => e.config.kind === "study";

  function showFacts(list, facts) {
    list.replaceChildren(
      ...Object.entries(facts).flatMap(([k, v]) => {
        const dt = document.createElement("dt");
        const dd = document.createElement("dd");
        dt.textContent = k;
        dd.textContent = String(v);
        return [dt, dd];
      }),
    );
  }

  function renderOverview(e) {
    $("exp-name").textContent = e.name || `Experiment ${e.id}`;
    $("exp-status").textContent = e.status;
    $("exp-status").className = `status ${e.status}`;
    const m = e.metrics;
    const annotator = e.annotator === "human" ? "human" : `${e.annotator} (threshold ${e.threshold})`;
    const source = e.config.threshold_source ? ` from ${e.config.threshold_source}` : "";
    const labels = `${m.labels} of ${e.max_queries} (${m.pending} waiting)`;
    const facts = isStudy(e)
      ? { kind: "study", task: e.task, grid: e.config.study_grid, pairs: e.config.study_pairs, annotator,
          "labels per pair": e.config.labels_per_query, preset: e.preset, seed: e.seed,
          labels: `${m.labels} of ${e.max_queries * e.config.labels_per_query} (${m.pending} pairs waiting)` }
      : { task: e.task, method: e.method, annotator: annotator + source, preset: e.preset, seed: e.seed, labels,
          iterations: m.iterations, "d_pref (latest / min)": `${dapper.num(m.d_pref)} / ${dapper.num(m.min_d_pref)}`,
          "discrimination rate": dapper.num(m.discriminable_rate, 2) };
    showFacts($("facts"), facts);
    $("study").hidden = !isStudy(e);
    for (const section of document.querySelectorAll(".loop-only")) section.hidden = isStudy(e);
    $("exp-phase").textContent = e.phase || "—";
    $("exp-percent").textContent = dapper.percent(e.progress);
    $("exp-fill").style.width = dapper.percent(e.progress).replace(" ", "");
    $("exp-eta").textContent = dapper.duration(e.eta_s);
    $("exp-message").textContent = e.message || "";
    for (const b of document.querySelectorAll("[data-action]")) b.disabled = !ALLOWED[b.dataset.action].includes(e.status);
  }

  function drawCurves(iterations) {
    const line = (key) => iterations.map((it) => ({ x: it.queries, y: it[key], title: `iteration ${it.iteration}` }));
    plots.chart($("plot-dpref"), {
      title: "d_pref against queries",
      x: { label: "queries", min: 0 },
      y: { label: "d_pref", min: 0 },
      series: [
        { name: "d_pref", color: "#2358c4", kind: "line", points: line("d_pref") },
        { name: "min d_pref", color: "#e67e22", kind: "line", dash: "4 3", points: line("min_d_pref") },
      ],
      hlines: [{ at: CATALOGUE.convergence, label: `converged < ${CATALOGUE.convergence}` }],
    });
    plots.chart($("plot-disc"), {
      title: "discrimination rate",
      x: { label: "queries", min: 0 },
      y: { label: "discriminable labels", min: 0, max: 1 },
      series: [
        { name: "per iteration", color: "#1f8a4c", kind: "line", points: line("discriminable_rate") },
        { name: "cumulative", color: "#8e44ad", kind: "line", dash: "4 3",
          points: line("discriminable_rate_cumulative") },
      ],
    });
  }

  /* A task of one's own carries its targets in the experiment's config; the paper's come from the catalogue. */
  const taskTargets = (experiment) => experiment.config.targets || CATALOGUE.tasks[experiment.task];

  function drawFeatures(policies, targets) {
    const names = Object.keys(targets);
    const [a, b] = names.length > 1 ? names : [names[0], names[0]];
    const fa = CATALOGUE.features[a];
    const fb = CATALOGUE.features[b];
    const last = Math.max(1, ...policies.map((p) => p.iteration));
    const point = (p, color) => ({
      x: p.features[a],
      y: p.features[b],
      color,
      title: `${p.key}: ${featureText(p.features, names)}`,
    });
    plots.chart($("plot-features"), {
      title: "policies in the feature plane",
      x: { label: `${a} [${fa.unit}]`, min: fa.low, max: fa.high },
      y: { label: `${b} [${fb.unit}]`, min: fb.low, max: fb.high },
      series: [
        { name: "seed", color: "#888", kind: "cross", points: policies.filter((p) => p.kind === "seed").map((p) => point(p)) },
        { name: "grid", color: "#888", kind: "cross", points: policies.filter((p) => p.kind === "grid").map((p) => point(p)) },
        { name: "reference", color: "#c0392b", kind: "cross",
          points: policies.filter((p) => p.kind === "reference").map((p) => point(p)) },
        { name: "probe", color: "#e67e22", kind: "cross",
          points: policies.filter((p) => p.kind === "probe").map((p) => point(p)) },
        { name: "learned", color: plots.ramp(1), kind: "dots",
          points: policies.filter((p) => p.kind === "learned").map((p) => point(p, plots.ramp(p.iteration / last))) },
      ].filter((s) => (isStudy(experiment) ? ["grid", "reference"] : ["seed", "reference", "probe", "learned"]).includes(s.name)),
      vlines: [{ at: targets[a], label: "f*" }],
      hlines: [{ at: targets[b] }],
    });
  }

  function drawQueries(queries, names) {
    const body = $("queries").querySelector("tbody");
    body.replaceChildren(
      ...queries.slice(-30).reverse().map((q) => {
        const row = document.createElement("tr");
        cell(row, q.id);
        cell(row, q.iteration);
        cell(row, `${q.policy_x}: ${featureText(q.features_x, names)}`);
        cell(row, `${q.policy_i}: ${featureText(q.features_i, names)}`);
        cell(row, q.status);
        cell(row, q.y === null ? "—" : q.y);
        cell(row, q.annotator || "—");
        return row;
      }),
    );
    const latest = [...queries].reverse().find((q) => q.clip_x_url && q.clip_i_url);
    if (!latest) return;
    const box = document.createElement("div");
    box.className = "clips-row";
    for (const [key, url, features] of [
      [latest.policy_x, latest.clip_x_url, latest.features_x],
      [latest.policy_i, latest.clip_i_url, latest.features_i],
    ]) {
      const figure = document.createElement("figure");
      figure.className = "clip";
      const video = document.createElement("video");
      Object.assign(video, { src: url, muted: true, loop: true, autoplay: true, playsInline: true, controls: true });
      const caption = document.createElement("figcaption");
      caption.textContent = `${key}: ${featureText(features, names)}`;
      figure.append(video, caption);
      box.append(figure);
    }
    const note = document.createElement("p");
    note.className = "muted";
    note.textContent = `Query ${latest.id} (iteration ${latest.iteration}), ${latest.status}` +
      (latest.y === null ? "" : `, y = ${latest.y}`);
    $("latest").replaceChildren(box, note);
  }

  function drawPolicies(policies, names) {
    const body = $("policies").querySelector("tbody");
    body.replaceChildren(
      ...policies.map((p) => {
        const row = document.createElement("tr");
        cell(row, p.id);
        cell(row, p.key);
        cell(row, p.kind);
        cell(row, p.iteration);
        cell(row, dapper.num(p.d_pref));
        cell(row, featureText(p.features, names));
        const actions = cell(row, "");
        const get = document.createElement("button");
        get.className = "link";
        get.textContent = "checkpoint";
        get.addEventListener("click", () => dapper.download(p.checkpoint_url, `${p.key}.pt`).catch(showError));
        const view = document.createElement("button");
        view.className = "link";
        view.textContent = "3D view";
        view.addEventListener("click", () => {
          $("view-command").textContent = `dapper view --experiment ${EID} --policy ${p.id}`;
          $("view-command").scrollIntoView({ block: "center" });
          $("view-link").hidden = false;
        });
        actions.append(get, " · ", view);
        return row;
      }),
    );
  }

  function drawAnnotators(figures) {
    const annotators = figures.annotators;
    $("annotators-empty").hidden = annotators.length > 0;
    $("agreement").textContent = figures.queries_with_several_labels
      ? `Krippendorff's α ${dapper.num(figures.krippendorff_alpha)} over ${figures.queries_with_several_labels} ` +
        "queries with several labels."
      : "";
    $("annotators").querySelector("tbody").replaceChildren(
      ...annotators.map((a) => {
        const row = document.createElement("tr");
        cell(row, a.name);
        cell(row, a.labels);
        cell(row, `${Math.round(100 * a.cant_decide_share)} %`);
        cell(row, a.median_response_ms === null ? "–" : `${(a.median_response_ms / 1000).toFixed(1)} s`);
        cell(row, a.skips);
        cell(row, a.agreement === null ? "–" : `${Math.round(100 * a.agreement)} %`);
        cell(row, a.check_accuracy === null ? "–" : `${Math.round(100 * a.check_accuracy)} % of ${a.checks}`);
        cell(row, new Date(a.last_label_at).toLocaleString());
        return row;
      }),
    );
  }

  /* A study's fit to every answer, each annotator's, and its figure (fitted by the server from the labels). */
  async function drawStudy() {
    const r = await dapper.researcher("GET", `${api}/study`);
    const body = $("study-annotators").querySelector("tbody");
    if (r.status !== 200) {
      $("study-status").textContent = dapper.detail(r);
      $("study-facts").replaceChildren();
      $("study-figure").hidden = true;
      body.replaceChildren();
      return;
    }
    const fit = r.data;
    const interval = (f) => (f.interval ? `${dapper.num(f.interval[0])}–${dapper.num(f.interval[1])}` : "—");
    $("study-status").textContent = `Fitted to ${fit.answers} of ${fit.answers_asked} answers.`;
    showFacts($("study-facts"), {
      "threshold t": dapper.num(fit.threshold),
      "95 % interval": interval(fit),
      scale: dapper.num(fit.scale),
      "wrong share above t": dapper.num(fit.wrong_share, 2),
      "pairs answered": `${fit.pairs} of ${fit.pairs_asked}`,
      "decided answers": `${fit.decided} of ${fit.answers}`,
    });
    body.replaceChildren(
      ...Object.entries(fit.annotators).map(([name, f]) => {
        const row = document.createElement("tr");
        cell(row, name);
        cell(row, f.threshold === null ? `— (${f.unfitted})` : dapper.num(f.threshold));
        cell(row, interval(f));
        cell(row, f.answers);
        cell(row, f.decided);
        cell(row, dapper.num(f.wrong_share, 2));
        return row;
      }),
    );
    const old = $("study-figure").src;
    $("study-figure").src = URL.createObjectURL(await dapper.file(fit.figure_url));
    $("study-figure").hidden = false;
    if (old) URL.revokeObjectURL(old);
  }

  function showError(err) {
    $("exp-error").textContent = err instanceof Error ? err.message : String(err);
  }

  async function get(url) {
    const r = await dapper.researcher("GET", url);
    if (r.status !== 200) throw new Error(dapper.detail(r));
    return r.data;
  }

  let refreshing = false; // one refresh at a time: a study's fit can take longer than the refresh interval

  async function refresh() {
    if (refreshing) return;
    refreshing = true;
    try {
      experiment = await get(api);
      $("exp-error").textContent = "";
      renderOverview(experiment);
      const key = `${experiment.metrics.iterations}/${experiment.metrics.labels}/${experiment.metrics.pending}`;
      if (key === seen) return;
      const [iterations, policies, queries, annotators] = await Promise.all([
        get(`${api}/iterations`),
        get(`${api}/policies`),
        get(`${api}/queries`),
        get(`${api}/annotators`),
      ]);
      const names = Object.keys(taskTargets(experiment));
      drawCurves(iterations);
      drawFeatures(policies, taskTargets(experiment));
      drawQueries(queries, names);
      drawPolicies(policies, names);
      drawAnnotators(annotators);
      if (isStudy(experiment)) await drawStudy();
      seen = key;
    } catch (err) {
      showError(err);
    } finally {
      refreshing = false;
    }
  }

  for (const b of document.querySelectorAll("[data-action]")) {
    b.addEventListener("click", async () => {
      const r = await dapper.researcher("POST", `${api}/${b.dataset.action}`).catch((err) => ({ status: 0, err }));
      if (r.status !== 200) showError(r.err || dapper.detail(r));
      refresh();
    });
  }
  $("export").addEventListener("click", () =>
    dapper.download(`${api}/export`, `experiment_${EID}_labels.jsonl`).catch(showError),
  );

  $("view-url").href = `${location.protocol}//${location.hostname}:8080/`;
  refresh();
  setInterval(refresh, 2000);
})();
