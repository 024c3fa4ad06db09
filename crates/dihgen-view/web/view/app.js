// dihgen view front-end: hash routes #/gallery, #/sample/<id>, #/dashboard, #/results.
"use strict";

const PER_PAGE = 48;
const FILTER_NAMES = ["fold", "character", "clip", "people_min", "people_max", "visible_min",
  "visible_max", "height_min", "height_max", "distance_min", "distance_max"];
const DEFAULT_LAYERS = ["depth", "outline", "keypoints", "limbs", "bbox"];
const LAYER_TITLES = { segments: "body-part map (<key>.parts.png), one colour per part",
  parts: "part confidence maps of the training ground truth" };
const state = { info: null, filters: {}, sort: "index", page: 0, total: 0, pos: null,
  layers: new Set(DEFAULT_LAYERS), report: null };

const $ = (id) => document.getElementById(id);
function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (k === "class") e.className = v; else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return e;
}
const SVG = "http://www.w3.org/2000/svg";
function svg(tag, attrs, text) {
  const e = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  if (text !== undefined) e.textContent = text;
  return e;
}

function showError(msg) { const e = $("error"); e.textContent = msg; e.hidden = !msg; }

async function api(path) {
  const r = await fetch(path);
  if (!r.ok) throw new Error(path + ": " + (await r.text()).trim());
  return r.json();
}

// Turbo colormap (Mikhailov 2019, polynomial fit), the same as the server's.
function turbo(t) {
  t = Math.min(1, Math.max(0, t));
  const p = (c) => Math.round(255 * Math.min(1, Math.max(0,
    c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5])))))));
  return `rgb(${p([0.13572138, 4.6153926, -42.66032258, 132.13108234, -152.94239396, 59.28637943])},` +
    `${p([0.09140261, 2.19418839, 4.84296658, -14.18503333, 4.27729857, 2.82956604])},` +
    `${p([0.1066733, 12.64194608, -60.58204836, 110.36276771, -89.90310912, 27.34824973])})`;
}

function legend(target, range) {
  target.replaceChildren();
  const stops = [];
  for (let i = 0; i <= 10; i++) stops.push(turbo(0.93 - (i / 10) * (0.93 - 0.1)));
  const ramp = el("span", { class: "ramp" });
  ramp.style.background = `linear-gradient(to right, ${stops.join(",")})`;
  target.append(el("span", { class: "near" }, range[0].toFixed(2) + " m"), ramp,
    el("span", { class: "far" }, range[1].toFixed(2) + " m"),
    el("span", { class: "sym" }, "● visible"), el("span", { class: "sym" }, "○ occluded"),
    el("span", { class: "sym" }, "┅ limb to an occluded point"));
}

function filterQuery() {
  const q = new URLSearchParams();
  for (const [k, v] of Object.entries(state.filters)) if (v !== "") q.set(k, v);
  return q;
}

function readFilters() {
  state.filters = {};
  for (const n of FILTER_NAMES) { const v = $("f-" + n).value.trim(); if (v !== "") state.filters[n] = v; }
  state.sort = $("f-sort").value;
}

async function loadInfo() {
  const info = await api("/api/info");
  state.info = info;
  $("dataset-name").textContent = `${info.name} · ${info.samples} samples`;
  for (const [name, list] of [["fold", info.folds], ["character", info.characters], ["clip", info.clips]]) {
    const s = $("f-" + name);
    for (const v of list) s.append(el("option", { value: v }, v));
    if (name === "fold" && list.length) s.append(el("option", { value: "-" }, "(none)"));
  }
  // Part names and colours of the segments layer, as the server draws them.
  $("part-legend").replaceChildren(...info.part_colors.map((p) => {
    const sw = el("span", { class: "swatch" }); sw.style.background = p.color;
    return el("span", { class: "sym", "data-part": p.id }, sw, p.name);
  }));
  if (info.results.predictions) $("sort-error").hidden = false;
  if (info.results.report || info.results.predictions) $("nav-results").hidden = false;
  const layers = $("layers");
  for (const l of info.layers) {
    if (l === "pred" && !info.results.predictions) continue;
    const box = el("input", { type: "checkbox", id: "layer-" + l, "data-layer": l });
    box.checked = state.layers.has(l);
    box.addEventListener("change", () => {
      if (box.checked) state.layers.add(l); else state.layers.delete(l);
      showSampleImage();
    });
    layers.append(el("label", LAYER_TITLES[l] ? { title: LAYER_TITLES[l] } : {}, box, " " + l));
  }
}

