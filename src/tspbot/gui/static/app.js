// The page of `tspbot gui`. Every text that comes from a user or a file (pen names, image names,
// messages) is put into the page with textContent or as an input's value, never as markup.
"use strict";

const $ = (sel) => document.querySelector(sel);
const state = {
  config: null, image: null, imageName: null, run: null, job: null, planJob: null,
  source: null, planSource: null, pens: [], suggested: null,
};
const ACCEPTED = ["image/png", "image/jpeg", "image/tiff", "image/bmp", "image/gif", "image/webp"];

function el(tag, props = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(props)) {
    if (k === "text") e.textContent = v;
    else if (k === "class") e.className = v;
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c);
  return e;
}

async function api(method, url, body, raw) {
  const init = { method, headers: {} };
  if (raw !== undefined) { init.body = raw; init.headers["content-type"] = "application/octet-stream"; }
  else if (body !== undefined) { init.body = JSON.stringify(body); init.headers["content-type"] = "application/json"; }
  const resp = await fetch(url, init);
  const type = resp.headers.get("content-type") || "";
  const data = type.includes("json") ? await resp.json() : await resp.blob();
  if (!resp.ok) throw new Error((data && data.error) || `the server answered ${resp.status}`);
  return data;
}

function fileUrl(runId, rel, download) {
  const path = rel.split("/").map(encodeURIComponent).join("/");
  return `/api/runs/${encodeURIComponent(runId)}/files/${path}` + (download ? "?download=1" : "");
}

const mib = (n) => `${Number((n / 2 ** 20).toPrecision(3))} MiB`;

// --- image ----------------------------------------------------------------------------------
async function takeFile(file) {
  const err = $("#image-error");
  err.textContent = "";
  const lim = state.config.limits;
  if (!ACCEPTED.includes(file.type) && file.type !== "") {
    err.textContent = `error: ${file.name} is not an image the app reads (PNG, JPEG, TIFF, BMP, GIF, WebP)`;
    return;
  }
  if (file.size > lim.max_upload_bytes) {
    err.textContent = `error: the file is ${mib(file.size)}, above the upload limit of ${mib(lim.max_upload_bytes)}; choose a smaller image`;
    return;
  }
  $("#image-info").textContent = `checking ${file.name}…`;
  try {
    const info = await api("POST", `/api/images?name=${encodeURIComponent(file.name)}`, undefined, file);
    state.image = info.image;
    state.imageName = file.name;
    state.run = null;
    const thumb = $("#thumb");
    thumb.src = URL.createObjectURL(file);
    thumb.hidden = false;
    $("#image-info").textContent = `${file.name}: ${info.width} × ${info.height} px`;
    $("#run").disabled = false;
  } catch (e) {
    $("#image-info").textContent = "";
    err.textContent = e.message;
  }
}

function setupDrop() {
  const drop = $("#drop");
  drop.addEventListener("dragover", (ev) => { ev.preventDefault(); drop.classList.add("over"); });
  drop.addEventListener("dragleave", () => drop.classList.remove("over"));
  drop.addEventListener("drop", (ev) => {
    ev.preventDefault();
    drop.classList.remove("over");
    if (ev.dataTransfer.files.length) takeFile(ev.dataTransfer.files[0]);
  });
  drop.addEventListener("keydown", (ev) => { if (ev.key === "Enter") $("#file").click(); });
  $("#file").addEventListener("change", (ev) => { if (ev.target.files.length) takeFile(ev.target.files[0]); });
}

// --- pens -----------------------------------------------------------------------------------
function swatches(pens, target = $("#swatches")) {
  target.replaceChildren(...pens.map((p) => {
    const chip = el("i");
    chip.style.background = p.color;
    return el("span", { class: "swatch", title: `${p.name} ${p.color} ${p.width_mm ?? ""} mm` }, chip,
      el("span", { text: p.name }));
  }));
}

function paletteChanged() {
  const v = $("#palette").value;
  $("#kmeans-box").hidden = v !== "kmeans";
  $("#pen-editor").hidden = v !== "custom";
  $("#pen-edit").hidden = v === "custom";
  $("#palette-error").textContent = "";
  if (v === "custom") { renderPens(); swatches(state.pens); }
  else if (v === "kmeans") swatches(state.suggested || []);
  else swatches(state.config.palettes[v] || []);
}

