// etgoa dashboard: the mission's story, drawn from a vehicle state's "story" (etgoa/dashboard/story.py)
// and "history". Loaded before app.js, which calls storyPanels(st), aliveBadge(st) and endBanner(st).
// Every chart here shares one step axis (storyAxis), so a goal change, a mode change, an SI dip and
// a forecast line up vertically across the panels.
"use strict";

const STORY_W = 560, STORY_L = 46, STORY_R = 12;
const MODE_COLOURS = {AUTO: "#2e8b57", HOLD: "#9aa3b0", MANUAL: "#2f6fb0", GUIDED: "#7b4bb0", LOITER: "#d4880f"};
const END_TEXT = {delivered: "delivered", broken: "broken", stopped: "stopped, not delivered"};

function storyOf(st) { return st.story || {}; }
function seriesOf(st) { return storyOf(st).series || {step: [], hits: [], si: {}, evidence: {}}; }

// the steps drawn: 0 to past the latest of now, the assessments, the end and the latest forecast's arrival
function storyAxis(st) {
  const story = storyOf(st), steps = seriesOf(st).step || [];
  let hi = Math.max(10, num(st.telemetry && st.telemetry.step) || 0, ...steps.map(s => num(s) || 0),
                    ...(st.history || []).map(a => num(a.step) || 0));
  if (story.ended && num(story.ended.step) !== null) hi = Math.max(hi, story.ended.step);
  const last = (story.forecasts || [])[(story.forecasts || []).length - 1];
  if (last && last.steps_to_goal && num(last.steps_to_goal[2]) !== null) {  // predicted vs happened
    hi = Math.max(hi, last.step + last.steps_to_goal[2]);
  }
  const tick = [1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000].find(t => hi / t <= 6) || 10000;
  const max = Math.ceil(hi / tick) * tick;
  return {max, tick, X: s => STORY_L + (STORY_W - STORY_L - STORY_R) * Math.max(0, Math.min(max, s)) / max};
}

function stepTicks(ax, H, B) {
  const out = [];
  for (let s = 0; s <= ax.max; s += ax.tick) {
    out.push(`<text x="${ax.X(s)}" y="${H - B + 14}" font-size="10" text-anchor="middle" fill="#8a93a0">${Math.round(s)}</text>`);
  }
  return out.join("");
}

// the chosen goal's runs: [{goal, from, to}] from the assessments' choices, to now (or the end)
function chosenRuns(st) {
  const chosen = storyOf(st).chosen || [], runs = [];
  const now = Math.max(num(st.telemetry && st.telemetry.step) || 0, ...chosen.map(c => num(c[0]) || 0));
  for (const [s, goal] of chosen) {
    if (num(s) === null) continue;
    if (runs.length && runs[runs.length - 1].goal === goal) continue;
    if (runs.length) runs[runs.length - 1].to = s;
    runs.push({goal, from: s, to: now});
  }
  return runs;
}

// the confidence the goal was given by the assessment in force at step s
function heldConfidence(hist, name, s) {
  let c = null;
  for (const a of hist) {
    if (num(a.step) === null || a.step > s) break;
    const v = num(a.confidence && a.confidence[name]);
    if (v !== null) c = v;
  }
  return c;
}

