// PlanIt labeling page: video transport, the segment timeline, submission.
//
// Segments are kept in frame boundaries: integers k = 0 … nFrames, where
// boundary k is k / fps seconds and frame i is on screen from i / fps to
// (i + 1) / fps. They are sent as k / fps seconds, so what the annotator saw
// is exactly what the server stores (it snaps to the same boundaries).

const config = JSON.parse(document.getElementById("task-config").textContent);
const fps = config.video.fps;
const nFrames = config.video.n_frames;
const KEY_LABEL = { b: "bad", n: "neutral", g: "good", 1: "bad", 2: "neutral", 3: "good" };
const LABELS = new Set(Object.values(KEY_LABEL));
// A press that moves less than this is a click (seek or select), not a drag.
const DRAG_THRESHOLD_PX = 4;
// Seek a little past a frame's start so the decoder shows that frame, not the one before.
const SEEK_INTO_FRAME_S = Math.min(0.001, 0.25 / fps);

const $ = (id) => document.getElementById(id);
const video = $("video");
const timeline = $("timeline");
const playhead = $("playhead");
const hover = $("hover");
const list = $("segment-list");
const message = $("message");
const submitButton = $("submit");

let segments = []; // [{id, start, end, label}], sorted by start, never overlapping
let selected = null; // id of the selected segment
let nextId = 1;
let drag = null;
let playUntil = null; // boundary at which "play selection" pauses
let submitted = false;
const undoStack = [];
const redoStack = [];
// The marks of this task survive a reload (or a crash of the tab) in sessionStorage,
// with the submission id, so a retry after a reload is still the same submission.
const draftKey = `planit-labels-${config.assignment_id}`;
const draft = loadDraft();
const submissionId =
  draft?.submissionId ||
  Array.from(crypto.getRandomValues(new Uint8Array(16)), (b) => b.toString(16).padStart(2, "0")).join("");
if (draft) {
  segments = draft.segments;
  nextId = Math.max(0, ...segments.map((s) => s.id)) + 1;
}

function loadDraft() {
  try {
    const saved = JSON.parse(sessionStorage.getItem(draftKey));
    const valid = (s, i, all) =>
      [s.id, s.start, s.end].every(Number.isInteger) &&
      (i === 0 ? s.start >= 0 : s.start >= all[i - 1].end) &&
      s.start < s.end &&
      s.end <= nFrames &&
      (s.label === null || LABELS.has(s.label));
    const id = saved?.submissionId;
    const ours = typeof id === "string" && /^[0-9a-f]{32}$/.test(id); // else every submit a 422
    if (ours && Array.isArray(saved.segments) && saved.segments.every(valid)) return saved;
  } catch {
    // no storage (private mode, blocked): the marks live only on the page
  }
  return null;
}

function saveDraft() {
  try {
    if (submitted) sessionStorage.removeItem(draftKey);
    else sessionStorage.setItem(draftKey, JSON.stringify({ submissionId, segments }));
  } catch {
    // as above
  }
}

const clamp = (x, lo, hi) => Math.min(Math.max(x, lo), hi);
const seconds = (k) => k / fps;
const fmt = (k) => `${seconds(k).toFixed(2)} s`;
const byId = (id) => segments.find((s) => s.id === id) || null;
const selectedSegment = () => byId(selected);
const describe = (s) => `${fmt(s.start)} – ${fmt(s.end)}, ${s.label || "no label yet"}`;

function say(text, isError = false) {
  message.textContent = text;
  message.classList.toggle("error", isError);
}

// ---- history ---------------------------------------------------------------

const state = () => JSON.stringify({ segments, selected });

function remember(before) {
  undoStack.push(before);
  redoStack.length = 0;
}

function edit(change) {
  const before = state();
  change();
  segments.sort((a, b) => a.start - b.start);
  if (state() !== before) remember(before); // an edit that changed nothing is no step to undo
  render();
  saveDraft();
}

