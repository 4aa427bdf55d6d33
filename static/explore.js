// /explore: a room, its learned cost map, and the shortest and learned plans between two clicks.
// Vanilla JS over the JSON API (/api/v1/environments, /api/v1/models, .../costmap, /api/v1/plan).
"use strict";

(() => {
  const config = JSON.parse(document.getElementById("explore-config").textContent);
  const $ = (id) => document.getElementById(id);
  const roomSelect = $("room");
  const modelSelect = $("model");
  const weightInput = $("weight");
  const canvas = $("map");
  const hover = $("hover");
  const status = $("status");
  const plansList = $("plans");
  const keyInput = $("api-key");
  const ctx = canvas.getContext("2d");

  const COLOURS = { shortest: "#222222", learned: "#11a3d9" };
  const ACTIVITY_COLOURS = {
    walking: "#ff8c00", watching: "#c800c8", interacting: "#dc0000",
    sitting: "#006ea0", working: "#009600", reaching: "#c8c800", presence: "#777777",
  };
  const state = { spec: null, map: null, costImage: null, start: null, goal: null, plans: [], view: null };

  keyInput.value = localStorage.getItem("planit_api_key") || "";
  keyInput.addEventListener("change", () => {
    localStorage.setItem("planit_api_key", keyInput.value.trim());
  });

  async function api(path, options = {}) {
    const headers = Object.assign({ Accept: "application/json" }, options.headers || {});
    const key = keyInput.value.trim();
    if (key) headers.Authorization = `Bearer ${key}`;
    const response = await fetch(path, Object.assign({}, options, { headers, credentials: "same-origin" }));
    const body = await response.json().catch(() => ({}));
    if (!response.ok) {
      const error = new Error((body.error && body.error.message) || body.detail || response.statusText);
      error.status = response.status;
      throw error;
    }
    return body;
  }

  // -- geometry: metres <-> canvas pixels (CSS px), +y up ---------------------------------
  function layout() {
    const spec = state.spec;
    if (!spec) return;
    const xs = spec.room.outline.map((p) => p[0]);
    const ys = spec.room.outline.map((p) => p[1]);
    const x0 = Math.min(...xs), x1 = Math.max(...xs), y0 = Math.min(...ys), y1 = Math.max(...ys);
    const cssWidth = canvas.parentElement.clientWidth || 600;
    const margin = 12;
    const scale = (cssWidth - 2 * margin) / (x1 - x0);
    const cssHeight = Math.round((y1 - y0) * scale + 2 * margin);
    const dpr = window.devicePixelRatio || 1;
    canvas.width = Math.round(cssWidth * dpr);
    canvas.height = Math.round(cssHeight * dpr);
    canvas.style.height = `${cssHeight}px`;
    state.view = { x0, y1, scale, margin, dpr };
  }
  const px = (x, y) => {
    const v = state.view;
    return [(x - v.x0) * v.scale + v.margin, (v.y1 - y) * v.scale + v.margin];
  };
  const metres = (u, w) => {
    const v = state.view;
    return [(u - v.margin) / v.scale + v.x0, v.y1 - (w - v.margin) / v.scale];
  };

  function rectCorners(o) {
    const a = o.pose.theta - Math.PI / 2; // the footprint's x axis runs along the front edge
    const c = Math.cos(a), s = Math.sin(a), hw = o.width / 2, hd = o.depth / 2;
    return [[-hw, -hd], [hw, -hd], [hw, hd], [-hw, hd]].map(([u, w]) => [o.pose.x + u * c - w * s, o.pose.y + u * s + w * c]);
  }

  // -- the cost map as an image, one pixel per cell, flipped so +y is up -----------------
  function costColour(t) {
    // white -> yellow -> orange -> deep red, alpha rising with the cost
    const stops = [[255, 255, 204], [254, 204, 92], [253, 141, 60], [227, 26, 28], [128, 0, 38]];
    const x = Math.min(0.999, Math.max(0, t)) * (stops.length - 1);
    const i = Math.floor(x), f = x - i;
    const rgb = stops[i].map((c, k) => Math.round(c + f * (stops[i + 1][k] - c)));
    return [...rgb, Math.round(255 * Math.min(1, 0.15 + 0.85 * Math.sqrt(Math.max(0, t))))];
  }
  function buildCostImage(map) {
    const image = document.createElement("canvas");
    image.width = map.width;
    image.height = map.height;
    const g = image.getContext("2d");
    const data = g.createImageData(map.width, map.height);
    const top = map.max_cost > 0 ? map.max_cost : 1;
    for (let i = 0; i < map.height; i++) {
      const row = map.cost[i];
      const out = (map.height - 1 - i) * map.width; // row 0 is the lowest y
      for (let j = 0; j < map.width; j++) {
        const v = row[j] / top;
        if (v < 0.01) continue;
        data.data.set(costColour(v), 4 * (out + j));
      }
    }
    g.putImageData(data, 0, 0);
    return image;
  }

  function draw() {
    const spec = state.spec;
    if (!spec || !state.view) return;
    const v = state.view;
    ctx.setTransform(v.dpr, 0, 0, v.dpr, 0, 0);
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    ctx.beginPath();
    spec.room.outline.forEach(([x, y], k) => (k ? ctx.lineTo(...px(x, y)) : ctx.moveTo(...px(x, y))));
    ctx.closePath();
    ctx.fillStyle = "#f5f5f0";
    ctx.fill();
    if (state.map && state.costImage) {
      const m = state.map;
      const [u, w] = px(m.origin[0], m.origin[1] + m.height * m.resolution);
      ctx.save();
      ctx.imageSmoothingEnabled = false;
      ctx.globalAlpha = 0.85;
      ctx.drawImage(state.costImage, u, w, m.width * m.resolution * v.scale, m.height * m.resolution * v.scale);
      ctx.restore();
    }
    ctx.lineWidth = 3;
    ctx.strokeStyle = "#3c3c3c";
    ctx.stroke();
    for (const o of spec.objects) {
      if (o.type === "rug") continue;
      const corners = rectCorners(o).map(([x, y]) => px(x, y));
      ctx.beginPath();
      corners.forEach((p, k) => (k ? ctx.lineTo(...p) : ctx.moveTo(...p)));
      ctx.closePath();
      ctx.fillStyle = o.type === "door" || o.type === "window" ? "rgba(60,120,200,0.5)" : "rgba(120,110,100,0.55)";
      ctx.fill();
      ctx.lineWidth = 1;
      ctx.strokeStyle = "#333";
      ctx.stroke();
    }
    const humans = Object.fromEntries(spec.humans.map((h) => [h.id, h]));
    const things = Object.fromEntries(spec.objects.map((o) => [o.id, o.pose]));
    for (const a of spec.activities) {
      const h = humans[a.human].pose;
      const t = humans[a.target] ? humans[a.target].pose : things[a.target];
      ctx.setLineDash([6, 5]);
      ctx.lineWidth = 2;
      ctx.strokeStyle = ACTIVITY_COLOURS[a.type] || "#555";
      ctx.beginPath();
      ctx.moveTo(...px(h.x, h.y));
      ctx.lineTo(...px(t.x, t.y));
      ctx.stroke();
      ctx.setLineDash([]);
    }
    for (const h of spec.humans) {
      const [u, w] = px(h.pose.x, h.pose.y);
      const r = 0.2 * v.scale;
      ctx.beginPath();
      ctx.arc(u, w, r, 0, 2 * Math.PI);
      ctx.fillStyle = "#2828e6";
      ctx.fill();
      ctx.lineWidth = 2;
      ctx.strokeStyle = "#fff";
      ctx.stroke();
      const [tu, tw] = px(h.pose.x + 0.45 * Math.cos(h.pose.theta), h.pose.y + 0.45 * Math.sin(h.pose.theta));
      ctx.beginPath();
      ctx.moveTo(u, w);
      ctx.lineTo(tu, tw);
      ctx.strokeStyle = "#141414";
      ctx.lineWidth = 3;
      ctx.stroke();
    }
    for (const plan of state.plans) {
      ctx.beginPath();
      plan.path.forEach(([x, y], k) => (k ? ctx.lineTo(...px(x, y)) : ctx.moveTo(...px(x, y))));
      ctx.lineWidth = 4;
      ctx.strokeStyle = COLOURS[plan.kind];
      ctx.setLineDash(plan.kind === "shortest" ? [10, 6] : []);
      ctx.stroke();
      ctx.setLineDash([]);
    }
    for (const [point, colour] of [[state.start, "#2e9d4f"], [state.goal, "#d64545"]]) {
      if (!point) continue;
      const [u, w] = px(point[0], point[1]);
      ctx.beginPath();
      ctx.arc(u, w, 7, 0, 2 * Math.PI);
      ctx.fillStyle = colour;
      ctx.fill();
      ctx.lineWidth = 2;
      ctx.strokeStyle = "#fff";
      ctx.stroke();
    }
  }

  // -- what is under the pointer -------------------------------------------------------
  function describeInstance(instance) {
    if (!instance) return "no activity";
    if (instance.type === "presence") return `${instance.human}'s personal space`;
    return `${instance.type} (${instance.human} → ${instance.target})`;
  }
  function pointerMetres(event) {
    const rect = canvas.getBoundingClientRect();
    return metres(event.clientX - rect.left, event.clientY - rect.top);
  }
  function readout(x, y) {
    const m = state.map;
    if (!m) return;
    const j = Math.floor((x - m.origin[0]) / m.resolution);
    const i = Math.floor((y - m.origin[1]) / m.resolution);
    if (i < 0 || j < 0 || i >= m.height || j >= m.width) {
      hover.textContent = "Outside the room.";
      return;
    }
    const cost = m.cost[i][j];
    const who = m.responsible[i][j];
    const because = who >= 0 ? `, mostly from ${describeInstance(m.instances[who])}` : "";
    hover.textContent = `(${x.toFixed(2)}, ${y.toFixed(2)}) m: cost ${cost.toFixed(3)}${because}.`;
  }
  canvas.addEventListener("pointermove", (event) => {
    if (!state.view) return;
    readout(...pointerMetres(event));
  });

  // -- start, goal and the two plans ---------------------------------------------------
  canvas.addEventListener("click", (event) => {
    if (!state.view) return;
    const point = pointerMetres(event).map((c) => Math.round(c * 100) / 100);
    if (!state.start || state.goal) {
      state.start = point;
      state.goal = null;
      state.plans = [];
      plansList.replaceChildren();
      status.textContent = `Start at (${point[0]}, ${point[1]}). Now click a goal.`;
      draw();
      return;
    }
    state.goal = point;
    draw();
    planBoth();
  });
  $("reset").addEventListener("click", () => {
    Object.assign(state, { start: null, goal: null, plans: [] });
    plansList.replaceChildren();
    status.textContent = "Click a start, then a goal.";
    draw();
  });

  async function planOne(kind) {
    const body = {
      environment_id: roomSelect.value,
      start: state.start,
      goal: state.goal,
      planner: kind === "shortest" ? "shortest" : "grid",
      weight: Number(weightInput.value) || 0,
    };
    if (modelSelect.value) body.model_version = Number(modelSelect.value);
    const plan = await api("/api/v1/plan", {
      method: "POST",
      headers: { "Content-Type": "application/json" },
      body: JSON.stringify(body),
    });
    return Object.assign(plan, { kind });
  }
  async function planBoth() {
    status.textContent = "Planning…";
    plansList.replaceChildren();
    const asked = [state.start, state.goal, loading];
    const stale = () => asked[0] !== state.start || asked[1] !== state.goal || asked[2] !== loading;
    try {
      const plans = await Promise.all([planOne("shortest"), planOne("learned")]);
      if (stale()) return;
      state.plans = plans;
    } catch (error) {
      if (stale()) return;
      state.plans = [];
      status.textContent = error.status === 401
        ? "Planning needs an API key here: open “API key” below."
        : `No plan: ${error.message}`;
      if (error.status === 401) $("key-box").open = true;
      draw();
      return;
    }
    status.textContent = "Two plans from the start (green) to the goal (red):";
    for (const plan of state.plans) {
      const item = document.createElement("li");
      item.className = `plan ${plan.kind}`;
      item.dataset.kind = plan.kind;
      item.innerHTML = `<span class="swatch ${plan.kind}"></span> <strong></strong>: <span class="length"></span> m, cost <span class="cost"></span>`;
      item.querySelector("strong").textContent = plan.kind === "shortest" ? "shortest" : "learned cost";
      item.querySelector(".length").textContent = plan.length_m.toFixed(2);
      item.querySelector(".cost").textContent = plan.cost.toFixed(2);
      plansList.append(item);
    }
    draw();
  }

  // -- loading ---------------------------------------------------------------------------
  let loading = 0; // a later pick of room or model makes earlier answers stale
  async function loadRoom() {
    const id = roomSelect.value;
    if (!id) return;
    const mine = ++loading;
    Object.assign(state, { start: null, goal: null, plans: [], map: null, costImage: null });
    plansList.replaceChildren();
    status.textContent = "Click a start, then a goal.";
    const room = await api(`/api/v1/environments/${encodeURIComponent(id)}`);
    if (mine !== loading) return;
    state.spec = room.spec;
    layout();
    draw();
    const query = new URLSearchParams({ format: "json", resolution: String(config.resolution) });
    if (modelSelect.value) query.set("model_version", modelSelect.value);
    try {
      const map = await api(`/api/v1/environments/${encodeURIComponent(id)}/costmap?${query}`);
      if (mine !== loading) return;
      state.map = map;
      state.costImage = buildCostImage(map);
      hover.textContent = `Highest cost in this room: ${state.map.max_cost.toFixed(3)}. Hover over the room.`;
    } catch (error) {
      if (mine !== loading) return;
      hover.textContent = error.status === 404 ? "No model yet: the room is shown without a cost." : `No cost map: ${error.message}`;
    }
    canvas.dataset.ready = "true";
    draw();
  }

  async function init() {
    const rooms = [];
    let cursor = null;
    do {
      const query = new URLSearchParams({ limit: "100" });
      if (cursor) query.set("cursor", cursor);
      const page = await api(`/api/v1/environments?${query}`);
      rooms.push(...page.items);
      cursor = page.next;
    } while (cursor && rooms.length < config.max_rooms);
    for (const room of rooms) {
      roomSelect.append(new Option(`${room.id} — ${room.name || room.category}`, room.id));
    }
    let models = await api("/api/v1/models").catch(() => []);
    if (models.length && !models.some((m) => m.is_current)) {
      // The list is the newest 100: a current version older than those is asked for.
      const current = await api("/api/v1/models/latest").catch(() => null);
      if (current) models = [current, ...models];
    }
    for (const model of models) {
      const label = `version ${model.id}${model.is_current ? " (current)" : ""}`;
      modelSelect.append(new Option(label, String(model.id), model.is_current, model.is_current));
    }
    if (!models.length) modelSelect.append(new Option("no model yet", ""));
    if (!rooms.length) {
      status.textContent = "No rooms yet: generate some (planit envs generate).";
      return;
    }
    roomSelect.addEventListener("change", loadRoom);
    modelSelect.addEventListener("change", loadRoom);
    window.addEventListener("resize", () => { layout(); draw(); });
    await loadRoom();
  }

  init().catch((error) => { status.textContent = `Could not load: ${error.message}`; });
})();