function imgUrl(id, size) {
  const layers = [...state.layers].filter((l) => l !== "pred").join(",");
  return `/img/${id}.png?size=${size}&layers=${encodeURIComponent(layers)}`;
}

async function showGallery() {
  const q = filterQuery();
  q.set("sort", state.sort); q.set("offset", state.page * PER_PAGE); q.set("limit", PER_PAGE);
  const data = await api("/api/samples?" + q);
  state.total = data.total;
  $("count").textContent = `${data.total} samples`;
  const pages = Math.max(1, Math.ceil(data.total / PER_PAGE));
  $("page").textContent = `page ${state.page + 1} / ${pages}`;
  $("page-prev").disabled = state.page === 0;
  $("page-next").disabled = state.page + 1 >= pages;
  legend($("gallery-legend"), state.info.depth_range);
  const grid = $("grid");
  grid.replaceChildren();
  data.items.forEach((s, i) => {
    const noParts = state.layers.has("segments") && !s.has_part_map ? " · no part map" : "";
    const cap = el("div", { class: "cap" }, `${s.key} · ${s.fold || "–"} · ${s.people}p · ` +
      `${Math.round(100 * s.visible)}% vis · ${s.characters.join(",")} · ${s.clips.join(",")}${noParts}`);
    // A broken sample (its depth or mask PNG does not decode) gets a marked placeholder, not
    // an image request that would fail.
    const pic = s.broken
      ? el("div", { class: "broken-img" }, el("span", { class: "badge" }, "broken"), "depth/mask PNG does not decode")
      : el("img", { src: imgUrl(s.id, "thumb"), alt: s.key, loading: "lazy" });
    const card = el("div", { class: s.broken ? "thumb broken" : "thumb", "data-id": s.id, "data-key": s.key,
      title: s.broken ? `${s.key} (broken)` : s.key }, pic, cap);
    if (s.error) card.append(el("div", { class: "cap err" }, `missed ${s.error.missed} · spurious ${s.error.spurious}`));
    card.addEventListener("click", () => {
      state.pos = state.page * PER_PAGE + i;
      location.hash = `#/sample/${s.id}`;
    });
    grid.append(card);
  });
}

let current = null;
function showSampleImage() {
  if (current === null) return;
  const img = $("sample-img"), note = $("sample-broken"), pred = $("sample-pred-img");
  const segments = state.layers.has("segments");
  $("part-legend").hidden = !segments || !current.summary.has_part_map;
  $("sample-no-parts").hidden = !segments || current.summary.has_part_map;
  note.hidden = !current.summary.broken;
  img.hidden = current.summary.broken;
  if (current.summary.broken) {
    // The server's answer for the image says why the sample does not render.
    img.removeAttribute("src"); pred.hidden = true;
    note.textContent = `${current.summary.key} is broken: its depth or mask PNG does not decode.`;
    const shown = current;
    fetch(imgUrl(current.summary.id, "full")).then((r) => r.text()).then((t) => {
      if (current === shown) note.textContent = t.trim();
    }).catch(() => {});
    return;
  }
  img.src = imgUrl(current.summary.id, "full");
  if (state.info.results.predictions && state.layers.has("pred")) {
    pred.hidden = false;
    pred.src = `/img/${current.summary.id}.png?size=full&layers=depth,outline,pred`;
  } else pred.hidden = true;
}

function factRows(rows) {
  const t = $("sample-facts"); t.replaceChildren();
  for (const [k, v] of rows) t.append(el("tr", {}, el("th", {}, k), el("td", {}, v)));
}

