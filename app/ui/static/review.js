"use strict";
// The review page: tiles of counted crossings, a focused tile, one key (or button) per decision; a decision shows
// as saved only once the server has committed it.
const keyToAction = Object.fromEntries(Object.entries(PAGE_DATA.labels).map(([action, key]) => [key, action]));
const filters = ["camera", "line", "class", "from", "to", "reviewed"].map((n) => document.getElementById(`f-${n}`));
const DECISION_TEXT = { confirm: "confirmed", reclass: "re-classed", not_vehicle: "not a vehicle",
  duplicate: "counted twice" };
const ACTION_TEXT = { confirm: "✓ right", not_vehicle: "not a vehicle", duplicate: "counted twice" };
const grid = new PagedGrid({ containerId: "tiles", itemSelector: ".tile", pageSize: 24, url: query,
  render: renderTile, empty: "no crossings match" });

function query(offset, limit) {
  const params = new URLSearchParams({ offset, limit });
  for (const input of filters) if (input.value) params.set(input.id.slice(2), input.value);
  return `/api/review/crossings?${params}`;
}

// What the tile says: the decision on this crossing, and the track's verdict where it came from another crossing
// (a vehicle's class, or "not a vehicle", holds for every crossing of its track; "counted twice" for its own only).
function verdict(card) {
  const judged = (decision, cls) => (decision === "not_vehicle" ? DECISION_TEXT[decision]
    : `${DECISION_TEXT[decision]}: ${cls}`);
  const vehicle = card.verdict ? judged(card.verdict, card.class) : null;
  if (!card.decision) return vehicle ? `not reviewed here; the vehicle was ${vehicle}` : "not reviewed";
  if (card.decision === "duplicate") return DECISION_TEXT.duplicate;
  const own = judged(card.decision, card.reviewed_class);
  return vehicle && vehicle !== own ? `${own}; since then ${vehicle}` : own;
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
    element("span", {}, `${card.ts} UTC · ${card.camera_id}`),
    element("span", {}, `track ${card.track_id}, counted as ${card.counted_class}`),
    element("span", { class: card.decision ? `verdict set ${card.decision}` : "verdict" }, verdict(card)),
  );
  const actions = element("div", { class: "actions" });
  for (const action of ["confirm", ...PAGE_DATA.classes, "not_vehicle", "duplicate"]) {
    const title = `key ${PAGE_DATA.labels[action]}`;
    const button = element("button", { type: "button", "data-action": action, title }, ACTION_TEXT[action] || action);
    button.addEventListener("click", (event) => { event.stopPropagation(); grid.focus(index); decide(action); });
    actions.append(button);
  }
  node.append(meta, actions);
  node.addEventListener("click", () => grid.focus(index));
  return node;
}

async function decide(action) {
  const index = grid.focused;
  const card = grid.cards[index];
  if (!card) return;
  const decision = PAGE_DATA.classes.includes(action) ? "reclass" : action;
  const payload = { video_id: card.video_id, track_id: card.track_id, line_id: card.line_id, frame: card.frame,
    first_frame: card.first_frame, last_frame: card.last_frame, decision };
  if (decision === "reclass") payload.class = action;
  if (decision === "confirm") {  // what "right" says is right: refused if the vehicle was decided on elsewhere since
    payload.shown_verdict = card.verdict;
    payload.shown_class = card.class;
  }
  const tile = grid.items()[index];
  tile.classList.add("saving");
  try {
    const saved = await postJSON("/api/review", payload);
    if (!card.decision && filters[5].value === "unreviewed") grid.gone += 1;
    card.decision = saved.decision;
    card.reviewed_class = saved.class;
    grid.cards.forEach((other, i) => {  // the verdict holds for every tile of the track
      if (other.video_id !== card.video_id || other.track_id !== card.track_id) return;
      other.verdict = saved.verdict;
      other.class = saved.counts_as;
      grid.items()[i].replaceWith(renderTile(other, i));
    });
    showStatus(`saved: track ${card.track_id} at ${card.line_id}: ${verdict(card)}`);
    grid.focus(index + 1);
  } catch (error) {
    tile.classList.remove("saving");
    showStatus(`not saved: ${error.message}`, true);
  }
}

grid.wire(filters, (key) => {
  if (!keyToAction[key]) return false;
  decide(keyToAction[key]);
  return true;
});
getJSON("/api/review/filters").then((options) => {
  fillSelect(filters[0], options.cameras, "all");
  fillSelect(filters[1], options.lines, "all");
  fillSelect(filters[2], options.classes, "all");
}).catch((error) => showStatus(error.message, true));
grid.load();