function currentPens() {
  const v = $("#palette").value;
  if (v === "custom") return state.pens;
  if (v === "kmeans") return state.suggested || [];
  return state.config.palettes[v] || [];
}

function renderPens() {
  const body = $("#pens tbody");
  body.replaceChildren(...state.pens.map((p, i) => {
    const name = el("input", { "aria-label": "pen name" });
    name.value = p.name;
    name.addEventListener("input", () => { p.name = name.value; swatches(state.pens); });
    const color = el("input", { type: "color", "aria-label": "pen colour" });
    color.value = p.color;
    color.addEventListener("input", () => { p.color = color.value; swatches(state.pens); });
    const width = el("input", { type: "number", step: "0.05", min: "0.05", "aria-label": "pen width" });
    width.value = p.width_mm;
    width.addEventListener("input", () => { p.width_mm = parseFloat(width.value); });
    const del = el("button", { type: "button", text: "×", title: "remove",
      onclick: () => { state.pens.splice(i, 1); renderPens(); swatches(state.pens); } });
    return el("tr", {}, el("td", {}, name), el("td", {}, color), el("td", {}, width), el("td", {}, del));
  }));
}

async function suggestPens() {
  $("#palette-error").textContent = "";
  if (!state.image) { $("#palette-error").textContent = "error: drop an image first"; return; }
  try {
    const k = parseInt($("#kmeans-k").value, 10);
    const res = await api("POST", `/api/images/${state.image}/kmeans`, { k });
    state.suggested = res.pens;
    swatches(res.pens);
  } catch (e) { $("#palette-error").textContent = e.message; }
}

async function savePalette() {
  $("#palette-error").textContent = "";
  try {
    const blob = await api("POST", "/api/palette", { pens: state.pens });
    const a = el("a", { href: URL.createObjectURL(blob), download: "palette.toml" });
    document.body.append(a);
    a.click();
    a.remove();
  } catch (e) { $("#palette-error").textContent = e.message; }
}

// --- runs -----------------------------------------------------------------------------------
function options() {
  const pal = $("#palette").value;
  return {
    palette: pal === "kmeans" ? `kmeans:${$("#kmeans-k").value}` : pal,
    points: $("#points").value.trim() || "auto",
    stippler: $("#stippler").value,
    canvas: $("#canvas").value.trim() || null,
    d_eps: parseFloat($("#d_eps").value),
    kappa_eps: parseFloat($("#kappa_eps").value),
    seed: parseInt($("#seed").value, 10) || 0,
  };
}

function clearStages() {
  for (const img of document.querySelectorAll("#stages img")) { img.hidden = true; img.removeAttribute("src"); }
  $("#figures").replaceChildren();
  $("#outputs").hidden = true;
}

async function startRun() {
  $("#run-error").textContent = "";
  const body = { options: options(), name: state.imageName };
  if (state.image) body.image = state.image;
  if (state.run) body.parent = state.run.id;
  if ($("#palette").value === "custom") body.pens = state.pens;
  try {
    const res = await api("POST", "/api/runs", body);
    state.run = res.run;
    clearStages();
    follow(res.job, "art");
    loadRuns();
  } catch (e) { $("#run-error").textContent = e.message; }
}

