"""The service's one web page: a token box, the stored records, and a plan's figures."""

PAGE_HTML = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>gcs planning service</title>
<style>
body{font-family:system-ui,sans-serif;margin:2em;max-width:70em}
table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:.2em .6em}
img{max-width:48%;margin:.5em 1% 0 0}
</style></head><body>
<h1>gcs planning service</h1>
<p><label>Token <input id="token" type="password" size="40"></label>
<button id="load">Load</button> <span id="msg"></span></p>
<h2>Areas</h2><table id="areas"></table>
<h2>Vehicles</h2><table id="vehicles"></table>
<h2>Plans</h2><table id="plans"></table>
<div id="figures"></div>
<p><a href="/docs">API documentation</a></p>
<script>
const $ = (id) => document.getElementById(id);
$("token").value = sessionStorage.getItem("gcs-token") || "";
async function api(path) {
  const r = await fetch(path, {headers: {Authorization: "Bearer " + $("token").value}});
  if (!r.ok) throw new Error(path + ": " + r.status + " " + (await r.text()));
  return r;
}
function table(id, rows, cols) {
  const t = $(id);
  t.replaceChildren();
  const head = t.insertRow();
  cols.forEach((c) => { const th = document.createElement("th"); th.textContent = c;
                        head.appendChild(th); });
  rows.forEach((row) => { const tr = t.insertRow();
    cols.forEach((c) => { tr.insertCell().textContent = JSON.stringify(row[c]); }); });
}
async function figure(path) {
  const img = document.createElement("img");
  img.src = URL.createObjectURL(await (await api(path)).blob());
  $("figures").appendChild(img);
}
async function load() {
  sessionStorage.setItem("gcs-token", $("token").value);
  $("msg").textContent = "";
  try {
    table("areas", await (await api("/areas")).json(), ["id", "name", "rows", "cols",
          "cell_size_m", "zone_count"]);
    table("vehicles", await (await api("/vehicles")).json(), ["id", "name", "url", "sysid",
          "signing"]);
    const plans = await (await api("/plans")).json();
    table("plans", plans, ["id", "area_id", "planner", "status", "progress", "error"]);
    $("figures").replaceChildren();
    const done = plans.filter((p) => p.status === "done").pop();
    if (done) {
      await figure("/plans/" + done.id + "/figures/paths_2d.png");
      await figure("/plans/" + done.id + "/figures/paths_3d.png");
    }
  } catch (e) { $("msg").textContent = e.message; }
}
$("load").onclick = load;
</script></body></html>
"""
