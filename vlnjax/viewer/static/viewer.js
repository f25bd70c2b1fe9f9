/* vlnjax viewer: plain JavaScript, no build step, no network access beyond this server.
 *
 * Online, every piece of data comes from the server's JSON / PNG routes (/api/...). Offline (an exported replay,
 * `python -m experiments.viewer --export DIR EPISODE`), window.VLNJAX_BUNDLE holds the house, the episode, the
 * replay and every image, and the same code draws it.
 *
 * Conventions (R2R): heading in radians clockwise from +y (0 looks along +y, pi/2 along +x); elevation above the
 * horizon. The map's y axis points up. */
"use strict";

const BUNDLE = window.VLNJAX_BUNDLE || null;
const TAU = 2 * Math.PI;
const STEP = Math.PI / 6;  // 30 degrees: the turn of the keyboard and of R2R's low-level actions
const METRICS = [["TL", "trajectory length", "m"], ["NE", "navigation error", "m"], ["SR", "success (NE < 3 m)", "%"],
  ["OSR", "oracle success", "%"], ["SPL", "success weighted by path length", "%"], ["nDTW", "normalised DTW", "%"],
  ["SDTW", "success-weighted DTW", "%"], ["CLS", "coverage weighted by length score", "%"]];

const S = {
  info: null, dataset: null, split: null, houseFilter: "", episodes: [], episode: null, house: null,
  mode: "walk", walk: null, replay: {source: null, robot: false, data: null, step: 0, timer: null},
  view: {mode: "rgb", size: "small"}, loadSeq: 0,
};