function travel(from, to) {
  if (!from.length) return;
  to.push(state());
  ({ segments, selected } = JSON.parse(from.pop()));
  render();
  saveDraft();
}
const undo = () => {
  if (undoStack.length) say("Undone.");
  travel(undoStack, redoStack);
};
const redo = () => {
  if (redoStack.length) say("Redone.");
  travel(redoStack, undoStack);
};

// ---- geometry ----------------------------------------------------------------

function boundaryAt(clientX) {
  const box = timeline.getBoundingClientRect();
  return clamp(Math.round(((clientX - box.left) / box.width) * nFrames), 0, nFrames);
}

// The free stretch [lo, hi] around boundary k, ignoring segment `except`.
function gapAround(k, except = null) {
  let lo = 0;
  let hi = nFrames;
  for (const s of segments) {
    if (s === except) continue;
    if (s.end <= k) lo = Math.max(lo, s.end);
    if (s.start >= k) hi = Math.min(hi, s.start);
  }
  return [lo, hi];
}

function neighbours(seg) {
  const others = segments.filter((s) => s !== seg);
  const lo = Math.max(0, ...others.filter((s) => s.end <= seg.start).map((s) => s.end));
  const hi = Math.min(nFrames, ...others.filter((s) => s.start >= seg.end).map((s) => s.start));
  return [lo, hi];
}

// ---- video -------------------------------------------------------------------

const currentFrame = () => clamp(Math.floor(video.currentTime * fps + 1e-6), 0, nFrames - 1);

function seek(k) {
  video.currentTime = seconds(clamp(k, 0, nFrames - 1)) + SEEK_INTO_FRAME_S;
}

// play() refuses (a rejected promise) while the video cannot play: the error handler
// below has said why already.
const play = () => video.play().catch(() => {});

function togglePlay() {
  playUntil = null;
  if (video.paused) play();
  else video.pause();
}

function step(delta) {
  video.pause();
  seek(currentFrame() + delta);
}

function playSelection() {
  const seg = selectedSegment();
  if (!seg) return say("Select a stretch first: click it on the bar.");
  playUntil = seg.end;
  seek(seg.start);
  play();
}

function tick() {
  const t = video.currentTime;
  if (playUntil !== null && t >= seconds(playUntil)) {
    video.pause();
    playUntil = null;
  }
  const k = video.paused ? currentFrame() : t * fps;
  playhead.style.left = `${(clamp(k, 0, nFrames) / nFrames) * 100}%`;
  $("clock").textContent = `${t.toFixed(2)} / ${seconds(nFrames).toFixed(2)} s`;
  timeline.setAttribute("aria-valuenow", t.toFixed(2));
  timeline.setAttribute("aria-valuetext", `${t.toFixed(2)} of ${seconds(nFrames).toFixed(2)} seconds`);
  requestAnimationFrame(tick);
}

// ---- editing -----------------------------------------------------------------

function applyLabel(label) {
  const seg = selectedSegment();
  if (!seg) return say("Select a stretch first, or drag along the bar to mark one.");
  edit(() => {
    seg.label = label;
  });
  say(`Labelled ${describe(seg)}.`);
}

function removeSelected() {
  const seg = selectedSegment();
  if (!seg) return;
  edit(() => {
    segments = segments.filter((s) => s !== seg);
    selected = null;
  });
  say(`Deleted ${describe(seg)}. Undo: Ctrl+Z.`);
}

function selectStep(delta) {
  if (!segments.length) return;
  const i = segments.findIndex((s) => s.id === selected);
  const j = i < 0 ? (delta > 0 ? 0 : segments.length - 1) : clamp(i + delta, 0, segments.length - 1);
  selected = segments[j].id;
  render();
  say(`Selected ${describe(segments[j])}.`);
}

// Marking at the frame on screen (keys I and O, or the buttons): how a keyboard marks a
// stretch, and how anyone marks one to the frame after stepping to it with ← →.
const segmentAtFrame = (i) => segments.find((s) => s.start <= i && i < s.end) || null;

// The stretch an edge at frame i is for: the one holding that frame, else the selected one
// when it can reach it without crossing another; else none.
function markTarget(i, side) {
  const seg = segmentAtFrame(i);
  if (seg) return seg;
  const sel = selectedSegment();
  if (!sel) return null;
  const [lo, hi] = neighbours(sel);
  return (side === "start" ? lo <= i && i < sel.start : sel.end <= i && i < hi) ? sel : null;
}