async function showSample(id) {
  const s = await api(`/api/sample/${id}`);
  current = s;
  const m = s.meta;
  $("sample-key").textContent = m.key;
  $("sample-pos").textContent = state.pos === null ? "" : `${state.pos + 1} / ${state.total}`;
  legend($("sample-legend"), s.depth_range);
  const f = (x, d) => (x === null || x === undefined || Number.isNaN(x)) ? "–" : Number(x).toFixed(d);
  const rows = [["shard", s.shard], ["fold", m.fold || "–"], ["people", m.people.length],
    ["camera", `height ${f(s.camera_height, 2)} m · position ${m.camera_position.map((v) => f(v, 2)).join(", ")}`],
    ["intrinsics", `${m.intrinsics.width}×${m.intrinsics.height} fx ${f(m.intrinsics.fx, 1)} fy ${f(m.intrinsics.fy, 1)}`],
    ["part map", s.summary.has_part_map ? "yes" : `none (schema ${m.schema})`]];
  m.people.forEach((p, i) => {
    const pe = s.persons[i];
    const vis = p.keypoints.filter((k) => k.visibility === 2).length;
    const occ = p.keypoints.filter((k) => k.visibility === 1).length;
    rows.push([`person ${p.mask_id}`, `${p.character} · ${p.clip} frame ${p.frame} · ${vis} visible, ${occ} occluded · ` +
      `${f(pe.height_px, 0)} px · ${f(pe.distance_m, 2)} m · azimuth ${f(pe.azimuth_deg, 0)}°`]);
  });
  if (m.background) rows.push(["background", m.background.id]);
  factRows(rows);
  const errs = $("sample-errors"); errs.replaceChildren();
  if (s.match) {
    const t = el("table", { id: "match-table" }, el("tr", {}, el("th", {}, "keypoint"),
      el("th", { class: "num" }, "truth"), el("th", { class: "num" }, "pred"),
      el("th", { class: "num" }, "missed"), el("th", { class: "num" }, "spurious")));
    KEYPOINTS.forEach((k, i) => t.append(el("tr", {}, el("td", {}, k),
      el("td", { class: "num" }, s.match.ground_truth[i]), el("td", { class: "num" }, s.match.predictions[i]),
      el("td", { class: "num" }, s.match.missed[i]), el("td", { class: "num" }, s.match.spurious[i]))));
    errs.append(el("p", { id: "sample-error-total" }, `κ = ${state.info.results.error_kappa.toFixed(2)}: missed ` +
      `${s.summary.error.missed}, spurious ${s.summary.error.spurious}`), t);
  } else if (state.info.results.predictions) errs.append(el("p", {}, "no predictions for this image"));
  $("sample-json").textContent = JSON.stringify(m, null, 1);
  showSampleImage();
}

const KEYPOINTS = ["Neck", "Head", "HeadTop", "LeftHip", "LeftKnee", "LeftAnkle", "LeftShoulder",
  "LeftElbow", "LeftWrist", "RightHip", "RightKnee", "RightAnkle", "RightShoulder", "RightElbow",
  "RightWrist", "LeftEye", "RightEye"];

async function step(delta) {
  if (current === null) return;
  let pos = state.pos;
  if (pos === null) { location.hash = `#/sample/${Math.max(0, current.summary.id + delta)}`; return; }
  pos += delta;
  if (pos < 0 || pos >= state.total) return;
  const q = filterQuery(); q.set("sort", state.sort); q.set("offset", pos); q.set("limit", 1);
  const data = await api("/api/samples?" + q);
  if (!data.items.length) return;
  state.pos = pos;
  state.page = Math.floor(pos / PER_PAGE);
  location.hash = `#/sample/${data.items[0].id}`;
}

