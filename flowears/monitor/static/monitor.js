// The flowears monitor page: tracks and potential sources over time (uPlot), the sphere, the source list
// with listening, live tuning, and the replay of a finished run.  Frames arrive as
// [frame, t, tracks [[id, x, y, z, activity]...], potentials [[x, y, z, energy, probability]...]].
"use strict";

const TOKEN = new URLSearchParams(location.search).get("token") || "";
const HEADERS = { "X-Flowears-Token": TOKEN };
const PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf",
  "#bcbd22", "#7f7f7f"];
const DEG = 180 / Math.PI;
const SHORT = { separated: "sep", postfiltered: "post" };   // the standard graph's audio sinks

const $ = (id) => document.getElementById(id);
const colorOf = (id) => PALETTE[((id % PALETTE.length) + PALETTE.length) % PALETTE.length];
const azimuthOf = (v) => Math.atan2(v[1], v[0]) * DEG;
const elevationOf = (v) => Math.asin(Math.max(-1, Math.min(1, v[2]))) * DEG;

const state = {
  info: null, frames: [], now: 0, hidden: new Set(), sources: new Map(), energyMax: 1e-9,
  threshold: 0, shade: "energy", window: 10, live: true, ended: false, listening: null,
};
// what the page drew last, for the tests (and for anyone curious in the console)
window.flowears = { state, drawn: { azimuth: [], elevation: [] }, audio: { chunks: 0, samples: 0, sumsq: 0, rate: 0 } };

async function api(path, options = {}) {
  const response = await fetch(path, { ...options, headers: { ...HEADERS, ...(options.headers || {}) } });
  const text = await response.text();
  let body;
  try { body = JSON.parse(text); } catch (e) { body = { text }; }
  return { ok: response.ok, status: response.status, body };
}

// ------------------------------------------------------------------ frames and sources
// The WebSocket's binary messages (flowears/monitor/wire.py): kind 1, an update: a JSON header, then the
// frames' tracks (count, S, 5) and potentials (count, Q, 5) as float32; kind 2, a WAV chunk of audio.
function readUpdate(buffer) {
  const view = new DataView(buffer);
  const n = view.getUint32(1, true);
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, 5, n)));
  const f = header.frames, at = (5 + n + 3) & ~3;
  const tracks = new Float32Array(buffer, at, f.count * f.S * 5);
  const pots = new Float32Array(buffer, at + 4 * f.count * f.S * 5, f.count * f.Q * 5);
  const round = (v, d) => Math.round(v * d) / d;
  const frames = [];
  for (let i = 0; i < f.count; i++) {
    const tr = [], po = [];
    for (let s = 0; s < f.S; s++) {
      const o = (i * f.S + s) * 5;
      if (tracks[o] >= 0) tr.push([Math.round(tracks[o]), tracks[o + 1], tracks[o + 2], tracks[o + 3], tracks[o + 4]]);
    }
    for (let q = 0; q < f.Q; q++) {
      const o = (i * f.Q + q) * 5;
      po.push([pots[o], pots[o + 1], pots[o + 2], pots[o + 3], pots[o + 4]]);
    }
    const frame = f.first + i;
    frames.push([frame, round(f.t0 + frame * f.dt, 1e4), tr, po]);
  }
  header.frames = frames;
  return header;
}

function addFrames(frames) {
  for (const fr of frames) {
    state.frames.push(fr);
    for (const p of fr[3]) if (p[3] > state.energyMax) state.energyMax = p[3];
    for (const tr of fr[2]) {
      const s = state.sources.get(tr[0]);
      if (!s) state.sources.set(tr[0], { id: tr[0], since: fr[1], last: fr[1], xyz: tr.slice(1, 4) });
      else { s.last = fr[1]; s.xyz = tr.slice(1, 4); }
    }
    state.now = fr[1];
  }
  if (state.live && state.frames.length) {   // keep what the window shows at most, and a minute
    const keep = Math.max(60, state.window) + 1;
    const first = state.frames.findIndex((f) => f[1] >= state.now - keep);
    if (first > 0) state.frames.splice(0, first);
  }
}

function framesBetween(t0, t1) {
  const out = [];
  for (const fr of state.frames) if (fr[1] >= t0 && fr[1] <= t1) out.push(fr);
  return out;
}

function frameAt(t) {
  let best = null;
  for (const fr of state.frames) { if (fr[1] <= t + 1e-9) best = fr; else break; }
  return best;
}

