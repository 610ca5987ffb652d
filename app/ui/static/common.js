"use strict";
// Shared by the pages: the per-run token, JSON requests, the status line, and the paged grid of cards.
const TOKEN = document.querySelector('meta[name="traffic-job-token"]').content;
const PAGE_DATA = {
  labels: JSON.parse(document.body.dataset.labels),
  classes: JSON.parse(document.body.dataset.classes),
  roles: JSON.parse(document.body.dataset.roles),
};

// The server's answer as JSON; an error's own message, or its status where the answer is no JSON (a 404 page).
async function answerOf(response) {
  let body;
  try {
    body = await response.json();
  } catch {
    throw new Error(`the server answered ${response.status} ${response.statusText}, not with data`);
  }
  if (!response.ok) throw new Error(body.error || response.statusText);
  return body;
}

async function getJSON(url) {
  return answerOf(await fetch(url, { headers: { Accept: "application/json" } }));
}

async function postJSON(url, payload) {
  return answerOf(await fetch(url, {
    method: "POST",
    headers: { "Content-Type": "application/json", "X-Traffic-Job-Token": TOKEN },
    body: JSON.stringify(payload),
  }));
}

function showStatus(text, bad = false) {
  const status = document.getElementById("status");
  status.textContent = text;
  status.classList.toggle("bad", bad);
}

function element(tag, attributes = {}, text = "") {
  const node = document.createElement(tag);
  for (const [key, value] of Object.entries(attributes)) node.setAttribute(key, value);
  if (text) node.textContent = text;
  return node;
}

function fillSelect(select, values, firstLabel) {
  const keep = select.value;
  select.replaceChildren(element("option", { value: "" }, firstLabel));
  for (const value of values) select.append(element("option", { value }, value));
  if (values.includes(keep)) select.value = keep;
}

// A paged grid of focusable items (the labelling and review pages): one page of `pageSize` items fetched from
// url(offset, limit) as { total, cards }, each drawn by render(card, index) into the element `containerId`; the
// item focused, and the keys that move the focus and turn the page. `gone` counts the items of this page that no
// longer match the filters (reviewed under "not reviewed"): the next page starts that much earlier.
class PagedGrid {
  constructor({ containerId, itemSelector, pageSize, url, render, empty }) {
    Object.assign(this, { containerId, itemSelector, pageSize, url, render, empty });
    Object.assign(this, { offset: 0, total: 0, cards: [], focused: 0, gone: 0 });
  }

  items() { return document.querySelectorAll(this.itemSelector); }

  focus(index) {
    const nodes = this.items();
    if (!nodes.length) return;
    this.focused = Math.max(0, Math.min(index, nodes.length - 1));
    nodes.forEach((node, i) => node.classList.toggle("focused", i === this.focused));
    nodes[this.focused].focus({ preventScroll: true });
    nodes[this.focused].scrollIntoView({ block: "nearest" });
  }

  async load() {
    try {
      const page = await getJSON(this.url(this.offset, this.pageSize));
      this.total = page.total;
      this.cards = page.cards;
      this.gone = 0;
      document.getElementById(this.containerId).replaceChildren(...page.cards.map((card, i) => this.render(card, i)));
      const last = Math.min(this.offset + page.cards.length, this.total);
      document.getElementById("page-info").textContent =
        this.total ? `${this.offset + 1}–${last} of ${this.total}` : this.empty;
      this.focus(0);
    } catch (error) {
      showStatus(error.message, true);
    }
  }

  turn(step) {
    if (step > 0 ? this.offset + this.pageSize - this.gone >= this.total - this.gone : this.offset === 0) return;
    this.offset = step > 0 ? this.offset + this.pageSize - this.gone : Math.max(0, this.offset - this.pageSize);
    this.load();
  }

  // Wires the filters (each reloads from the first page), the page buttons, and the keys: arrows or j/k move, n/p
  // turn the page, and any other key goes to onKey(key), which says whether it used it.
  wire(filters, onKey) {
    for (const input of filters) {
      input.addEventListener("change", () => { this.offset = 0; this.load(); input.blur(); });
    }
    document.getElementById("prev").addEventListener("click", () => this.turn(-1));
    document.getElementById("next").addEventListener("click", () => this.turn(1));
    document.addEventListener("keydown", (event) => {
      if (event.ctrlKey || event.metaKey || event.altKey || ["SELECT", "INPUT"].includes(event.target.tagName)) return;
      const key = event.key.toLowerCase();
      if (key === "arrowright" || key === "j") this.focus(this.focused + 1);
      else if (key === "arrowleft" || key === "k") this.focus(this.focused - 1);
      else if (key === "n") this.turn(1);
      else if (key === "p") this.turn(-1);
      else if (!onKey(key)) return;
      event.preventDefault();
    });
  }
}

// Every page shows crops or frames of the stored videos: say once, above the status line, when some of those files
// are not where the database (or --videos) says, instead of leaving broken images.
getJSON("/api/videos/missing").then((answer) => {
  if (!answer.missing) return;
  const where = answer.videos_dir ? `in ${answer.videos_dir} (or have another size there)`
    : "where the database says (moved, removed, or another size)";
  const notice = document.getElementById("notice");
  notice.textContent = `${answer.missing} of the ${answer.stored} stored videos are not ${where}, e.g. ` +
    `${answer.examples.join(", ")}: their crops and frames cannot be shown. Start traffic-job ui with ` +
    "--videos FOLDER, the folder they are in now.";
  notice.hidden = false;
}).catch((error) => showStatus(error.message, true));