// ---- confidence per goal, the choices and the goal changes ------------------------------------
function confidenceChart(st, ax) {
  const H = 210, T = 22, B = 22;
  const hist = (st.history || []).filter(a => num(a.step) !== null).slice().sort((a, b) => a.step - b.step);
  const story = storyOf(st);
  const Yc = c => T + (H - T - B) * (1 - c);
  const now = num(st.telemetry && st.telemetry.step);
  const out = [`<svg viewBox="0 0 ${STORY_W} ${H}" class="chart confidence-chart">`];
  for (const c of [0, 0.25, 0.5, 0.75, 1]) {
    out.push(`<line x1="${STORY_L}" x2="${STORY_W - STORY_R}" y1="${Yc(c)}" y2="${Yc(c)}" stroke="#e3e7ee"/>` +
             `<text x="${STORY_L - 4}" y="${Yc(c) + 4}" font-size="10" text-anchor="end" fill="#8a93a0">${c}</text>`);
  }
  out.push(stepTicks(ax, H, B));
  // above the plot, one label per assessment (close ones share the first): its trigger, and the
  // change of goal it made, if any, in bold (the change's line and ▼ are drawn below)
  const changed = new Map((story.changes || []).filter(ch => num(ch.step) !== null).map(ch => [ch.step, ch]));
  let free = -Infinity;  // x where the next label may start
  for (const a of hist) {
    const colour = TRIGGER_COLOURS[a.trigger] || "#6b7686", x = ax.X(a.step), ch = changed.get(a.step);
    out.push(`<line x1="${x}" x2="${x}" y1="${T - 4}" y2="${H - B}" stroke="${colour}" stroke-dasharray="3 3" ` +
             `class="assess" data-step="${a.step}" data-trigger="${esc(a.trigger)}"/>`);
    const text = esc(a.trigger) + (ch ? `: <tspan font-weight="700" fill="#1d2430">${esc(ch.from)} → ${esc(ch.to)}</tspan>` : "");
    const width = 5.2 * (String(a.trigger).length + (ch ? String(ch.from).length + String(ch.to).length + 5 : 0));
    if (x >= free && x + width <= STORY_W || ch) {
      const left = x + width > STORY_W;  // a change late in the chart is named leftwards of its line
      out.push(`<text x="${left ? x - 3 : x + 2}" y="${T - 8}" font-size="${ch ? 10 : 9}" fill="${colour}" ` +
               `text-anchor="${left ? "end" : "start"}">${text}</text>`);
      free = x + width + 6;
    }
    if (ch) changed.delete(a.step);
  }
  for (const ch of changed.values()) {  // a change known from its event only (an assessment missed)
    const x = ax.X(ch.step);
    out.push(`<text x="${x + 2}" y="${T - 8}" font-size="10" font-weight="700" fill="#1d2430">${esc(ch.from)} → ${esc(ch.to)}</text>`);
  }
  for (const name of goalNames(st)) {  // every goal thin, held between assessments
    const pts = [];
    for (const a of hist) {
      const c = num(a.confidence && a.confidence[name]);
      if (c === null) continue;
      if (pts.length) pts.push([a.step, pts[pts.length - 1][1]]);
      pts.push([a.step, c]);
    }
    if (!pts.length) continue;
    if (now !== null && now > pts[pts.length - 1][0]) pts.push([now, pts[pts.length - 1][1]]);
    const colour = seriesColour(st, name);
    out.push(`<polyline points="${pts.map(([s, c]) => `${ax.X(s)},${Yc(c)}`).join(" ")}" fill="none" stroke="${colour}" ` +
             `stroke-width="1.3" stroke-opacity="0.75" class="goal-line" data-goal="${esc(name)}"/>`);
    for (const a of hist) {
      const c = num(a.confidence && a.confidence[name]);
      if (c !== null) out.push(`<circle cx="${ax.X(a.step)}" cy="${Yc(c)}" r="2.6" fill="${colour}"/>`);
    }
  }
  // the goal chosen at each step, thick: one run per choice, from the assessment that made it
  for (const run of chosenRuns(st)) {
    const pts = [];
    for (const a of hist) {
      if (a.step < run.from || a.step > run.to) continue;
      const c = num(a.confidence && a.confidence[run.goal]);
      if (c === null) continue;
      if (pts.length) pts.push([a.step, pts[pts.length - 1][1]]);
      pts.push([a.step, c]);
    }
    if (!pts.length) {
      const c = heldConfidence(hist, run.goal, run.from);
      if (c !== null) pts.push([run.from, c]);
    }
    if (pts.length && run.to > pts[pts.length - 1][0]) pts.push([run.to, pts[pts.length - 1][1]]);
    if (pts.length === 1) pts.push(pts[0]);
    if (!pts.length) continue;
    out.push(`<polyline points="${pts.map(([s, c]) => `${ax.X(s)},${Yc(c)}`).join(" ")}" fill="none" ` +
             `stroke="${seriesColour(st, run.goal)}" stroke-width="4" stroke-linecap="round" class="chosen" ` +
             `data-goal="${esc(run.goal)}" data-from="${run.from}" data-to="${run.to}"/>`);
  }
  for (const ch of story.changes || []) {  // where the choice changed: at that step, named
    if (num(ch.step) === null) continue;
    const x = ax.X(ch.step);
    out.push(`<g class="goal-change" data-step="${ch.step}" data-from="${esc(ch.from)}" data-to="${esc(ch.to)}">` +
             `<line x1="${x}" x2="${x}" y1="${T}" y2="${H - B}" stroke="#1d2430" stroke-width="1.6"/>` +
             `<path d="M${x - 5},${T - 4} L${x + 5},${T - 4} L${x},${T + 4} Z" fill="#1d2430"/></g>`);
  }
  out.push(endMark(st, ax, T, H - B));
  out.push("</svg>");
  return out.join("");
}

