"use strict";
// Shared by both pages: the per-run token, JSON requests, and the status line.
const TOKEN = document.querySelector('meta[name="traffic-job-token"]').content;
const PAGE_DATA = {
  labels: JSON.parse(document.body.dataset.labels),
  classes: JSON.parse(document.body.dataset.classes),
  roles: JSON.parse(document.body.dataset.roles),
};

async function getJSON(url) {
  const response = await fetch(url, { headers: { Accept: "application/json" } });
  const body = await response.json();
  if (!response.ok) throw new Error(body.error || response.statusText);
  return body;
}

async function postJSON(url, payload) {
  const response = await fetch(url, {
    method: "POST",
    headers: { "Content-Type": "application/json", "X-Traffic-Job-Token": TOKEN },
    body: JSON.stringify(payload),
  });
  const body = await response.json();
  if (!response.ok) throw new Error(body.error || response.statusText);
  return body;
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
