"use strict";
/* The experiment list and the form that creates one. */
(() => {
  const $ = (id) => document.getElementById(id);

  async function list() {
    let r;
    try {
      r = await dapper.researcher("GET", "/api/v1/experiments");
    } catch {
      $("list-error").textContent = "The server does not answer; retrying.";
      return;
    }
    if (r.status !== 200) {
      $("list-error").textContent = dapper.detail(r);
      return;
    }
    $("empty").hidden = r.data.length > 0;
    $("experiments").querySelector("tbody").replaceChildren(
      ...r.data.map((e) => {
        const row = document.createElement("tr");
        const texts = [e.id, e.name, e.task, e.method, e.annotator, e.status,
          `${e.metrics.labels} / ${e.max_queries}`, dapper.num(e.metrics.min_d_pref)];
        for (const t of texts) row.insertCell().textContent = String(t);
        const links = row.insertCell();
        links.innerHTML = `<a href="/experiments/${e.id}">dashboard</a> · <a href="/label/${e.id}">label</a>`;
        return row;
      }),
    );
  }

  async function create(ev) {
    ev.preventDefault();
    const form = ev.target;
    const data = Object.fromEntries(new FormData(form));
    const body = {
      ...data,
      seed: Number(data.seed),
      max_queries: Number(data.max_queries),
      queries_per_iteration: Number(data.queries_per_iteration),
      threshold: isNaN(Number(data.threshold)) || data.threshold === "" ? data.threshold : Number(data.threshold),
      access_code: data.access_code || null,
    };
    const r = await dapper.researcher("POST", "/api/v1/experiments", body).catch(() => ({ status: 0, data: null }));
    if (r.status !== 201) {
      $("form-error").textContent = dapper.detail(r);
      return;
    }
    if ($("f-start").checked) {
      const started = await dapper.researcher("POST", `/api/v1/experiments/${r.data.id}/start`);
      if (started.status !== 200) {
        $("form-error").textContent = dapper.detail(started);
        return;
      }
    }
    location.href = `/experiments/${r.data.id}`;
  }

  if ($("experiments")) {
    list();
    setInterval(list, 5000);
  }
  if ($("new-experiment")) $("new-experiment").addEventListener("submit", create);
})();