function follow(job, kind) {
  const isArt = kind === "art";
  const bar = isArt ? $("#bar") : $("#plan-bar");
  const line = isArt ? $("#stage-line") : $("#plan-line");
  const errBox = isArt ? $("#run-error") : $("#plan-error");
  const runId = job.run;
  if (isArt) { state.job = job.id; if (state.source) state.source.close(); }
  else { state.planJob = job.id; if (state.planSource) state.planSource.close(); }
  $("#cancel").disabled = false;
  bar.style.width = "0%";
  errBox.textContent = "";
  line.textContent = "queued";
  const src = new EventSource(`/api/jobs/${job.id}/events`);
  if (isArt) state.source = src; else state.planSource = src;
  const onStage = (ev) => {
    const d = JSON.parse(ev.data);
    if (d.fraction != null) bar.style.width = `${Math.round(100 * d.fraction)}%`;
    const next = d.next ? ` · next: ${d.next}, ~${Math.ceil(d.next_s)} s` : "";
    const left = d.remaining_s != null ? ` · about ${Math.ceil(d.remaining_s)} s left` : "";
    line.textContent = `${d.message}${next}${left}`;
  };
  src.addEventListener("stage", onStage);
  src.addEventListener("picture", (ev) => {
    const d = JSON.parse(ev.data);
    if (!state.run || state.run.id !== runId) return;
    const img = document.querySelector(`#stages figure[data-stage="${d.stage}"] img`);
    const [path, query] = d.image.split("?");
    if (img) { img.onload = () => { img.hidden = false; }; img.src = `${fileUrl(runId, path)}?${query}`; }
  });
  src.addEventListener("log", (ev) => { line.textContent = JSON.parse(ev.data).message; });
  src.addEventListener("started", () => { line.textContent = "started"; });
  src.addEventListener("cancelling", () => { line.textContent = "cancelling at the next stage…"; });
  src.addEventListener("end", async (ev) => {
    src.close();
    const d = JSON.parse(ev.data);
    if ((isArt && state.job === job.id) || (!isArt && state.planJob === job.id)) $("#cancel").disabled = true;
    if (d.state === "done") {
      bar.style.width = "100%";
      line.textContent = isArt ? "done" : "planned";
      if (state.run && state.run.id === runId) showRun(d.result);
    } else if (d.state === "cancelled") {
      line.textContent = "cancelled";
    } else {
      line.textContent = "failed";
      errBox.textContent = d.error || "failed";
    }
    loadRuns();
  });
}

function figureRow(label, value) {
  return el("span", {}, `${label} `, el("b", { text: String(value) }));
}

function showRun(run) {
  state.run = run;
  const v = `?v=${Date.now()}`;
  const art = run.outputs.art;
  for (const stage of ["channels", "stipples", "tours", "preview"]) {
    const img = document.querySelector(`#stages figure[data-stage="${stage}"] img`);
    const name = `${stage}.png`;
    if (art.includes(name)) { img.src = fileUrl(run.id, `art/${name}`) + v; img.hidden = false; }
    else if (run.outputs.live.includes(name)) { img.src = fileUrl(run.id, `live/${name}`) + v; img.hidden = false; }
    else { img.hidden = true; }
  }
  const f = run.figures;
  const figs = $("#figures");
  figs.replaceChildren();
  if (f) {
    figs.append(figureRow("points", f.points.toLocaleString()), figureRow("tours", `${f.tour_length_m} m`),
      figureRow("canvas", `${Math.round(f.canvas_mm[0])} × ${Math.round(f.canvas_mm[1])} mm`),
      figureRow("art", `${f.wall_s} s`));
    if (f.delta_e_mean != null) figs.append(figureRow("ΔE00", Number(f.delta_e_mean).toFixed(1)));
    const sw = el("span", { class: "swatches" });
    swatches(f.pens, sw);
    figs.append(sw);
  }
  if (run.state === "failed" && run.error) $("#run-error").textContent = run.error;
  $("#outputs").hidden = !art.length;
  const dl = $("#downloads");
  dl.replaceChildren();
  const links = [["art.svg", "SVG"], ["preview.png", "preview PNG"], ["drawing.json", "drawing.json"],
    ["drawing.npz", "drawing.npz"], ["report.json", "report.json"], ["palette.toml", "palette.toml"]];
  for (const [name, label] of links) {
    if (art.includes(name)) dl.append(el("a", { class: "button", href: fileUrl(run.id, `art/${name}`, true), text: label, "data-file": name }));
  }
  if (art.includes("report.html")) dl.append(el("button", { type: "button", text: "art report", onclick: () => view(run.id, "art/report.html") }));
  dl.append(el("a", { class: "button", href: `/api/runs/${encodeURIComponent(run.id)}/zip`, text: "everything (zip)" }));
  const gf = $("#gcode-files");
  gf.replaceChildren();
  for (const g of run.outputs.gcode_files || []) gf.append(el("a", { class: "button", href: fileUrl(run.id, g, true), text: g }));
  showPlan(run);
  markCurrent();
}

function showCellReach() {
  // before a plan: where the chosen preset's arms reach, and the largest canvas it can draw
  const img = $("#reach");
  img.src = `/api/cells/${encodeURIComponent($("#cell").value)}/reach.png`;
  img.hidden = false;
}