function shadeOf(p) {
  return state.shade === "probability" ? p[4] : Math.min(1, p[3] / state.energyMax);
}

function thresholdEnergy() { return state.threshold * state.energyMax; }

// ------------------------------------------------------------------ the time plots
function drawLayer(u, which) {
  const ctx = u.ctx, t1 = state.now, t0 = t1 - state.window;
  const value = which === "azimuth" ? azimuthOf : elevationOf;
  const { left, top, width, height } = u.bbox;
  ctx.save();
  ctx.beginPath(); ctx.rect(left, top, width, height); ctx.clip();
  const frames = framesBetween(t0, t1), floor = thresholdEnergy();
  const dot = Math.max(2, Math.round(2 * devicePixelRatio));
  for (const fr of frames) {
    const x = u.valToPos(fr[1], "x", true);
    for (const p of fr[3]) {
      if (p[3] < floor) continue;
      ctx.fillStyle = `rgba(30, 30, 30, ${0.08 + 0.8 * shadeOf(p)})`;
      ctx.fillRect(x - dot / 2, u.valToPos(value(p), "y", true) - dot / 2, dot, dot);
    }
  }
  const lines = new Map();   // id -> [[x, y] | null (a break)]
  let previous = new Map();
  for (const fr of frames) {
    const here = new Map();
    for (const tr of fr[2]) {
      if (state.hidden.has(tr[0])) continue;
      const v = value(tr.slice(1, 4));
      const pts = lines.get(tr[0]) || [];
      const before = previous.get(tr[0]);
      if (before === undefined || Math.abs(v - before) > 180) pts.push(null);   // a gap or the wrap at +-180
      pts.push([u.valToPos(fr[1], "x", true), u.valToPos(v, "y", true)]);
      lines.set(tr[0], pts);
      here.set(tr[0], v);
    }
    previous = here;
  }
  ctx.lineWidth = 2.5 * devicePixelRatio;
  ctx.lineJoin = "round";
  for (const [id, pts] of lines) {
    ctx.strokeStyle = colorOf(id);
    ctx.beginPath();
    let pen = false;
    for (const p of pts) {
      if (p === null) { pen = false; continue; }
      if (pen) ctx.lineTo(p[0], p[1]); else { ctx.moveTo(p[0], p[1]); pen = true; }
    }
    ctx.stroke();
  }
  ctx.restore();
  window.flowears.drawn[which] = [...lines.keys()];
}

function makePlot(el, which, range) {
  return new uPlot({
    width: Math.max(320, el.clientWidth - 2), height: 240,
    scales: { x: { time: false }, y: { auto: false, range } },
    axes: [{ label: "time (s)" }, { label: `${which} (deg)`, values: (u, ticks) => ticks.map((v) => v.toFixed(0)) }],
    series: [{}, { label: which, stroke: "transparent", points: { show: false } }],
    legend: { show: false },
    cursor: { show: false },
    hooks: { draw: [(u) => drawLayer(u, which)] },
  }, [[0, 1], [null, null]], el);
}

let plots = [];
let sphere = null;
let drawPending = false;

function redraw() {
  if (drawPending) return;
  drawPending = true;
  requestAnimationFrame(() => {
    drawPending = false;
    const t1 = Math.max(state.now, state.window * 0.02), t0 = t1 - state.window;
    for (const u of plots) u.setData([[t0, t1], [null, null]]);
    const fr = frameAt(state.now);
    const tracks = fr ? fr[2].filter((t) => !state.hidden.has(t[0])).map((t) => ({ id: t[0], xyz: t.slice(1, 4), color: colorOf(t[0]) })) : [];
    const floor = thresholdEnergy();
    const pots = fr ? fr[3].filter((p) => p[3] >= floor).map((p) => ({ xyz: p.slice(0, 3), shade: shadeOf(p) })) : [];
    sphere.draw(tracks, pots);
    renderSources(fr);
  });
}