function barChart(title, hist) {
  const W = 340, H = 150, L = 36, B = 22;
  const box = svg("svg", { width: W, height: H, class: "hist", "data-label": hist.label });
  const max = Math.max(1, ...hist.counts);
  const n = hist.counts.length, bw = (W - L - 4) / n;
  box.append(svg("line", { x1: L, y1: H - B, x2: W, y2: H - B, class: "axis" }));
  hist.counts.forEach((c, i) => {
    const h = (H - B - 8) * c / max;
    const r = svg("rect", { x: L + i * bw + 1, y: H - B - h, width: Math.max(1, bw - 2), height: h, class: "bar" });
    const lo = hist.lo + (hist.hi - hist.lo) * i / n, hi = hist.lo + (hist.hi - hist.lo) * (i + 1) / n;
    r.append(svg("title", {}, `${lo.toFixed(1)}–${hi.toFixed(1)} ${hist.unit}: ${c}`));
    box.append(r);
  });
  box.append(svg("text", { x: L, y: H - 6 }, `${hist.lo} ${hist.unit}`));
  box.append(svg("text", { x: W - 4, y: H - 6, "text-anchor": "end" }, `${hist.hi} ${hist.unit}`));
  box.append(svg("text", { x: L - 4, y: 12, "text-anchor": "end" }, max));
  return el("div", { class: "chart" }, el("h3", {}, title), box);
}

function nameTable(table, head, rows) {
  table.replaceChildren(el("tr", {}, ...head.map((h, i) => el("th", { class: i ? "num" : "" }, h))));
  for (const r of rows) table.append(el("tr", {}, ...r.map((v, i) => el("td", { class: i ? "num" : "" }, v))));
}

async function showDashboard() {
  const st = await api("/api/stats?" + filterQuery());
  $("dash-summary").textContent = `${st.samples} samples, ${st.people} people (filters apply)`;
  const W = 780, H = 190, L = 40, B = 64;
  const vis = svg("svg", { width: W, height: H, id: "visibility-chart" });
  const bw = (W - L - 50) / st.keypoints.length;
  st.visibility.forEach((v, i) => {
    let y = H - B;
    [["bar-v", v[0], "visible"], ["bar-o", v[1], "occluded"], ["bar-x", v[2], "outside"]].forEach(([cls, f, name]) => {
      const h = (H - B - 10) * f;
      y -= h;
      const r = svg("rect", { x: L + i * bw + 2, y, width: bw - 4, height: h, class: cls });
      r.append(svg("title", {}, `${st.keypoints[i]} ${name}: ${(100 * f).toFixed(1)}%`));
      vis.append(r);
    });
    vis.append(svg("text", { x: L + (i + 0.5) * bw, y: H - B + 8, transform: `rotate(50 ${L + (i + 0.5) * bw} ${H - B + 8})` }, st.keypoints[i]));
    vis.append(svg("text", { x: L + (i + 0.5) * bw, y: H - B - (H - B - 10) * v[0] + 12, "text-anchor": "middle", class: "pct" }, Math.round(100 * v[0])));
  });
  vis.append(svg("text", { x: 2, y: 14 }, "100%"));
  vis.append(svg("text", { x: 2, y: H - B }, "0%"));
  $("dash-visibility").replaceChildren(vis, el("div", { class: "legend" }, "green visible · red occluded · grey outside the image (% = visible)"));
  $("dash-histograms").replaceChildren(...st.histograms.map((h) => barChart(h.label, h)));
  nameTable($("dash-characters"), ["character", "samples"], st.characters.map((c) => [c.name, c.samples]));
  nameTable($("dash-clips"), ["clip", "samples"], st.clips.map((c) => [c.name, c.samples]));
  nameTable($("dash-diversity"), ["clip", "people", "distinct frames", "pose spread m"],
    st.diversity.map((d) => [d.clip, d.people, d.distinct_frames, d.spread_m.toFixed(3)]));
}

const pct = (v) => (v === null || v === undefined) ? "n/a" : v.toFixed(4);

function prCurve(report) {
  const W = 420, H = 320, L = 44, B = 36, T = 10, R = 10;
  const s = svg("svg", { width: W, height: H, id: "pr-svg" });
  const x = (r) => L + (W - L - R) * r, y = (p) => T + (H - T - B) * (1 - p);
  for (let i = 0; i <= 10; i++) {
    s.append(svg("line", { x1: x(i / 10), y1: y(0), x2: x(i / 10), y2: y(1), class: "grid" }));
    s.append(svg("line", { x1: x(0), y1: y(i / 10), x2: x(1), y2: y(i / 10), class: "grid" }));
  }
  s.append(svg("text", { x: x(0.5), y: H - 6, "text-anchor": "middle" }, "recall"));
  s.append(svg("text", { x: 12, y: y(0.5), transform: `rotate(-90 12 ${y(0.5)})`, "text-anchor": "middle" }, "precision"));
  [["complete", "#1f77b4"], ["upper", "#ff7f0e"]].forEach(([set, colour], k) => {
    const pts = report.pr_curve.filter((c) => c[set].precision !== null && c[set].recall !== null)
      .map((c) => `${x(c[set].recall).toFixed(1)},${y(c[set].precision).toFixed(1)}`);
    s.append(svg("polyline", { points: pts.join(" "), fill: "none", stroke: colour, "stroke-width": 2, class: "pr-" + set }));
    s.append(svg("text", { x: x(0.05), y: y(0.12) + 14 * k, fill: colour, style: `fill:${colour}` }, set + " body"));
  });
  return s;
}