function endMark(st, ax, y1, y2) {
  const e = storyOf(st).ended;
  if (!e || num(e.step) === null) return "";
  const colour = e.kind === "delivered" ? "#2e8b57" : e.kind === "broken" ? "#b03a2e" : "#d4880f";
  const x = ax.X(e.step);
  return `<line x1="${x}" x2="${x}" y1="${y1}" y2="${y2}" stroke="${colour}" stroke-width="2.5" class="end-mark" ` +
         `data-kind="${esc(e.kind)}" data-step="${e.step}"/>`;
}

// ---- mode, armed, mission item and chosen goal over steps, on the same axis -------------------
function timelineSvg(st, ax) {
  const story = storyOf(st), rows = ["goal", "mode", "armed", "item"], RH = 15, T = 2, H = T + RH * rows.length + 4;
  const now = Math.max(num(st.telemetry && st.telemetry.step) || 0, (story.ended && num(story.ended.step)) || 0);
  const out = [`<svg viewBox="0 0 ${STORY_W} ${H}" class="chart timeline">`];
  rows.forEach((r, i) => out.push(`<text x="${STORY_L - 4}" y="${T + RH * i + 11}" font-size="10" text-anchor="end" fill="#5a6576">${r}</text>`));
  const band = (row, from, to, fill, text, cls) => {
    const x1 = ax.X(from), x2 = Math.max(ax.X(to), x1 + 1.5), y = T + RH * row;
    return `<g class="${cls}" data-from="${from}" data-to="${to}" data-value="${esc(text)}">` +
           `<rect x="${x1}" y="${y + 1}" width="${x2 - x1}" height="${RH - 3}" fill="${fill}" rx="2"/>` +
           (x2 - x1 > 8 * String(text).length ? `<text x="${x1 + 3}" y="${y + 11}" font-size="9.5" fill="#fff">${esc(text)}</text>` : "") + `</g>`;
  };
  for (const run of chosenRuns(st)) out.push(band(0, run.from, Math.max(run.to, now), seriesColour(st, run.goal), run.goal, "tl-goal"));
  const modes = story.modes || [];
  modes.forEach(([s, mode, armed], i) => {
    const to = i + 1 < modes.length ? modes[i + 1][0] : now;
    if (num(s) === null) return;
    out.push(band(1, s, to, MODE_COLOURS[mode] || "#5d6b1f", mode === null ? "-" : mode, "tl-mode"));
    if (armed !== null && armed !== undefined) {
      out.push(band(2, s, to, armed ? "#1d2430" : "#c9c4b5", armed ? "armed" : "disarmed", "tl-armed"));
    }
  });
  const items = story.items || [];
  items.forEach(([s, item], i) => {
    const to = i + 1 < items.length ? items[i + 1][0] : now;
    if (num(s) === null) return;
    out.push(band(3, s, to, i % 2 ? "#5a8fc4" : "#2f6fb0", item === null ? "-" : `#${item}`, "tl-item"));
  });
  out.push(endMark(st, ax, T, H - 2));
  out.push("</svg>");
  return out.join("");
}

// ---- SI and evidence over steps, against the threshold that re-assesses ----------------------
function logScale(lo, hi, top, bottom) {
  const a = Math.log10(lo), b = Math.log10(hi);
  return v => bottom - (bottom - top) * (Math.log10(Math.max(lo, Math.min(hi, v))) - a) / (b - a);
}

function seriesLines(st, ax, values, Y, cls) {
  const steps = seriesOf(st).step || [], out = [];
  Object.entries(values || {}).forEach(([name, vals], k) => {
    const colour = SERIES[(k + 3) % SERIES.length], segs = [[]];
    let n = 0;
    vals.forEach((v, i) => {
      const s = num(steps[i]), y = num(v);
      if (s === null || y === null) { if (segs[segs.length - 1].length) segs.push([]); return; }
      segs[segs.length - 1].push(`${ax.X(s)},${Y(y)}`);
      n += 1;
    });
    out.push(`<g class="${cls}" data-marginal="${esc(name)}" data-n="${n}">` +
             segs.filter(p => p.length).map(p => p.length === 1 ?
               `<circle cx="${p[0].split(",")[0]}" cy="${p[0].split(",")[1]}" r="1.6" fill="${colour}"/>` :
               `<polyline points="${p.join(" ")}" fill="none" stroke="${colour}" stroke-width="1.5"/>`).join("") + `</g>`);
  });
  return out.join("");
}

