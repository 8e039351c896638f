// etgoa dashboard page: renders the server's per-vehicle state (etgoa/dashboard/fleet.py) as it
// arrives over server-sent events. No folding here: each "vehicle" event is that vehicle's
// whole state, so the page is a pure function of the last event per vehicle.
"use strict";

const vehicles = new Map();  // name -> state
const TRIGGER_COLOURS = {initial: "#6b7686", surprise: "#b03a2e", outlook: "#1b8a7a",
                         exhausted: "#d4880f",
                         periodic: "#2f6fb0", resume: "#7b4bb0"};
const SERIES = ["#2f6fb0", "#d4880f", "#7b4bb0", "#1b8a7a", "#c2417a", "#5d6b1f", "#8c564b"];
const MAX_GRID = 1000;  // cells a side drawn at most (etgoa/dashboard/fleet.py MAX_GRID)
const SI_MIN = 0.001;  // the SI bar is log-scaled from here to 1
// feed put -> drawn, seconds, per event (clocks of one host): read by the benchmark and tests
const latency = window.etgoaLatency = [];

function esc(v) {
  return String(v === null || v === undefined ? "-" : v).replace(/[&<>"']/g,
    c => ({"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;"}[c]));
}
function num(v) { return typeof v === "number" && isFinite(v) ? v : null; }
function fmt(v, d = 2) { const n = num(v); return n === null ? "-" : n.toFixed(d); }
function confColour(c) {
  const n = num(c);
  if (n === null) return "#9aa3b0";
  const x = Math.max(0, Math.min(1, n));
  return `hsl(${Math.round(120 * x)},70%,${x > 0.75 ? 38 : 45}%)`;
}
function clock(t) { return num(t) === null ? "--:--:--" : new Date(t * 1000).toTimeString().slice(0, 8); }
function seriesColour(st, name) {
  const names = goalNames(st);
  const i = names.indexOf(name);
  return SERIES[(i < 0 ? names.length : i) % SERIES.length];
}
function goalNames(st) {
  const names = [];
  for (const g of (st.mission && st.mission.goals) || []) names.push(g.name);
  for (const g of st.goals || []) if (!names.includes(g.name)) names.push(g.name);
  return names;
}
function goalConf(st, name) {
  const g = (st.goals || []).find(e => e.name === name);
  return g ? g.confidence : null;
}

// ---- the map --------------------------------------------------------------------------------
function mapSvg(st) {
  const m = st.mission || {};
  const path = st.path || [];
  // a grid of millions of lines would hang every new tab: the server bounds it, and so does the page
  const side = v => { const n = num(v); return n !== null && n >= 1 && n <= MAX_GRID ? Math.round(n) : null; };
  let w = m.size && side(m.size[0]), h = m.size && side(m.size[1]);
  if (!w || !h) {  // no mission yet: a grid that holds the path so far
    let hi = 20;
    for (const [, x, y] of path) hi = Math.max(hi, (num(x) || 0) + 2, (num(y) || 0) + 2);
    w = h = Math.min(MAX_GRID, Math.ceil(hi / 10) * 10);
  }
  const Y = y => h - y;  // grid y grows north, SVG y grows down
  const out = [`<svg class="map" viewBox="-3 -1.5 ${w + 4.5} ${h + 4}" data-size="${w}x${h}">`,
               `<defs><clipPath id="clip-${esc(st.vehicle)}"><rect x="0" y="0" width="${w}" height="${h}"/></clipPath></defs>`];
  const lines = [];
  for (let i = 0; i <= w; i += 1) lines.push(`<line x1="${i}" y1="0" x2="${i}" y2="${h}" class="${i % 10 ? "g1" : "g10"}"/>`);
  for (let j = 0; j <= h; j += 1) lines.push(`<line x1="0" y1="${Y(j)}" x2="${w}" y2="${Y(j)}" class="${j % 10 ? "g1" : "g10"}"/>`);
  out.push(`<g stroke-width="0.04" stroke="#e6e3da">${lines.filter(l => l.includes("g1")).join("")}</g>`);
  out.push(`<g stroke-width="0.1" stroke="#c9c4b5">${lines.filter(l => l.includes("g10")).join("")}</g>`);
  for (let i = 0; i <= w; i += 10) out.push(`<text x="${i}" y="${h + 1.6}" class="axis">${i}</text>`);
  for (let j = 10; j <= h; j += 10) out.push(`<text x="-1.6" y="${Y(j) + 0.4}" class="axis">${j}</text>`);
  const hazards = (st.belief && st.belief.hazards) || [];
  for (const z of hazards) {
    const crater = z.kind === "crater";
    out.push(`<circle cx="${z.x}" cy="${Y(z.y)}" r="${z.r}" fill="${crater ? "#6b4a2b" : "#d9b56a"}" ` +
             `fill-opacity="${crater ? 0.55 : 0.35}" class="belief ${esc(z.kind)}"/>`);
  }
  const seen = (st.telemetry && st.telemetry.seen) || [];
  for (const z of seen) {
    out.push(`<circle cx="${z.x}" cy="${Y(z.y)}" r="${z.r}" fill="none" stroke="${z.kind === "crater" ? "#b03a2e" : "#b8860b"}" ` +
             `stroke-width="0.25" class="seen"/>`);
  }
  if (m.start) out.push(`<rect x="${m.start[0] - 0.7}" y="${Y(m.start[1]) - 0.7}" width="1.4" height="1.4" fill="#1d2430"/>` +
                        `<text x="${m.start[0] + 1}" y="${Y(m.start[1]) + 1.6}" class="lbl">home</text>`);
  for (const g of m.goals || []) {
    const c = goalConf(st, g.name), chosen = st.goal === g.name;
    const r = num(m.reach_radius) || 1.5;
    out.push(`<g class="goal" data-goal="${esc(g.name)}"><circle cx="${g.x}" cy="${Y(g.y)}" r="${r}" fill="${confColour(c)}" ` +
             `fill-opacity="0.85" stroke="${chosen ? "#1d2430" : "#fff"}" stroke-width="${chosen ? 0.45 : 0.2}"/>` +
             `<text x="${g.x}" y="${Y(g.y) - r - 0.6}" class="glbl">${esc(g.name)} ${fmt(c)}</text></g>`);
  }
  if (path.length > 1) {
    out.push(`<polyline points="${path.map(([, x, y]) => `${x},${Y(y)}`).join(" ")}" fill="none" ` +
             `stroke="#2f6fb0" stroke-width="0.3" stroke-linejoin="round" class="path"/>`);
  }
  if (path.length) {
    const [, x, y] = path[path.length - 1];
    const fov = num(m.fov_radius);
    if (fov) out.push(`<circle clip-path="url(#clip-${esc(st.vehicle)})" cx="${x}" cy="${Y(y)}" r="${fov}" fill="#2f6fb0" fill-opacity="0.08" ` +
                      `stroke="#2f6fb0" stroke-width="0.12" stroke-dasharray="0.6 0.4" class="fov"/>`);
    out.push(`<circle cx="${x}" cy="${Y(y)}" r="0.9" fill="#2f6fb0" stroke="#fff" stroke-width="0.25" class="rover"/>`);
  }
  out.push(storyMapMarks(st, Y));  // story.js: where the goal changed on the path, the leg to the goal
  out.push(`<style>.axis{font-size:1.4px;fill:#8a93a0;text-anchor:middle}.lbl{font-size:1.2px;fill:#1d2430}` +
           `.glbl{font-size:1.5px;font-weight:700;fill:#1d2430;text-anchor:middle;paint-order:stroke;stroke:#fff;stroke-width:0.35px}</style>`);
  out.push("</svg>");
  const legend = [`<i style="background:#2f6fb0"></i>rover, path, field of view`];
  if (hazards.length) legend.push(`<i style="background:#6b4a2b"></i>believed crater <i style="background:#d9b56a"></i>believed dust`);
  if (seen.length) legend.push(`<i style="border:2px solid #b03a2e;background:none"></i>seen this step`);
  let note = "";
  if (!st.mission) note = `<div class="note">No mission geometry on the feed: goals are not placed (give --spec, or a companion that publishes its mission).</div>`;
  else if (!st.belief) note = `<div class="note">The feed carries no belief map: hazards are not drawn.</div>`;
  return out.join("") + `<div class="legend">${legend.join(" ")}</div>${note}`;
}

// ---- the Surprise Index beside its threshold ---------------------------------------------------
// What re-assesses is the mission's trigger (st.trigger, from fleet.py): "si", an SI at or below
// δ (the paper's rule), or "evidence", a marginal's evidence since the last assessment reaching 1/δ.
// Under "evidence" an SI below δ is not the rule, so the SI bar then draws no δ line and no verdict.
function siBar(v, d) {
  const pos = x => 100 * (Math.log10(Math.max(SI_MIN, Math.min(1, x))) - Math.log10(SI_MIN)) / -Math.log10(SI_MIN);
  const surprising = v !== null && d !== null && v <= d;
  return `<svg viewBox="0 0 100 12" preserveAspectRatio="none" height="14" class="si-bar">` +
    `<rect x="0" y="2" width="100" height="8" fill="#eef1f5"/>` +
    (v !== null ? `<rect x="0" y="2" width="${pos(v)}" height="8" fill="${surprising ? "#b03a2e" : "#2f6fb0"}"/>` : "") +
    (d !== null ? `<line x1="${pos(d)}" x2="${pos(d)}" y1="0" y2="12" stroke="#1d2430" stroke-width="0.8"/>` : "") + `</svg>`;
}
// the evidence from 1 (nothing against the prediction) to 1/δ on a log scale, 1/δ at EVIDENCE_AT
// of the bar so that an overshoot stays visible
const EVIDENCE_AT = 80;
function evidenceBar(e, bound) {
  let width = 0;
  if (e !== null && bound !== null) {
    width = bound > 1 ? EVIDENCE_AT * Math.log(Math.max(1, e)) / Math.log(bound) : (e >= bound ? 100 : 0);
  }
  const fired = e !== null && bound !== null && e >= bound;
  return `<svg viewBox="0 0 100 12" preserveAspectRatio="none" height="14" class="evidence-bar">` +
    `<rect x="0" y="2" width="100" height="8" fill="#eef1f5"/>` +
    `<rect x="0" y="2" width="${Math.min(100, width)}" height="8" fill="${fired ? "#b03a2e" : "#d4880f"}"/>` +
    (bound !== null ? `<line x1="${EVIDENCE_AT}" x2="${EVIDENCE_AT}" y1="0" y2="12" stroke="#1d2430" stroke-width="0.8"/>` : "") + `</svg>`;
}
function bound(d) { return d === null ? null : d > 0 ? 1 / d : Infinity; }  // δ 0: it never fires
function fmtBound(b) { return b === Infinity ? "∞" : String(Number(b.toPrecision(3))); }

function siRows(st) {
  const si = (st.telemetry && st.telemetry.si) || (st.assessment && st.assessment.si) || {};
  const thr = st.threshold || {};
  const evidence = st.trigger === "evidence" ? ((st.telemetry && st.telemetry.evidence) || {}) : null;
  const names = Array.from(new Set([...Object.keys(si), ...Object.keys(thr), ...Object.keys(evidence || {})]));
  if (!names.length) return `<div class="hint">no SI yet</div>`;
  return names.map(name => {
    const v = num(si[name]), d = num(thr[name]);
    if (evidence) {
      const e = num(evidence[name]), b = bound(d);
      const fired = e !== null && b !== null && e >= b;
      const said = e === null ? (Object.prototype.hasOwnProperty.call(evidence, name) ? "evidence -" : "no evidence yet") :
        b === null ? `evidence ${fmt(e, 1)} (no threshold known)` :
        `evidence ${fmt(e, 1)} ${fired ? "≥" : "of"} ${fmtBound(b)}${fired ? " re-assess" : ""}`;
      return `<div class="si-row evidence" data-si="${esc(name)}"><span>${esc(name)}</span>${siBar(v, null)}` +
             `<span class="si-value">${v === null ? "not computed" : fmt(v, 3)}</span>${evidenceBar(e, b)}` +
             `<span class="verdict ${fired ? "surprising" : ""}" data-evidence="${e === null ? "" : e}">${said}</span></div>`;
    }
    const surprising = v !== null && d !== null && v <= d;
    const verdict = v === null ? "not computed" : d === null ? `${fmt(v, 3)} (no threshold known)` :
      `${fmt(v, 3)} ${surprising ? "≤" : ">"} δ ${fmt(d, 3)} ${surprising ? "surprising" : "as expected"}`;
    return `<div class="si-row" data-si="${esc(name)}"><span>${esc(name)}</span>${siBar(v, d)}` +
           `<span class="verdict ${surprising ? "surprising" : ""}">${verdict}</span></div>`;
  }).join("");
}

function siHeading(st) {
  if (st.trigger !== "evidence") {
    return `Surprise Index <small>(trigger si: re-assesses at or below the threshold δ, black line; ` +
           `low = surprising; log scale)</small>`;
  }
  const bounds = Array.from(new Set(Object.values(st.threshold || {}).map(num).filter(d => d !== null).map(bound)));
  const at = bounds.length === 1 ? fmtBound(bounds[0]) : "1/δ";
  return `Surprise Index and evidence <small>(trigger evidence: re-assesses at evidence ${at} since the ` +
         `last assessment, black line; low SI = surprising)</small>`;
}

// ---- one vehicle's card ------------------------------------------------------------------------
function goalsTable(st) {
  const rows = (st.goals || []).map(g => `<tr class="${st.goal === g.name ? "chosen" : ""}" data-goal="${esc(g.name)}">` +
    `<td><span class="swatch" style="background:${seriesColour(st, g.name)}"></span>${esc(g.name)}${st.goal === g.name ? " ◀" : ""}</td>` +
    `<td><span class="conf" data-conf="${num(g.confidence) === null ? "" : g.confidence}" style="background:${confColour(g.confidence)}">${fmt(g.confidence)}</span></td>` +
    `<td>${esc(g.label)}</td><td>${fmt(g.success_probability)}</td></tr>`).join("");
  const a = st.assessment || {};
  const head = a.step === undefined ? "no assessment yet" :
    `step ${esc(a.step)}, trigger ${esc(a.trigger)}, ${esc(a.rollouts)} rollouts, ${fmt(a.compute_ms, 0)} ms`;
  return `<table class="goals"><tr><th>goal</th><th>confidence</th><th>label</th><th>P(success)</th></tr>${rows}</table>` +
         `<div class="legend">last assessment: ${head}</div>`;
}

function eventsList(st) {
  const items = (st.events || []).slice().reverse().map(e => {
    const detail = Object.entries(e.detail || {}).map(([k, v]) => `${esc(k)}=${esc(v)}`).join(" ");
    return `<li>${clock(e.time)} step ${esc(e.step)} <span class="k ${esc(e.kind)}">${esc(e.kind)}</span> ${detail}</li>`;
  });
  return items.length ? `<ol class="events">${items.join("")}</ol>` : `<div class="hint">no event yet</div>`;
}

function badges(st) {
  const alive = aliveBadge(st);  // story.js: after the mission's end a closed feed is no alarm
  const link = st.link === "lost" ? `<span class="badge off">MAVLink lost</span>` :
    st.link === "ok" ? `<span class="badge ok">MAVLink ok</span>` : "";
  return alive + link + `<span class="badge age" data-received="${num(st.received) || ""}"></span>`;
}

function render(st) {
  let card = document.getElementById("v-" + st.vehicle);
  if (!card) {
    card = document.createElement("section");
    card.className = "card";
    card.id = "v-" + st.vehicle;
    card.dataset.vehicle = st.vehicle;
    const fleet = document.getElementById("fleet");
    const after = Array.from(fleet.querySelectorAll(".card")).find(c => c.dataset.vehicle > st.vehicle);
    fleet.insertBefore(card, after || null);
  }
  const t = st.telemetry || {};
  card.classList.toggle("gone", st.alive === false);
  card.dataset.step = num(t.step) === null ? "" : t.step;
  card.innerHTML =
    `<h2>${esc(st.vehicle)} ${badges(st)}</h2>` +
    `<div class="facts"><span>step <b data-field="step">${esc(t.step)}</b></span>` +
    `<span>position <b data-field="pos">${esc(t.x)},${esc(t.y)}</b></span>` +
    `<span>goal <b data-field="goal">${esc(st.goal)}</b></span>` +
    `<span>confidence <b data-field="confidence"><span class="conf" style="background:${confColour(st.confidence)}">${fmt(st.confidence)}</span></b> ${esc(st.label)}</span>` +
    `<span>mode <b>${esc(t.mode)}</b> item <b>${esc(t.mission_item)}</b></span>` +
    `<span>hits <b>${esc(t.hits)}</b>${st.mission && st.mission.breaking_hits ? ` / ${st.mission.breaking_hits}` : ""}</span>` +
    `<span>in view: craters <b>${esc(t.craters)}</b> dust <b>${esc(t.dust)}</b></span></div>` + endBanner(st) +
    `<div class="body"><div><div class="panel">${mapSvg(st)}</div>` +
    `<div class="panel"><h3>Goals</h3>${goalsTable(st)}</div>` +
    `<div class="panel si" data-trigger="${esc(st.trigger)}"><h3>${siHeading(st)}</h3>${siRows(st)}</div>` +
    `<div class="panel"><h3>Events</h3>${eventsList(st)}</div></div>` +
    // story.js: confidence with the choices and goal changes, the timeline, the forecast, SI history
    `<div>${storyPanels(st)}</div></div>`;
  ages();
}

function ages() {  // "last message n s ago", so a silent vehicle is visible as such
  const now = Date.now() / 1000;
  for (const el of document.querySelectorAll(".badge.age")) {
    const t = parseFloat(el.dataset.received);
    if (!isFinite(t)) { el.textContent = ""; continue; }
    if (document.body.dataset.mode === "replay") { el.textContent = `recorded ${clock(t)}`; el.className = "badge age"; continue; }
    const age = Math.max(0, now - t);
    el.textContent = age < 2 ? "live" : `last message ${age.toFixed(0)} s ago`;
    el.className = "badge age " + (age < 2 ? "ok" : age < 10 ? "warn" : "off");
  }
}

function accept(st) {
  if (!st || typeof st.vehicle !== "string") return;
  vehicles.set(st.vehicle, st);
  const lag = Date.now() / 1000 - num(st.feed_time);
  if (num(st.feed_time) !== null && latency.length < 10000) latency.push(lag);
  const empty = document.getElementById("empty");
  if (empty) empty.remove();
  render(st);
}

function acceptSafely(st) {  // one vehicle the page cannot draw must not stop the others
  try { accept(st); } catch (e) { console.error("etgoa: cannot draw", st && st.vehicle, e); }
}

let source = null;  // the open EventSource: replaced when the selection changes
function connect() {
  const conn = document.getElementById("conn");
  if (source) source.close();
  const mine = source = new EventSource("/events" + detailQuery());
  mine.addEventListener("fleet", ev => {  // every (re)connection starts from a fresh snapshot
    const data = JSON.parse(ev.data);
    const about = data.about || {};
    if (about.replay) { source.close(); startReplay(about.replay); return; }  // replay.js: a record, not the feed
    document.getElementById("about").textContent = `zenoh ${about.zenoh || "?"} · keys ${about.keys || "?"}` +
      (about.spec ? ` · map from ${about.spec}` : "");
    const names = new Set((data.vehicles || []).map(st => st && st.vehicle));
    for (const card of document.querySelectorAll("#fleet .card")) {  // forgotten by the server meanwhile
      if (!names.has(card.dataset.vehicle)) { vehicles.delete(card.dataset.vehicle); card.remove(); }
    }
    for (const st of data.vehicles || []) acceptSafely(st);
    overviewSnapshot(data.summaries || []);
  });
  mine.addEventListener("vehicle", ev => acceptSafely(JSON.parse(ev.data)));
  mine.addEventListener("summary", ev => acceptLineSafely(JSON.parse(ev.data)));
  mine.onopen = () => { conn.textContent = "live"; conn.className = "badge ok"; };
  mine.onerror = () => {
    if (mine !== source) return;  // one closed for a new selection
    conn.textContent = "reconnecting…"; conn.className = "badge off";
    // a closed stream (the server dropped a page that fell behind) reconnects by itself; a refused
    // one (503: too many pages) does not, so try again
    if (mine.readyState === EventSource.CLOSED) setTimeout(() => { if (mine === source) connect(); }, 2000 + Math.random() * 1000);
  };
}

// ---- the fleet overview: one line per vehicle; a click selects the one detailed below -----------
// The server sends every vehicle's line ("summary" events, a few hundred bytes) and whole states
// only of the vehicles this page details (/events?detail=): `#rover3` in the address details
// rover3, no selection details all while the fleet is small (AUTO_ALL) and else the first.
const lines = new Map();  // name -> overview line
const AUTO_ALL = 4;  // etgoa/dashboard/server.py AUTO_ALL
function selected() { try { return decodeURIComponent(location.hash.slice(1)) || null; } catch (e) { return null; } }
function detailQuery() { const s = selected(); return s ? `?detail=${encodeURIComponent(s)}` : "?detail=auto"; }
function byName(a, b) { return a.localeCompare(b, undefined, {numeric: true}); }  // rover2 before rover10

function overviewRow(l) {
  const a = l.assessment || {};
  const alive = l.alive === true ? `<span class="badge ok">online</span>` :
    l.alive === false ? `<span class="badge off">gone</span>` : `<span class="badge">?</span>`;
  const link = l.link === "lost" ? `<span class="badge off">lost</span>` :
    l.link === "ok" ? `<span class="badge ok">ok</span>` : `<span class="badge">?</span>`;
  const hits = l.hits === null || l.hits === undefined ? "-" : `${esc(l.hits)}${l.breaking_hits ? "/" + esc(l.breaking_hits) : ""}`;
  const last = a.step === null || a.step === undefined ? "none yet" :
    `step ${esc(a.step)} ${esc(a.trigger)} <span class="o-age" data-time="${num(a.time) || ""}"></span>`;
  return `<td class="o-name">${esc(l.vehicle)}</td><td>${alive}</td><td>${link}</td>` +
    `<td data-field="step">${esc(l.step)}</td><td data-field="goal">${esc(l.goal)}</td>` +
    `<td><span class="conf" data-conf="${num(l.confidence) === null ? "" : l.confidence}" style="background:${confColour(l.confidence)}">${fmt(l.confidence)}</span></td>` +
    `<td>${esc(l.label)}</td><td>${hits}</td><td data-field="last">${last} <small>(${esc(l.assessments)})</small></td>` +
    `<td data-field="outcome">${l.outcome ? `<span class="k ${esc(l.outcome)}">${esc(l.outcome)}</span>` : ""}</td>` +
    `<td data-field="missed" class="${l.missed ? "missed" : ""}">${esc(l.missed)}</td>`;
}

function renderLine(l) {
  const body = document.querySelector("#overview tbody");
  let row = body.querySelector(`tr[data-vehicle="${CSS.escape(l.vehicle)}"]`);
  if (!row) {
    row = document.createElement("tr");
    row.dataset.vehicle = l.vehicle;
    row.addEventListener("click", () => { location.hash = encodeURIComponent(row.dataset.vehicle); });
    const after = Array.from(body.rows).find(r => byName(r.dataset.vehicle, l.vehicle) > 0);
    body.insertBefore(row, after || null);
  }
  row.classList.toggle("gone", l.alive === false);
  row.classList.toggle("selected", vehicles.has(l.vehicle));
  row.innerHTML = overviewRow(l);
}

function renderOverview() {
  const box = document.getElementById("overview");
  box.hidden = lines.size < 2;
  const missed = Array.from(lines.values()).reduce((n, l) => n + (num(l.missed) || 0), 0);
  const pick = selected();
  document.getElementById("overview-head").innerHTML = `Fleet <small>${lines.size} vehicles · ` +
    `feed messages missed ${missed} · ${pick ? `showing ${esc(pick)}` : "click a line to show its map and timeline"}` +
    `${pick && lines.size <= AUTO_ALL ? ` · <a href="#" id="show-all">show all</a>` : ""}</small>`;
  for (const row of document.querySelectorAll("#overview tbody tr")) row.classList.toggle("selected", vehicles.has(row.dataset.vehicle));
  overviewAges();
}

function overviewAges() {  // the last assessment's age, so a vehicle that stopped assessing shows
  const now = Date.now() / 1000;
  for (const el of document.querySelectorAll("#overview .o-age")) {
    const t = parseFloat(el.dataset.time);
    el.textContent = isFinite(t) ? `${Math.max(0, now - t).toFixed(0)} s ago` : "";
  }
}

// the vehicle autoSelect picked, not the user: while it stands, a vehicle listed before it that is heard
// only later (a fleet's lines arrive in any order) takes its place; a click or an address ends it
let autoPicked = null;
function autoSelect() {  // a fleet too big to show whole: detail the first vehicle
  const current = selected();
  if (lines.size <= AUTO_ALL || (current && current !== autoPicked)) return;
  const first = Array.from(lines.keys()).sort(byName)[0];
  if (first === current) return;
  autoPicked = first;
  history.replaceState(null, "", "#" + encodeURIComponent(first));
  connect();
}

function acceptLine(l) {
  if (!l || typeof l.vehicle !== "string") return;
  lines.set(l.vehicle, l);
  const lag = Date.now() / 1000 - num(l.feed_time);
  if (num(l.feed_time) !== null && latency.length < 10000) latency.push(lag);
  renderLine(l);
}

function acceptLineSafely(l) {
  try { acceptLine(l); renderOverview(); autoSelect(); } catch (e) { console.error("etgoa: cannot list", l && l.vehicle, e); }
}

function overviewSnapshot(all) {
  const names = new Set(all.map(l => l && l.vehicle));
  for (const row of document.querySelectorAll("#overview tbody tr")) {
    if (!names.has(row.dataset.vehicle)) { lines.delete(row.dataset.vehicle); row.remove(); }
  }
  for (const l of all) { try { acceptLine(l); } catch (e) { console.error("etgoa: cannot list", l && l.vehicle, e); } }
  renderOverview();
  autoSelect();
}

document.addEventListener("click", ev => {
  if (ev.target && ev.target.id === "show-all") { ev.preventDefault(); history.replaceState(null, "", location.pathname); connect(); }
});
window.addEventListener("hashchange", () => { autoPicked = null; connect(); });
setInterval(overviewAges, 1000);

setInterval(ages, 1000);
connect();
