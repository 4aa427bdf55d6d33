// /models/heatcloud: a manipulation scene's learned cost over its 3-D workspace, for one held axis.
// A point cloud on a canvas, turned by dragging (or the arrow keys), and a horizontal slice at
// the height the slider picks, drawn from above. Vanilla JS over
// GET /api/v1/manipulation/scenes/{id}/heatcloud; nothing from outside this origin.
"use strict";

(() => {
  const config = JSON.parse(document.getElementById("heatcloud-config").textContent);
  const $ = (id) => document.getElementById(id);
  const sceneSelect = $("scene");
  const versionSelect = $("version");
  const axisSelect = $("axis");
  const quantileSelect = $("quantile");
  const heightInput = $("height");
  const status = $("status");
  const cloud = $("cloud");
  const slice = $("slice");
  const cloudCtx = cloud.getContext("2d");
  const sliceCtx = slice.getContext("2d");

  // Inferno's colours at six evenly spaced stops (matplotlib's, as opencv's COLORMAP_INFERNO).
  const INFERNO = [[0, 0, 4], [66, 10, 104], [147, 38, 103], [221, 81, 58], [252, 165, 10], [252, 255, 164]];
  const SLICE_PX = 320;  // the slice's longer side at most, canvas pixels
  const UNREACHABLE = "rgb(190, 190, 190)";
  const DRAG_RAD_PER_PX = 0.01;
  const KEY_STEP_RAD = 0.1;
  const PITCH_MIN = -0.2, PITCH_MAX = 1.5;

  const state = { data: null, yaw: -0.5, pitch: 0.6, k: 0, pending: false, shown: [] };

  function colour(t) {
    const x = Math.min(Math.max(Number.isFinite(t) ? t : 0, 0), 1) * (INFERNO.length - 1);
    const i = Math.min(Math.floor(x), INFERNO.length - 2);
    const f = x - i;
    const c = INFERNO[i].map((a, n) => Math.round(a + f * (INFERNO[i + 1][n] - a)));
    return `rgb(${c[0]}, ${c[1]}, ${c[2]})`;
  }

  function option(select, value, text) {
    const o = document.createElement("option");
    o.value = value;
    o.textContent = text;
    select.appendChild(o);
  }

  for (const id of config.scenes) option(sceneSelect, id, id);
  option(versionSelect, "", "current");
  for (const v of config.versions) option(versionSelect, String(v.id), `version ${v.id}${v.current ? " (current)" : ""}`);
  for (const a of config.axes) option(axisSelect, a, `pointing ${a.startsWith("-") ? "−" + a.slice(1) : "+" + a}`);
  if (config.scene) sceneSelect.value = config.scene;
  if (config.version !== null) versionSelect.value = String(config.version);

  async function load() {
    const scene = sceneSelect.value;
    if (!scene) {
      status.textContent = "No manipulation scene is stored yet: `planit manipulation generate`.";
      return;
    }
    const params = new URLSearchParams({ axis: axisSelect.value, cell_m: String(config.cell_m) });
    if (versionSelect.value) params.set("model_version", versionSelect.value);
    status.textContent = "Loading…";
    cloud.dataset.ready = "false";
    const response = await fetch(`/api/v1/manipulation/scenes/${encodeURIComponent(scene)}/heatcloud?${params}`,
      { headers: { Accept: "application/json" }, credentials: "same-origin" });
    const body = await response.json().catch(() => ({}));
    if (!response.ok) {
      state.data = null;
      status.textContent = body.detail || `The heat cloud could not be loaded (${response.status}).`;
      return;
    }
    state.data = body;
    const nz = body.shape[2];
    heightInput.max = String(nz - 1);
    state.k = Math.min(state.k, nz - 1);
    if (heightInput.dataset.touched !== "true") state.k = Math.floor(nz / 2);
    heightInput.value = String(state.k);
    const nReach = body.reachable.filter(Boolean).length;
    status.textContent = `Model version ${body.model_version}, ${body.shape.join(" × ")} cells of ${body.cell_m} m, ` +
      `${nReach} within reach; highest cost ${body.max.toPrecision(3)}.`;
    $("scale-top").textContent = `0 … ${body.max.toPrecision(3)}`;
    select();
    draw();
  }

  // The reachable cells at or above the chosen quantile of the reachable cells' cost.
  function select() {
    const d = state.data;
    const reach = [];
    for (let n = 0; n < d.values.length; n++) if (d.reachable[n]) reach.push(d.values[n]);
    reach.sort((a, b) => a - b);
    const q = Number(quantileSelect.value);
    const threshold = reach.length ? reach[Math.min(reach.length - 1, Math.floor(q * reach.length))] : Infinity;
    const [nx, ny, nz] = d.shape;
    state.shown = [];
    for (let i = 0; i < nx; i++) for (let j = 0; j < ny; j++) for (let k = 0; k < nz; k++) {
      const n = (i * ny + j) * nz + k;
      if (d.reachable[n] && d.values[n] >= threshold) state.shown.push([i, j, k, n]);
    }
  }

  function draw() {
    state.pending = false;
    if (!state.data) return;
    drawCloud();
    drawSlice();
    cloud.dataset.yaw = state.yaw.toFixed(3);
    cloud.dataset.pitch = state.pitch.toFixed(3);
    slice.dataset.k = String(state.k);
    cloud.dataset.ready = "true";
  }

  function schedule() {
    if (!state.pending) {
      state.pending = true;
      requestAnimationFrame(draw);
    }
  }

  // -- the cloud: an orthographic view turned by yaw (about z) and pitch (looking down) -------
  function camera() {
    const { yaw, pitch } = state;
    const f = [Math.sin(yaw) * Math.cos(pitch), Math.cos(yaw) * Math.cos(pitch), -Math.sin(pitch)];
    const r = [Math.cos(yaw), -Math.sin(yaw), 0];
    const u = [Math.sin(yaw) * Math.sin(pitch), Math.cos(yaw) * Math.sin(pitch), Math.cos(pitch)];
    const [lo, hi] = state.data.scene.workspace;
    const centre = lo.map((a, n) => (a + hi[n]) / 2);
    const diagonal = Math.hypot(...lo.map((a, n) => hi[n] - a));
    const scale = 0.9 * Math.min(cloud.width, cloud.height) / diagonal;
    return (p) => {
      const d = p.map((a, n) => a - centre[n]);
      const dot = (v) => d[0] * v[0] + d[1] * v[1] + d[2] * v[2];
      return [cloud.width / 2 + scale * dot(r), cloud.height / 2 - scale * dot(u), dot(f), scale];
    };
  }

  function polygon(ctx, points, stroke, width) {
    ctx.beginPath();
    points.forEach(([x, y], n) => (n ? ctx.lineTo(x, y) : ctx.moveTo(x, y)));
    ctx.closePath();
    ctx.strokeStyle = stroke;
    ctx.lineWidth = width;
    ctx.stroke();
  }

  function drawCloud() {
    const d = state.data;
    const ctx = cloudCtx;
    const project = camera();
    const [xs, ys, zs] = d.ticks;
    ctx.fillStyle = "#ffffff";
    ctx.fillRect(0, 0, cloud.width, cloud.height);
    const s = d.scene.surface;
    const [cx, cy] = s.center, hx = s.size[0] / 2, hy = s.size[1] / 2;
    const rect = (z) => [[cx - hx, cy - hy, z], [cx + hx, cy - hy, z], [cx + hx, cy + hy, z], [cx - hx, cy + hy, z]];
    polygon(ctx, rect(s.height).map(project), "#999999", 2);
    const [lo, hi] = d.scene.workspace;
    const z = zs[state.k];
    polygon(ctx, [[lo[0], lo[1], z], [hi[0], lo[1], z], [hi[0], hi[1], z], [lo[0], hi[1], z]].map(project), "#11a3d9", 1.5);
    const points = state.shown.map(([i, j, k, n]) => {
      const [px, py, depth, scale] = project([xs[i], ys[j], zs[k]]);
      return { px, py, depth, scale, k, value: d.values[n] };
    });
    points.sort((a, b) => b.depth - a.depth);
    const top = d.max > 0 ? d.max : 1;
    for (const p of points) {
      const inSlice = p.k === state.k;
      const radius = Math.max(1.5, d.cell_m * p.scale * (inSlice ? 0.5 : 0.38));
      ctx.globalAlpha = inSlice ? 1 : 0.75;
      ctx.fillStyle = colour(p.value / top);
      ctx.beginPath();
      ctx.arc(p.px, p.py, radius, 0, 2 * Math.PI);
      ctx.fill();
      if (inSlice) {
        ctx.strokeStyle = "#11a3d9";
        ctx.lineWidth = 1;
        ctx.stroke();
      }
    }
    ctx.globalAlpha = 1;
    for (const head of d.heads) {
      const [px, py, , scale] = project(head);
      ctx.beginPath();
      ctx.arc(px, py, 0.1 * scale, 0, 2 * Math.PI);
      ctx.strokeStyle = "#28a0c8";
      ctx.lineWidth = 2;
      ctx.stroke();
    }
    drawAxes(ctx);
    const robot = project([d.scene.robot.x, d.scene.robot.y, s.height]);
    ctx.fillStyle = "#333333";
    ctx.beginPath();
    ctx.moveTo(robot[0], robot[1] - 8);
    ctx.lineTo(robot[0] - 7, robot[1] + 6);
    ctx.lineTo(robot[0] + 7, robot[1] + 6);
    ctx.closePath();
    ctx.fill();
  }

  // The world's x, y and z as short arrows in the corner, turned as the cloud is.
  function drawAxes(ctx) {
    const { yaw, pitch } = state;
    const r = [Math.cos(yaw), -Math.sin(yaw), 0];
    const u = [Math.sin(yaw) * Math.sin(pitch), Math.cos(yaw) * Math.sin(pitch), Math.cos(pitch)];
    const origin = [40, cloud.height - 40];
    const names = ["x", "y", "z"];
    ctx.font = "13px sans-serif";
    ctx.lineWidth = 2;
    for (let n = 0; n < 3; n++) {
      const e = [0, 0, 0];
      e[n] = 1;
      const tip = [origin[0] + 28 * (e[0] * r[0] + e[1] * r[1]), origin[1] - 28 * (e[0] * u[0] + e[1] * u[1] + e[2] * u[2])];
      ctx.strokeStyle = ctx.fillStyle = "#555555";
      ctx.beginPath();
      ctx.moveTo(origin[0], origin[1]);
      ctx.lineTo(tip[0], tip[1]);
      ctx.stroke();
      ctx.fillText(names[n], tip[0] + 3, tip[1] - 3);
    }
  }

  // -- the slice at height index k, from above, +y up ----------------------------------------
  function drawSlice() {
    const d = state.data;
    const ctx = sliceCtx;
    const [nx, ny, nz] = d.shape;
    const [lo, hi] = d.scene.workspace;
    const cell = Math.max(2, Math.floor(Math.min(SLICE_PX / nx, SLICE_PX / ny)));
    slice.height = cell * ny;
    slice.width = cell * nx;
    const top = d.max > 0 ? d.max : 1;
    for (let i = 0; i < nx; i++) for (let j = 0; j < ny; j++) {
      const n = (i * ny + j) * nz + state.k;
      ctx.fillStyle = d.reachable[n] ? colour(d.values[n] / top) : UNREACHABLE;
      ctx.fillRect(i * cell, (ny - 1 - j) * cell, cell, cell);
    }
    const px = (x, y) => [((x - lo[0]) / (hi[0] - lo[0])) * slice.width, ((hi[1] - y) / (hi[1] - lo[1])) * slice.height];
    const box = (x, y, w, h, stroke) => {
      const [x0, y0] = px(x - w / 2, y + h / 2);
      const [x1, y1] = px(x + w / 2, y - h / 2);
      ctx.strokeStyle = stroke;
      ctx.lineWidth = 1;
      ctx.strokeRect(x0, y0, x1 - x0, y1 - y0);
    };
    const s = d.scene.surface;
    box(s.center[0], s.center[1], s.size[0], s.size[1], "#ffffff");
    for (const o of d.scene.objects) box(o.position[0], o.position[1], o.size[0], o.size[1], "#78dc78");
    const mPerPx = (hi[0] - lo[0]) / slice.width;
    for (const head of d.heads) {
      const [x, y] = px(head[0], head[1]);
      ctx.beginPath();
      ctx.arc(x, y, 0.1 / mPerPx, 0, 2 * Math.PI);
      ctx.strokeStyle = "#00ffff";
      ctx.lineWidth = 2;
      ctx.stroke();
    }
    const [rx, ry] = px(d.scene.robot.x, d.scene.robot.y);
    ctx.fillStyle = "#ffffff";
    ctx.beginPath();
    ctx.moveTo(rx, ry - 7);
    ctx.lineTo(rx - 6, ry + 5);
    ctx.lineTo(rx + 6, ry + 5);
    ctx.closePath();
    ctx.fill();
    $("slice-title").textContent = `Slice at z = ${d.ticks[2][state.k].toFixed(2)} m`;
  }

  // -- interaction -----------------------------------------------------------------------------
  function turn(dYaw, dPitch) {
    state.yaw -= dYaw;
    state.pitch = Math.min(PITCH_MAX, Math.max(PITCH_MIN, state.pitch + dPitch));
    schedule();
  }

  let drag = null;
  cloud.addEventListener("pointerdown", (event) => {
    drag = { x: event.clientX, y: event.clientY };
    cloud.setPointerCapture(event.pointerId);
    cloud.classList.add("dragging");
  });
  cloud.addEventListener("pointermove", (event) => {
    if (!drag) return;
    turn((event.clientX - drag.x) * DRAG_RAD_PER_PX, (event.clientY - drag.y) * DRAG_RAD_PER_PX);
    drag = { x: event.clientX, y: event.clientY };
  });
  const release = () => {
    drag = null;
    cloud.classList.remove("dragging");
  };
  cloud.addEventListener("pointerup", release);
  cloud.addEventListener("pointercancel", release);
  cloud.tabIndex = 0;
  cloud.addEventListener("keydown", (event) => {
    const steps = { ArrowLeft: [-KEY_STEP_RAD, 0], ArrowRight: [KEY_STEP_RAD, 0], ArrowUp: [0, -KEY_STEP_RAD], ArrowDown: [0, KEY_STEP_RAD] };
    if (!(event.key in steps)) return;
    event.preventDefault();
    turn(...steps[event.key]);
  });

  heightInput.addEventListener("input", () => {
    heightInput.dataset.touched = "true";
    state.k = Number(heightInput.value);
    schedule();
  });
  quantileSelect.addEventListener("change", () => {
    if (!state.data) return;
    select();
    schedule();
  });
  for (const control of [sceneSelect, versionSelect, axisSelect]) control.addEventListener("change", load);

  load();
})();