// ------------------------------------------------------------------ the source list
function renderSources(fr) {
  const body = $("sources").tBodies[0];
  const current = new Set(fr ? fr[2].map((t) => t[0]) : []);
  const rows = [...state.sources.values()].filter((s) => current.has(s.id) || s.last >= state.now - state.window)
    .filter((s) => s.since <= state.now + 1e-9).sort((a, b) => a.id - b.id);
  const seen = new Set();
  for (const s of rows) {
    seen.add(String(s.id));
    let tr = body.querySelector(`tr[data-id="${s.id}"]`);
    if (!tr) {
      tr = document.createElement("tr");
      tr.dataset.id = s.id;
      tr.innerHTML = `<td><span class="swatch" style="background:${colorOf(s.id)}"></span></td><td>${s.id}</td>` +
        `<td class="az"></td><td class="el"></td><td class="since"></td>` +
        `<td><input type="checkbox" class="show" checked aria-label="show source ${s.id}"></td><td class="listen"></td>`;
      tr.querySelector(".show").addEventListener("change", (e) => {
        if (e.target.checked) state.hidden.delete(s.id); else state.hidden.add(s.id);
        tr.classList.toggle("hidden", !e.target.checked);
        redraw();
      });
      const cell = tr.querySelector(".listen");
      for (const stream of state.info.audio) {
        const b = document.createElement("button");
        b.type = "button"; b.className = "listen-button"; b.dataset.stream = stream;
        b.textContent = SHORT[stream] || stream.slice(0, 5); b.title = `listen to source ${s.id}, ${stream}`;
        b.addEventListener("click", () => toggleListen(s.id, stream));
        cell.appendChild(b);
      }
      // keep the rows in id order
      const after = [...body.rows].find((r) => Number(r.dataset.id) > s.id);
      body.insertBefore(tr, after || null);
    }
    const xyz = current.has(s.id) ? fr[2].find((t) => t[0] === s.id).slice(1, 4) : s.xyz;
    tr.querySelector(".az").textContent = azimuthOf(xyz).toFixed(1) + "\u00b0";
    tr.querySelector(".el").textContent = elevationOf(xyz).toFixed(1) + "\u00b0";
    tr.querySelector(".since").textContent = s.since.toFixed(2) + " s";
    tr.classList.toggle("gone", !current.has(s.id));
    for (const b of tr.querySelectorAll(".listen-button")) {
      b.classList.toggle("on", !!state.listening && state.listening.id === s.id && state.listening.stream === b.dataset.stream);
    }
  }
  for (const tr of [...body.rows]) if (!seen.has(tr.dataset.id)) tr.remove();
}

// ------------------------------------------------------------------ listening
let audioContext = null, playAt = 0, replayAudio = null;

function toggleListen(id, stream) {
  const same = state.listening && state.listening.id === id && state.listening.stream === stream;
  state.listening = same ? null : { id, stream };
  $("listening").textContent = state.listening ? `listening to source ${id} (${stream})` : "";
  if (state.live) {
    if (!audioContext) audioContext = new AudioContext({ sampleRate: state.info.sample_rate || 48000 });
    audioContext.resume();
    playAt = 0;
    socket && socket.send(JSON.stringify({ type: "listen", stream: state.listening ? stream : null, source: state.listening ? id : null }));
  } else {
    if (replayAudio) { replayAudio.pause(); replayAudio = null; }
    if (state.listening) {
      replayAudio = new Audio(`files/${encodeURIComponent(stream)}/source_${id}.wav?token=${encodeURIComponent(TOKEN)}`);
      replayAudio.currentTime = state.now;
      replayAudio.play().catch(() => {});
    }
  }
  redraw();
}

async function playChunk(buffer) {
  if (!audioContext || !state.listening) return;
  const audio = await audioContext.decodeAudioData(buffer);   // each chunk is a whole WAV file
  const data = audio.getChannelData(0);
  const stats = window.flowears.audio;
  stats.chunks += 1; stats.samples += data.length; stats.rate = audio.sampleRate;
  for (let i = 0; i < data.length; i++) stats.sumsq += data[i] * data[i];
  const node = audioContext.createBufferSource();
  node.buffer = audio;
  node.connect(audioContext.destination);
  // a little ahead of now, then back to back: the chunks join without gaps
  playAt = Math.max(playAt, audioContext.currentTime + 0.15);
  node.start(playAt);
  playAt += audio.duration;
}

// ------------------------------------------------------------------ the run's state
function fmt(v, digits, unit = "") { return v === null || v === undefined ? "-" : Number(v).toFixed(digits) + unit; }