function showPlan(run) {
  const plan = run.outputs.plan;
  const v = `?v=${Date.now()}`;
  for (const id of ["reach", "sim"]) {
    const img = $(`#${id}`);
    if (plan.includes(`${id}.png`)) { img.src = fileUrl(run.id, `plan/${id}.png`) + v; img.hidden = false; }
    else if (id === "reach" && run.outputs.art.length) showCellReach();  // the preset's, before a plan
    else img.hidden = true;
  }
  const links = $("#plan-links");
  links.replaceChildren();
  if (plan.includes("animation.html")) links.append(el("button", { type: "button", text: "3D viewer", onclick: () => view(run.id, "plan/animation.html") }));
  if (plan.includes("report.html")) links.append(el("button", { type: "button", text: "plan report", onclick: () => view(run.id, "plan/report.html") }));
  for (const p of run.outputs.programs || []) links.append(el("a", { class: "button", href: fileUrl(run.id, `plan/programs/${p}`, true), text: p }));
  // folders download as zips that unzip to the folder (a ROS 2 user runs `ros2 bag play rosbag2_plan`)
  const folders = [["rosbag2_plan", "ROS 2 bag (zip)"], ["ros2_goals", "trajectory goals (zip)"], ["trajectories", "trajectory CSVs (zip)"]];
  for (const [name, label] of folders) {
    if (plan.includes(name)) links.append(el("a", { class: "button", href: `/api/runs/${encodeURIComponent(run.id)}/zip/${name}`, text: label, "data-folder": name }));
  }
  if (run.plan_state === "failed" && run.plan_error) $("#plan-error").textContent = run.plan_error;
  if (!plan.length) $("#viewer").hidden = true;
}

function view(runId, rel) {
  const frame = $("#viewer");
  frame.src = fileUrl(runId, rel);
  frame.hidden = false;
}

async function makeGcode() {
  $("#run-error").textContent = "";
  try {
    const body = { profile: $("#gcode-profile").value, fit: $("#gcode-fit").checked };
    const paper = $("#gcode-paper").value.trim();
    if (paper) body.paper = paper;
    const penM = parseFloat($("#gcode-pen-m").value);
    if (penM > 0) body.pen_length_m = penM;
    const res = await api("POST", `/api/runs/${encodeURIComponent(state.run.id)}/gcode`, body);
    const gf = $("#gcode-files");
    gf.replaceChildren(...res.files.map((g) => el("a", { class: "button", href: fileUrl(state.run.id, g, true), text: g })));
    const est = res.estimate;
    $("#gcode-estimate").textContent = est ? `about ${est.plotter_min.toFixed(0)} min of plotting (length / feed says ${est.naive_min.toFixed(0)} min), `
      + est.pens.map((p) => `${p.pen} ${p.ink_m.toFixed(1)} m`).join(", ") : "";
  } catch (e) { $("#run-error").textContent = e.message; }
}

async function startPlan() {
  $("#plan-error").textContent = "";
  const body = { cell: $("#cell").value, speed: parseFloat($("#speed").value) };
  const f = $("#cell-file").files[0];
  if (f) body.cell_toml = await f.text();
  try {
    const res = await api("POST", `/api/runs/${encodeURIComponent(state.run.id)}/plan`, body);
    follow(res.job, "plan");
  } catch (e) { $("#plan-error").textContent = e.message; }
}

async function cancel() {
  for (const id of [state.job, state.planJob]) {
    if (id) { try { await api("POST", `/api/jobs/${id}/cancel`); } catch (e) { /* ended already */ } }
  }
}