function legendOf(values) {
  return Object.keys(values || {}).map((name, k) => `<i style="background:${SERIES[(k + 3) % SERIES.length]}"></i>${esc(name)}`).join(" ");
}

function siHistoryChart(st, ax) {
  const series = seriesOf(st), thr = st.threshold || {};
  const deltas = Array.from(new Set(Object.values(thr).map(num).filter(d => d !== null && d > 0)));
  const evidenceRule = st.trigger === "evidence";
  const H = 120, T = 8, B = 22, out = [];
  const assessLines = (top, bottom) => (st.history || []).filter(a => num(a.step) !== null).map(a =>
    `<line x1="${ax.X(a.step)}" x2="${ax.X(a.step)}" y1="${top}" y2="${bottom}" stroke="#d9dee6"/>`).join("");
  if (evidenceRule) {  // the evidence since the last assessment, from 1 up to past its bound 1/δ
    const bounds = deltas.map(d => 1 / d);
    let hi = Math.max(2, ...bounds.map(b => b * 2));
    for (const vals of Object.values(series.evidence || {})) for (const v of vals) if (num(v) !== null) hi = Math.max(hi, v * 1.2);
    const Y = logScale(1, hi, T, H - B);
    out.push(`<svg viewBox="0 0 ${STORY_W} ${H}" class="chart evidence-history">`, assessLines(T, H - B));
    for (const v of [1, 10, 100, 1000, 10000].filter(v => v <= hi)) {
      out.push(`<line x1="${STORY_L}" x2="${STORY_W - STORY_R}" y1="${Y(v)}" y2="${Y(v)}" stroke="#eef1f5"/>` +
               `<text x="${STORY_L - 4}" y="${Y(v) + 4}" font-size="10" text-anchor="end" fill="#8a93a0">${v}</text>`);
    }
    for (const b of bounds) {
      out.push(`<line x1="${STORY_L}" x2="${STORY_W - STORY_R}" y1="${Y(b)}" y2="${Y(b)}" stroke="#1d2430" stroke-width="1.2" ` +
               `class="threshold" data-value="${b}"/><text x="${STORY_W - STORY_R - 2}" y="${Y(b) - 3}" font-size="10" ` +
               `text-anchor="end" fill="#1d2430">1/δ = ${fmtBound(b)}: re-assess</text>`);
    }
    out.push(seriesLines(st, ax, series.evidence, Y, "evidence-line"), stepTicks(ax, H, B), "</svg>");
    out.push(`<div class="legend">evidence against the last assessment's prediction (log scale): ${legendOf(series.evidence)}</div>`);
  }
  const Y = logScale(SI_MIN, 1, T, H - B);
  out.push(`<svg viewBox="0 0 ${STORY_W} ${H}" class="chart si-history">`, assessLines(T, H - B));
  for (const v of [0.001, 0.01, 0.1, 1]) {
    out.push(`<line x1="${STORY_L}" x2="${STORY_W - STORY_R}" y1="${Y(v)}" y2="${Y(v)}" stroke="#eef1f5"/>` +
             `<text x="${STORY_L - 4}" y="${Y(v) + 4}" font-size="10" text-anchor="end" fill="#8a93a0">${v}</text>`);
  }
  if (!evidenceRule) {
    for (const d of deltas) {
      out.push(`<line x1="${STORY_L}" x2="${STORY_W - STORY_R}" y1="${Y(d)}" y2="${Y(d)}" stroke="#1d2430" stroke-width="1.2" ` +
               `class="threshold" data-value="${d}"/><text x="${STORY_W - STORY_R - 2}" y="${Y(d) + 12}" font-size="10" ` +
               `text-anchor="end" fill="#1d2430">δ = ${d}: re-assess at or below</text>`);
    }
  }
  out.push(seriesLines(st, ax, series.si, Y, "si-line"), stepTicks(ax, H, B), "</svg>");
  out.push(`<div class="legend">Surprise Index (log scale, low = surprising)${evidenceRule ? "" : ", black line δ"}: ${legendOf(series.si)}` +
           `${series.stride > 1 ? ` · every ${series.stride}th step kept` : ""}</div>`);
  return out.join("");
}

