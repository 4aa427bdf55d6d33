// The admin data page: polls its progress JSON while work is queued or running; no library.
"use strict";
(function () {
  const root = document.querySelector(".admin-data");
  if (!root) return;
  const url = root.dataset.progressUrl;
  const POLL_MS = 2000;

  function node(tag, attrs, text) {
    const el = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) el.setAttribute(k, String(v));
    if (text !== undefined) el.textContent = text;
    return el;
  }

  function progress(done, total) {
    const wrap = node("span", { class: "job-progress" });
    if (total) {
      const bar = node("progress", { max: total, value: done || 0 }, `${done || 0} of ${total}`);
      wrap.append(bar, " ", node("span", { class: "progress-label" }, `${done || 0} of ${total}`));
    } else if (done !== null && done !== undefined) {
      wrap.append(node("span", { class: "progress-label" }, `${done} done`));
    }
    return wrap;
  }

  function jobItem(job) {
    const li = node("li", { class: `job ${job.status}`, id: `data-job-${job.id}` });
    const head = node("div", { class: "job-head" });
    head.append(
      node("span", { class: "job-status" }, job.status), " ",
      node("strong", {}, `#${job.id} ${job.kind}`), " ",
      node("code", { class: "payload" }, JSON.stringify(job.payload)), " ",
      progress(job.progress_done, job.progress_total),
    );
    li.append(head);
    if (job.result) {
      const p = node("p", { class: "job-meta" }, "result ");
      p.append(node("code", {}, JSON.stringify(job.result)));
      li.append(p);
    }
    if (job.last_error) li.append(node("p", { class: "job-meta error" }, job.last_error));
    return li;
  }

  function show(data) {
    for (const dd of root.querySelectorAll("[data-count]")) {
      const v = data[dd.dataset.count];
      if (v !== undefined) dd.textContent = String(v);
    }
    const r = data.render;
    const bar = node("progress", { max: Math.max(1, r.trajectories), value: r.rendered }, `${r.rendered} of ${r.trajectories}`);
    const label = node("span", { class: "progress-label" },
      `${r.rendered} of ${r.trajectories} rendered · ${r.queued} queued · ${r.running} rendering · ${r.failed} failed`);
    document.getElementById("render-progress").replaceChildren(bar, " ", label);
    const list = document.getElementById("data-jobs");
    if (data.jobs.length) list.replaceChildren(...data.jobs.map(jobItem));
    document.getElementById("data-polling").textContent = data.active ? "Refreshing every 2 s while work is queued or running." : "";
    root.dataset.active = data.active ? "true" : "false";
  }

  async function refresh() {
    let data = null;
    try {
      const response = await fetch(url, { headers: { Accept: "application/json" }, credentials: "same-origin" });
      if (response.ok) data = await response.json();
      else if (response.status === 401 || response.status === 403) return; // logged out
    } catch (err) {
      // A dropped connection: keep what is shown and ask again at the next tick.
    }
    if (data) show(data);
    if (!data || data.active) setTimeout(refresh, POLL_MS);
  }

  // Nothing moves on an idle page: ask only while work is queued or running.
  if (root.dataset.active === "true") setTimeout(refresh, POLL_MS);
})();