// --- the runs list and the comparison --------------------------------------------------------
let runsCache = [];
async function loadRuns() {
  try { runsCache = (await api("GET", "/api/runs")).runs; } catch (e) { return; }
  const checked = new Set([...document.querySelectorAll("#runs input:checked")].map((c) => c.value));
  $("#runs").replaceChildren(...runsCache.map((r) => {
    const box = el("input", { type: "checkbox", value: r.id, "aria-label": "compare" });
    box.checked = checked.has(r.id);
    box.addEventListener("change", compare);
    const opts = r.options || {};
    const name = el("span", { class: "name", text: `${r.name} · ${opts.palette || ""} · ${opts.points ?? ""}`, title: r.id,
      onclick: () => {
        state.image = null; state.imageName = r.name; $("#run").disabled = false; clearStages(); showRun(r);
        // a job still at work (also one started in another tab): follow its progress here
        if (r.job && ["queued", "running"].includes(r.job.state)) follow(r.job, "art");
        if (r.plan_job && ["queued", "running"].includes(r.plan_job.state)) follow(r.plan_job, "plan");
      } });
    return el("li", { "data-run": r.id }, box, name, el("span", { class: "state", text: r.state }));
  }));
  markCurrent();
  compare();
}

function markCurrent() {
  for (const li of document.querySelectorAll("#runs li")) li.classList.toggle("current", !!state.run && li.dataset.run === state.run.id);
}

function compare() {
  const ids = [...document.querySelectorAll("#runs input:checked")].map((c) => c.value).slice(0, 2);
  const box = $("#compare");
  box.hidden = ids.length < 2;
  if (ids.length < 2) return;
  const sides = box.querySelectorAll(".side");
  ids.forEach((id, i) => {
    const r = runsCache.find((x) => x.id === id);
    const items = [el("h3", { text: r.name })];
    if (r.outputs.art.includes("preview.png")) items.push(el("img", { src: fileUrl(r.id, "art/preview.png"), alt: "drawing" }));
    const dl = el("dl");
    const o = r.options || {};
    const rows = [["palette", o.palette], ["points", o.points], ["stippler", o.stippler], ["canvas", o.canvas || "auto"],
      ["d_eps", o.d_eps], ["κ_eps", o.kappa_eps], ["seed", o.seed]];
    if (r.figures) rows.push(["stipples", r.figures.points], ["tours", `${r.figures.tour_length_m} m`], ["art", `${r.figures.wall_s} s`],
      ["ΔE00", r.figures.delta_e_mean != null ? Number(r.figures.delta_e_mean).toFixed(1) : "–"]);
    for (const [k, v] of rows) dl.append(el("dt", { text: k }), el("dd", { text: String(v ?? "") }));
    items.push(dl);
    if (r.figures) { const sw = el("div", { class: "swatches" }); swatches(r.figures.pens, sw); items.push(sw); }
    sides[i].replaceChildren(...items);
  });
}

// --- start ----------------------------------------------------------------------------------
async function init() {
  state.config = await api("GET", "/api/config");
  const pal = $("#palette");
  for (const name of Object.keys(state.config.palettes)) pal.append(el("option", { value: name, text: name }));
  pal.append(el("option", { value: "kmeans", text: "k-means (K inks from the image)" }));
  pal.append(el("option", { value: "custom", text: "my pens" }));
  pal.value = "cmyk";
  pal.addEventListener("change", paletteChanged);
  for (const c of state.config.cells) $("#cell").append(el("option", { value: c, text: c }));
  // the reach figure is computed on first use: only once the robot step shows, not beside a first run
  $("#cell").addEventListener("change", showCellReach);
  for (const g of state.config.gcode_profiles) $("#gcode-profile").append(el("option", { value: g, text: g }));
  $("#points").value = String(state.config.defaults.points);
  $("#kmeans-suggest").addEventListener("click", suggestPens);
  $("#pen-add").addEventListener("click", () => { state.pens.push({ name: `pen ${state.pens.length + 1}`, color: "#000000", width_mm: 0.3 }); renderPens(); swatches(state.pens); });
  $("#pen-save").addEventListener("click", savePalette);
  $("#pen-edit").addEventListener("click", () => {
    state.pens = currentPens().map((p) => ({ name: p.name, color: p.color, width_mm: p.width_mm ?? 0.3 }));
    pal.value = "custom";
    paletteChanged();
  });
  $("#run").addEventListener("click", startRun);
  $("#cancel").addEventListener("click", cancel);
  $("#gcode").addEventListener("click", makeGcode);
  $("#plan").addEventListener("click", startPlan);
  setupDrop();
  paletteChanged();
  await loadRuns();
  document.body.dataset.ready = "1";
}

init().catch((e) => { $("#run-error").textContent = `the app could not start: ${e.message}`; });
