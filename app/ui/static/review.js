"use strict";
// The review page: tiles of counted crossings, a focused tile, one key per decision; saved only once the server
// has committed it.
const PAGE_SIZE = 24;
const state = { offset: 0, total: 0, cards: [], focus: 0 };
const keyToAction = Object.fromEntries(Object.entries(PAGE_DATA.labels).map(([action, key]) => [key, action]));
const filters = ["camera", "line", "class", "from", "to", "reviewed"].map((n) => document.getElementById(`f-${n}`));
const DECISION_TEXT = { confirm: "confirmed", reclass: "re-classed", not_vehicle: "not a vehicle",
  duplicate: "counted twice" };
const ACTION_TEXT = { confirm: "✓ right", not_vehicle: "not a vehicle", duplicate: "counted twice" };

function query() {
  const params = new URLSearchParams({ offset: state.offset, limit: PAGE_SIZE });
  for (const input of filters) if (input.value) params.set(input.id.slice(2), input.value);
  return `/api/review/crossings?${params}`;
}

function verdict(card) {
  if (!card.decision) return "not reviewed";
  const text = DECISION_TEXT[card.decision];
  return card.decision === "confirm" || card.decision === "reclass" ? `${text}: ${card.class}` : text;
}

function renderTile(card, index) {
  const node = element("article", { class: "tile", tabindex: "-1", "data-index": index, "data-video": card.video_id,
    "data-track": card.track_id, "data-line": card.line_id, "data-frame": card.frame });
  node.append(element("img", { src: `/api/review/crop/${card.video_id}/${card.track_id}/${card.frame}.jpg`,
    alt: `track ${card.track_id} crossing ${card.line_id}`, loading: "lazy" }));
  const meta = element("div", { class: "meta" });
  meta.append(
    element("strong", { class: "class" }, card.class),
    element("span", {}, `${card.line_id} · ${card.direction || "?"}`),
    element("span", {}, `${card.ts} · ${card.camera_id}`),
    element("span", {}, `track ${card.track_id}, counted as ${card.counted_class}`),
    element("span", { class: card.decision ? `verdict set ${card.decision}` : "verdict" }, verdict(card)),
  );
  const actions = element("div", { class: "actions" });
  for (const action of ["confirm", ...PAGE_DATA.classes, "not_vehicle", "duplicate"]) {
    const button = element("button", { type: "button", "data-action": action, title: `key ${PAGE_DATA.labels[action]}` },
      ACTION_TEXT[action] || action);
    button.addEventListener("click", (event) => { event.stopPropagation(); setFocus(index); decide(action); });
    actions.append(button);
  }
  node.append(meta, actions);
  node.addEventListener("click", () => setFocus(index));
  return node;
}

function setFocus(index) {
  const nodes = document.querySelectorAll(".tile");
  if (!nodes.length) return;
  state.focus = Math.max(0, Math.min(index, nodes.length - 1));
  nodes.forEach((node, i) => node.classList.toggle("focused", i === state.focus));
  nodes[state.focus].focus({ preventScroll: true });
  nodes[state.focus].scrollIntoView({ block: "nearest" });
}

async function load() {
  try {
    const page = await getJSON(query());
    state.total = page.total;
    state.cards = page.cards;
    document.getElementById("tiles").replaceChildren(...page.cards.map(renderTile));
    const last = Math.min(state.offset + page.cards.length, state.total);
    document.getElementById("page-info").textContent =
      state.total ? `${state.offset + 1}–${last} of ${state.total}` : "no crossings match";
    setFocus(0);
  } catch (error) {
    showStatus(error.message, true);
  }
}

async function decide(action) {
  const index = state.focus;
  const card = state.cards[index];
  if (!card) return;
  const decision = PAGE_DATA.classes.includes(action) ? "reclass" : action;
  const payload = { video_id: card.video_id, track_id: card.track_id, line_id: card.line_id, frame: card.frame,
    first_frame: card.first_frame, last_frame: card.last_frame, decision };
  if (decision === "reclass") payload.class = action;
  const tile = document.querySelectorAll(".tile")[index];
  tile.classList.add("saving");
  try {
    const saved = await postJSON("/api/review", payload);
    card.decision = saved.decision;
    card.class = saved.class || card.class;
    tile.replaceWith(renderTile(card, index));
    showStatus(`saved: track ${card.track_id} at ${card.line_id}: ${verdict(card)}`);
    setFocus(index + 1);
  } catch (error) {
    tile.classList.remove("saving");
    showStatus(`not saved: ${error.message}`, true);
  }
}

function turnPage(step) {
  const next = state.offset + step * PAGE_SIZE;
  if (next < 0 || next >= state.total) return;
  state.offset = next;
  load();
}

document.addEventListener("keydown", (event) => {
  if (event.ctrlKey || event.metaKey || event.altKey || ["SELECT", "INPUT"].includes(event.target.tagName)) return;
  const key = event.key.toLowerCase();
  if (keyToAction[key]) decide(keyToAction[key]);
  else if (key === "arrowright" || key === "j") setFocus(state.focus + 1);
  else if (key === "arrowleft" || key === "k") setFocus(state.focus - 1);
  else if (key === "n") turnPage(1);
  else if (key === "p") turnPage(-1);
  else return;
  event.preventDefault();
});
for (const input of filters) input.addEventListener("change", () => { state.offset = 0; load(); input.blur(); });
document.getElementById("prev").addEventListener("click", () => turnPage(-1));
document.getElementById("next").addEventListener("click", () => turnPage(1));

getJSON("/api/review/filters").then((options) => {
  fillSelect(filters[0], options.cameras, "all");
  fillSelect(filters[1], options.lines, "all");
  fillSelect(filters[2], options.classes, "all");
}).catch((error) => showStatus(error.message, true));
load();