// ---- the chosen goal's rollout forecast against what happened ----------------------------------
function hitsAt(st, s) {
  const series = seriesOf(st);
  let h = null;
  (series.step || []).forEach((t, i) => { if (num(t) !== null && t <= s && num(series.hits[i]) !== null) h = series.hits[i]; });
  return h === null ? 0 : h;
}

function fanChart(st, ax) {
  const story = storyOf(st), series = seriesOf(st), forecasts = story.forecasts || [];
  const breaking = num(st.mission && st.mission.breaking_hits);
  let top = Math.max(2, breaking || 0);
  for (const h of series.hits || []) if (num(h) !== null) top = Math.max(top, h);
  for (const f of forecasts) if (f.hits && num(f.hits[2]) !== null) top = Math.max(top, f.hits[2]);
  const H = 150, T = 10, B = 22, Y = h => T + (H - T - B) * (1 - h / top);
  const out = [`<svg viewBox="0 0 ${STORY_W} ${H}" class="chart fan-chart">`,
               `<defs><clipPath id="fanclip-${esc(st.vehicle)}"><rect x="${STORY_L}" y="0" width="${STORY_W - STORY_L - STORY_R}" height="${H}"/></clipPath></defs>`];
  for (let h = 0; h <= top; h += Math.max(1, Math.ceil(top / 5))) {
    out.push(`<line x1="${STORY_L}" x2="${STORY_W - STORY_R}" y1="${Y(h)}" y2="${Y(h)}" stroke="#eef1f5"/>` +
             `<text x="${STORY_L - 4}" y="${Y(h) + 4}" font-size="10" text-anchor="end" fill="#8a93a0">${h}</text>`);
  }
  if (breaking) out.push(`<line x1="${STORY_L}" x2="${STORY_W - STORY_R}" y1="${Y(breaking)}" y2="${Y(breaking)}" stroke="#b03a2e" ` +
                         `stroke-dasharray="5 3"/><text x="${STORY_L + 4}" y="${Y(breaking) + 12}" font-size="10" fill="#b03a2e">breaks at ${breaking} hits</text>`);
  out.push(`<g clip-path="url(#fanclip-${esc(st.vehicle)})">`);
  forecasts.forEach((f, i) => {
    const latest = i === forecasts.length - 1, colour = seriesColour(st, f.goal), h0 = hitsAt(st, f.step);
    const x0 = ax.X(f.step), hq = f.hits || [h0, h0, h0], sq = f.steps_to_goal;
    const attrs = `class="fan${latest ? " latest" : ""}" data-step="${f.step}" data-goal="${esc(f.goal)}"`;
    if (sq) {  // a fan from the hits at the assessment to the predicted spread at the median arrival
      const xm = ax.X(f.step + sq[1]), lo = Math.max(hq[0], h0), mid = Math.max(hq[1], h0), hi = Math.max(hq[2], h0);
      out.push(`<g ${attrs}><path d="M${x0},${Y(h0)} L${xm},${Y(hi) - 1.5} L${xm},${Y(lo) + 1.5} Z" fill="${colour}" ` +
               `fill-opacity="${latest ? 0.3 : 0.12}" stroke="${colour}" stroke-opacity="${latest ? 0.9 : 0.35}"/>` +
               `<line x1="${x0}" x2="${xm}" y1="${Y(h0)}" y2="${Y(mid)}" stroke="${colour}" stroke-width="${latest ? 2 : 1}" ` +
               `stroke-dasharray="4 2" stroke-opacity="${latest ? 1 : 0.5}"/></g>`);
    } else {  // an older companion: the hits band only, at the assessment
      out.push(`<g ${attrs}><rect x="${x0 - 2}" y="${Y(hq[2])}" width="4" height="${Math.max(1, Y(hq[0]) - Y(hq[2]))}" fill="${colour}" ` +
               `fill-opacity="${latest ? 0.6 : 0.25}"/></g>`);
    }
  });
  out.push("</g>");
  const pts = [];
  (series.step || []).forEach((s, i) => {
    const h = num(series.hits[i]);
    if (num(s) === null || h === null) return;
    if (pts.length) pts.push([s, pts[pts.length - 1][1]]);
    pts.push([s, h]);
  });
  if (pts.length) out.push(`<polyline points="${pts.map(([s, h]) => `${ax.X(s)},${Y(h)}`).join(" ")}" fill="none" stroke="#1d2430" ` +
                           `stroke-width="2" class="hits-actual"/>`);
  const e = story.ended;
  if (e && num(e.step) !== null) {
    const h = num(e.hits) !== null ? e.hits : hitsAt(st, e.step), x = ax.X(e.step), y = Y(h);
    out.push(e.kind === "delivered" ?
      `<path d="M${x},${y - 7} L${x + 7},${y} L${x},${y + 7} L${x - 7},${y} Z" fill="#2e8b57" stroke="#fff" class="actual-end" data-kind="delivered"/>` :
      `<path d="M${x - 6},${y - 6} L${x + 6},${y + 6} M${x + 6},${y - 6} L${x - 6},${y + 6}" stroke="${e.kind === "broken" ? "#b03a2e" : "#d4880f"}" stroke-width="3" class="actual-end" data-kind="${esc(e.kind)}"/>`);
  }
  out.push(stepTicks(ax, H, B), "</svg>");
  return out.join("") + arrivalRows(st, ax) + `<div class="legend fan-caption">${fanCaption(st)}</div>`;
}

