// auxft serve page: pick a photo, see the detections, name an object, see the name.
// Plain JS, no framework, no network beyond this server's /api (docs/serve.md).
"use strict";

const $ = (id) => document.getElementById(id);
const state = {
  model: null,        // GET /api/model
  blob: null,         // the current photo's bytes (re-sent when the server forgot image_id)
  bitmap: null,       // the decoded photo, drawn under the boxes
  imageId: null, width: 0, height: 0,
  detections: [],
  selected: -1,       // index into detections, or -1
  box: null,          // [x0,y0,x1,y1] in image pixels: the box to enrol
  instances: [],
  stream: null,       // webcam MediaStream
};

// ---- messages ---------------------------------------------------------------
function say(text) { $("status").textContent = text; }
function showError(text) {
  const el = $("error");
  el.textContent = text;
  el.hidden = !text;
}

// ---- the API ----------------------------------------------------------------
class ApiError extends Error {
  constructor(status, message) { super(message); this.status = status; }
}

function tokenHeaders() {
  const token = sessionStorage.getItem("auxft-token") || "";
  return state.model && state.model.token_required && token ? { "X-Auxft-Token": token } : {};
}

async function api(path, options = {}) {
  const response = await fetch(path, options);
  let body = null;
  try { body = await response.json(); } catch (_) { /* not JSON: reported below */ }
  if (!response.ok) {
    const why = body && body.error ? body.error : `${response.status} ${response.statusText}`;
    if (response.status === 401) $("token-box").hidden = false;
    throw new ApiError(response.status, `${path.split("?")[0]}: ${why}`);
  }
  if (body === null) throw new ApiError(response.status, `${path}: the answer was not JSON`);
  return body;
}

const jsonPost = (path, value, method = "POST") => api(path, {
  method, headers: { "Content-Type": "application/json", ...tokenHeaders() }, body: JSON.stringify(value),
});

// ---- names: the server's rules, checked here first ---------------------------
function nameProblem(name) {
  const bytes = new TextEncoder().encode(name).length;
  if (bytes === 0) return "Type a name (1-64 bytes).";
  if (bytes > 64) return `The name is ${bytes} bytes; at most 64 are allowed.`;
  if (name.startsWith(" ") || name.endsWith(" ")) return "The name may not start or end with a space.";
  if (/[\u0000-\u001f\u007f-\u009f]/.test(name)) return "The name may not hold control characters.";
  if (/[\/\\]/.test(name)) return "The name may not hold / or \\.";
  return "";
}

// ---- the model ----------------------------------------------------------------
async function loadModel() {
  const m = await api("/api/model");
  state.model = m;
  $("model-info").textContent =
    `${m.model}: ${m.nc} classes at ${m.imgsz} px, ${m.feature_dim}-d features (${m.features}); ` +
    `uploads up to ${(m.max_upload_bytes / 1048576).toFixed(0)} MB and ${(m.max_pixels / 1e6).toFixed(0)} Mpx`;
  const select = $("coarse");
  select.replaceChildren(...m.classes.map((name, i) => new Option(`${name} (${i})`, String(i))));
  $("token-box").hidden = !m.token_required;
}

// ---- detect -------------------------------------------------------------------
async function decodeForCanvas(blob) {
  if (window.createImageBitmap) {
    try { return await createImageBitmap(blob, { imageOrientation: "none" }); } catch (_) { /* below */ }
  }
  return new Promise((resolve, reject) => {
    const img = new Image();
    img.onload = () => resolve(img);
    img.onerror = () => reject(new Error("the browser cannot show this image (the server may still read it)"));
    img.src = URL.createObjectURL(blob);
  });
}

async function detect(blob, keepSelection = false) {
  showError("");
  say("Detecting…");
  const result = await api("/api/detect", { method: "POST", headers: { "Content-Type": blob.type || "application/octet-stream" }, body: blob });
  state.blob = blob;
  state.imageId = result.image_id;
  state.width = result.width;
  state.height = result.height;
  state.detections = result.detections;
  state.selected = -1;                       // indices change with each detect
  if (!keepSelection) setBox(null);
  try { state.bitmap = await decodeForCanvas(blob); } catch (e) { state.bitmap = null; showError(e.message); }
  draw();
  renderDetections();
  const t = result.timing_ms;
  $("timing").textContent = `detect ${fmt(t.total)} ms (decode ${fmt(t.decode)}, preprocess ${fmt(t.preprocess)}, ` +
    `inference ${fmt(t.inference)}, nms ${fmt(t.nms)}, personalize ${fmt(t.personalize)}) · ${result.width}×${result.height}`;
  const personal = result.detections.filter((d) => d.personal).length;
  say(`${result.detections.length} detections, ${personal} of them named by you.`);
}

