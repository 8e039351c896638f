// etgoa dashboard: scrubbing a recorded run (etgoa dashboard --replay RUN.mcap; etgoa/dashboard/replay.py).
// app.js calls startReplay(about.replay) when the server says it serves a record: the live stream is
// closed and a step slider asks /api/replay?step=N for every vehicle's state at that step, drawn by
// the same render() as a live page.
"use strict";

const replay = window.etgoaReplay = {step: null, shown: null, asked: 0, info: null};

function replayBar(info) {
  const bar = document.createElement("div");
  bar.id = "replay";
  bar.className = "replay";
  bar.innerHTML = `<b>Replay</b> <span class="file">${esc(info.file)}</span>` +
    `<button data-act="first" title="first step">«</button><button data-act="prev" title="previous step (←)">◀</button>` +
    `<input type="range" min="${info.first_step}" max="${info.last_step}" value="${info.last_step}" step="1">` +
    `<button data-act="next" title="next step (→)">▶</button><button data-act="last" title="last step">»</button>` +
    `<button data-act="play">play</button> <span class="at">step <b data-field="replay-step">-</b> of ${info.last_step}</span>` +
    `${info.complete ? "" : ` <span class="badge warn">record cut short</span>`}`;
  return bar;
}

function showReplayStep(step) {
  const asked = ++replay.asked;
  replay.step = step;
  return fetch(`/api/replay?step=${step}`).then(r => r.json()).then(data => {
    if (asked !== replay.asked) return;  // a later request is on its way: its answer wins
    const names = new Set((data.vehicles || []).map(st => st && st.vehicle));
    for (const card of document.querySelectorAll("#fleet .card")) {
      if (!names.has(card.dataset.vehicle)) { vehicles.delete(card.dataset.vehicle); card.remove(); }
    }
    for (const st of data.vehicles || []) acceptSafely(st);
    replay.shown = data.step;
    document.querySelector("[data-field=replay-step]").textContent = data.step;
    document.querySelector("#replay input").value = data.step;
  }).catch(e => console.error("etgoa: replay step", step, e));
}

function startReplay(info) {
  replay.info = info;
  document.body.dataset.mode = "replay";
  const conn = document.getElementById("conn");
  conn.textContent = "replay"; conn.className = "badge done";
  document.getElementById("about").textContent = `replay of ${info.file}: steps ${info.first_step}-${info.last_step}, ` +
    `${info.messages} feed messages, vehicles ${(info.vehicles || []).join(", ")}`;
  if (document.getElementById("replay")) return;
  const bar = replayBar(info);
  document.querySelector("main").before(bar);
  const slider = bar.querySelector("input");
  const go = s => showReplayStep(Math.max(info.first_step, Math.min(info.last_step, s)));
  let timer = null;
  const stopPlay = () => { if (timer) { clearInterval(timer); timer = null; bar.querySelector("[data-act=play]").textContent = "play"; } };
  slider.addEventListener("input", () => { stopPlay(); go(Number(slider.value)); });
  bar.addEventListener("click", ev => {
    const act = ev.target.dataset && ev.target.dataset.act;
    const now = replay.step === null ? info.last_step : replay.step;
    if (act === "first") { stopPlay(); go(info.first_step); }
    else if (act === "prev") { stopPlay(); go(now - 1); }
    else if (act === "next") { stopPlay(); go(now + 1); }
    else if (act === "last") { stopPlay(); go(info.last_step); }
    else if (act === "play") {
      if (timer) { stopPlay(); return; }
      ev.target.textContent = "pause";
      if (now >= info.last_step) go(info.first_step);
      timer = setInterval(() => {
        if (replay.step >= info.last_step) { stopPlay(); return; }
        go(replay.step + 1);
      }, 250);
    }
  });
  document.addEventListener("keydown", ev => {
    if (ev.target === slider) return;  // the slider steps itself
    if (ev.key === "ArrowLeft") { stopPlay(); go((replay.step === null ? info.last_step : replay.step) - 1); }
    else if (ev.key === "ArrowRight") { stopPlay(); go((replay.step === null ? info.last_step : replay.step) + 1); }
  });
  go(info.last_step);
}