function markStart() {
  const i = currentFrame();
  const seg = markTarget(i, "start");
  if (seg) {
    const [lo] = neighbours(seg);
    edit(() => {
      seg.start = clamp(i, lo, seg.end - 1);
      selected = seg.id;
    });
    return say(`Start moved: ${describe(seg)}.`);
  }
  const created = { id: nextId++, start: i, end: i + 1, label: null };
  edit(() => {
    segments.push(created);
    selected = created.id;
  });
  say(`Stretch started at ${fmt(i)}. Go to its last frame and press End here (O), then choose a label.`);
}

function markEnd() {
  const i = currentFrame();
  const seg = markTarget(i, "end");
  if (!seg) return say("Press Start here (I) on the stretch's first frame first, or select a stretch.");
  const [, hi] = neighbours(seg);
  edit(() => {
    seg.end = clamp(i + 1, seg.start + 1, hi);
    selected = seg.id;
  });
  const next = seg.label ? "" : " Now choose a label: Bad (B), Neutral (N) or Good (G).";
  say(`End moved: ${describe(seg)}.${next}`);
}

function onPointerDown(e) {
  if (e.button !== 0 || drag) return;
  e.preventDefault();
  timeline.focus({ preventScroll: true });
  timeline.setPointerCapture(e.pointerId);
  const k = boundaryAt(e.clientX);
  const segEl = e.target.closest(".segment");
  const base = { pointerId: e.pointerId, x0: e.clientX, k0: k, before: state(), moved: false };
  if (segEl) {
    const seg = byId(Number(segEl.dataset.id));
    const handle = e.target.closest(".handle");
    const mode = handle ? (handle.classList.contains("start") ? "start" : "end") : "move";
    selected = seg.id;
    drag = { ...base, mode, seg, origin: { start: seg.start, end: seg.end }, range: neighbours(seg) };
  } else {
    drag = { ...base, mode: "create", seg: null, range: gapAround(k) };
  }
  render();
}

function onPointerMove(e) {
  const k = boundaryAt(e.clientX);
  hover.hidden = false;
  hover.style.left = `${(k / nFrames) * 100}%`;
  hover.textContent = fmt(k);
  if (!drag || e.pointerId !== drag.pointerId) return;
  if (!drag.moved && Math.abs(e.clientX - drag.x0) < DRAG_THRESHOLD_PX) return;
  drag.moved = true;
  const [lo, hi] = drag.range;
  const seg = drag.seg;
  if (drag.mode === "create") {
    if (hi - lo < 1) return; // no free frame here
    let start = clamp(Math.min(drag.k0, k), lo, hi);
    let end = clamp(Math.max(drag.k0, k), lo, hi);
    if (end - start < 1) {
      if (start + 1 <= hi) end = start + 1;
      else start = end - 1;
    }
    if (!seg) {
      drag.seg = { id: nextId++, start, end, label: null };
      segments.push(drag.seg);
      selected = drag.seg.id;
    } else {
      Object.assign(seg, { start, end });
    }
  } else if (drag.mode === "move") {
    const length = drag.origin.end - drag.origin.start;
    const start = clamp(drag.origin.start + (k - drag.k0), lo, hi - length);
    Object.assign(seg, { start, end: start + length });
  } else if (drag.mode === "start") {
    seg.start = clamp(k, lo, seg.end - 1);
  } else {
    seg.end = clamp(k, seg.start + 1, hi);
  }
  segments.sort((a, b) => a.start - b.start);
  render();
}

function onPointerUp(e) {
  if (!drag || e.pointerId !== drag.pointerId) return;
  const finished = drag;
  drag = null;
  if (!finished.moved && finished.mode === "create") {
    selected = null; // a click on the empty bar seeks there
    video.pause();
    seek(finished.k0);
  } else if (JSON.stringify(JSON.parse(finished.before).segments) !== JSON.stringify(segments)) {
    remember(finished.before);
    if (finished.mode === "create") say("Now choose a label: Bad (B), Neutral (N) or Good (G).");
  }
  render();
  saveDraft();
}