// one row per recent assessment: where its rollouts put the arrival at the chosen goal, against the end
const ARRIVALS_SHOWN = 6;
function arrivalRows(st, ax) {
  const story = storyOf(st), shown = (story.forecasts || []).filter(f => f.steps_to_goal).slice(-ARRIVALS_SHOWN);
  if (!shown.length) return "";
  const RH = 16, T = 4, H = T + RH * shown.length + 4, out = [`<svg viewBox="0 0 ${STORY_W} ${H}" class="chart arrivals">`];
  shown.forEach((f, i) => {
    const y = T + RH * i + RH / 2, colour = seriesColour(st, f.goal), [a, m, b] = f.steps_to_goal;
    out.push(`<g class="arrival" data-step="${f.step}" data-goal="${esc(f.goal)}" data-median="${f.step + m}">` +
             `<text x="${STORY_L - 4}" y="${y + 3.5}" font-size="9.5" text-anchor="end" fill="#5a6576">${esc(f.goal)} @${f.step}</text>` +
             `<line x1="${ax.X(f.step)}" x2="${ax.X(f.step + a)}" y1="${y}" y2="${y}" stroke="${colour}" stroke-dasharray="2 3"/>` +
             `<rect x="${ax.X(f.step + a)}" y="${y - 4}" width="${Math.max(1.5, ax.X(f.step + b) - ax.X(f.step + a))}" height="8" ` +
             `fill="${colour}" fill-opacity="0.45" rx="2"/>` +
             `<line x1="${ax.X(f.step + m)}" x2="${ax.X(f.step + m)}" y1="${y - 6}" y2="${y + 6}" stroke="${colour}" stroke-width="2.5"/>` +
             `<circle cx="${ax.X(f.step)}" cy="${y}" r="2.5" fill="${colour}"/>` +
             (f.step + m > ax.max ? `<text x="${STORY_W - STORY_R - 4}" y="${y - 3}" font-size="9.5" text-anchor="end" ` +
              `fill="${colour}" paint-order="stroke" stroke="#fff" stroke-width="3">median ${f.step + m} →</text>` : "") + `</g>`);
  });
  out.push(endMark(st, ax, 0, H), "</svg>");
  return `<div class="legend">predicted arrival (10-90 % of the rollouts that deliver, tick median), from each assessment (dot):</div>` +
         out.join("");
}

function quantiles(q, offset = 0) {
  if (!q) return null;
  const [a, m, b] = q.map(v => Math.round(v + offset));
  return a === b ? `${m}` : `${a}-${b} (median ${m})`;
}

