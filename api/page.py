"""The service's one web page: plan, upload, start and watch a fleet over the area map.

Everything the page needs is in this one document (inline CSS and JavaScript, no outside
fetches), so it works on a field laptop with no internet. It speaks only the service's own
routes, with the token typed in sent as `Authorization: Bearer`; a route that is missing or
refuses shows a visible notice instead of breaking the page.
"""

PAGE_HTML = r"""<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>gcs planning service</title>
<style>
:root{--bg:#0f1419;--panel:#161d24;--line:#27313b;--text:#d7dee5;--dim:#8593a1;
  --accent:#38bdf8;--ok:#34d399;--warn:#fbbf24;--bad:#f87171}
*{box-sizing:border-box}
html,body{margin:0;height:100%;background:var(--bg);color:var(--text);
  font:13px/1.4 system-ui,-apple-system,"Segoe UI",Roboto,sans-serif}
header{display:flex;align-items:center;gap:1em;padding:.55em 1em;
  border-bottom:1px solid var(--line);
  background:#121920}
header h1{font-size:15px;margin:0;font-weight:600;letter-spacing:.02em}
header h1 span{color:var(--dim);font-weight:400}
header .grow{flex:1}
#conn{font-size:12px;color:var(--dim)}
#conn.ok{color:var(--ok)}#conn.bad{color:var(--bad)}
input,select,button{font:inherit;color:var(--text);background:#0c1116;border:1px solid var(--line);
  border-radius:4px;padding:.3em .5em}
button{background:#1e2a35;cursor:pointer;padding:.35em .9em}
button:hover:not(:disabled){border-color:var(--accent)}
button:disabled{opacity:.45;cursor:default}
button.primary{background:#0e4a66;border-color:#176a91}
main{display:grid;grid-template-columns:350px 1fr;height:calc(100% - 43px)}
aside{border-right:1px solid var(--line);overflow-y:auto;padding:.4em .8em 1em;
  background:var(--panel)}
section{border-bottom:1px solid var(--line);padding:.6em 0}
section:last-child{border-bottom:0}
h2{font-size:11px;text-transform:uppercase;letter-spacing:.08em;color:var(--dim);margin:0 0 .45em}
.row{display:flex;gap:.4em;align-items:center;margin:.3em 0}
.row select{flex:1;min-width:0}
label.small{color:var(--dim);font-size:12px}
#notices div{border-left:3px solid var(--warn);background:#2a2415;padding:.35em .6em;margin:.3em 0;
  font-size:12px}
#notices div.bad{border-color:var(--bad);background:#2d1a1c}
.result{font-size:12px;margin:.3em 0;white-space:pre-wrap;word-break:break-word}
.result.ok{color:var(--ok)}.result.bad{color:var(--bad)}
.bar{height:6px;background:#0c1116;border-radius:3px;overflow:hidden;border:1px solid var(--line)}
.bar i{display:block;height:100%;background:var(--accent);width:0}
table{border-collapse:collapse;width:100%;font-size:12px}
td,th{padding:.2em .3em;text-align:left;border-bottom:1px solid var(--line);white-space:nowrap}
th{color:var(--dim);font-weight:400}
th.num{text-align:right}
td.num{text-align:right;font-variant-numeric:tabular-nums}
.sw{display:inline-block;width:12px;height:12px;border-radius:2px;vertical-align:-2px;margin-right:.35em}
#legend li{list-style:none;margin:.15em 0}
#legend{padding:0;margin:0}
#mapwrap{position:relative;overflow:hidden}
#map{position:absolute;inset:0;width:100%;height:100%}
#status{position:absolute;left:0;right:0;bottom:0;padding:.35em .8em;background:rgba(12,17,22,.86);
  border-top:1px solid var(--line);font-size:12px;font-variant-numeric:tabular-nums}
#readout{position:absolute;right:.6em;top:.5em;background:rgba(12,17,22,.8);padding:.2em .5em;
  border-radius:3px;font-size:11px;color:var(--dim);font-variant-numeric:tabular-nums}
#empty{position:absolute;inset:0;display:flex;align-items:center;justify-content:center;
  color:var(--dim);font-size:14px;pointer-events:none}
#empty[hidden]{display:none}
.bar.mini{width:70px;display:inline-block;vertical-align:middle}
.sw.hatch{border:1px solid #f87171;
  background:repeating-linear-gradient(45deg,#f87171 0 2px,transparent 2px 5px)}
.key{display:flex;flex-wrap:wrap;gap:.2em .9em;font-size:11px;color:var(--dim);margin-top:.4em}
</style></head><body>
<header>
  <h1>gcs <span>coverage mission planning</span></h1>
  <div class="grow"></div>
  <label class="small" for="token">API token</label>
  <input id="token" type="password" size="28" autocomplete="off" placeholder="GCS_TOKEN">
  <button id="connect" class="primary">Connect</button>
  <span id="conn">not connected</span>
</header>
<main>
<aside>
  <div id="notices" aria-live="polite"></div>
  <section>
    <h2>Plan</h2>
    <div class="row"><select id="plan-select" aria-label="plan">
      <option value="">no plans</option></select>
      <button id="refresh" title="reload areas, vehicles and plans">&#x21bb;</button></div>
    <div class="row"><label class="small" for="area-select">Area</label>
      <select id="area-select"><option value="">no areas</option></select></div>
    <div class="row"><label class="small" for="planner-select">Planner</label>
      <select id="planner-select"><option value="pso">PSO (mPSO)</option>
      <option value="lawnmower">lawnmower</option></select>
      <span class="small" id="fleet-note"></span></div>
    <div class="row"><button id="plan-btn" disabled>Plan</button>
      <button id="upload-btn" disabled>Upload</button>
      <button id="start-btn" disabled>Start</button></div>
    <div class="bar" id="plan-bar" hidden><i></i></div>
    <div id="plan-result" class="result"></div>
    <div id="upload-result" class="result"></div>
    <div id="start-result" class="result"></div>
  </section>
  <section>
    <h2>Vehicles</h2>
    <ul id="legend"></ul>
    <table id="progress"><thead><tr><th>UAV</th><th>mode</th><th class="num">alt m</th>
      <th class="num">batt</th><th>items</th></tr></thead><tbody></tbody></table>
  </section>
  <section>
    <h2>Map key</h2>
    <div class="key">
      <span><span class="sw" style="background:rgba(245,158,11,.45)"></span>SAI 3 (edge)</span>
      <span><span class="sw" style="background:rgba(245,158,11,.22)"></span>SAI 2</span>
      <span><span class="sw" style="background:rgba(245,158,11,.06);border:1px solid #333">
        </span>SAI 1</span>
      <span><span class="sw" style="background:rgba(52,211,153,.55)"></span>covered</span>
      <span><span class="sw hatch"></span>restricted</span>
      <span id="terrain-key"></span>
    </div>
  </section>
  <section><h2>Links</h2><a href="/docs" style="color:var(--accent)">API documentation</a></section>
</aside>
<div id="mapwrap">
  <canvas id="map"></canvas>
  <div id="empty">Enter the API token and pick a plan</div>
  <div id="readout"></div>
  <div id="status">idle</div>
</div>
</main>
<script>
"use strict";
const $ = (id) => document.getElementById(id);
const COLOURS = ["#22d3ee", "#f472b6", "#facc15", "#a3e635", "#fb923c", "#a78bfa", "#60a5fa",
                 "#f8fafc", "#2dd4bf", "#e879f9", "#fde047", "#4ade80"];
const EARTH_RADIUS_M = 6378137.0;  // WGS-84 equatorial radius
const TOKEN_KEY = "gcs-token";
const PROGRESS_POLL_MS = 1000;
// What tests and a curious operator can read from the console.
const gcsPage = window.gcsPage = {drawnPaths: 0, legend: [], coveredCells: 0, requiredCells: 0,
  markers: 0, telemetryEvents: 0, notices: [], planId: null, colours: COLOURS};
const S = {plan: null, planId: null, areas: [], vehicles: [], plans: [], sai: null,
  restricted: null,
  covered: null, tele: {}, trails: {}, progress: null, terrainImg: null, view: null,
  telemetryAbort: null, progressTimer: null, planAbort: null, missing: new Set()};

// ---------------------------------------------------------------- notices and API access
function notice(key, text, bad) {
  let el = document.querySelector(`#notices div[data-key="${key}"]`);
  if (!text) { if (el) el.remove(); gcsPage.notices = noticeTexts(); return; }
  if (!el) { el = document.createElement("div"); el.dataset.key = key; $("notices").appendChild(el);
    }
  el.textContent = text; el.className = bad ? "bad" : "";
  gcsPage.notices = noticeTexts();
}
function noticeTexts() {
  return [...document.querySelectorAll("#notices div")].map((d) => d.textContent);
  }

class ApiError extends Error {
  constructor(method, path, status, detail) {
    const missing = status === 404 && detail === "Not Found";
    const what = status === 0 ? "the service did not answer"
      : missing ? "this service has no such route (404)"
      : status === 401 ? "token refused (401): " + detail
      : `${status}: ${detail}`;
    super(`${method} ${path}: ${what}`);
    this.status = status; this.missingRoute = missing;
  }
}
function token() { return $("token").value.trim(); }
async function api(method, path, body) {
  const opts = {method, headers: {Authorization: "Bearer " + token()}};
  if (body !== undefined) {
    opts.headers["Content-Type"] = "application/json"; opts.body = JSON.stringify(body);
  }
  let r;
  try { r = await fetch(path, opts); } catch (e) { throw new ApiError(method, path, 0, String(e)); }
  if (!r.ok) {
    let detail = await r.text();
    try {
      const j = JSON.parse(detail);
      detail = typeof j.detail === "string" ? j.detail : JSON.stringify(j.detail ?? j);
    } catch (e) { /* not JSON: keep the text */ }
    throw new ApiError(method, path, r.status, detail.slice(0, 400));
  }
  return r;
}
const getJson = async (path) => (await api("GET", path)).json();

// Server-Sent Events over fetch, so the token can travel as a header as well.
async function readEvents(path, onEvent, signal) {
  let r;
  try {
    r = await fetch(path, {headers: {Authorization: "Bearer " + token(),
                                     Accept: "text/event-stream"}, signal});
  } catch (e) { if (signal.aborted) return;
    throw new ApiError("GET", path.split("?")[0], 0, String(e)); }
  if (!r.ok) {
    let detail = await r.text();
    try { const j = JSON.parse(detail); detail = typeof j.detail === "string" ? j.detail : detail;
      } catch (e) {}
    throw new ApiError("GET", path.split("?")[0], r.status, detail.slice(0, 300));
  }
  const reader = r.body.pipeThrough(new TextDecoderStream()).getReader();
  let buf = "";
  for (;;) {
    let chunk;
    try { chunk = await reader.read(); } catch (e) { if (signal.aborted) return; throw e; }
    if (chunk.done) return;
    buf = (buf + chunk.value).replace(/\r\n?/g, "\n");
    let cut;
    while ((cut = buf.indexOf("\n\n")) >= 0) {
      const block = buf.slice(0, cut); buf = buf.slice(cut + 2);
      let kind = "message"; const data = [];
      for (const line of block.split("\n")) {
        if (!line || line.startsWith(":")) continue;
        const c = line.indexOf(":");
        const field = c < 0 ? line : line.slice(0, c);
        let value = c < 0 ? "" : line.slice(c + 1);
        if (value.startsWith(" ")) value = value.slice(1);
        if (field === "event") kind = value; else if (field === "data") data.push(value);
      }
      if (data.length) onEvent(kind, data.join("\n"));
    }
  }
}

// ---------------------------------------------------------------- records
async function connect() {
  localStorage.setItem(TOKEN_KEY, token());
  $("conn").textContent = "connecting…"; $("conn").className = "";
  try {
    const [areas, plans] = await Promise.all([getJson("/areas"), getJson("/plans")]);
    S.areas = areas; S.plans = plans;
    try { S.vehicles = await getJson("/vehicles"); notice("vehicles", ""); }
    catch (e) { S.vehicles = []; notice("vehicles", e.message); }
    $("conn").textContent = "connected"; $("conn").className = "ok";
    notice("connect", "");
    fillAreas(); fillPlans();
    $("plan-btn").disabled = S.areas.length === 0;
    if (!S.planId) {
      const done = S.plans.filter((p) => p.status === "done").pop();
      if (done) { $("plan-select").value = String(done.id); await selectPlan(done.id); }
    }
  } catch (e) {
    $("conn").textContent = e.status === 401 ? "token refused" : "not connected";
    $("conn").className = "bad";
    notice("connect", e.message, true);
  }
}
function areaName(id) { const a = S.areas.find((x) => x.id === id);
  return a ? a.name : "area " + id; }
function fillAreas() {
  const sel = $("area-select"), keep = sel.value;
  sel.replaceChildren(...(S.areas.length ? S.areas.map((a) => new Option(
    `${a.name} · ${a.rows}×${a.cols} × ${a.cell_size_m} m · ${a.zone_count} zones`, a.id))
    : [new Option("no areas", "")]));
  if (keep && S.areas.some((a) => String(a.id) === keep)) sel.value = keep;
  else if (S.plan && S.plans.find((p) => p.id === S.planId)) {
    sel.value = String(S.plans.find((p) => p.id === S.planId).area_id);
  }
  const n = S.vehicles.length;
  $("fleet-note").textContent = n ? `fleet: ${n} registered` : "fleet: 4 vehicles";
}
function planLabel(p) {
  const pct = p.status === "running" ? ` ${Math.round(100 * p.progress)} %` : "";
  return `#${p.id} · ${areaName(p.area_id)} · ${p.planner} · ${p.vehicle_count} UAV · `
    + `${p.status}${pct}`;
}
function fillPlans() {
  const sel = $("plan-select");
  const opts = S.plans.slice().reverse().map((p) => new Option(planLabel(p), p.id));
  sel.replaceChildren(new Option(S.plans.length ? "choose a plan…" : "no plans", ""), ...opts);
  if (S.planId) sel.value = String(S.planId);
}
async function refresh() {
  try {
    S.plans = await getJson("/plans"); S.areas = await getJson("/areas");
    try { S.vehicles = await getJson("/vehicles"); } catch (e) { S.vehicles = []; }
    fillAreas(); fillPlans(); notice("connect", "");
  } catch (e) { notice("connect", e.message, true); }
}

// ---------------------------------------------------------------- plan selection
async function selectPlan(id) {
  stopLive();
  S.planId = id ? Number(id) : null; gcsPage.planId = S.planId;
  S.plan = null; gcsPage.drawnPaths = 0; gcsPage.legend = [];
  $("upload-result").textContent = ""; $("start-result").textContent = "";
  updateButtons(); renderLegend(); draw();
  if (!S.planId) return;
  const rec = S.plans.find((p) => p.id === S.planId);
  if (rec && rec.status !== "done") {
    $("empty").textContent = rec.status === "failed" ? `plan #${rec.id} failed: ${rec.error}`
      : `plan #${rec.id} is ${rec.status}; it is drawn when done`;
    $("empty").hidden = false;
    if (rec.status !== "failed") followPlanning(rec.id);
    return;
  }
  try {
    const doc = await getJson(`/plans/${S.planId}/plan.json`);
    if (S.planId !== Number(id)) return;  // another plan was picked meanwhile
    loadPlan(doc);
    notice("plan", "");
  } catch (e) { notice("plan", e.message, true); $("empty").textContent = e.message; }
  updateButtons();
  startLive();
}
function loadPlan(doc) {
  S.plan = doc;
  const {rows, cols} = doc.area;
  S.sai = saiLevels(rows, cols);
  S.restricted = restrictedCells(doc);
  S.covered = new Uint8Array(rows * cols);
  S.tele = {}; S.trails = {}; S.progress = null;
  gcsPage.requiredCells = S.restricted.reduce((n, r) => n + (r ? 0 : 1), 0);
  gcsPage.coveredCells = 0;
  S.terrainImg = terrainImage(doc);
  $("empty").hidden = true;
  const rec = S.plans.find((p) => p.id === S.planId);
  if (rec) $("area-select").value = String(rec.area_id);
  renderLegend(); renderProgress(); draw();
}
function updateButtons() {
  const ready = !!S.plan;
  $("upload-btn").disabled = !ready; $("start-btn").disabled = !ready;
}

// Importance level of each cell (planner/area.py sai_levels): edge ring 3, middle 2, centre 1.
function saiLevels(rows, cols) {
  const half = Math.max(1, Math.floor((Math.min(rows, cols) + 1) / 2));
  const ring = Math.ceil(half / 3);
  const out = new Uint8Array(rows * cols);
  for (let r = 0; r < rows; r++) for (let c = 0; c < cols; c++) {
    const depth = Math.min(r, rows - 1 - r, c, cols - 1 - c);
    out[r * cols + c] = depth < ring ? 3 : depth < 2 * ring ? 2 : 1;
  }
  return out;
}
function insidePolygon(x, y, poly) {
  let inside = false;
  for (let i = 0, j = poly.length - 1; i < poly.length; j = i++) {
    const [xi, yi] = poly[i], [xj, yj] = poly[j];
    if ((yi > y) !== (yj > y) && x < (xj - xi) * (y - yi) / (yj - yi) + xi) inside = !inside;
  }
  return inside;
}
// Cells whose centre lies in a restricted zone need no coverage.
function restrictedCells(doc) {
  const {rows, cols, cell_size_m: cell} = doc.area;
  const out = new Uint8Array(rows * cols);
  for (let r = 0; r < rows; r++) for (let c = 0; c < cols; c++) {
    const x = (c + 0.5) * cell, y = (r + 0.5) * cell;
    if ((doc.restricted || []).some((z) => insidePolygon(x, y, z.polygon_m))) out[r * cols + c] = 1;
  }
  return out;
}
// Terrain as a small image (one pixel per elevation sample): height tint plus hill shading.
function terrainImage(doc) {
  const t = doc.terrain, grid = t && t.elevation_m;
  if (!grid || !grid.length) { $("terrain-key").textContent = "no terrain"; return null; }
  const ny = grid.length, nx = grid[0].length;
  let lo = Infinity, hi = -Infinity;
  for (const row of grid) for (const v of row) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
  const span = Math.max(hi - lo, 1e-6), res = t.resolution_m;
  const cv = document.createElement("canvas"); cv.width = nx; cv.height = ny;
  const g = cv.getContext("2d"), img = g.createImageData(nx, ny);
  const low = [30, 44, 38], high = [112, 96, 70];
  for (let j = 0; j < ny; j++) for (let i = 0; i < nx; i++) {
    const h = grid[j][i], f = (h - lo) / span;
    const dx = (grid[j][Math.min(i + 1, nx - 1)] - grid[j][Math.max(i - 1, 0)]) / (2 * res);
    const dy = (grid[Math.min(j + 1, ny - 1)][i] - grid[Math.max(j - 1, 0)][i]) / (2 * res);
    // Light from the north-west, as on a printed map.
    const slope = (-dx + dy) / Math.sqrt(1 + dx * dx + dy * dy);
    const shade = Math.max(0.55, Math.min(1.35, 1 + 1.6 * slope));
    const p = 4 * ((ny - 1 - j) * nx + i);  // image rows run north to south
    for (let k = 0; k < 3;
      k++) img.data[p + k] = Math.min(255, (low[k] + f * (high[k] - low[k])) * shade);
    img.data[p + 3] = 255;
  }
  g.putImageData(img, 0, 0);
  $("terrain-key").textContent =
    `terrain ${lo.toFixed(0)}–${hi.toFixed(0)} m (darker green low, brown high)`;
  return {canvas: cv, extentX: (nx - 1) * res, extentY: (ny - 1) * res};
}

// ---------------------------------------------------------------- planning
async function planArea() {
  const areaId = Number($("area-select").value);
  if (!areaId) { $("plan-result").textContent = "pick an area first"; return; }
  const body = {area_id: areaId, planner: $("planner-select").value};
  if (S.vehicles.length) body.vehicle_ids = S.vehicles.map((v) => v.id);
  else body.vehicle_count = 4;
  $("plan-btn").disabled = true;
  $("plan-result").className = "result"; $("plan-result").textContent = "submitting…";
  try {
    const acc = await (await api("POST", "/plans", body)).json();
    $("plan-result").textContent = `plan #${acc.id} ${acc.status}`;
    await refresh();
    $("plan-select").value = String(acc.id);
    await selectPlan(acc.id);
    // A quick plan can be finished before the page looks; otherwise followPlanning reports.
    const rec = S.plans.find((p) => p.id === acc.id);
    if (rec && rec.status === "done") {
      $("plan-result").className = "result ok";
      $("plan-result").textContent = `plan #${acc.id} done`;
    } else if (rec && rec.status === "failed") {
      $("plan-result").className = "result bad";
      $("plan-result").textContent = `plan #${acc.id} failed: ${rec.error || "unknown error"}`;
    }
  } catch (e) {
    $("plan-result").className = "result bad";
      $("plan-result").textContent = "Plan failed: " + e.message;
  } finally { $("plan-btn").disabled = S.areas.length === 0; }
}
async function followPlanning(id) {
  if (S.planAbort) S.planAbort.abort();
  const ctl = S.planAbort = new AbortController();
  const bar = $("plan-bar"); bar.hidden = false;
  let final = null;
  const show = (st) => {
    bar.firstElementChild.style.width = `${Math.round(100 * (st.progress || 0))}%`;
    const pct = Math.round(100 * (st.progress || 0));
    $("plan-result").textContent = `plan #${id} ${st.status} ${pct} % ${st.label || ""}`;
  };
  try {
    await readEvents(`/plans/${id}/events`, (kind, data) => {
      const st = JSON.parse(data);
      if (kind === "progress") show(st); else final = st;
    }, ctl.signal);
  } catch (e) {
    // No event stream: poll the plan instead.
    notice("events", e.message + "; polling the plan instead");
    while (!ctl.signal.aborted) {
      try { const p = await getJson(`/plans/${id}`); show(p);
        if (p.status === "done" || p.status === "failed") { final = p; break; } }
      catch (err) { notice("events", err.message, true); break; }
      await new Promise((r) => setTimeout(r, 500));
    }
  }
  if (ctl.signal.aborted) return;
  bar.hidden = true;
  if (final) {
    $("plan-result").className = final.status === "done" ? "result ok" : "result bad";
    $("plan-result").textContent = final.status === "done" ? `plan #${id} done`
      : `plan #${id} failed: ${final.error || "unknown error"}`;
  }
  await refresh();
  if (S.planId === id) await selectPlan(id);
}

// ---------------------------------------------------------------- upload and start
function reportLines(body) {
  const list = Array.isArray(body) ? body : Array.isArray(body.vehicles) ? body.vehicles
    : Array.isArray(body.reports) ? body.reports
    : body.vehicles && typeof body.vehicles === "object" ? Object.values(body.vehicles) : null;
  if (!list) return {ok: body.ok !== false, text: JSON.stringify(body)};
  let ok = true;
  const lines = list.map((r) => {
    const good = r.ok !== false; ok = ok && good;
    const items = r.mission_items !== undefined ? ` ${r.mission_items} items` : "";
    const why = r.error ? " — " + r.error : "";
    const who = r.plan_vehicle ? `${r.plan_vehicle} → vehicle ${r.vehicle_id}`
      : r.vehicle_id != null ? `vehicle ${r.vehicle_id}` : "?";
    return `${who}: ${good ? "ok" : "FAILED"}${items}${why}`;
  });
  return {ok: ok && body.ok !== false, text: lines.join("\n") || "no vehicles"};
}
async function vehicleAction(kind) {
  const id = S.planId, out = $(kind + "-result"), btn = $(kind + "-btn");
  if (!id) return;
  btn.disabled = true; out.className = "result"; out.textContent = `${kind}: working…`;
  try {
    const r = await api("POST", `/plans/${id}/${kind}`);
    const body = r.status === 204 ? {} : await r.json();
    const rep = reportLines(body);
    out.className = rep.ok ? "result ok" : "result bad";
    const verb = kind === "upload" ? "Upload" : "Start";
    out.textContent = `${verb} ${rep.ok ? "done" : "failed"}\n${rep.text}`;
    if (kind === "start") startLive();
  } catch (e) {
    out.className = "result bad";
      out.textContent = `${kind === "upload" ? "Upload" : "Start"} failed: ${e.message}`;
  } finally { btn.disabled = !S.plan; }
}

// ---------------------------------------------------------------- live telemetry and progress
function stopLive() {
  if (S.telemetryAbort) { S.telemetryAbort.abort(); S.telemetryAbort = null; }
  if (S.progressTimer) { clearTimeout(S.progressTimer); S.progressTimer = null; }
}
function startLive() {
  if (!S.plan) return;
  if (!S.telemetryAbort) followTelemetry();
  if (!S.progressTimer) pollProgress();
}
async function followTelemetry() {
  const ctl = S.telemetryAbort = new AbortController();
  let delay = 1000;
  while (!ctl.signal.aborted) {
    try {
      await readEvents(`/telemetry/events?token=${encodeURIComponent(token())}`, (kind, data) => {
        if (kind !== "state") return;
        onTelemetry(JSON.parse(data)); delay = 1000;
        notice("telemetry", "");
      }, ctl.signal);
    } catch (e) {
      if (ctl.signal.aborted) return;
      notice("telemetry", (e.missingRoute ? "live telemetry unavailable: " : "telemetry: ")
             + e.message, !e.missingRoute);
      if (e.missingRoute || e.status === 401) { S.telemetryAbort = null; return; }
    }
    await new Promise((r) => setTimeout(r, delay)); delay = Math.min(delay * 2, 10000);
  }
}
function toLocal(latDeg, lonDeg) {
  const o = S.plan.origin, rad = Math.PI / 180;
  return [(lonDeg - o.lon) * rad * EARTH_RADIUS_M * Math.cos(o.lat * rad),
          (latDeg - o.lat) * rad * EARTH_RADIUS_M];
}
function onTelemetry(st) {
  if (!S.plan) return;
  gcsPage.telemetryEvents++;
  const key = String(st.vehicle_id);
  S.tele[key] = st;
  if (st.lat_deg == null || st.lon_deg == null) { scheduleDraw(); renderProgress(); return; }
  const [x, y] = toLocal(st.lat_deg, st.lon_deg);
  st.x_m = x; st.y_m = y;
  const trail = S.trails[key] || (S.trails[key] = []);
  const last = trail[trail.length - 1];
  if (!last || Math.hypot(last[0] - x, last[1] - y) > 1) trail.push([x, y]);
  // Only a vehicle flying this plan surveys it, and only in the air, not parked at the base.
  const flying = st.armed !== false && (st.alt_rel_m == null || st.alt_rel_m > 1);
  if (flying && planNameOf(st) !== null) markCovered(x, y);
  renderProgress(); scheduleDraw();
}
// Which of this plan's vehicles a registered vehicle flies: the service's progress says for
// this plan; without it, the plan vehicle the telemetry names (from the latest upload).
function planNameOf(st) {
  if (S.progress && S.progress.vehicles) {
    for (const [name, p] of Object.entries(S.progress.vehicles)) {
      if (p.vehicle_id === st.vehicle_id) return name;
    }
    return null;
  }
  const name = st.plan_vehicle;
  return name && S.plan.vehicles.some((v) => v.id === name) ? name : null;
}
function markCovered(x, y) {
  const {rows, cols, cell_size_m: cell} = S.plan.area, r2 = S.plan.constraints.sensor_radius_m;
  const c0 = Math.max(0, Math.floor((x - r2) / cell));
  const c1 = Math.min(cols - 1, Math.floor((x + r2) / cell));
  const k0 = Math.max(0, Math.floor((y - r2) / cell));
  const k1 = Math.min(rows - 1, Math.floor((y + r2) / cell));
  for (let r = k0; r <= k1; r++) for (let c = c0; c <= c1; c++) {
    const i = r * cols + c;
    if (S.covered[i] || S.restricted[i]) continue;
    if (Math.hypot((c + 0.5) * cell - x, (r + 0.5) * cell - y) <= r2) {
      S.covered[i] = 1; gcsPage.coveredCells++;
    }
  }
}
async function pollProgress() {
  const id = S.planId;
  S.progressTimer = null;
  if (!id || !S.plan) return;
  try {
    S.progress = await getJson(`/plans/${id}/progress`);
    notice("progress", "");
  } catch (e) {
    S.progress = null;
    if (e.missingRoute) { notice("progress", "mission progress unavailable: " + e.message);
      renderProgress(); return; }
    // Not uploaded yet and similar refusals are normal before a flight: say so in the status.
    S.progressNote = e.message;
  }
  if (S.planId !== id) return;
  renderProgress();
  S.progressTimer = setTimeout(pollProgress, PROGRESS_POLL_MS);
}

// ---------------------------------------------------------------- legend, table, status
function colourOf(index) { return COLOURS[index % COLOURS.length]; }
function renderLegend() {
  const ul = $("legend"); ul.replaceChildren(); gcsPage.legend = [];
  if (!S.plan) return;
  const m = S.plan.metrics || {}, speed = S.plan.constraints.speed_mps;
  S.plan.vehicles.forEach((v, k) => {
    const li = document.createElement("li"); li.className = "legend-entry";
      li.dataset.vehicle = v.id;
    const len = (m.length_m || {})[v.id];
    const sw = document.createElement("span"); sw.className = "sw";
      sw.style.background = colourOf(k);
    const dist = len != null
      ? ` · ${(len / 1000).toFixed(2)} km · ${(len / speed / 60).toFixed(1)} min` : "";
    li.append(sw, `${v.id} · ${v.path_m.length} waypoints${dist}`);
    ul.appendChild(li); gcsPage.legend.push(v.id);
  });
}
function renderProgress() {
  const tb = $("progress").tBodies[0]; tb.replaceChildren();
  if (!S.plan) { $("status").textContent = "idle"; return; }
  const pv = (S.progress && S.progress.vehicles) || {};
  const cells = [];
  S.plan.vehicles.forEach((v, k) => {
    const t = Object.values(S.tele).find((s) => planNameOf(s) === v.id) || {};
    const p = pv[v.id] || {};
    const reached = p.items_reached ?? t.items_reached, total = p.mission_total ?? t.mission_total;
    const tr = tb.insertRow();
    tr.insertCell().innerHTML = `<span class="sw" style="background:${colourOf(k)}"></span>${v.id}`;
    tr.insertCell().textContent = t.connected === false ? "lost"
      : (t.mode || "—") + (t.armed ? " ●" : "");
    const alt = tr.insertCell(); alt.className = "num";
      alt.textContent = t.alt_rel_m != null ? t.alt_rel_m.toFixed(0) : "—";
    const bat = tr.insertCell(); bat.className = "num";
      bat.textContent = t.battery_pct != null ? t.battery_pct + "%" : "—";
    const it = tr.insertCell();
    if (total) {
      const f = Math.min(1, (reached || 0) / total);
      it.innerHTML = `<div class="bar mini"><i style="width:${(100 * f).toFixed(0)}%;`
        + `background:${colourOf(k)}"></i></div> ${reached || 0}/${total}`
        + (p.complete ? " ✓" : "");
      cells.push(`${v.id} ${reached || 0}/${total}`);
    } else it.textContent = "—";
  });
  gcsPage.markers = Object.values(S.tele).filter((t) => t.x_m != null).length;
  const m = S.plan.metrics || {}, req = gcsPage.requiredCells;
  const parts = [`plan #${S.planId}`,
    `${S.plan.planner || ""} ${S.plan.vehicles.length} UAV`.trim(),
    `planned coverage ${m.coverage != null ? (100 * m.coverage).toFixed(1) + " %" : "—"}`];
  if (m.makespan_s != null) parts.push(`makespan ${(m.makespan_s / 60).toFixed(1)} min`);
  const seen = req ? (100 * gcsPage.coveredCells / req).toFixed(1) : "0.0";
  parts.push(`seen covered ${seen} % (${gcsPage.coveredCells}/${req} cells)`);
  if (S.progress && S.progress.covered_fraction != null) {
    parts.push(`service: ${(100 * S.progress.covered_fraction).toFixed(1)} % covered`);
  }
  if (cells.length) parts.push(cells.join(", "));
  $("status").textContent = parts.join(" · ");
}

// ---------------------------------------------------------------- drawing
let drawQueued = false;
function scheduleDraw() { if (!drawQueued) { drawQueued = true;
  requestAnimationFrame(() => { drawQueued = false; draw(); }); } }
function niceStep(span, target) {
  const raw = span / target, p = Math.pow(10, Math.floor(Math.log10(raw)));
  return [1, 2, 5, 10].map((k) => k * p).find((s) => s >= raw) || raw;
}
function draw() {
  const cv = $("map"), dpr = window.devicePixelRatio || 1;
  const W = cv.clientWidth, H = cv.clientHeight;
  if (cv.width !== Math.round(W * dpr) || cv.height !== Math.round(H * dpr)) {
    cv.width = Math.round(W * dpr);
    cv.height = Math.round(H * dpr); }
  const g = cv.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.fillStyle = "#0b1015"; g.fillRect(0, 0, W, H);
  if (!S.plan) { gcsPage.drawnPaths = 0; return; }
  const {rows, cols, cell_size_m: cell} = S.plan.area, wm = cols * cell, hm = rows * cell;
  const ml = 56, mr = 24, mt = 20, mb = 80;
  const k = Math.max(0.01, Math.min((W - ml - mr) / wm, (H - mt - mb) / hm));
  const ox = ml + ((W - ml - mr) - wm * k) / 2, oy = mt + ((H - mt - mb) - hm * k) / 2 + hm * k;
  const X = (x) => ox + x * k, Y = (y) => oy - y * k;
  S.view = {X, Y, k, ox, oy, wm, hm};
  // Terrain, then cell importance and coverage tints, then grid lines.
  if (S.terrainImg) {
    g.imageSmoothingEnabled = true;
    const t = S.terrainImg;
    g.drawImage(t.canvas, X(0), Y(t.extentY), t.extentX * k, t.extentY * k);
  }
  for (let r = 0; r < rows; r++) for (let c = 0; c < cols; c++) {
    const i = r * cols + c;
    const lvl = S.sai[i];
    g.fillStyle = S.covered[i] ? "rgba(52,211,153,0.50)"
      : lvl === 3 ? "rgba(245,158,11,0.24)" : lvl === 2 ? "rgba(245,158,11,0.11)"
      : "rgba(245,158,11,0.03)";
    g.fillRect(X(c * cell), Y((r + 1) * cell), cell * k, cell * k);
  }
  g.strokeStyle = "rgba(255,255,255,0.09)"; g.lineWidth = 1; g.beginPath();
  for (let c = 0; c <= cols; c++) { g.moveTo(X(c * cell) + 0.5, Y(0));
    g.lineTo(X(c * cell) + 0.5, Y(hm)); }
  for (let r = 0; r <= rows; r++) { g.moveTo(X(0), Y(r * cell) + 0.5);
    g.lineTo(X(wm), Y(r * cell) + 0.5); }
  g.stroke();
  g.strokeStyle = "rgba(255,255,255,0.45)"; g.strokeRect(X(0), Y(hm), wm * k, hm * k);
  drawZones(g, X, Y);
  drawAxes(g, X, Y, wm, hm, k, W, H);
  // Base station.
  const b = S.plan.base_station_m;
  if (b) {
    g.fillStyle = "#e2e8f0"; g.strokeStyle = "#0b1015"; g.lineWidth = 1.5;
    g.beginPath(); g.moveTo(X(b[0]), Y(b[1]) - 9); g.lineTo(X(b[0]) + 8, Y(b[1]) + 5);
      g.lineTo(X(b[0]) - 8, Y(b[1]) + 5); g.closePath(); g.fill(); g.stroke();
    g.font = "11px system-ui"; g.fillStyle = "#e2e8f0"; g.textAlign = "left";
      g.fillText("base", X(b[0]) + 10, Y(b[1]) - 4);
  }
  // Planned paths, each vehicle in its own colour.
  let drawn = 0;
  S.plan.vehicles.forEach((v, idx) => {
    const pts = v.path_m;
    if (!pts || !pts.length) return;
    const col = colourOf(idx);
    g.lineJoin = "round"; g.lineCap = "round";
    g.strokeStyle = "rgba(0,0,0,0.55)"; g.lineWidth = 4.5; tracePath(g, pts, X, Y); g.stroke();
    g.strokeStyle = col; g.lineWidth = 2.5; tracePath(g, pts, X, Y); g.stroke();
    g.fillStyle = col;
    g.beginPath(); g.arc(X(pts[0][0]), Y(pts[0][1]), 4, 0, 2 * Math.PI); g.fill();
    const e = pts[pts.length - 1];
    g.fillRect(X(e[0]) - 4, Y(e[1]) - 4, 8, 8);
    drawn++;
  });
  gcsPage.drawnPaths = drawn;
  // Flown trails and live vehicle markers.
  const index = Object.fromEntries(S.plan.vehicles.map((v, i) => [v.id, i]));
  const colourFor = (t) => {
    const name = t ? planNameOf(t) : null;
    return name !== null && name in index ? colourOf(index[name]) : "#94a3b8";
  };
  for (const [key, trail] of Object.entries(S.trails)) {
    if (trail.length < 2) continue;
    const col = colourFor(S.tele[key]);
    g.strokeStyle = col; g.globalAlpha = 0.6; g.lineWidth = 5; tracePath(g, trail, X, Y);
      g.stroke(); g.globalAlpha = 1;
  }
  for (const t of Object.values(S.tele)) {
    if (t.x_m == null) continue;
    const col = colourFor(t), name = planNameOf(t) ?? `vehicle ${t.vehicle_id}`;
    const hd = (t.heading_deg || 0) * Math.PI / 180, px = X(t.x_m), py = Y(t.y_m);
    g.save(); g.translate(px, py); g.rotate(hd);
    g.beginPath(); g.moveTo(0, -11); g.lineTo(7, 8); g.lineTo(0, 4); g.lineTo(-7, 8); g.closePath();
    g.fillStyle = col; g.strokeStyle = "#0b1015"; g.lineWidth = 2; g.stroke(); g.fill();
      g.restore();
    g.font = "bold 11px system-ui"; g.textAlign = "left"; g.lineWidth = 3;
      g.strokeStyle = "#0b1015";
    const label = `${name}${t.alt_rel_m != null ? " " + t.alt_rel_m.toFixed(0) + " m" : ""}`;
    g.strokeText(label, px + 10, py - 8); g.fillStyle = col; g.fillText(label, px + 10, py - 8);
  }
}
function tracePath(g, pts, X, Y) {
  g.beginPath(); g.moveTo(X(pts[0][0]), Y(pts[0][1]));
  for (let i = 1; i < pts.length; i++) g.lineTo(X(pts[i][0]), Y(pts[i][1]));
}
function drawZones(g, X, Y) {
  for (const z of S.plan.restricted || []) {
    const poly = z.polygon_m;
    if (!poly || poly.length < 3) continue;
    g.save();
    g.beginPath(); g.moveTo(X(poly[0][0]), Y(poly[0][1]));
    for (const p of poly.slice(1)) g.lineTo(X(p[0]), Y(p[1]));
    g.closePath();
    g.fillStyle = "rgba(127,29,29,0.55)"; g.fill();
    g.clip();
    g.strokeStyle = "rgba(248,113,113,0.6)"; g.lineWidth = 1.5; g.beginPath();
    const xs = poly.map((p) => X(p[0])), ys = poly.map((p) => Y(p[1]));
    const x0 = Math.min(...xs), x1 = Math.max(...xs), y0 = Math.min(...ys), y1 = Math.max(...ys);
    for (let s = x0 - (y1 - y0); s < x1; s += 8) { g.moveTo(s, y1); g.lineTo(s + (y1 - y0), y0); }
    g.stroke(); g.restore();
    g.strokeStyle = "#f87171"; g.lineWidth = 1.5; g.beginPath();
      g.moveTo(X(poly[0][0]), Y(poly[0][1]));
    for (const p of poly.slice(1)) g.lineTo(X(p[0]), Y(p[1]));
    g.closePath(); g.stroke();
    const cx = poly.reduce((s, p) => s + p[0], 0) / poly.length;
    const cy = poly.reduce((s, p) => s + p[1], 0) / poly.length;
    g.font = "11px system-ui"; g.textAlign = "center"; g.fillStyle = "#fecaca";
      g.fillText(z.name || "zone", X(cx), Y(cy) + 4);
  }
}
function drawAxes(g, X, Y, wm, hm, k, W, H) {
  const step = niceStep(Math.max(wm, hm), 8);
  g.font = "11px system-ui"; g.fillStyle = "#8593a1"; g.strokeStyle = "#8593a1"; g.lineWidth = 1;
  g.textAlign = "center";
  for (let x = 0; x <= wm + 1e-6; x += step) { g.beginPath(); g.moveTo(X(x), Y(0));
    g.lineTo(X(x), Y(0) + 4); g.stroke(); g.fillText(String(Math.round(x)), X(x), Y(0) + 16); }
  g.textAlign = "right";
  for (let y = 0; y <= hm + 1e-6; y += step) { g.beginPath(); g.moveTo(X(0) - 4, Y(y));
    g.lineTo(X(0), Y(y)); g.stroke(); g.fillText(String(Math.round(y)), X(0) - 7, Y(y) + 4); }
  g.textAlign = "center"; g.fillText("east (m)", X(wm / 2), Y(0) + 32);
  g.save(); g.translate(X(0) - 42, Y(hm / 2)); g.rotate(-Math.PI / 2);
    g.fillText("north (m)", 0, 0); g.restore();
  // North arrow at the top right of the area.
  const nx = X(wm) - 14, ny = Y(hm) + 16;
  g.fillStyle = "#e2e8f0"; g.beginPath(); g.moveTo(nx, ny - 10); g.lineTo(nx + 6, ny + 6);
    g.lineTo(nx, ny + 2); g.lineTo(nx - 6, ny + 6); g.closePath(); g.fill();
  g.font = "bold 10px system-ui"; g.fillText("N", nx, ny + 18);
}
function readout(ev) {
  if (!S.plan || !S.view) { $("readout").textContent = ""; return; }
  const rect = $("map").getBoundingClientRect(), v = S.view;
  const x = (ev.clientX - rect.left - v.ox) / v.k, y = (v.oy - (ev.clientY - rect.top)) / v.k;
  const {rows, cols, cell_size_m: cell} = S.plan.area;
  const c = Math.floor(x / cell), r = Math.floor(y / cell);
  if (c < 0 || r < 0 || c >= cols || r >= rows) { $("readout").textContent = ""; return; }
  const i = r * cols + c, t = S.plan.terrain;
  let ground = "";
  if (t && t.elevation_m) {
    const j = Math.min(t.elevation_m.length - 1, Math.round(y / t.resolution_m));
    const row = t.elevation_m[j] || [];
    const h = row[Math.min(row.length - 1, Math.round(x / t.resolution_m))];
    if (h != null) ground = ` · ground ${h.toFixed(1)} m`;
  }
  $("readout").textContent =
    `x ${x.toFixed(0)} m, y ${y.toFixed(0)} m · cell (${c}, ${r}) · SAI ${S.sai[i]}` +
    (S.restricted[i] ? " · restricted" : S.covered[i] ? " · covered" : "") + ground;
}

// ---------------------------------------------------------------- wiring
// A link like /#token=... (as `gcs demo` prints) fills the token; the fragment never reaches
// the server, and it is wiped from the address bar so it does not linger in the history.
const fromLink = new URLSearchParams(location.hash.slice(1)).get("token");
if (fromLink) {
  localStorage.setItem(TOKEN_KEY, fromLink);
  history.replaceState(null, "", location.pathname + location.search);
}
$("token").value = localStorage.getItem(TOKEN_KEY) || "";
$("connect").onclick = connect;
$("token").addEventListener("keydown", (e) => { if (e.key === "Enter") connect(); });
$("refresh").onclick = refresh;
$("plan-select").onchange = (e) => selectPlan(e.target.value);
$("plan-btn").onclick = planArea;
$("upload-btn").onclick = () => vehicleAction("upload");
$("start-btn").onclick = () => vehicleAction("start");
$("map").addEventListener("mousemove", readout);
window.addEventListener("resize", scheduleDraw);
draw();
if (token()) connect();
</script></body></html>
"""