const fmt = (ms) => (ms === undefined || ms === null ? "–" : Number(ms).toFixed(1));
const labelOf = (d) => d.personal
  ? `${d.name} ${Number(d.score).toFixed(2)} · ${d.coarse_name} ${d.conf.toFixed(2)}`
  : `${d.coarse_name} ${d.conf.toFixed(2)}`;

function renderDetections() {
  const list = $("detections");
  list.replaceChildren(...state.detections.map((d, i) => {
    const button = document.createElement("button");
    button.type = "button";
    button.className = d.personal ? "personal" : "";
    button.setAttribute("aria-pressed", String(i === state.selected));
    button.textContent = labelOf(d);
    const tag = document.createElement("span");
    tag.className = d.personal ? "tag personal" : "tag";
    tag.textContent = d.personal ? "personal" : "fallback";
    button.append(tag);
    button.addEventListener("click", () => selectDetection(i));
    const item = document.createElement("li");
    item.append(button);
    return item;
  }));
  if (!state.detections.length && state.imageId) {
    const item = document.createElement("li");
    item.className = "muted";
    item.textContent = "No detections: drag a box on the photo.";
    list.append(item);
  }
}

function selectDetection(i) {
  state.selected = i;
  const d = state.detections[i];
  setBox(d.box.map((v) => Math.round(v)));
  $("coarse").value = String(d.coarse);
  draw();
  renderDetections();
  $("name").focus();
}

function setBox(box) {
  state.box = box;
  $("box").value = box ? box.join(",") : "";
}

// ---- drawing --------------------------------------------------------------------
const canvas = $("view");
const ctx = canvas.getContext("2d");

function draw(dragBox = null) {
  const w = state.width || 640, h = state.height || 360;
  if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
  ctx.clearRect(0, 0, w, h);
  if (state.bitmap) ctx.drawImage(state.bitmap, 0, 0, w, h);
  $("drop-hint").hidden = Boolean(state.bitmap || state.imageId);
  const line = Math.max(2, Math.round(w / 320));
  const font = Math.max(12, Math.round(w / 48));
  ctx.font = `${font}px system-ui, sans-serif`;
  ctx.textBaseline = "top";
  state.detections.forEach((d, i) => {
    const color = d.personal ? "#e8590c" : "#0b5fff";
    strokeBox(d.box, color, i === state.selected ? line * 2 : line, []);
    const text = (d.personal ? "★ " : "") + labelOf(d);
    const [x0, y0] = d.box;
    const tw = ctx.measureText(text).width + 8, th = font + 6;
    const ty = y0 - th >= 0 ? y0 - th : y0;
    ctx.fillStyle = color;
    ctx.fillRect(x0, ty, tw, th);
    ctx.fillStyle = "#fff";
    ctx.fillText(text, x0 + 4, ty + 3);
  });
  const own = dragBox || (state.selected < 0 ? state.box : null);
  if (own) strokeBox(own, "#1b7f3b", line, [line * 3, line * 2]);
}

function strokeBox([x0, y0, x1, y1], color, width, dash) {
  ctx.strokeStyle = color;
  ctx.lineWidth = width;
  ctx.setLineDash(dash);
  ctx.strokeRect(x0, y0, x1 - x0, y1 - y0);
  ctx.setLineDash([]);
}

// Canvas pixels are image pixels; the canvas is only scaled by CSS.
function imagePoint(event) {
  const r = canvas.getBoundingClientRect();
  const x = ((event.clientX - r.left) / r.width) * canvas.width;
  const y = ((event.clientY - r.top) / r.height) * canvas.height;
  return [Math.min(Math.max(Math.round(x), 0), canvas.width), Math.min(Math.max(Math.round(y), 0), canvas.height)];
}