function onPointerCancel(e) {
  if (!drag || e.pointerId !== drag.pointerId) return;
  ({ segments, selected } = JSON.parse(drag.before));
  drag = null;
  render();
  saveDraft();
}

// ---- drawing -----------------------------------------------------------------

function render() {
  for (const el of timeline.querySelectorAll(".segment")) el.remove();
  list.replaceChildren();
  segments.forEach((s, i) => {
    const el = document.createElement("div");
    el.className = `segment ${s.label || "unlabeled"}${s.id === selected ? " selected" : ""}`;
    Object.assign(el.dataset, {
      id: s.id,
      start: seconds(s.start),
      end: seconds(s.end),
      label: s.label || "",
    });
    el.style.left = `${(s.start / nFrames) * 100}%`;
    el.style.width = `${((s.end - s.start) / nFrames) * 100}%`;
    el.title = `${fmt(s.start)} – ${fmt(s.end)}: ${s.label || "no label yet"}`;
    for (const side of ["start", "end"]) {
      const handle = document.createElement("div");
      handle.className = `handle ${side}`;
      el.append(handle);
    }
    timeline.insertBefore(el, playhead);

    const item = document.createElement("li");
    item.className = `${s.label || "unlabeled"}${s.id === selected ? " selected" : ""}`;
    item.dataset.id = s.id;
    if (s.id === selected) item.setAttribute("aria-current", "true");
    item.textContent = `${i + 1}. ${fmt(s.start)} – ${fmt(s.end)} · ${s.label || "choose a label"}`;
    list.append(item);
  });
  const seg = selectedSegment();
  $("delete").disabled = !seg;
  $("play-selection").disabled = !seg;
  $("undo").disabled = !undoStack.length;
  $("redo").disabled = !redoStack.length;
}

// ---- submission --------------------------------------------------------------

const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

async function submit() {
  if (submitted) return location.assign(config.next_url); // "Go on" after a 409
  if (!segments.length) return say("Mark at least one stretch of the video before you submit.", true);
  const missing = segments.find((s) => !s.label);
  if (missing) {
    selected = missing.id;
    render();
    return say(`Choose Bad, Neutral or Good for ${fmt(missing.start)} – ${fmt(missing.end)}.`, true);
  }
  const body = JSON.stringify({
    client_submission_id: submissionId,
    assignment_id: config.assignment_id,
    trajectory_id: config.trajectory_id,
    segments: segments.map((s) => ({ start_s: seconds(s.start), end_s: seconds(s.end), label: s.label })),
  });
  submitButton.disabled = true;
  say("Saving…");
  // The same submission id on every try: a retry of a request that did land stores nothing twice.
  for (let attempt = 0; attempt < 4; attempt++) {
    let response = null;
    try {
      response = await fetch(config.submit_url, {
        method: "POST",
        headers: { "content-type": "application/json" },
        body,
        credentials: "same-origin",
      });
    } catch {
      response = null;
    }
    if (response && response.ok) {
      submitted = true;
      saveDraft();
      location.assign(config.next_url);
      return;
    }
    if (response && response.status < 500) {
      const problem = await response.json().catch(() => ({}));
      const detail =
        typeof problem.detail === "string"
          ? problem.detail
          : `The server refused these labels (${response.status}).`;
      submitButton.disabled = false;
      if (response.status === 409 || response.status === 404) {
        // This task is closed (submitted already, from another tab; the session is
        // complete; or, 404, another session replaced this tab's): no retry can store
        // it, so lead on to the current session's task.
        submitted = true;
        saveDraft();
        submitButton.textContent = "Go on";
        const closed = "Nothing more can be stored for this video: press Go on to continue.";
        return say(`${detail.replace(/\.$/, "")}. ${closed}`, true);
      }
      return say(detail, true);
    }
    await sleep(500 * 2 ** attempt);
  }
  submitButton.disabled = false;
  say("Could not reach the server. Your marks are kept on this page; try Submit again.", true);
}

