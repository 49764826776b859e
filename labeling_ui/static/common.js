"use strict";
/* Helpers shared by the pages: JSON requests, the researcher's token, number and time formatting. */
window.dapper = (() => {
  const TOKEN_KEY = "dapper.token";

  // A token handed over in the link (#token=...) is kept and removed from the address bar.
  const fromLink = new URLSearchParams(location.hash.slice(1)).get("token");
  if (fromLink) {
    localStorage.setItem(TOKEN_KEY, fromLink);
    history.replaceState(null, "", location.pathname + location.search);
  }

  async function request(method, url, body, headers = {}) {
    const opts = { method, headers: { ...headers } };
    if (body !== undefined) {
      opts.headers["Content-Type"] = "application/json";
      opts.body = JSON.stringify(body);
    }
    const response = await fetch(url, opts);
    let data = null;
    if (response.status !== 204) {
      try {
        data = await response.json();
      } catch {
        data = null;
      }
    }
    return { status: response.status, data };
  }

  function detail(result) {
    if (result.status === 0) return "the server does not answer";
    return (result.data && result.data.detail) || `the server answered ${result.status}`;
  }

  /* Requests with the researcher's token; asks for it (once) when it is missing or refused. */
  async function researcher(method, url, body) {
    for (;;) {
      const token = localStorage.getItem(TOKEN_KEY) || "";
      const result = await request(method, url, body, token ? { Authorization: `Bearer ${token}` } : {});
      if (result.status !== 401) return result;
      await askToken(token ? "That token was refused." : "");
    }
  }

  let pendingAsk = null;
  function askToken(message) {
    if (pendingAsk) return pendingAsk;
    pendingAsk = new Promise((resolve) => {
      const dialog = document.createElement("div");
      dialog.className = "overlay";
      dialog.innerHTML = `<form class="card narrow" id="token-form">
          <h2>Researcher token</h2>
          <p>This page needs the token that <code>dapper up</code> or <code>dapper serve</code> printed
          (also in <code>DATA_DIR/api_token</code>). It stays in this browser.</p>
          <p class="error" role="alert"></p>
          <label for="token-input">Token</label>
          <input id="token-input" autocomplete="off" required>
          <button class="primary" type="submit">Continue</button></form>`;
      dialog.querySelector(".error").textContent = message;
      document.body.append(dialog);
      dialog.querySelector("input").focus();
      dialog.querySelector("form").addEventListener("submit", (ev) => {
        ev.preventDefault();
        localStorage.setItem(TOKEN_KEY, dialog.querySelector("input").value.trim());
        dialog.remove();
        pendingAsk = null;
        resolve();
      });
    });
    return pendingAsk;
  }

  /* A file behind the token (a figure, an export, a checkpoint), fetched with the header, as a Blob. */
  async function file(url) {
    const token = localStorage.getItem(TOKEN_KEY) || "";
    const response = await fetch(url, { headers: { Authorization: `Bearer ${token}` } });
    if (!response.ok) throw new Error(`download failed: ${response.status}`);
    return response.blob();
  }

  /* A file behind the token, saved under ``filename``. */
  async function download(url, filename) {
    const link = document.createElement("a");
    link.href = URL.createObjectURL(await file(url));
    link.download = filename;
    link.click();
    setTimeout(() => URL.revokeObjectURL(link.href), 10000);
  }

  function duration(seconds) {
    if (seconds === null || seconds === undefined || !isFinite(seconds)) return "—";
    const s = Math.max(0, Math.round(seconds));
    if (s < 60) return `${s} s`;
    if (s < 3600) return `${Math.floor(s / 60)} min ${String(s % 60).padStart(2, "0")} s`;
    return `${Math.floor(s / 3600)} h ${String(Math.floor((s % 3600) / 60)).padStart(2, "0")} min`;
  }

  function num(x, digits = 3) {
    return x === null || x === undefined || !isFinite(x) ? "—" : Number(x).toFixed(digits);
  }

  function percent(fraction) {
    return `${Math.round(100 * Math.min(1, Math.max(0, fraction || 0)))} %`;
  }

  return { request, detail, researcher, file, download, duration, num, percent };
})();
