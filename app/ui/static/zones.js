"use strict";
// The zone editor: a frame of the camera, its count lines and polygons drawn on it, drag to move corners.
const canvas = document.getElementById("frame");
const context = canvas.getContext("2d");
const errors = document.getElementById("zone-errors");
const form = document.getElementById("zone-form");
const editor = { name: null, doc: null, image: null, selected: null, drawing: null, drag: null };

function defaultDoc(width, height) {
  return { frame_size: [width, height], anchor: "bottom_center", lines: [], polygons: [], calibration_points: [] };
}

function toFrame(event) {
  const box = canvas.getBoundingClientRect();
  const x = ((event.clientX - box.left) * canvas.width) / box.width;
  const y = ((event.clientY - box.top) * canvas.height) / box.height;
  return [Math.round(Math.max(0, Math.min(canvas.width, x))), Math.round(Math.max(0, Math.min(canvas.height, y)))];
}

function pixelsPerScreenPixel() {
  return canvas.width / canvas.getBoundingClientRect().width;
}

function arrow(x, y, dx, dy, text, color) {
  const tipX = x + dx, tipY = y + dy;
  context.strokeStyle = color;
  context.fillStyle = color;
  context.beginPath(); context.moveTo(x, y); context.lineTo(tipX, tipY); context.stroke();
  const angle = Math.atan2(dy, dx), size = 8 * pixelsPerScreenPixel();
  context.beginPath();
  context.moveTo(tipX, tipY);
  context.lineTo(tipX - size * Math.cos(angle - 0.4), tipY - size * Math.sin(angle - 0.4));
  context.lineTo(tipX - size * Math.cos(angle + 0.4), tipY - size * Math.sin(angle + 0.4));
  context.fill();
  context.fillText(text, tipX + 4, tipY + 4);
}

function drawLine(line, selected) {
  const pts = line.points;
  context.lineWidth = (selected ? 4 : 2.5) * pixelsPerScreenPixel();
  context.strokeStyle = selected ? "#ffd23f" : "#2bd9fe";
  context.beginPath();
  pts.forEach(([x, y], i) => (i ? context.lineTo(x, y) : context.moveTo(x, y)));
  context.stroke();
  if (pts.length < 2) return;
  // Arrows on the middle segment: walking first -> last point, the left side (on the image) is (dy, -dx).
  const i = Math.floor((pts.length - 1) / 2);
  const [x0, y0] = pts[i], [x1, y1] = pts[i + 1];
  const length = Math.hypot(x1 - x0, y1 - y0) || 1;
  const nx = -(y1 - y0) / length, ny = (x1 - x0) / length;  // towards the right side
  const mx = (x0 + x1) / 2, my = (y0 + y1) / 2, reach = 30 * pixelsPerScreenPixel();
  context.lineWidth = 2 * pixelsPerScreenPixel();
  arrow(mx - nx * reach, my - ny * reach, nx * reach * 1.6, ny * reach * 1.6, line.directions[0] || "?", "#ff7a45");
  arrow(mx + nx * reach + 6, my + ny * reach + 6, -nx * reach * 1.6, -ny * reach * 1.6, line.directions[1] || "?", "#b4ff45");
  context.fillStyle = "#fff";
  context.fillText(line.id, pts[0][0] + 4, pts[0][1] - 6);
}

function drawPolygon(polygon, selected) {
  context.lineWidth = (selected ? 4 : 2) * pixelsPerScreenPixel();
  context.strokeStyle = selected ? "#ffd23f" : "#ff5ac8";
  context.fillStyle = "rgba(255, 90, 200, 0.18)";
  context.beginPath();
  polygon.points.forEach(([x, y], i) => (i ? context.lineTo(x, y) : context.moveTo(x, y)));
  context.closePath();
  context.fill();
  context.stroke();
  context.fillStyle = "#fff";
  const [x, y] = polygon.points[0] || [0, 0];
  context.fillText(`${polygon.id} (${polygon.roles.join(", ")})`, x + 4, y + 14);
}

function corners(points) {
  const r = 4 * pixelsPerScreenPixel();
  context.fillStyle = "#fff";
  for (const [x, y] of points) { context.beginPath(); context.arc(x, y, r, 0, 2 * Math.PI); context.fill(); }
}