function fanCaption(st) {
  const story = storyOf(st), f = (story.forecasts || [])[(story.forecasts || []).length - 1];
  const parts = [];
  if (!f) parts.push("no forecast yet");
  else {
    parts.push(`<b>forecast</b> at step ${esc(f.step)} for ${esc(f.goal)} (P(delivered) ${fmt(f.p)}):`);
    if (f.steps_to_goal) parts.push(`arrival at step ${quantiles(f.steps_to_goal, f.step)},`);
    if (f.hits) parts.push(`crater hits ${quantiles(f.hits)}`);
    if (f.source === "pmf") parts.push("(from the crater-hits pmf: this companion sends no forecast)");
  }
  const e = story.ended;
  if (e) parts.push(`· <b>happened</b>: ${esc(END_TEXT[e.kind] || e.kind)}${e.goal ? ` at ${esc(e.goal)}` : ""}, step ${esc(e.step)}` +
                    `${num(e.hits) !== null ? `, ${e.hits} hits` : ""}`);
  else if (f) parts.push(`· so far: step ${esc(st.telemetry && st.telemetry.step)}, ${esc(st.telemetry && st.telemetry.hits)} hits`);
  return parts.join(" ") + `<br>fans: from each assessment, the chosen goal's predicted crater hits (10-90 %) at its median ` +
         `arrival, dashed the median; black: the hits that happened; green: the end`;
}

// ---- on the map: where each goal change happened, and the leg being driven --------------------
function storyMapMarks(st, Y) {
  const path = st.path || [], goals = (st.mission && st.mission.goals) || [], out = [];
  const at = s => {  // the last path point at or before step s
    let p = null;
    for (const q of path) { if (num(q[0]) !== null && q[0] <= s) p = q; else if (num(q[0]) !== null) break; }
    return p;
  };
  const e = storyOf(st).ended, goal = goals.find(g => g.name === st.goal);
  if (path.length && goal && !e) {
    const [, x, y] = path[path.length - 1];
    out.push(`<line x1="${x}" y1="${Y(y)}" x2="${goal.x}" y2="${Y(goal.y)}" stroke="#1d2430" stroke-width="0.15" ` +
             `stroke-dasharray="0.8 0.6" class="leg"/>`);
  }
  for (const ch of storyOf(st).changes || []) {
    const p = num(ch.step) === null ? null : at(ch.step);
    if (!p) continue;
    const x = p[1], y = Y(p[2]);
    out.push(`<g class="map-change" data-step="${ch.step}"><path d="M${x},${y - 1.1} L${x + 1.1},${y} L${x},${y + 1.1} ` +
             `L${x - 1.1},${y} Z" fill="#1d2430" stroke="#fff" stroke-width="0.2"/><text x="${x + 1.5}" y="${y + 0.5}" ` +
             `class="glbl" style="text-anchor:start;font-size:1.3px">${esc(ch.from)}→${esc(ch.to)} @${ch.step}</text></g>`);
  }
  return out.join("");
}

// ---- the card's pieces app.js places -----------------------------------------------------------
function storyPanels(st) {
  const ax = storyAxis(st);
  return `<div class="panel story"><h3>Confidence per goal over steps <small>(thick: the goal chosen at the time; ` +
         `black ▼: goal change; dashed: assessments, by trigger)</small></h3>${confidenceChart(st, ax)}${timelineSvg(st, ax)}` +
         `<div class="legend">${Object.entries(TRIGGER_COLOURS).map(([k, c]) => `<i style="background:${c}"></i>${k}`).join(" ")}</div></div>` +
         `<div class="panel story"><h3>Rollout forecast of the chosen goal vs what happened</h3>${fanChart(st, ax)}</div>` +
         `<div class="panel story"><h3>${st.trigger === "evidence" ? "Evidence and SI over steps" : "SI over steps"}</h3>${siHistoryChart(st, ax)}</div>`;
}

function endBanner(st) {
  const e = storyOf(st).ended;
  if (!e) return "";
  const cls = e.kind === "delivered" ? "ok" : e.kind === "broken" ? "off" : "warn";
  return `<div class="end-banner ${cls}" data-kind="${esc(e.kind)}">Mission over: ${esc(END_TEXT[e.kind] || e.kind)}` +
         `${e.goal ? ` at ${esc(e.goal)}` : ""}, step ${esc(e.step)}${num(e.hits) !== null ? `, ${e.hits} crater hits` : ""}` +
         `${st.alive === false ? " · the companion has closed its feed" : ""}</div>`;
}

// online / gone; after the end of the mission a closed feed is the expected end, not an alarm
function aliveBadge(st) {
  const e = storyOf(st).ended;
  if (document.body.dataset.mode === "replay") return `<span class="badge done">recorded</span>`;
  if (st.alive === true) return `<span class="badge ok">online</span>`;
  if (st.alive === false) return e ? `<span class="badge done">companion done</span>` : `<span class="badge off">gone</span>`;
  return `<span class="badge">?</span>`;
}