function renderStatus(st) {
  if (!st) return;
  const parts = [];
  if (state.info.input) parts.push(`input <b>${state.info.input.split("/").pop()}</b>`);
  if (state.live) {
    parts.push(`elapsed <b>${fmt(st.elapsed, 1, " s")}</b>`, `audio <b>${fmt(st.audio_seconds, 1, " s")}</b>`,
      `RTF <b>${fmt(st.real_time_factor, 3)}</b>`, `CPU <b>${fmt(st.cpu === undefined ? null : st.cpu * 100, 0, " %")}</b>`,
      `latency <b>${fmt(st.latency_ms, 1, " ms")}</b>`);
    if (st.overflows !== undefined) parts.push(`overflows <b>${st.overflows}</b>`, `underflows <b>${st.underflows}</b>`);
    if (st.paced) parts.push("paced");
    if (st.behind) parts.push(`<span class="behind">${st.behind}</span>`);
  } else {
    parts.push(`run ${state.info.status}`, `audio <b>${fmt(state.info.duration, 1, " s")}</b>`,
      `RTF <b>${fmt(state.info.real_time_factor, 3)}</b>`);
  }
  $("status").innerHTML = parts.join(" \u00b7 ");
  const mode = $("mode");
  if (state.live) {
    mode.textContent = st.status || "running";
    mode.classList.toggle("ended", st.status !== "running" && st.status !== "starting");
  }
}

// ------------------------------------------------------------------ tuning
function parseValue(text, kind) {
  const t = text.trim();
  if (kind.startsWith("list")) { try { return JSON.parse(t); } catch (e) { return t; } }
  if (kind === "float" || kind === "int") { const v = Number(t); return t !== "" && Number.isFinite(v) ? v : t; }
  if (kind === "bool") return t === "true" ? true : t === "false" ? false : t;
  return t;
}

function message(text, ok) {
  const el = $("param-message");
  el.textContent = text;
  el.className = "message " + (ok ? "ok" : "bad");
}

function renderParams() {
  const box = $("params");
  box.innerHTML = "";
  if (!state.live) {
    box.innerHTML = `<p class="note">A finished run: its tuning log is below. Run it again with
      <code>--overlay</code> (save one here) to start from those values.</p>`;
    $("load").disabled = true;
    return;
  }
  let block = null, group = null;
  for (const p of state.info.tunables) {
    if (p.block !== block) {   // one box per block, kept whole in one column
      block = p.block;
      group = document.createElement("div");
      group.className = "block";
      group.innerHTML = `<div class="blockname">${p.block} (${p.type})</div>`;
      box.appendChild(group);
    }
    const row = document.createElement("div");
    row.className = "param";
    row.title = `${p.doc}${p.bounds ? "\n" + p.bounds : ""}${p.unit ? "\nunit: " + p.unit : ""}\ndefault ${JSON.stringify(p.default)}`;
    row.innerHTML = `<span class="name">${p.param} <small>${p.bounds || ""}</small></span>` +
      `<input data-block="${p.block}" data-param="${p.param}" value='${JSON.stringify(p.value)}' aria-label="${p.block}.${p.param}">` +
      `<span class="unit">${p.unit || ""}</span>`;
    const input = row.querySelector("input");
    input.addEventListener("change", () => tune(p, input));
    group.appendChild(row);
  }
}

async function tune(p, input) {
  const value = parseValue(input.value, p.kind);
  const got = await api("api/tune", { method: "POST", headers: { "Content-Type": "application/json" },
    body: JSON.stringify({ block: p.block, param: p.param, value }) });
  input.classList.toggle("bad", !got.ok);
  if (got.ok) message(`${p.block}.${p.param} = ${JSON.stringify(got.body.values[p.param])}: ${got.body.note}`, true);
  else message(got.body.error || got.body.text, false);
}

function logTuning(entries) {
  const list = $("tuning-log");
  for (const e of entries) {
    const li = document.createElement("li");
    li.textContent = `frame ${e.frame} (${Number(e.t).toFixed(2)} s): ${e.block}.${e.param} ${JSON.stringify(e.previous)} \u2192 ${JSON.stringify(e.value)}`;
    list.appendChild(li);
    const input = document.querySelector(`#params input[data-block="${e.block}"][data-param="${e.param}"]`);
    if (input && document.activeElement !== input) input.value = JSON.stringify(e.value);
  }
}

async function saveOverlay() {
  const response = await fetch("api/overlay", { headers: HEADERS });
  const blob = new Blob([await response.text()], { type: "application/x-yaml" });
  const a = document.createElement("a");
  a.href = URL.createObjectURL(blob); a.download = "tuned.yaml";
  document.body.appendChild(a); a.click(); a.remove();
}