function redraw() {
  context.clearRect(0, 0, canvas.width, canvas.height);
  if (editor.image) context.drawImage(editor.image, 0, 0, canvas.width, canvas.height);
  if (!editor.doc) return;
  context.font = `${Math.round(13 * pixelsPerScreenPixel())}px sans-serif`;
  for (const p of editor.doc.polygons) drawPolygon(p, editor.selected && editor.selected.item === p);
  for (const l of editor.doc.lines) drawLine(l, editor.selected && editor.selected.item === l);
  for (const item of [...editor.doc.lines, ...editor.doc.polygons]) corners(item.points);
  context.fillStyle = "#9dff00";
  for (const [x, y] of editor.doc.calibration_points) context.fillRect(x - 3, y - 3, 6, 6);
  if (editor.drawing) {
    const preview = editor.drawing;
    context.setLineDash([6, 4]);
    if (preview.kind === "lines") drawLine(preview.item, true); else if (preview.item.points.length) drawPolygon(preview.item, true);
    context.setLineDash([]);
    corners(preview.item.points);
  }
}

function listItems() {
  for (const kind of ["lines", "polygons"]) {
    const list = document.getElementById(kind === "lines" ? "line-list" : "polygon-list");
    list.replaceChildren(...editor.doc[kind].map((item) => {
      const li = element("li", {}, item.id);
      if (editor.selected && editor.selected.item === item) li.classList.add("selected");
      li.addEventListener("click", () => select(kind, item));
      return li;
    }));
  }
}

function checkboxes(fieldset, names, ticked, onChange) {
  fieldset.querySelectorAll("label").forEach((node) => node.remove());
  for (const name of names) {
    const box = element("input", { type: "checkbox", value: name, name: fieldset.id });
    box.checked = ticked.includes(name);
    box.addEventListener("change", onChange);
    const label = element("label");
    label.append(box, ` ${name}`);
    fieldset.append(label);
  }
}

function ticked(fieldset) {
  return [...fieldset.querySelectorAll("input:checked")].map((box) => box.value);
}

function select(kind, item) {
  editor.selected = item ? { kind, item } : null;
  form.classList.toggle("hidden", !item);
  if (item) {
    document.getElementById("form-title").textContent = kind === "lines" ? "Selected line" : "Selected polygon";
    document.getElementById("zone-id").value = item.id;
    document.getElementById("direction-fields").classList.toggle("hidden", kind !== "lines");
    document.getElementById("role-fields").classList.toggle("hidden", kind !== "polygons");
    if (kind === "lines") {
      document.getElementById("direction-0").value = item.directions[0];
      document.getElementById("direction-1").value = item.directions[1];
    } else {
      checkboxes(document.getElementById("role-fields"), PAGE_DATA.roles, item.roles,
        () => { item.roles = ticked(document.getElementById("role-fields")); redraw(); });
    }
    checkboxes(document.getElementById("class-fields"), PAGE_DATA.classes, item.classes || [], () => {
      const chosen = ticked(document.getElementById("class-fields"));
      item.classes = chosen.length ? chosen : null;
    });
  }
  listItems();
  redraw();
}

function bindField(id, apply) {
  document.getElementById(id).addEventListener("input", (event) => {
    if (editor.selected) { apply(editor.selected.item, event.target.value.trim()); listItems(); redraw(); }
  });
}
bindField("zone-id", (item, value) => { item.id = value; });
bindField("direction-0", (item, value) => { item.directions[0] = value; });
bindField("direction-1", (item, value) => { item.directions[1] = value; });

function freshId(prefix) {
  const used = new Set([...editor.doc.lines, ...editor.doc.polygons].map((z) => z.id));
  let n = 1;
  while (used.has(`${prefix}_${n}`)) n++;
  return `${prefix}_${n}`;
}

function startDrawing(kind) {
  if (!editor.doc) return;
  const item = kind === "lines"
    ? { id: freshId("line"), points: [], directions: ["left_to_right", "right_to_left"], classes: null }
    : { id: freshId("zone"), points: [], roles: ["dwell"], classes: null };
  editor.drawing = { kind, item };
  showStatus(kind === "lines" ? "drawing a line: click its points, Enter to finish" : "drawing a polygon: click its corners, Enter to finish");
  redraw();
}

function finishDrawing() {
  const drawing = editor.drawing;
  if (!drawing) return;
  editor.drawing = null;
  if (drawing.item.points.length < (drawing.kind === "lines" ? 2 : 3)) { showStatus("too few points: nothing added", true); redraw(); return; }
  editor.doc[drawing.kind].push(drawing.item);
  showStatus(`added ${drawing.item.id}; name it and save`);
  select(drawing.kind, drawing.item);
}

function nearestCorner(at) {
  const reach = 9 * pixelsPerScreenPixel();
  let best = null;
  for (const kind of ["lines", "polygons"]) {
    for (const item of editor.doc[kind]) {
      item.points.forEach((p, index) => {
        const d = Math.hypot(p[0] - at[0], p[1] - at[1]);
        if (d <= reach && (!best || d < best.d)) best = { kind, item, index, d };
      });
    }
  }
  return best;
}