let dragStart = null;
canvas.addEventListener("pointerdown", (e) => {
  if (!state.imageId) return;
  dragStart = imagePoint(e);
  canvas.setPointerCapture(e.pointerId);
});
canvas.addEventListener("pointermove", (e) => {
  if (dragStart) draw(boxFrom(dragStart, imagePoint(e)));
});
canvas.addEventListener("pointerup", (e) => {
  if (!dragStart) return;
  const end = imagePoint(e), start = dragStart;
  dragStart = null;
  const box = boxFrom(start, end);
  const minSide = Math.max(4, canvas.width / 100);
  if (box[2] - box[0] < minSide && box[3] - box[1] < minSide) return clickAt(end);
  state.selected = -1;
  setBox(box);
  draw();
  renderDetections();
  say(`Box ${box.join(",")} drawn: name it and enrol.`);
});

const boxFrom = ([ax, ay], [bx, by]) => [Math.min(ax, bx), Math.min(ay, by), Math.max(ax, bx), Math.max(ay, by)];

// A click selects the smallest detection under the pointer.
function clickAt([x, y]) {
  let best = -1, bestArea = Infinity;
  state.detections.forEach((d, i) => {
    const [x0, y0, x1, y1] = d.box, area = (x1 - x0) * (y1 - y0);
    if (x >= x0 && x <= x1 && y >= y0 && y <= y1 && area < bestArea) { best = i; bestArea = area; }
  });
  if (best >= 0) selectDetection(best);
}

// ---- photo sources: file, drop, webcam ------------------------------------------------
function run(task) {
  task().catch((e) => { say(""); showError(e.message || String(e)); });
}

$("file").addEventListener("change", (e) => {
  const file = e.target.files[0];
  if (file) run(() => detect(file));
});

const drop = $("drop");
drop.addEventListener("dragover", (e) => { e.preventDefault(); drop.classList.add("over"); });
drop.addEventListener("dragleave", () => drop.classList.remove("over"));
drop.addEventListener("drop", (e) => {
  e.preventDefault();
  drop.classList.remove("over");
  const file = e.dataTransfer.files[0];
  if (file) run(() => detect(file));
});

function showWebcam(on) {
  $("video").hidden = !on;
  canvas.hidden = on;
  $("webcam-start").hidden = on;
  $("webcam-capture").hidden = !on;
  $("webcam-stop").hidden = !on;
}

if (navigator.mediaDevices && navigator.mediaDevices.getUserMedia) {
  $("webcam-start").hidden = false;
  $("webcam-start").addEventListener("click", () => run(async () => {
    state.stream = await navigator.mediaDevices.getUserMedia({ video: true, audio: false });
    $("video").srcObject = state.stream;
    showWebcam(true);
    $("webcam-capture").focus();
  }));
  $("webcam-capture").addEventListener("click", () => run(async () => {
    const video = $("video");
    const frame = document.createElement("canvas");
    frame.width = video.videoWidth;
    frame.height = video.videoHeight;
    frame.getContext("2d").drawImage(video, 0, 0);
    const blob = await new Promise((resolve) => frame.toBlob(resolve, "image/jpeg", 0.92));
    stopWebcam();
    await detect(blob);
  }));
  $("webcam-stop").addEventListener("click", stopWebcam);
}

function stopWebcam() {
  if (state.stream) state.stream.getTracks().forEach((t) => t.stop());
  state.stream = null;
  showWebcam(false);
}

// ---- enrol --------------------------------------------------------------------------
function parseBox(text) {
  const parts = text.split(",").map((s) => Number(s.trim()));
  if (parts.length !== 4 || parts.some((v) => !Number.isFinite(v))) return null;
  const [x0, y0, x1, y1] = parts;
  return x1 > x0 && y1 > y0 ? parts : null;
}

$("name").addEventListener("input", () => {
  const name = $("name").value;
  const known = state.instances.find((i) => i.name === name);
  $("name").setAttribute("aria-invalid", String(Boolean(name) && Boolean(nameProblem(name))));
  $("enroll-result").textContent = known ? `Adds support photo ${known.count + 1} to "${name}".` : "";
});

$("enroll-form").addEventListener("submit", (e) => {
  e.preventDefault();
  run(enroll);
});

