// The admin overview's two charts (inline SVG bars) and its polling; no library.
"use strict";
(function () {
  const root = document.querySelector(".admin-overview");
  if (!root) return;
  const url = root.dataset.overviewUrl;
  const SVG = "http://www.w3.org/2000/svg";
  const POLL_MS = 5000;

  function el(name, attrs, text) {
    const node = document.createElementNS(SVG, name);
    for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, String(v));
    if (text !== undefined) node.textContent = text;
    return node;
  }

  function titled(node, text) {
    node.appendChild(el("title", {}, text));
    return node;
  }

  // Stacked bars, one per hour: crowd, simulated, imported.
  function drawLabels(hours) {
    const width = 480, height = 140, bottom = 16, top = 12;
    const max = Math.max(1, ...hours.map((h) => h.crowd + h.simulated + h.imported));
    const step = width / hours.length;
    const svg = el("svg", { viewBox: `0 0 ${width} ${height}`, role: "img", "aria-label": "Label submissions per hour" });
    hours.forEach((h, i) => {
      let y = height - bottom;
      for (const source of ["crowd", "simulated", "imported"]) {
        const n = h[source];
        if (!n) continue;
        const bar = ((height - bottom - top) * n) / max;
        y -= bar;
        const hour = h.hour.slice(0, 13).replace("T", " ") + ":00";
        svg.appendChild(titled(el("rect", { class: source, x: i * step + 1, y, width: Math.max(1, step - 2), height: bar }), `${hour}: ${n} ${source}`));
      }
    });
    svg.appendChild(el("text", { class: "axis", x: 0, y: height - 3 }, "48 h ago"));
    svg.appendChild(el("text", { class: "axis", x: width, y: height - 3, "text-anchor": "end" }, "now"));
    svg.appendChild(el("text", { class: "axis", x: 0, y: 11 }, `max ${max}/h`));
    return svg;
  }

  // One horizontal bar: rendered, pending (queued + running), failed, the rest not rendered.
  function drawRender(r) {
    const width = 480, height = 48;
    const total = Math.max(1, r.trajectories, r.rendered + r.queued + r.running + r.failed);
    const parts = [
      ["rendered", r.rendered, "rendered"],
      ["pending", r.queued + r.running, "pending"],
      ["failed", r.failed, "failed"],
    ];
    const svg = el("svg", { viewBox: `0 0 ${width} ${height}`, role: "img", "aria-label": `${r.rendered} of ${r.trajectories} videos rendered` });
    svg.appendChild(el("rect", { class: "missing", x: 0, y: 0, width, height: 24, rx: 4 }));
    let x = 0;
    for (const [cls, n, word] of parts) {
      if (!n) continue;
      const w = (width * n) / total;
      svg.appendChild(titled(el("rect", { class: cls, x, y: 0, width: w, height: 24 }), `${n} ${word}`));
      x += w;
    }
    const text = `${r.rendered} of ${r.trajectories} rendered · ${r.queued + r.running} pending · ${r.failed} failed`;
    svg.appendChild(el("text", { class: "axis", x: 0, y: 43 }, text));
    return svg;
  }

  function value(data, path) {
    if (path === "annotators") return Object.values(data.annotators).reduce((a, b) => a + b, 0);
    if (path === "render.pending") return data.render.queued + data.render.running;
    return path.split(".").reduce((o, k) => (o == null ? undefined : o[k]), data);
  }

  function show(data) {
    for (const dd of root.querySelectorAll("[data-count]")) {
      const v = value(data, dd.dataset.count);
      if (v !== undefined) dd.textContent = String(v);
    }
    document.getElementById("labels-chart").replaceChildren(drawLabels(data.labels_per_hour));
    document.getElementById("render-chart").replaceChildren(drawRender(data.render));
    const at = document.getElementById("generated-at");
    at.dateTime = data.generated_at;
    at.textContent = data.generated_at.slice(0, 19).replace("T", " ") + " UTC";
    document.getElementById("polling").textContent = data.active ? "· refreshing every 5 s while jobs are queued or running" : "";
  }

  async function refresh() {
    let data = null;
    try {
      const response = await fetch(url, { headers: { Accept: "application/json" }, credentials: "same-origin" });
      if (response.ok) data = await response.json();
      else if (response.status === 401 || response.status === 403) return; // logged out: stop asking
    } catch (err) {
      // A dropped connection: keep the last numbers and try again at the next tick.
    }
    if (data) show(data);
    // Poll only while work is moving; an idle dashboard asks nothing more.
    if (!data || data.active) setTimeout(refresh, POLL_MS);
  }

  refresh();
})();