canvas.addEventListener("mousedown", (event) => {
  if (!editor.doc) return;
  const at = toFrame(event);
  if (editor.drawing) { editor.drawing.item.points.push(at); redraw(); return; }
  const corner = nearestCorner(at);
  if (corner) { editor.drag = corner; select(corner.kind, corner.item); }
});
canvas.addEventListener("mousemove", (event) => {
  if (!editor.drag) return;
  editor.drag.item.points[editor.drag.index] = toFrame(event);
  redraw();
});
window.addEventListener("mouseup", () => { editor.drag = null; });
canvas.addEventListener("dblclick", (event) => { event.preventDefault(); finishDrawing(); });

function deleteSelected() {
  if (!editor.selected) return;
  const list = editor.doc[editor.selected.kind];
  list.splice(list.indexOf(editor.selected.item), 1);
  select(null, null);
}

async function save() {
  if (!editor.doc) return;
  errors.textContent = "";
  const { frame_size, anchor, lines, polygons } = editor.doc;
  try {
    const result = await postJSON(`/api/zones/${encodeURIComponent(editor.name)}`, { frame_size, anchor, lines, polygons });
    showStatus(result.saved ? `saved ${editor.name}.yaml: ${result.lines} lines, ${result.polygons} polygons`
      : `${editor.name}.yaml unchanged`);
  } catch (error) {
    errors.textContent = error.message;
    showStatus("not saved", true);
  }
}

function loadFrame(name, doc) {
  return new Promise((resolve) => {
    const image = new Image();
    image.onload = () => resolve(image);
    image.onerror = () => resolve(null);
    image.src = `/api/frame/${encodeURIComponent(name)}.jpg`;
  }).then((image) => {
    editor.image = image;
    const [width, height] = doc ? doc.frame_size : image ? [image.naturalWidth, image.naturalHeight] : [640, 360];
    canvas.width = width;
    canvas.height = height;
  });
}

async function open(name) {
  errors.textContent = "";
  editor.drawing = null;
  try {
    const file = await getJSON(`/api/zones/${encodeURIComponent(name)}`);
    if (file.invalid) {
      editor.doc = null;
      errors.textContent = `${file.invalid}\nFix the file by hand, then reload.`;
      return;
    }
    await loadFrame(name, file.exists ? file : null);
    editor.name = name;
    editor.doc = file.exists ? file : defaultDoc(canvas.width, canvas.height);
    const note = document.getElementById("calibration-note");
    note.classList.toggle("hidden", !editor.doc.calibration_points.length);
    note.textContent = `${editor.doc.calibration_points.length} calibration points (green squares) are kept as they are.`;
    select(null, null);
    showStatus(file.exists ? `opened ${name}.yaml` : `new camera file ${name}.yaml (saved on Save)`);
  } catch (error) {
    errors.textContent = error.message;
  }
}

document.getElementById("draw-line").addEventListener("click", () => startDrawing("lines"));
document.getElementById("draw-polygon").addEventListener("click", () => startDrawing("polygons"));
document.getElementById("delete-zone").addEventListener("click", deleteSelected);
document.getElementById("save").addEventListener("click", save);
document.getElementById("camera-file").addEventListener("change", (event) => open(event.target.value));
// The rule of app.camera_file.folder.CAMERA_NAME, checked here too: a name with a "/" would not even reach it.
const CAMERA_NAME = /^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$/;
document.getElementById("create-camera").addEventListener("click", () => {
  const name = document.getElementById("new-camera").value.trim();
  if (!name) return;
  if (CAMERA_NAME.test(name) && !name.includes("..")) open(name);
  else errors.textContent = `camera file name '${name}' must be letters, digits, '_', '-' or '.' (no leading dot), ` +
    "at most 100 characters";
});
document.addEventListener("keydown", (event) => {
  const typing = ["INPUT", "SELECT"].includes(event.target.tagName);
  if ((event.ctrlKey || event.metaKey) && event.key.toLowerCase() === "s") { event.preventDefault(); save(); return; }
  if (event.key === "Enter" && editor.drawing) { event.preventDefault(); finishDrawing(); return; }
  if (event.key === "Escape" && editor.drawing) { editor.drawing = null; showStatus("drawing cancelled"); redraw(); return; }
  if (typing) return;
  if (event.key === "l") startDrawing("lines");
  else if (event.key === "g") startDrawing("polygons");
  else if (event.key === "Delete") deleteSelected();
});

getJSON("/api/cameras").then((cameras) => {
  const select = document.getElementById("camera-file");
  const names = [...cameras.files, ...cameras.cameras_without_file];
  select.replaceChildren(...names.map((name) => element("option", { value: name },
    cameras.files.includes(name) ? `${name}.yaml` : `${name} (no file yet)`)));
  if (names.length) open(names[0]);
}).catch((error) => showStatus(error.message, true));
