"use strict";
// The labelling page: pages of track cards, a focused card, one key per label.
const keyToLabel = Object.fromEntries(Object.entries(PAGE_DATA.labels).map(([label, key]) => [key, label]));
const filters = ["camera", "class", "line", "labelled"].map((name) => document.getElementById(`f-${name}`));
const grid = new PagedGrid({ containerId: "cards", itemSelector: ".card", pageSize: 12, url: query,
  render: renderCard, empty: "no tracks match" });

function query(offset, limit) {
  const params = new URLSearchParams({ offset, limit });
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
  node.addEventListener("click", () => grid.focus(index));
  return node;
}

async function label(value) {
  const index = grid.focused;  // the card labelled, wherever the focus is when the answer comes
  const card = grid.cards[index];
  if (!card) return;
  try {
    await postJSON("/api/labels", { video_id: card.video_id, track_id: card.track_id, label: value });
    if (!card.label && filters[3].value === "unlabelled") grid.gone += 1;
    card.label = value;
    const badge = grid.items()[index].querySelector(".label");
    badge.textContent = value;
    badge.className = "label set";
    showStatus(`track ${card.track_id}: ${value}`);
    grid.focus(index + 1);
  } catch (error) {
    showStatus(error.message, true);
  }
}

grid.wire(filters, (key) => {
  if (!keyToLabel[key]) return false;
  label(keyToLabel[key]);
  return true;
});
getJSON("/api/filters").then((options) => {
  fillSelect(filters[0], options.cameras, "all");
  fillSelect(filters[1], options.classes, "all");
  fillSelect(filters[2], options.lines, "any");
}).catch((error) => showStatus(error.message, true));
grid.load();
