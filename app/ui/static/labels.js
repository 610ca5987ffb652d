"use strict";
// The labelling page: pages of track cards, a focused card, one key per label.
const PAGE_SIZE = 12;
const state = { offset: 0, total: 0, cards: [], focus: 0 };
const keyToLabel = Object.fromEntries(Object.entries(PAGE_DATA.labels).map(([label, key]) => [key, label]));
const filters = ["camera", "class", "line", "labelled"].map((name) => document.getElementById(`f-${name}`));

function query() {
  const params = new URLSearchParams({ offset: state.offset, limit: PAGE_SIZE });
  for (const select of filters) if (select.value) params.set(select.id.slice(2), select.value);
  return `/api/tracks?${params}`;
}

function renderCard(card, index) {
  const node = element("article", { class: "card", tabindex: "-1", "data-video": card.video_id,
    "data-track": card.track_id, "data-index": index });
  const meta = element("div", { class: "meta" });
  meta.append(
    element("strong", {}, `track ${card.track_id}`),
    element("span", {}, `camera ${card.camera_id}`),
    element("span", {}, `class ${card.class}`),
    element("span", {}, `${card.first_ts} (${card.n_points} points)`),
    element("span", {}, card.lines.length ? `crossed ${card.lines.join(", ")}` : "crossed no line"),
    element("span", { class: card.label ? "label set" : "label" }, card.label || "unlabelled"),
  );
  const crops = element("div", { class: "crops" });
  for (let i = 0; i < 3; i++) {
    crops.append(element("img", { src: `/api/crop/${card.video_id}/${card.track_id}/${i}.jpg`,
      alt: `track ${card.track_id}, crop ${i + 1}`, loading: "lazy" }));
  }
  node.append(meta, crops);
  node.addEventListener("click", () => setFocus(index));
  return node;
}

function setFocus(index) {
  const nodes = document.querySelectorAll(".card");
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
    const main = document.getElementById("cards");
    main.replaceChildren(...page.cards.map(renderCard));
    const last = Math.min(state.offset + page.cards.length, state.total);
    document.getElementById("page-info").textContent =
      state.total ? `${state.offset + 1}–${last} of ${state.total}` : "no tracks match";
    setFocus(0);
  } catch (error) {
    showStatus(error.message, true);
  }
}

async function label(value) {
  const card = state.cards[state.focus];
  if (!card) return;
  try {
    await postJSON("/api/labels", { video_id: card.video_id, track_id: card.track_id, label: value });
    card.label = value;
    const badge = document.querySelectorAll(".card")[state.focus].querySelector(".label");
    badge.textContent = value;
    badge.className = "label set";
    showStatus(`track ${card.track_id}: ${value}`);
    setFocus(state.focus + 1);
  } catch (error) {
    showStatus(error.message, true);
  }
}

function turnPage(step) {
  const next = state.offset + step * PAGE_SIZE;
  if (next < 0 || next >= state.total) return;
  state.offset = next;
  load();
}

document.addEventListener("keydown", (event) => {
  if (event.ctrlKey || event.metaKey || event.altKey || event.target.tagName === "SELECT") return;
  const key = event.key.toLowerCase();
  if (keyToLabel[key]) label(keyToLabel[key]);
  else if (key === "arrowright" || key === "j") setFocus(state.focus + 1);
  else if (key === "arrowleft" || key === "k") setFocus(state.focus - 1);
  else if (key === "n") turnPage(1);
  else if (key === "p") turnPage(-1);
  else return;
  event.preventDefault();
});
for (const select of filters) select.addEventListener("change", () => { state.offset = 0; load(); select.blur(); });
document.getElementById("prev").addEventListener("click", () => turnPage(-1));
document.getElementById("next").addEventListener("click", () => turnPage(1));

getJSON("/api/filters").then((options) => {
  fillSelect(filters[0], options.cameras, "all");
  fillSelect(filters[1], options.classes, "all");
  fillSelect(filters[2], options.lines, "any");
}).catch((error) => showStatus(error.message, true));
load();