async function showResults() {
  const info = state.info.results;
  const files = $("results-files"); files.replaceChildren();
  if (!info.report) {
    $("table-one").replaceChildren(el("tr", {}, el("td", {}, "no report.json in the results folder")));
    $("pr-curve").replaceChildren(); $("per-landmark").replaceChildren();
    return;
  }
  const r = state.report || (state.report = await api("/api/report"));
  nameTable($("table-one"), ["body", "AP (precision)", "AR (recall)"],
    [["complete", pct(r.complete.precision), pct(r.complete.recall)], ["upper", pct(r.upper.precision), pct(r.upper.recall)]]);
  $("table-one").append(el("caption", {}, `${r.images} images, ${r.ground_truth_people} people, ${r.predicted_people} predicted; mean over κ = ${r.config.kappas[0]}…${r.config.kappas[r.config.kappas.length - 1]}`));
  $("pr-curve").replaceChildren(prCurve(r));
  nameTable($("per-landmark"), ["landmark", "truth", "predictions", "precision", "recall"],
    r.per_landmark.map((l) => [l.landmark, l.ground_truth, l.predictions, pct(l.precision), pct(l.recall)]));
  for (const f of ["report.md", "per_landmark.csv", "per_kappa.csv", "pr_curve.csv"])
    files.append(el("a", { href: "/files/results/" + f }, f), " ");
}

function show(name) {
  for (const v of ["gallery", "sample", "dashboard", "results"]) {
    $("view-" + v).hidden = v !== name;
    const nav = $("nav-" + v); if (nav) nav.classList.toggle("active", v === name);
  }
}

async function route() {
  showError("");
  const h = location.hash || "#/gallery";
  try {
    const m = h.match(/^#\/sample\/(\d+)$/);
    if (m) { show("sample"); await showSample(Number(m[1])); }
    else if (h === "#/dashboard") { show("dashboard"); await showDashboard(); }
    else if (h === "#/results") { show("results"); await showResults(); }
    else { show("gallery"); current = null; await showGallery(); }
    document.body.dataset.ready = h;
  } catch (e) { showError(e.message); document.body.dataset.ready = "error"; }
}

$("filters").addEventListener("submit", (e) => {
  e.preventDefault(); readFilters(); state.page = 0; state.pos = null;
  if (location.hash.startsWith("#/sample") || location.hash === "#/results") location.hash = "#/gallery";
  else route();
});
$("clear").addEventListener("click", () => { $("filters").reset(); readFilters(); state.page = 0; route(); });
$("page-prev").addEventListener("click", () => { if (state.page > 0) { state.page--; route(); } });
$("page-next").addEventListener("click", () => { state.page++; route(); });
$("back").addEventListener("click", () => { location.hash = "#/gallery"; });
$("prev").addEventListener("click", () => step(-1));
$("next").addEventListener("click", () => step(1));
document.addEventListener("keydown", (e) => {
  if (e.target.tagName === "INPUT" || e.target.tagName === "SELECT") return;
  if (!$("view-sample").hidden && e.key === "ArrowLeft") step(-1);
  if (!$("view-sample").hidden && e.key === "ArrowRight") step(1);
  if (!$("view-sample").hidden && e.key === "Escape") location.hash = "#/gallery";
});
window.addEventListener("hashchange", route);
loadInfo().then(route).catch((e) => { showError(e.message); document.body.dataset.ready = "error"; });
