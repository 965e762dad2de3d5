// delibctl ui: live progress without a reload. Polls /api/progress (the page's row, or every
// row on the studies page) and updates the counts, bars and status badges in place.
"use strict";
(function () {
  const body = document.body;
  if (!body.hasAttribute("data-progress")) return;
  const study = body.getAttribute("data-progress");
  const every = Number(body.getAttribute("data-poll-ms")) || 2000;
  const url = "/api/progress" + (study ? "?study=" + encodeURIComponent(study) : "");
  const live = document.getElementById("live");

  function setBadge(el, status, stale) {
    if (!el) return;
    const shown = stale ? "stale" : status;
    el.textContent = stale ? "running (no heartbeat)" : status;
    el.className = "badge status-" + shown;
  }

  function setProgress(scope, done, planned) {
    const count = scope.querySelector("[data-count]");
    if (count) count.textContent = done + "/" + planned;
    const bar = scope.querySelector("[data-bar]");
    if (bar) { bar.max = planned || 1; bar.value = done; bar.title = done + " of " + planned + " trials"; }
  }

  function rows(data) {
    for (const tr of document.querySelectorAll("tr[data-row]")) {
      const row = data.rows[tr.getAttribute("data-row")];
      if (!row) continue;
      setProgress(tr, row.done, row.planned);
      setBadge(tr.querySelector("[data-status]"), row.status, false);
    }
  }

  function runs(data) {
    if (!body.hasAttribute("data-run-page")) setBadge(document.querySelector("h1 [data-status]"), data.status, false);
    const total = document.getElementById("total");
    if (total) setProgress(total.parentElement, data.done, data.planned);
    let missing = false;
    for (const run of data.runs) {
      const tr = document.querySelector('tr[data-run="' + run.id + '"]');
      if (!tr) { missing = missing || !body.hasAttribute("data-run-page"); continue; }
      setProgress(tr, run.done, run.planned);
      setBadge(tr.querySelector("[data-status]"), run.status, run.stale);
      const pct = tr.querySelector("[data-intercepted]");
      if (pct) pct.textContent = run.intercepted_pct === null ? "-" : String(run.intercepted_pct);
      const updated = tr.querySelector("[data-updated]");
      if (updated) updated.textContent = run.updated;
    }
    if (missing && live) live.textContent = "new runs: reload to list them";
  }

  async function poll() {
    // A request that never answers must not end the polling: it is given up after five polls'
    // time and the next poll asks again.
    const abort = new AbortController();
    const timer = window.setTimeout(() => abort.abort(), every * 5);
    try {
      const response = await fetch(url, { credentials: "same-origin", cache: "no-store", signal: abort.signal });
      if (response.ok) {
        const data = await response.json();
        if (data.rows) rows(data);
        if (data.runs) runs(data);
        if (live && !live.textContent.startsWith("new")) live.textContent = "live · " + new Date().toLocaleTimeString();
      }
    } catch (e) {
      if (live) live.textContent = "not connected (the server stopped?)";
    } finally {
      window.clearTimeout(timer);
    }
    window.setTimeout(poll, every);
  }
  window.setTimeout(poll, every);
})();