async function loadOverlay(file) {
  const got = await api("api/overlay", { method: "POST", body: await file.text() });
  if (got.ok) message(`overlay ${file.name}: ${Object.keys(got.body.applied).length} values, applied at the next frame boundary`, true);
  else message(got.body.error || got.body.text, false);
}

// ------------------------------------------------------------------ live and replay
let socket = null;

function connect() {
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  socket = new WebSocket(`${scheme}://${location.host}/ws?token=${encodeURIComponent(TOKEN)}`);
  socket.binaryType = "arraybuffer";
  socket.onmessage = (event) => {
    if (typeof event.data === "string") {   // an error about a request of ours
      const msg = JSON.parse(event.data);
      if (msg.error) message(msg.error, false);
      return;
    }
    if (new Uint8Array(event.data, 0, 1)[0] === 2) { playChunk(event.data.slice(1)); return; }
    const msg = readUpdate(event.data);
    addFrames(msg.frames);
    if (window.flowears.firstTrack === undefined && msg.state && msg.frames.some((f) => f[2].length)) {
      window.flowears.firstTrack = msg.state.elapsed;   // the run's time when the page first had a track
    }
    renderStatus(msg.state);
    logTuning(msg.tuning || []);
    for (const r of msg.refused || []) message(`refused at frame ${r.frame}: ${r.error}`, false);
    state.ended = msg.state && msg.state.status && !["running", "starting"].includes(msg.state.status);
    redraw();
  };
  socket.onclose = () => {
    const mode = $("mode");
    mode.classList.add("ended");
    if (!state.ended) mode.textContent = "disconnected";
  };
}

async function startReplay() {
  const got = await api("api/replay");
  addFrames(got.body.frames);
  const last = state.frames.length ? state.frames[state.frames.length - 1][1] : 0;
  const slider = $("slider");
  $("replay").hidden = false;
  slider.max = last.toFixed(3);
  slider.step = (1 / (state.info.frame_rate || 100)).toFixed(4);
  const seek = (t) => {
    state.now = Math.max(0, Math.min(last, t));
    slider.value = state.now; $("slider-time").textContent = state.now.toFixed(2) + " s";
    redraw();
  };
  slider.addEventListener("input", () => { seek(Number(slider.value)); if (replayAudio) replayAudio.currentTime = state.now; });
  let playing = null;
  $("play").addEventListener("click", () => {
    if (playing) { cancelAnimationFrame(playing); playing = null; $("play").textContent = "play"; return; }
    if (state.now >= last) seek(0);
    $("play").textContent = "pause";
    let before = performance.now();
    const step = (now) => {
      seek(state.now + (now - before) / 1000); before = now;
      playing = state.now < last ? requestAnimationFrame(step) : null;
      if (!playing) $("play").textContent = "play";
    };
    playing = requestAnimationFrame(step);
  });
  logTuning(state.info.tuning || []);
  seek(last);
  renderStatus({});
}

async function main() {
  const got = await api("api/info");
  if (!got.ok) { $("status").textContent = got.body.text || `error ${got.status}`; return; }
  state.info = got.body;
  state.live = state.info.mode === "live";
  $("mode").textContent = state.live ? "live" : "replay";
  $("graph").textContent = state.info.graph;
  document.title = `flowears monitor \u2014 ${state.info.graph}`;
  plots = [makePlot($("azimuth"), "azimuth", [-180, 180]), makePlot($("elevation"), "elevation", [-90, 90])];
  sphere = window.flowears.sphere = new Sphere($("sphere"));
  sphere.onturn = redraw;
  if (state.info.array) sphere.setArray(state.info.array.positions);
  $("threshold").addEventListener("input", (e) => {
    state.threshold = Number(e.target.value);
    $("threshold-value").textContent = thresholdEnergy().toPrecision(2);
    redraw();
  });
  $("shade").addEventListener("change", (e) => { state.shade = e.target.value; redraw(); });
  $("window").addEventListener("change", (e) => { state.window = Number(e.target.value); redraw(); });
  $("save").addEventListener("click", saveOverlay);
  $("load").addEventListener("change", (e) => { if (e.target.files[0]) loadOverlay(e.target.files[0]); });
  window.addEventListener("resize", () => { for (const u of plots) u.setSize({ width: Math.max(320, u.root.parentNode.clientWidth - 2), height: 240 }); });
  renderParams();
  if (state.live) connect(); else await startReplay();
  redraw();
}

main();