const $ = (id) => document.getElementById(id);
const el = (tag, attrs = {}, text = null) => {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (text !== null) e.textContent = text;
  return e;
};
const svg = (tag, attrs = {}) => {
  const e = document.createElementNS("http://www.w3.org/2000/svg", tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  return e;
};
const wrap = (a) => ((a % TAU) + TAU) % TAU;
const relAngle = (a) => { const r = wrap(a); return r > Math.PI ? r - TAU : r; };
const deg = (r) => r * 180 / Math.PI;

// ------------------------------------------------------------------------------------------ errors and status

function showError(msg) {
  const e = $("error");
  e.textContent = msg;
  e.hidden = false;
}
function clearError() { $("error").hidden = true; $("error").textContent = ""; }
function setStatus(msg) { $("status").textContent = msg || ""; }

// ------------------------------------------------------------------------------------------ data access

class ApiError extends Error {}

async function api(route, params = {}) {
  const q = new URLSearchParams(params).toString();
  let res;
  try {
    res = await fetch(`/api/${route}${q ? "?" + q : ""}`);
  } catch (e) {
    throw new ApiError(`the viewer server did not answer (${e.message}); is it still running?`);
  }
  let body = null;
  try { body = await res.json(); } catch (e) { body = null; }
  if (!res.ok) throw new ApiError((body && body.error) || `${route}: HTTP ${res.status}`);
  return body;
}

function hashBytes(buf) {  // FNV-1a of an image's bytes: lets a test see that the picture changed
  const b = new Uint8Array(buf);
  let h = 0x811c9dc5;
  for (let i = 0; i < b.length; i++) { h ^= b[i]; h = Math.imul(h, 0x01000193) >>> 0; }
  return h.toString(16);
}

async function loadImage(img, route, params, key) {
  if (BUNDLE) {
    const src = BUNDLE.images[key];
    if (src) { img.src = src; img.dataset.key = key; }
    return;
  }
  const q = new URLSearchParams(params).toString();
  const res = await fetch(`/api/${route}?${q}`);
  if (!res.ok) {
    let msg = `${route}: HTTP ${res.status}`;
    try { msg = (await res.json()).error || msg; } catch (e) { /* not JSON */ }
    throw new ApiError(msg);
  }
  const buf = await res.arrayBuffer();
  const url = URL.createObjectURL(new Blob([buf], {type: "image/png"}));
  const old = img.dataset.url;
  img.src = url;
  img.dataset.url = url;
  img.dataset.key = key;
  img.dataset.hash = hashBytes(buf);
  if (old) URL.revokeObjectURL(old);
}

// ------------------------------------------------------------------------------------------ the URL hash

function readHash() {
  const p = new URLSearchParams(location.hash.slice(1));
  return Object.fromEntries(p.entries());
}
function writeHash() {
  if (BUNDLE) return;
  const p = new URLSearchParams();
  if (S.dataset) p.set("dataset", S.dataset);
  if (S.split) p.set("split", S.split);
  if (S.episode) p.set("episode", S.episode.instr_id);
  p.set("mode", S.mode);
  if (S.view.size === "sharp") p.set("size", "sharp");
  if (S.view.mode === "depth") p.set("view", "depth");
  if (S.mode === "replay" && S.replay.source) { p.set("source", S.replay.source); p.set("robot", S.replay.robot ? 1 : 0); }
  history.replaceState(null, "", "#" + p.toString());
}

// ------------------------------------------------------------------------------------------ the current pose

function vp(node) { return S.house.viewpoints[node]; }

function currentPose() {
  /* {node, x, y, heading, elevation, free} of what the views show: the walk's last viewpoint, or the replay step
   * (the robot's true, continuous position: free = true). */
  if (S.mode === "replay" && S.replay.data) {
    const st = S.replay.data.steps[S.replay.step];
    const free = S.replay.data.env === "robot";
    return {node: st.node, x: st.pose[0], y: st.pose[1], heading: st.pose[2], elevation: st.pose[3], free};
  }
  if (!S.walk) return null;
  const node = S.walk.path[S.walk.path.length - 1];
  return {node, x: vp(node).x, y: vp(node).y, heading: S.walk.heading, elevation: S.walk.elevation, free: false};
}

function neighboursOf(node) {
  /* [{slot, node, id, room, heading, distance}] of a viewpoint, from the house's graph (the walk's server answer
   * carries the same for its last viewpoint). */
  const here = vp(node);
  return S.house.neighbours[node].map((j, slot) => {
    const o = vp(j);
    return {slot, node: j, id: o.id, room: o.room_name, heading: wrap(Math.atan2(o.x - here.x, o.y - here.y)),
      distance: Math.hypot(o.x - here.x, o.y - here.y)};
  });
}

function neighbourHeadings(pose) {
  /* neighbours of the viewpoint nearest the pose, with headings from the pose's position (the robot is off-node) */
  return neighboursOf(pose.node).map((n) => {
    const o = vp(n.node);
    return {...n, heading: wrap(Math.atan2(o.x - pose.x, o.y - pose.y)), distance: Math.hypot(o.x - pose.x, o.y - pose.y)};
  });
}

// ------------------------------------------------------------------------------------------ the views

async function drawViews() {
  const pose = currentPose();
  if (!pose) return;
  const seq = ++S.loadSeq;
  $("fpv").dataset.ready = "";
  const base = {dataset: S.dataset, house: S.house.index, elevation: deg(pose.elevation).toFixed(2)};
  const at = pose.free ? {x: pose.x.toFixed(3), y: pose.y.toFixed(3)} : {node: pose.node};
  const key = (kind) => BUNDLE ? `${kind}:${kind === "pano" ? "rgb" : S.view.mode}:${S.replay.step}`
    : `${kind}:${S.view.mode}:${S.view.size}:${pose.node}:${pose.x.toFixed(2)}:${pose.y.toFixed(2)}:` +
      `${deg(pose.heading).toFixed(1)}:${deg(pose.elevation).toFixed(1)}`;
  drawMarks(pose);
  const room = vp(pose.node).room_name || "unknown room";
  $("pose").textContent = `${vp(pose.node).id} · ${room} · heading ${deg(wrap(pose.heading)).toFixed(0)}° · ` +
    `elevation ${deg(pose.elevation).toFixed(0)}°` + (pose.free ? ` · robot at (${pose.x.toFixed(2)}, ${pose.y.toFixed(2)})` : "");
  $("pose").dataset.node = pose.node;
  $("pose").dataset.id = vp(pose.node).id;
  $("pose").dataset.heading = wrap(pose.heading).toFixed(4);
  try {
    await Promise.all([
      loadImage($("fpv"), "view", {...base, ...at, heading: deg(pose.heading).toFixed(2), mode: S.view.mode,
        size: S.view.size}, key("view")),
      loadImage($("pano"), "pano", {...base, ...at, mode: S.view.mode}, key("pano")),
    ]);
    if (seq === S.loadSeq) { $("fpv").dataset.ready = key("view"); }
  } catch (e) {
    showError(e.message);
  }
}

function drawMarks(pose) {
  const marks = $("fpv-marks"), pmarks = $("pano-marks");
  marks.replaceChildren(); pmarks.replaceChildren();
  const hfov = (S.info ? S.info.hfov_deg[S.view.size] : 75) * Math.PI / 180;
  const vfov = Math.PI / 3;
  const clickable = S.mode === "walk";
  let probs = {}, chosen = null;
  if (S.mode === "replay" && S.replay.data) {
    const dec = S.replay.data.steps[S.replay.step].decision;
    if (dec) {
      chosen = dec.target === undefined ? null : dec.target;
      for (const c of dec.candidates || []) if (c.node !== null && c.p !== null) probs[c.node] = c.p;
    }
  }
  for (const n of neighbourHeadings(pose)) {
    const rel = relAngle(n.heading - pose.heading);
    const label = n.node in probs ? `${vp(n.node).id.split("_").pop()} ${fmtP(probs[n.node], S.replay.data)}`
      : vp(n.node).id.split("_").pop();
    if (Math.abs(rel) < hfov / 2 - 0.02) {
      const fx = 0.5 + Math.tan(rel) / (2 * Math.tan(hfov / 2));
      const below = Math.atan2(1.5, Math.max(n.distance, 0.3)) + pose.elevation;
      const fy = Math.min(0.94, Math.max(0.06, 0.5 + Math.tan(below) / (2 * Math.tan(vfov / 2))));
      const b = el("button", {class: "mark" + (clickable ? "" : " passive") + (n.node === chosen ? " chosen" : ""),
        "data-node": n.node, title: `${n.id} · ${n.room || "unknown room"} · ${n.distance.toFixed(1)} m`}, label);
      b.style.left = `${100 * fx}%`; b.style.top = `${100 * fy}%`;
      if (clickable) b.addEventListener("click", () => moveTo(n.node));
      marks.appendChild(b);
    }
    const px = panoX(n.heading);
    const pm = el("div", {class: "pmark" + (clickable ? "" : " passive"), "data-node": n.node, title: `${n.id}`});
    pm.style.left = `${100 * px}%`;
    pm.appendChild(el("span", {}, vp(n.node).id.split("_").pop()));
    if (clickable) pm.addEventListener("click", (ev) => { ev.stopPropagation(); moveTo(n.node); });
    pmarks.appendChild(pm);
  }
  // the current view's extent on the strip
  const tile = 1 / 12, k = Math.round(wrap(pose.heading) / STEP) % 12;
  const box = el("div", {class: "pfov"});
  box.style.left = `${100 * k * tile}%`; box.style.width = `${100 * tile}%`;
  pmarks.appendChild(box);
}

function panoX(heading) {
  /* horizontal position (0..1) of an absolute heading on the strip of 12 tiles centred on 0, 30, ..., 330 deg */
  const phf = (S.info ? S.info.pano_hfov_deg : 75) * Math.PI / 180;
  const k = Math.round(wrap(heading) / STEP) % 12;
  const rel = relAngle(heading - k * STEP);
  return (k + 0.5 + Math.tan(rel) / (2 * Math.tan(phf / 2))) / 12;
}

function fmtP(p, data) {
  const dec = data && data.steps[S.replay.step].decision;
  return dec && dec.kind === "probability" ? `${(100 * p).toFixed(0)}%` : p.toFixed(2);
}

// ------------------------------------------------------------------------------------------ side panels

function drawInstruction(attn = null, parse = null, subgoal = null) {
  const p = $("instruction");
  p.replaceChildren();
  const words = S.episode.words;
  // shade by attention relative to uniform: 1 / n (uniform) is light, 4 / n or more is full
  const n = words.length;
  words.forEach((w, i) => {
    const special = w.w.startsWith("<");
    const s = el("span", {class: "w" + (w.known ? "" : " unk") + (special ? " special" : ""), "data-i": i}, w.w);
    if (attn && i < attn.length) {
      const a = Math.min(1, attn[i] * n / 4);
      s.style.backgroundColor = `rgba(255, 146, 43, ${(0.9 * a).toFixed(3)})`;
      s.title = `attention ${attn[i].toFixed(3)}`;
    }
    if (!w.known) s.title = (s.title ? s.title + " · " : "") + "not in the vocabulary (<unk>)";
    p.appendChild(s);
    p.appendChild(document.createTextNode(" "));
  });
  $("instr-id").textContent = S.episode.instr_id;
  const ol = $("parse");
  ol.replaceChildren();
  ol.hidden = !parse;
  if (parse) {
    parse.forEach((g, i) => {
      const what = [g.action, g.direction !== "none" ? g.direction : null, g.colour, g.object, g.room ? `(${g.room})` : null]
        .filter(Boolean).join(" ");
      const li = el("li", {class: subgoal === null ? "" : i === subgoal ? "current" : i < subgoal ? "done" : ""});
      li.appendChild(el("span", {class: "mono"}, what));
      li.appendChild(el("span", {class: "dim"}, ` — “${g.text}”`));
      ol.appendChild(li);
    });
  }
}

function drawMetrics(m) {
  const t = $("metrics");
  t.replaceChildren();
  for (const [k, what, unit] of METRICS) {
    const tr = el("tr");
    tr.appendChild(el("td", {}, k));
    const v = m ? m[k] : null;
    const shown = v === null || v === undefined ? "–" : unit === "%" ? `${(100 * v).toFixed(1)}%` : `${v.toFixed(2)} m`;
    tr.appendChild(el("td", {class: "v", id: `metric-${k}`, "data-value": v === null || v === undefined ? "" : v}, shown));
    tr.appendChild(el("td", {class: "d"}, what));
    t.appendChild(tr);
  }
}

function drawDecision(step, data) {
  const box = $("decision-box");
  const dec = step.decision;
  box.hidden = !dec;
  if (!dec) { $("decision-action").textContent = ""; return; }
  $("decision-action").textContent = dec.action_name;
  const bars = $("candidates");
  bars.replaceChildren();
  const cands = dec.candidates || [];
  if (cands.length) {
    const vals = cands.map((c) => c.p).filter((p) => p !== null);
    const lo = dec.kind === "probability" ? 0 : Math.min(...vals), hi = dec.kind === "probability" ? 1 : Math.max(...vals);
    bars.appendChild(el("div", {class: "dim small"}, dec.kind === "probability" ? "candidate probabilities" :
      "candidate scores (higher is better)"));
    for (const c of cands) {
      const isChosen = (c.node !== null && c.node === dec.target) || (c.node === null && dec.action_name === "STOP") ||
        (data.action_space === "lowlevel" && c.slot === dec.action);
      const row = el("div", {class: "bar" + (isChosen ? " chosen" : "")});
      const room = c.node !== null ? ` · ${vp(c.node).room_name}` : "";
      row.appendChild(el("span", {class: "mono", title: c.id + room}, c.node !== null ? c.id.split("_").pop() + room : c.id));
      const tr = el("div", {class: "track"}), f = el("div", {class: "fill"});
      const frac = c.p === null ? 0 : hi > lo ? (c.p - lo) / (hi - lo) : 1;
      f.style.width = `${(100 * Math.max(0, Math.min(1, frac))).toFixed(1)}%`;
      tr.appendChild(f); row.appendChild(tr);
      row.appendChild(el("span", {class: "num"}, c.p === null ? "masked" : dec.kind === "probability" ?
        `${(100 * c.p).toFixed(1)}%` : c.p.toFixed(3)));
      bars.appendChild(row);
    }
  }
  const pr = $("progress");
  pr.hidden = dec.progress === undefined;
  if (dec.progress !== undefined) {
    pr.textContent = `progress monitor ${dec.progress.toFixed(3)}` +
      (dec.progress_target !== undefined ? ` (target ${dec.progress_target.toFixed(3)}: 1 - distance to goal / start distance)` : "");
  }
  const rm = $("room");
  rm.hidden = !dec.room;
  if (dec.room) {
    rm.textContent = "room prediction: " + dec.room.map((r) => `${r.name} ${(100 * r.p).toFixed(0)}%`).join(", ") +
      (dec.room_true ? ` · true: ${dec.room_true}` : "");
  }
  const mm = $("memory");
  mm.hidden = !dec.memory;
  if (dec.memory) {
    const m = dec.memory;
    mm.textContent = `memory graph: ${m.visited.length} visited` + (m.frontier ? `, ${m.frontier.length} frontier` : "") +
      (m.target !== undefined && m.target >= 0 ? `, backtracking to ${vp(m.target).id}` : "") +
      (dec.backtrack ? " (this step walks back)" : "");
  }
}

// ------------------------------------------------------------------------------------------ walk it yourself

async function startWalk() {
  S.walk = {path: [S.episode.start], heading: S.episode.heading, elevation: 0, data: null};
  await refreshWalk();
}

async function refreshWalk() {
  try {
    const d = await api("walk", {dataset: S.dataset, split: S.split, episode: S.episode.instr_id,
      path: S.walk.path.join(",")});
    S.walk.data = d;
    clearError();
    drawMetrics(d.metrics);
    $("map-foot").textContent = `walked ${S.walk.path.length - 1} step(s) · at ${d.id} (${d.room || "unknown room"})` +
      ` · ${d.neighbours.length} neighbours`;
  } catch (e) {
    showError(e.message);
  }
  drawAgentLayers();
  drawInstruction();
  await drawViews();
}

async function moveTo(node) {
  const here = S.walk.path[S.walk.path.length - 1];
  S.walk.heading = wrap(Math.atan2(vp(node).x - vp(here).x, vp(node).y - vp(here).y));
  S.walk.path.push(node);
  await refreshWalk();
}

function forward() {
  /* R2R's low-level FORWARD: the neighbour nearest the view centre within the field of view */
  const pose = currentPose();
  const hfov = S.info.hfov_deg[S.view.size] * Math.PI / 180;
  let best = null, bd = Infinity;
  for (const n of neighbourHeadings(pose)) {
    const d = Math.abs(relAngle(n.heading - pose.heading));
    if (d <= hfov / 2 && d < bd) { best = n; bd = d; }
  }
  if (best) moveTo(best.node);
}

// ------------------------------------------------------------------------------------------ replay

async function loadReplay() {
  stopPlaying();
  S.replay.data = null;
  if (!S.replay.source) { showError("no replay source: start the viewer with --results FILE or --checkpoint DIR, " +
    "or pick tier 1 / tier 3 / the oracle"); return; }
  setStatus("running… (the first run of an agent compiles it: seconds, a minute on the robot)");
  try {
    const d = BUNDLE ? BUNDLE.replay : await api("replay", {dataset: S.dataset, split: S.split,
      episode: S.episode.instr_id, source: S.replay.source, robot: S.replay.robot ? 1 : 0});
    S.replay.data = d;
    S.replay.step = 0;
    clearError();
  } catch (e) {
    setStatus("");
    showError(e.message);
    return;
  }
  setStatus("");
  const d = S.replay.data;
  $("slider").max = d.steps.length - 1;
  $("agent-label").textContent = d.label + (d.collisions !== null && d.collisions !== undefined ?
    ` · ${d.collisions} collision(s)` : "");
  $("notes").textContent = (d.outputs.length ? `Per-step outputs of this agent: ${d.outputs.join(", ")}. ` : "") + d.notes;
  await showStep(0);
}

async function showStep(i) {
  const d = S.replay.data;
  if (!d) return;
  S.replay.step = Math.max(0, Math.min(d.steps.length - 1, i));
  const st = d.steps[S.replay.step];
  $("slider").value = S.replay.step;
  $("step-index").textContent = `${S.replay.step} / ${d.steps.length - 1}`;
  $("step-index").dataset.step = S.replay.step;
  drawMetrics(st.metrics);
  const dec = st.decision;
  drawInstruction(dec && dec.text_attn ? dec.text_attn : null, d.parse, dec && dec.subgoal !== undefined ? dec.subgoal : null);
  drawDecision(st, d);
  drawAgentLayers();
  $("map-foot").textContent = `step ${S.replay.step}: ${st.id} (${st.room || "unknown room"})` +
    (st.collided ? " · collided" : "") + (dec ? ` · next: ${dec.action_name}` :
    S.replay.step === d.steps.length - 1 ? " · end of the episode" : "");
  await drawViews();
}

function stopPlaying() {
  if (S.replay.timer) { clearInterval(S.replay.timer); S.replay.timer = null; }
  $("play").textContent = "play";
}

function togglePlay() {
  if (S.replay.timer) { stopPlaying(); return; }
  const d = S.replay.data;
  if (!d) return;
  if (S.replay.step >= d.steps.length - 1) showStep(0);
  $("play").textContent = "pause";
  S.replay.timer = setInterval(() => {
    if (S.replay.step >= S.replay.data.steps.length - 1) { stopPlaying(); return; }
    showStep(S.replay.step + 1);
  }, 900);
}

// ------------------------------------------------------------------------------------------ pickers

function fillSelect(sel, items, value) {
  sel.replaceChildren();
  for (const [v, label] of items) {
    const o = el("option", {value: v}, label);
    if (String(v) === String(value)) o.selected = true;
    sel.appendChild(o);
  }
}

async function selectDataset(name, want = {}) {
  S.dataset = name;
  setStatus("");
  $("pick-dataset").value = name;
  let info;
  $("map-foot").textContent = `loading dataset ${name}… (its first use builds and caches it)`;
  try {
    info = await api("dataset", {dataset: name});
  } catch (e) { showError(e.message); return; }
  fillSelect($("pick-split"), info.splits.map((s) => [s.name, `${s.name} (${s.episodes})`]), want.split || "val_seen");
  S.datasetInfo = info;
  const split = info.splits.some((s) => s.name === want.split) ? want.split :
    (info.splits.some((s) => s.name === "val_seen") ? "val_seen" : info.splits[0].name);
  fillSources();
  await selectSplit(split, want);
}

async function selectSplit(split, want = {}) {
  S.split = split;
  $("pick-split").value = split;
  let eps;
  try {
    eps = await api("episodes", {dataset: S.dataset, split});
  } catch (e) { showError(e.message); return; }
  S.episodes = eps.episodes;
  const houses = [...new Set(S.episodes.map((e) => e.house))].sort((a, b) => a - b);
  fillSelect($("pick-house"), [["", "all"], ...houses.map((h) => [h, S.datasetInfo.houses[h].scan])], S.houseFilter);
  fillEpisodes();
  const id = want.episode || (S.episodes[0] && S.episodes[0].instr_id);
  await selectEpisode(id, want);
}

function fillEpisodes() {
  const f = S.houseFilter;
  const items = S.episodes.filter((e) => f === "" || String(e.house) === String(f))
    .map((e) => [e.instr_id, `${e.instr_id}${e.results ? " ●" : ""} · ${e.text}`]);
  fillSelect($("pick-episode"), items, S.episode ? S.episode.instr_id : "");
}

async function selectEpisode(id, want = {}) {
  stopPlaying();
  let ep;
  try {
    ep = await api("episode", {dataset: S.dataset, split: S.split, episode: id});
  } catch (e) {
    showError(e.message);
    return;
  }
  clearError();
  S.episode = ep;
  $("pick-episode").value = ep.instr_id;
  if (!S.house || S.house.index !== ep.house || S.houseDataset !== S.dataset) {
    try {
      S.house = await api("house", {dataset: S.dataset, house: ep.house});
      S.houseDataset = S.dataset;
    } catch (e) { showError(e.message); return; }
    drawMapBase();
  }
  drawEpisodeLayers();
  if (want.mode) S.mode = want.mode;
  if (want.source) S.replay.source = want.source;
  if (want.robot !== undefined) S.replay.robot = want.robot === "1";
  await applyMode();
}

function fillSources() {
  const srcs = (S.info.sources || []).filter((s) => s.dataset === null || s.dataset === S.dataset);
  const sel = $("pick-source");
  const labels = {results: "results file", checkpoint: "checkpoint (live rollout)", tier1: "tier 1 (modular)",
    tier3: "tier 3 (zero-shot)", oracle: "shortest-path oracle"};
  fillSelect(sel, srcs.map((s) => [s.key, labels[s.key] || s.key]), S.replay.source);
  if (!srcs.some((s) => s.key === S.replay.source)) S.replay.source = srcs.length ? srcs[0].key : null;
  sel.value = S.replay.source || "";
  syncRobot();
}

function syncRobot() {
  const src = (S.info.sources || []).find((s) => s.key === S.replay.source);
  const box = $("pick-robot");
  box.disabled = !src || !src.robot || src.robot_only;
  if (src && src.robot_only) S.replay.robot = true;
  if (!src || !src.robot) S.replay.robot = false;
  box.checked = S.replay.robot;
}

async function applyMode() {
  $("mode-walk").classList.toggle("on", S.mode === "walk");
  $("mode-replay").classList.toggle("on", S.mode === "replay");
  $("replay-box").hidden = S.mode !== "replay";
  $("keys").hidden = S.mode !== "walk";
  $("decision-box").hidden = true;
  $("notes").textContent = "";
  writeHash();
  if (S.mode === "walk") {
    stopPlaying();
    $("agent-label").textContent = "";
    await startWalk();
  } else {
    syncRobot();
    await loadReplay();
  }
  writeHash();
}

// ------------------------------------------------------------------------------------------ events

function bind() {
  for (const id of ["pick-dataset", "pick-split", "pick-house", "pick-episode", "pick-source"]) {
    $(id).addEventListener("change", (e) => e.target.blur());  // the arrow keys turn the agent again
  }
  $("pick-dataset").addEventListener("change", (e) => selectDataset(e.target.value));
  $("pick-split").addEventListener("change", (e) => selectSplit(e.target.value));
  $("pick-house").addEventListener("change", (e) => {
    S.houseFilter = e.target.value;
    fillEpisodes();
    const first = $("pick-episode").value;
    if (first) selectEpisode(first);
  });
  $("pick-episode").addEventListener("change", (e) => selectEpisode(e.target.value));
  $("mode-walk").addEventListener("click", () => { S.mode = "walk"; applyMode(); });
  $("mode-replay").addEventListener("click", () => { S.mode = "replay"; applyMode(); });
  $("pick-source").addEventListener("change", (e) => { S.replay.source = e.target.value; syncRobot(); writeHash(); loadReplay(); });
  $("pick-robot").addEventListener("change", (e) => { S.replay.robot = e.target.checked; writeHash(); loadReplay(); });
  $("view-rgb").addEventListener("click", () => setViewMode("rgb"));
  $("view-depth").addEventListener("click", () => setViewMode("depth"));
  $("view-sharp").addEventListener("click", () => {
    S.view.size = S.view.size === "sharp" ? "small" : "sharp";
    $("view-sharp").classList.toggle("on", S.view.size === "sharp");
    writeHash();
    drawAgentLayers();
    drawViews();
  });
  $("step-first").addEventListener("click", () => { stopPlaying(); showStep(0); });
  $("step-prev").addEventListener("click", () => { stopPlaying(); showStep(S.replay.step - 1); });
  $("step-next").addEventListener("click", () => { stopPlaying(); showStep(S.replay.step + 1); });
  $("step-last").addEventListener("click", () => { stopPlaying(); showStep(S.replay.data ? S.replay.data.steps.length - 1 : 0); });
  $("play").addEventListener("click", togglePlay);
  $("slider").addEventListener("input", (e) => { stopPlaying(); showStep(Number(e.target.value)); });
  $("pano").addEventListener("click", (ev) => {
    if (S.mode !== "walk") return;
    const r = $("pano").getBoundingClientRect();
    const k = Math.floor(12 * (ev.clientX - r.left) / r.width);
    S.walk.heading = wrap(k * STEP);
    drawAgentLayers(); drawViews();
  });
  document.addEventListener("keydown", (ev) => {
    if (ev.target && ["SELECT", "INPUT"].includes(ev.target.tagName) && ev.target.type !== "range") return;
    if (S.mode === "walk" && S.walk) {
      const k = ev.key;
      if (k === "ArrowLeft" || k === "ArrowRight") {
        S.walk.heading = wrap(S.walk.heading + (k === "ArrowLeft" ? -STEP : STEP));
      } else if (k === "ArrowUp" || k === "ArrowDown") {
        S.walk.elevation = Math.max(-STEP, Math.min(STEP, S.walk.elevation + (k === "ArrowUp" ? STEP : -STEP)));
      } else if (k === "w" || k === "W") { forward(); ev.preventDefault(); return; }
      else if (k === "Backspace") {
        if (S.walk.path.length > 1) { S.walk.path.pop(); refreshWalk(); }
        ev.preventDefault(); return;
      } else if (k === "r" || k === "R") { startWalk(); return; }
      else return;
      ev.preventDefault();
      drawAgentLayers(); drawViews();
    } else if (S.mode === "replay") {
      if (ev.key === "ArrowLeft") { stopPlaying(); showStep(S.replay.step - 1); ev.preventDefault(); }
      else if (ev.key === "ArrowRight") { stopPlaying(); showStep(S.replay.step + 1); ev.preventDefault(); }
      else if (ev.key === " ") { togglePlay(); ev.preventDefault(); }
    }
  });
}

function setViewMode(m) {
  S.view.mode = m;
  $("view-rgb").classList.toggle("on", m === "rgb");
  $("view-depth").classList.toggle("on", m === "depth");
  writeHash();
  drawViews();
}

async function main() {
  bind();
  if (BUNDLE) {
    document.body.classList.add("offline");
    S.info = BUNDLE.info;
    S.dataset = BUNDLE.info.default.dataset;
    S.house = BUNDLE.house;
    S.episode = BUNDLE.episode;
    S.mode = "replay";
    S.view.size = "sharp";
    $("view-sharp").classList.add("on");
    $("view-sharp").hidden = true;
    $("replay-box").hidden = false;
    drawMapBase();
    drawEpisodeLayers();
    S.replay.source = BUNDLE.replay.source;
    await loadReplay();
    document.body.dataset.ready = "1";
    return;
  }
  try {
    S.info = await api("info");
  } catch (e) { showError(e.message); return; }
  const want = {...S.info.default, ...readHash()};
  if (want.size === "sharp") { S.view.size = "sharp"; $("view-sharp").classList.add("on"); }
  if (want.view === "depth") setViewMode("depth");
  fillSelect($("pick-dataset"), S.info.datasets.map((d) => [d.name, d.name]), want.dataset);
  S.replay.source = want.source || null;
  try {
    if (!S.info.datasets.some((d) => d.name === want.dataset)) {
      showError(`unknown dataset ${JSON.stringify(want.dataset)}; this server offers ` +
        S.info.datasets.map((d) => d.name).join(", "));
      return;
    }
    await selectDataset(want.dataset, want);
  } finally {
    document.body.dataset.ready = "1";
  }
}

main();