// ---- wiring ------------------------------------------------------------------

function onKey(e) {
  if (e.target.closest("input, textarea, select")) return;
  const key = e.key.length === 1 ? e.key.toLowerCase() : e.key;
  if ((e.ctrlKey || e.metaKey) && key === "z" && !e.altKey) {
    e.preventDefault();
    if (e.shiftKey) redo();
    else undo();
    return;
  }
  if (e.ctrlKey || e.metaKey || e.altKey) return; // every other chord belongs to the browser
  // Space and Enter press the button (or open the help) that the keyboard focused.
  if ((key === " " || key === "Enter") && e.target.closest("button, summary, a")) return;
  if (key in KEY_LABEL) applyLabel(KEY_LABEL[key]);
  else if (key === " ") togglePlay();
  else if (key === "ArrowLeft") step(e.shiftKey ? -Math.round(fps) : -1); // Shift: a second
  else if (key === "ArrowRight") step(e.shiftKey ? Math.round(fps) : 1);
  else if (key === "Home" && e.target === timeline) step(-nFrames);
  else if (key === "End" && e.target === timeline) step(nFrames);
  else if (key === "p") playSelection();
  else if (key === "i") markStart();
  else if (key === "o") markEnd();
  else if (key === "[") selectStep(-1);
  else if (key === "]") selectStep(1);
  else if (key === "Delete" || key === "Backspace") removeSelected();
  else if (key === "Escape") {
    selected = null;
    render();
  } else return;
  e.preventDefault();
}

timeline.addEventListener("pointerdown", onPointerDown);
timeline.addEventListener("pointermove", onPointerMove);
timeline.addEventListener("pointerup", onPointerUp);
timeline.addEventListener("pointercancel", onPointerCancel);
timeline.addEventListener("pointerleave", () => {
  if (!drag) hover.hidden = true;
});
document.addEventListener("keydown", onKey);
// Buttons do not take focus from a mouse, so Space keeps meaning play/pause. (Not for
// touch: there Chrome drops the tap's click when pointerdown is cancelled.)
for (const button of document.querySelectorAll("button")) {
  button.addEventListener("pointerdown", (e) => {
    if (e.pointerType === "mouse") e.preventDefault();
  });
}
for (const button of document.querySelectorAll("button.label")) {
  button.addEventListener("click", () => applyLabel(button.dataset.label));
}
for (const button of document.querySelectorAll("button.speed")) {
  button.addEventListener("click", () => {
    video.playbackRate = Number(button.dataset.rate);
    for (const b of document.querySelectorAll("button.speed")) {
      b.classList.toggle("active", b === button);
      b.setAttribute("aria-pressed", String(b === button));
    }
  });
}
list.addEventListener("click", (e) => {
  const item = e.target.closest("li");
  if (!item) return;
  selected = Number(item.dataset.id);
  video.pause();
  seek(selectedSegment().start);
  render();
});
$("play").addEventListener("click", togglePlay);
$("frame-back").addEventListener("click", () => step(-1));
$("frame-forward").addEventListener("click", () => step(1));
$("play-selection").addEventListener("click", playSelection);
$("mark-start").addEventListener("click", markStart);
$("mark-end").addEventListener("click", markEnd);
$("delete").addEventListener("click", removeSelected);
$("undo").addEventListener("click", undo);
$("redo").addEventListener("click", redo);
submitButton.addEventListener("click", submit);
const LOADING = "Loading the video…";
const videoFailed = () =>
  say("The video could not be loaded. Check your connection and reload the page (your marks are kept).", true);
// The video may have failed, or loaded, before this module ran.
if (video.error) videoFailed();
else if (video.readyState < 2) say(LOADING);
video.addEventListener("loadeddata", () => {
  if (message.textContent === LOADING) say("");
});
video.addEventListener("error", videoFailed);
video.addEventListener("play", () => ($("play").textContent = "Pause"));
video.addEventListener("pause", () => ($("play").textContent = "Play"));
window.addEventListener("beforeunload", (e) => {
  if (segments.length && !submitted) e.preventDefault();
});

render();
requestAnimationFrame(tick);
