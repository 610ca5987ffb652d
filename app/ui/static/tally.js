"use strict";
// Tally mode: play a window of a stored video from frames the server decodes, count a vehicle per key press, and
// store the counts of the window played (zeros for classes not pressed).
const keyToClass = Object.fromEntries(Object.entries(PAGE_DATA.labels).map(([cls, key]) => [key, cls]));
const $ = (id) => document.getElementById(id);
// ready: the window is valid and its first frame was read; played: play has started in it (presses count only
// then); dirty: counts pressed since the last save; saved: nothing played or pressed since the last save; inputs:
// the controls' values the window was set from.
const state = { videos: [], video: null, playing: false, shown: -1, startFrame: 0, endFrame: 0, counts: {},
  presses: [], ready: false, played: false, dirty: false, saved: false, inputs: {} };
const WINDOW_INPUTS = ["t-video", "t-line", "t-directions", "t-start", "t-end"];

function directions() {
  const line = state.video && state.video.lines.find((l) => l.line_id === $("t-line").value);
  if (!line) return [];
  const pick = $("t-directions").value;
  return pick === "" ? line.directions : [pick];
}

function resetCounts() {
  const zeros = () => Object.fromEntries(PAGE_DATA.classes.map((c) => [c, 0]));
  state.counts = Object.fromEntries(directions().map((d) => [d, zeros()]));
  state.presses = [];
  state.dirty = false;
  renderCounts();
}

// Counts pressed and not saved go only when the person says so.
function mayDiscard() {
  return !state.dirty || window.confirm("Throw away the counts tallied here since they were last saved?");
}

// Save stores the window played: it needs some of a valid window played (all of a window of one frame).
function updateSave() {
  const reached = Math.min(state.startFrame + 1, state.endFrame - 1);
  $("t-save").disabled = !(state.ready && state.played && !state.playing && !state.saved && state.shown >= reached);
}

function renderCounts() {
  const dirs = directions();
  const head = element("tr");
  head.append(element("th", {}, "class"), ...dirs.map((d, i) => element("th", {}, i ? `${d} (Shift)` : d)));
  const rows = PAGE_DATA.classes.map((cls) => {
    const row = element("tr");
    row.append(element("th", {}, `${cls} (${PAGE_DATA.labels[cls]})`),
      ...dirs.map((d) => element("td", { "data-direction": d, "data-class": cls }, String(state.counts[d][cls]))));
    return row;
  });
  $("tally-counts").replaceChildren(head, ...rows);
}

function fillLines() {
  state.video = state.videos.find((v) => v.video_id === $("t-video").value) || null;
  const lines = state.video ? state.video.lines : [];
  $("t-line").replaceChildren(...lines.map((l) => element("option", { value: l.line_id }, l.line_id)));
  fillDirections();
}

function fillDirections() {
  const line = state.video && state.video.lines.find((l) => l.line_id === $("t-line").value);
  const dirs = line ? line.directions : [];
  $("t-directions").replaceChildren(element("option", { value: "" }, `both (${dirs.join(" / ")})`),
    ...dirs.map((d) => element("option", { value: d }, `only ${d}`)));
  restart();
}

async function restart() {
  pause();
  state.ready = false;
  state.played = false;
  state.saved = false;
  state.shown = -1;
  resetCounts();
  updateSave();
  const video = state.video;
  if (!video) { showStatus("no stored video has a count line to tally", true); return; }
  state.inputs = Object.fromEntries(WINDOW_INPUTS.map((id) => [id, $(id).value]));
  const start = Math.max(0, Math.floor(Number($("t-start").value) * video.fps));
  const end = Math.min(video.frame_count, Math.floor(Number($("t-end").value) * video.fps));
  if (!(start < end)) {
    showStatus(`the window must lie in 0–${(video.frame_count / video.fps).toFixed(1)} s`, true);
    return;
  }
  state.startFrame = start;
  state.endFrame = end;
  if (!(await show(start))) {
    showStatus(`${video.name}: its frames cannot be read here (see the note above, if any)`, true);
    return;
  }
  state.ready = true;
  showStatus(`${video.name}: ready, window ${(start / video.fps).toFixed(1)}–${(end / video.fps).toFixed(1)} s`);
}

function restartAsked() {
  if (mayDiscard()) restart();
}

function show(frame) {
  const image = $("tally-frame");
  return new Promise((resolve) => {
    image.onload = () => { state.shown = frame; updateClock(); resolve(true); };
    image.onerror = () => resolve(false);
    image.src = `/api/tally/frame/${state.video.video_id}/${frame}.jpg?line=${encodeURIComponent($("t-line").value)}`;
  });
}