async function enroll() {
  showError("");
  if (!state.imageId) throw new Error("Pick a photo first.");
  const box = parseBox($("box").value);
  if (!box) throw new Error("Box: select a detection, drag a box, or type x0,y0,x1,y1 with x1 > x0 and y1 > y0.");
  const name = $("name").value;
  const problem = nameProblem(name);
  $("name").setAttribute("aria-invalid", String(Boolean(problem)));
  if (problem) { $("name").focus(); throw new Error(`Name: ${problem}`); }
  const coarse = Number($("coarse").value);
  $("enroll").disabled = true;
  try {
    say("Enrolling…");
    let result;
    try {
      result = await jsonPost("/api/enroll", { image_id: state.imageId, box, name, coarse });
    } catch (err) {
      if (!(err instanceof ApiError) || err.status !== 404 || !state.blob) throw err;
      result = await enrollUpload(box, name, coarse);  // the server no longer holds this image
    }
    const inst = result.instance, t = result.timing_ms;
    $("enroll-result").textContent =
      `"${inst.name}" (${inst.coarse_name}): ${inst.count} support photo${inst.count === 1 ? "" : "s"}` +
      (inst.count > 5 ? " (the paper's protocol uses 1-5)" : "") +
      ` · features ${fmt(t.features)} ms, store ${fmt(t.store)} ms, total ${fmt(t.total)} ms`;
    await loadInstances();
    await detect(state.blob, true);
    say(`Enrolled "${inst.name}"; the photo was detected again.`);
  } finally {
    $("enroll").disabled = false;
  }
}

function enrollUpload(box, name, coarse) {
  const form = new FormData();
  form.append("image", state.blob, "photo");
  form.append("box", box.join(","));
  form.append("name", name);
  form.append("coarse", String(coarse));
  return api("/api/enroll", { method: "POST", headers: tokenHeaders(), body: form });
}

// ---- instances ------------------------------------------------------------------------
async function loadInstances() {
  state.instances = (await api("/api/instances")).instances;
  $("instances-empty").hidden = state.instances.length > 0;
  $("instances").replaceChildren(...state.instances.map(instanceRow));
}

function instanceRow(inst) {
  const row = document.createElement("tr");
  const cells = [inst.name, inst.coarse_name, String(inst.count)].map((text) => {
    const td = document.createElement("td");
    td.textContent = text;
    return td;
  });
  const actions = document.createElement("td");
  actions.className = "actions";
  actions.append(
    actionButton("Rename", `Rename ${inst.name}`, () => startRename(row, cells[0], inst.name)),
    actionButton("Delete", `Delete ${inst.name}`, () => run(() => removeInstance(inst.name))));
  row.append(...cells, actions);
  return row;
}

function actionButton(text, label, onClick) {
  const b = document.createElement("button");
  b.type = "button";
  b.textContent = text;
  b.setAttribute("aria-label", label);
  b.addEventListener("click", onClick);
  return b;
}

// Rename in place: Enter saves, Escape cancels.
function startRename(row, cell, oldName) {
  const input = document.createElement("input");
  input.value = oldName;
  input.setAttribute("aria-label", `New name for ${oldName}`);
  cell.replaceChildren(input);
  input.focus();
  input.select();
  input.addEventListener("keydown", (e) => {
    if (e.key === "Escape") { cell.textContent = oldName; return; }
    if (e.key !== "Enter") return;
    e.preventDefault();
    const to = input.value;
    const problem = nameProblem(to);
    if (problem) { showError(`New name: ${problem}`); return; }
    run(async () => {
      await jsonPost(`/api/instances/${encodeURIComponent(oldName)}/rename`, { to });
      say(`Renamed "${oldName}" to "${to}".`);
      await afterInstancesChanged();
    });
  });
}

async function removeInstance(name) {
  if (!window.confirm(`Delete "${name}" and all its support photos?`)) return;
  await api(`/api/instances/${encodeURIComponent(name)}`, { method: "DELETE", headers: tokenHeaders() });
  say(`Deleted "${name}".`);
  await afterInstancesChanged();
}

async function afterInstancesChanged() {
  await loadInstances();
  if (state.blob) await detect(state.blob, true);
}

// ---- start ------------------------------------------------------------------------------
const tokenInput = $("token");
tokenInput.value = sessionStorage.getItem("auxft-token") || "";
tokenInput.addEventListener("input", () => sessionStorage.setItem("auxft-token", tokenInput.value));

draw();
run(async () => {
  await loadModel();
  await loadInstances();
  say("Ready: pick or drop a photo.");
});
