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
        const method = e.config.kind === "study" ? "study" : e.method; // a study runs no method
        const texts = [e.id, e.name, e.task, method, e.annotator, e.status,
          `${e.metrics.labels} / ${e.max_queries}`, dapper.num(e.metrics.min_d_pref)];
        for (const t of texts) row.insertCell().textContent = String(t);
        const links = row.insertCell();
        links.innerHTML = `<a href="/experiments/${e.id}">dashboard</a> · <a href="/label/${e.id}">label</a>`;
        return row;
      }),
    );
  }

  /* "body_height=50, body_incline=2" as {feature: f*}; a part that is not feature=number goes as text, for the
     server to refuse with its message. */
  function targets(text) {
    const out = {};
    for (const part of text.split(",").map((p) => p.trim()).filter(Boolean)) {
      const [name, value] = part.split("=").map((p) => p.trim());
      if (value === undefined || value === "" || isNaN(Number(value))) return text;
      out[name] = Number(value);
    }
    return out;
  }

  async function create(ev) {
    ev.preventDefault();
    const form = ev.target;
    const body = {
      name: form.elements.name.value,
      access_code: form.elements.access_code.value || null,
      instructions: form.elements.instructions.value,
    };
    // Each setting's input says its kind; an empty number is null, the server's "default".
    for (const input of form.querySelectorAll("[data-kind]")) {
      const v = input.value.trim();
      const kind = input.dataset.kind;
      if (kind === "bool") body[input.name] = input.checked;
      else if (kind === "int" || kind === "float") body[input.name] = v === "" ? null : Number(v);
      else if (kind === "threshold") body[input.name] = v !== "" && !isNaN(Number(v)) ? Number(v) : v;
      else if (kind === "targets") body[input.name] = v === "" ? null : targets(v);
      else body[input.name] = v;
    }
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