function updateClock() {
  const fps = state.video.fps;
  $("tally-clock").textContent = `${(state.shown / fps).toFixed(1)} s of ${(state.startFrame / fps).toFixed(1)}–` +
    `${(state.endFrame / fps).toFixed(1)} s`;
}

async function play() {
  if (state.playing || !state.video) return;
  if (state.ready && state.shown >= state.endFrame - 1) {  // played to its end: a new tally of the window
    if (!mayDiscard()) return;
    await restart();
  }
  if (!state.ready) return;
  state.playing = true;
  state.played = true;
  state.saved = false;
  updateSave();
  $("t-play").textContent = "pause (space)";
  const speed = Number($("t-speed").value);
  const fromFrame = state.shown, since = performance.now();
  while (state.playing) {
    const due = fromFrame + Math.floor(((performance.now() - since) / 1000) * state.video.fps * speed);
    const next = Math.min(Math.max(due, state.shown + 1), state.endFrame - 1);
    if (!(await show(next))) { showStatus("the video could not be read here", true); break; }
    if (next >= state.endFrame - 1) { showStatus("window played: check the counts, then save"); break; }
    await new Promise((resolve) => setTimeout(resolve, 15));
  }
  pause();
}

function pause() {
  state.playing = false;
  $("t-play").textContent = "play (space)";
  updateSave();
}

function press(cls, second) {
  const dirs = directions();
  const direction = second && dirs.length > 1 ? dirs[1] : dirs[0];
  if (!direction) return;
  if (!state.ready || !state.played) {
    showStatus(state.ready ? "press space to play the window first: a press counts the vehicle crossing now"
      : "no window to tally: check the video, line and window first", true);
    return;
  }
  state.counts[direction][cls] += 1;
  state.presses.push([direction, cls]);
  state.dirty = true;
  state.saved = false;
  updateSave();
  $("tally-last").textContent = `+1 ${cls} ${direction} at ${(state.shown / state.video.fps).toFixed(1)} s`;
  renderCounts();
}

function undo() {
  const last = state.presses.pop();
  if (!last) return;
  state.dirty = true;
  state.saved = false;
  updateSave();
  state.counts[last[0]][last[1]] -= 1;
  $("tally-last").textContent = `undone: ${last[1]} ${last[0]}`;
  renderCounts();
}

async function save() {
  pause();
  if ($("t-save").disabled) return;  // nothing of a valid window played, or saved already
  const payload = { video_id: state.video.video_id, line_id: $("t-line").value, start_frame: state.startFrame,
    end_frame: state.shown + 1, directions: directions(), counts: state.counts };
  try {
    const saved = await postJSON("/api/tally", payload);
    showStatus(`saved ${saved.vehicles} vehicles of ${saved.line_id}, ${saved.start_ts} – ${saved.end_ts} UTC ` +
      `(${saved.saved} rows)`);
    state.dirty = false;
    state.saved = true;
    updateSave();
  } catch (error) {
    showStatus(`not saved: ${error.message}`, true);
  }
}

// The keys work wherever the focus is but in the window's number boxes (a focused drop-down included: Tab leaves
// the focus there, and a class key must not change it).
document.addEventListener("keydown", (event) => {
  if (event.ctrlKey || event.metaKey || event.altKey || event.target.tagName === "INPUT") return;
  const key = event.key.toLowerCase();
  if (keyToClass[key]) press(keyToClass[key], event.shiftKey);
  else if (key === " ") { if (state.playing) pause(); else play(); }
  else if (key === "z" || key === "backspace") undo();
  else if (key === "r") restartAsked();
  else return;
  event.preventDefault();
});
// A change of the window asks before it throws away unsaved counts, and is taken back when the person says no.
const CHANGED = { "t-video": fillLines, "t-line": fillDirections, "t-directions": restart, "t-start": restart,
  "t-end": restart };
for (const [id, then] of Object.entries(CHANGED)) {
  $(id).addEventListener("change", () => {
    if (mayDiscard()) then(); else $(id).value = state.inputs[id];
    $(id).blur();
  });
}
$("t-speed").addEventListener("change", () => $("t-speed").blur());
$("t-play").addEventListener("click", () => (state.playing ? pause() : play()));
$("t-restart").addEventListener("click", restartAsked);
$("t-save").addEventListener("click", save);
window.addEventListener("beforeunload", (event) => {
  if (!state.dirty) return;
  event.preventDefault();
  event.returnValue = "";  // what Chromium still needs to ask
});

getJSON("/api/tally/videos").then((answer) => {
  state.videos = answer.videos.filter((v) => v.lines.length && v.fps && v.frame_count);
  $("t-video").replaceChildren(...state.videos.map((v) =>
    element("option", { value: v.video_id }, `${v.camera_id} · ${v.name} · ${v.recorded_at}`)));
  fillLines();
}).catch((error) => showStatus(error.message, true));
