// The admin trajectory page: a playhead over the stacked timeline that follows the video,
// clicking a lane seeks there, and the gold editor on its own lane of the same time axis.
// No library. The lanes themselves are drawn by the server (HTML/CSS); this only adds to them.
//
// The editor keeps segments in frame boundaries k = 0 … nFrames (boundary k is k / fps
// seconds), the grid the server snaps gold to, and writes them as JSON seconds into the
// form's `segments` field on every change.
"use strict";
(function () {
  const timeline = document.getElementById("timeline");
  if (!timeline) return;
  const config = JSON.parse(document.getElementById("timeline-config").textContent);
  const fps = config.fps;
  const nFrames = config.n_frames;
  const duration = nFrames / fps;
  const LABELS = ["bad", "neutral", "good"];
  const KEY_LABEL = { b: "bad", n: "neutral", g: "good" };
  const DRAG_THRESHOLD_PX = 4; // a press that moves less is a click (seek or select)

  const $ = (id) => document.getElementById(id);
  const video = $("video"); // null before the trajectory is rendered
  const playhead = $("playhead");
  const clock = $("clock");
  const track = $("editor-track");
  const list = $("draft-list");
  const field = $("gold-json");
  const message = $("editor-message");
  const form = $("gold-form");

  const clamp = (x, lo, hi) => Math.min(Math.max(x, lo), hi);
  const fmt = (k) => `${(k / fps).toFixed(2)} s`;
  const fromSeconds = (s) => ({
    start: clamp(Math.round(s.start_s * fps), 0, nFrames),
    end: clamp(Math.round(s.end_s * fps), 0, nFrames),
    label: s.label,
  });

  let segments = config.gold.map(fromSeconds); // [{start, end, label}], sorted, never overlapping
  let selected = null; // the selected segment object
  let label = "bad"; // what a new segment is labelled
  let markedStart = null; // boundary set by "Start at playhead"
  let drag = null;
  let stillTime = 0; // the playhead's time when there is no video

  function say(text, isError = false) {
    message.textContent = text;
    message.classList.toggle("error", isError);
  }

  // ---- time and the playhead ---------------------------------------------------

  const now = () => (video ? video.currentTime : stillTime);
  const playheadFrame = () => clamp(Math.round(now() * fps), 0, nFrames);

  function seek(t) {
    t = clamp(t, 0, duration);
    if (video) {
      video.pause();
      video.currentTime = Math.min(t, Math.max(0, duration - 0.5 / fps));
    } else stillTime = t;
  }

  function timeAt(clientX, el) {
    const box = el.getBoundingClientRect();
    return clamp((clientX - box.left) / box.width, 0, 1) * duration;
  }

  function tick() {
    const t = now();
    playhead.style.left = `${clamp(t / duration, 0, 1) * 100}%`;
    clock.textContent = `${t.toFixed(2)} / ${duration.toFixed(2)} s`;
    requestAnimationFrame(tick);
  }

  // Any lane but the editor's: a click seeks to its time.
  timeline.addEventListener("click", (e) => {
    const lane = e.target.closest(".lane-track");
    if (!lane || lane === track || e.target.closest("a")) return;
    seek(timeAt(e.clientX, lane));
  });

  // ---- the editor --------------------------------------------------------------

  function boundaryAt(clientX) {
    return clamp(Math.round((timeAt(clientX, track) / duration) * nFrames), 0, nFrames);
  }

  // The free stretch [lo, hi] around boundary k.
  function gapAround(k) {
    let lo = 0;
    let hi = nFrames;
    for (const s of segments) {
      if (s.end <= k) lo = Math.max(lo, s.end);
      if (s.start >= k) hi = Math.min(hi, s.start);
    }
    return [lo, hi];
  }

  const inside = (x) => segments.find((s) => s.start < x && x < s.end) || null;

  // The frames from boundary `anchor` towards `to`, inside the free stretch `range`
  // around the frame centred at `centre` (at least that frame).
  function span(anchor, to, [lo, hi], centre) {
    const start = clamp(Math.min(anchor, to), lo, hi);
    const end = clamp(Math.max(anchor, to), lo, hi);
    if (end - start >= 1) return { start, end };
    return { start: Math.floor(centre), end: Math.floor(centre) + 1 };
  }

  // A new segment from boundary `anchor` towards `to`, with the chosen label, kept out of
  // the others; null (and a message) where the first frame is already marked.
  function create(anchor, to) {
    if (to === anchor) return null;
    const centre = to > anchor ? anchor + 0.5 : anchor - 0.5;
    if (inside(centre)) {
      say("That is inside a marked stretch: select it and delete it first.", true);
      return null;
    }
    if (segments.length >= config.max_segments) {
      say(`At most ${config.max_segments} stretches.`, true);
      return null;
    }
    const range = gapAround(centre);
    const seg = { ...span(anchor, to, range, centre), label };
    segments.push(seg);
    segments.sort((x, y) => x.start - y.start);
    selected = seg;
    say(seg.end - seg.start < Math.abs(to - anchor) ? "Shortened to the free stretch." : "");
    return { seg, range, centre };
  }

  function chooseLabel(value) {
    label = value;
    for (const b of document.querySelectorAll("#editor-tools button.label")) {
      b.setAttribute("aria-pressed", String(b.dataset.label === value));
    }
    if (selected) selected.label = value;
    render();
  }

  function remove(seg) {
    segments = segments.filter((s) => s !== seg);
    if (selected === seg) selected = null;
    render();
  }

  track.addEventListener("pointerdown", (e) => {
    if (e.button !== 0) return;
    e.preventDefault();
    track.setPointerCapture(e.pointerId);
    const k = boundaryAt(e.clientX);
    const segEl = e.target.closest(".segment");
    const hit = segEl ? segments[Number(segEl.dataset.index)] : null;
    drag = { pointerId: e.pointerId, x0: e.clientX, k0: k, made: null, hit };
  });

  track.addEventListener("pointermove", (e) => {
    if (!drag || e.pointerId !== drag.pointerId || drag.hit) return;
    if (!drag.made && Math.abs(e.clientX - drag.x0) < DRAG_THRESHOLD_PX) return;
    const k = boundaryAt(e.clientX);
    if (!drag.made) {
      const to = clamp(k === drag.k0 ? k + Math.sign(e.clientX - drag.x0) : k, 0, nFrames);
      if (to === drag.k0) return;
      drag.made = create(drag.k0, to);
      if (!drag.made) drag = null;
    } else {
      const { seg, range, centre } = drag.made;
      Object.assign(seg, span(drag.k0, k, range, centre));
    }
    render();
  });

  track.addEventListener("pointerup", (e) => {
    if (!drag || e.pointerId !== drag.pointerId) return;
    const finished = drag;
    drag = null;
    if (finished.hit) selected = finished.hit === selected ? null : finished.hit;
    else if (!finished.made) seek(finished.k0 / fps);
    render();
  });

  track.addEventListener("pointercancel", () => (drag = null));

  $("mark-start").addEventListener("click", () => {
    markedStart = playheadFrame();
    say(`Start marked at ${fmt(markedStart)}; move the playhead and press "End at playhead".`);
  });
  $("mark-end").addEventListener("click", () => {
    if (markedStart === null) return say('Press "Start at playhead" first.', true);
    const end = playheadFrame();
    if (end === markedStart) return say("The end is where the start is: move the playhead first.", true);
    if (create(markedStart, end)) markedStart = null;
    render();
  });
  $("copy-gold").addEventListener("click", () => {
    segments = config.gold.map(fromSeconds);
    selected = null;
    render();
  });
  $("clear").addEventListener("click", () => {
    segments = [];
    selected = null;
    render();
  });
  for (const b of document.querySelectorAll("#editor-tools button.label")) {
    b.addEventListener("click", () => chooseLabel(b.dataset.label));
  }
  list.addEventListener("click", (e) => {
    const item = e.target.closest("li");
    if (!item) return;
    const seg = segments[Number(item.dataset.index)];
    if (e.target.closest("button")) return remove(seg);
    selected = seg;
    seek(seg.start / fps);
    render();
  });

  // The text field is the form's value; typing valid JSON there redraws the editor.
  field.addEventListener("input", () => {
    try {
      const parsed = JSON.parse(field.value);
      if (!Array.isArray(parsed)) throw new Error();
      const next = parsed.map(fromSeconds);
      if (next.some((s) => !LABELS.includes(s.label) || !(s.start < s.end))) throw new Error();
      segments = next.sort((x, y) => x.start - y.start);
      selected = null;
      render(false);
      say("");
    } catch {
      say("The JSON is not a list of {start_s, end_s, label} yet; the server will say what is wrong.");
    }
  });

  form.addEventListener("submit", (e) => {
    if (!segments.length) {
      e.preventDefault();
      say("Mark at least one stretch before you save.", true);
    }
  });

  document.addEventListener("keydown", (e) => {
    if (e.target.closest("input, textarea, select") || e.ctrlKey || e.metaKey || e.altKey) return;
    const key = e.key.length === 1 ? e.key.toLowerCase() : e.key;
    if (key === " " && e.target.closest("button, a, summary")) return; // Space presses those
    if (key in KEY_LABEL) chooseLabel(KEY_LABEL[key]);
    else if (key === " " && video) video.paused ? video.play() : video.pause();
    else if ((key === "Delete" || key === "Backspace") && selected) remove(selected);
    else if (key === "Escape") (selected = null), render();
    else return;
    e.preventDefault();
  });

  function render(writeField = true) {
    track.replaceChildren();
    list.replaceChildren();
    segments.forEach((s, i) => {
      const el = document.createElement("div");
      el.className = `segment ${s.label}${s === selected ? " selected" : ""}`;
      el.dataset.index = i;
      el.style.left = `${(s.start / nFrames) * 100}%`;
      el.style.width = `${((s.end - s.start) / nFrames) * 100}%`;
      el.title = `${fmt(s.start)} – ${fmt(s.end)}: ${s.label}`;
      track.append(el);
      const item = document.createElement("li");
      item.className = `${s.label}${s === selected ? " selected" : ""}`;
      item.dataset.index = i;
      item.textContent = `${i + 1}. ${fmt(s.start)} – ${fmt(s.end)} · ${s.label}`;
      const del = document.createElement("button");
      del.type = "button";
      del.textContent = "Delete";
      del.setAttribute("aria-label", `Delete stretch ${i + 1}`);
      item.append(del);
      list.append(item);
    });
    if (writeField) {
      field.value = JSON.stringify(
        segments.map((s) => ({ start_s: s.start / fps, end_s: s.end / fps, label: s.label })),
      );
    }
  }

  if (video) {
    $("play").addEventListener("click", () => (video.paused ? video.play() : video.pause()));
    video.addEventListener("play", () => ($("play").textContent = "Pause"));
    video.addEventListener("pause", () => ($("play").textContent = "Play"));
  }
  for (const id of ["gold-editor", "editor-tools", "editor-help"]) $(id).hidden = false;
  render();
  requestAnimationFrame(tick);
})();
