/* vlnjax viewer: the top-down map (SVG). Loaded before viewer.js, whose state (S) and helpers ($, svg, vp,
 * currentPose, moveTo) these functions use when called. Coordinates: metres, y up; mx / my map them to the SVG. */
"use strict";

const MAP = {scale: 1, pad: 18, x0: 0, y1: 0};
const mx = (x) => MAP.pad + (x - MAP.x0) * MAP.scale;
const my = (y) => MAP.pad + (MAP.y1 - y) * MAP.scale;

function drawMapBase() {
  const m = $("map");
  m.replaceChildren();
  const [x0, y0, x1, y1] = S.house.bounds;
  const width = 760;
  MAP.scale = (width - 2 * MAP.pad) / Math.max(x1 - x0, 1);
  MAP.x0 = x0; MAP.y1 = y1;
  const height = Math.round((y1 - y0) * MAP.scale + 2 * MAP.pad);
  m.setAttribute("viewBox", `0 0 ${width} ${height}`);
  const g = (id) => { const e = svg("g", {id}); m.appendChild(e); return e; };
  const rooms = g("g-rooms"), walls = g("g-walls"), doors = g("g-doors"), objects = g("g-objects");
  const edges = g("g-edges");
  g("g-goal"); g("g-ref"); g("g-memory"); g("g-agent"); g("g-robot");
  const vps = g("g-vps");
  g("g-marker"); const labels = g("g-labels");
  for (const r of S.house.rooms) {
    const [a, b, c, d] = r.box;
    rooms.appendChild(svg("rect", {x: mx(a), y: my(d), width: (c - a) * MAP.scale, height: (d - b) * MAP.scale,
      fill: r.rgb, "fill-opacity": 0.55}));
    const t = svg("text", {x: (mx(a) + mx(c)) / 2, y: my(d) + 13, "text-anchor": "middle", class: "room-label"});
    t.textContent = r.name;
    labels.appendChild(t);
  }
  for (const [a, b, c, d] of S.house.walls) {
    walls.appendChild(svg("line", {x1: mx(a), y1: my(b), x2: mx(c), y2: my(d), stroke: "#1d2430", "stroke-width": 2.2,
      "stroke-linecap": "round"}));
  }
  for (const [x, y] of S.house.doors) {
    doors.appendChild(svg("rect", {x: mx(x) - 3, y: my(y) - 3, width: 6, height: 6, fill: "#fff", stroke: "#5a6475",
      "stroke-width": 0.8}));
  }
  for (const o of S.house.objects) {
    const c = svg("circle", {cx: mx(o.x), cy: my(o.y), r: Math.max(o.r * MAP.scale, 2), fill: o.rgb, stroke: "#333",
      "stroke-width": 0.6, "fill-opacity": 0.9});
    const t = svg("title"); t.textContent = `${o.colour} ${o.cls}`; c.appendChild(t);
    objects.appendChild(c);
  }
  for (const [i, j] of S.house.edges) {
    edges.appendChild(svg("line", {x1: mx(vp(i).x), y1: my(vp(i).y), x2: mx(vp(j).x), y2: my(vp(j).y),
      stroke: "#7b8494", "stroke-width": 0.9, "stroke-opacity": 0.65}));
  }
  S.house.viewpoints.forEach((p, i) => {
    const c = svg("circle", {cx: mx(p.x), cy: my(p.y), r: 4, class: "vp", "data-node": i, "data-id": p.id});
    const t = svg("title"); t.textContent = `${p.id} · ${p.room_name || "unknown room"}`; c.appendChild(t);
    c.addEventListener("mouseenter", (ev) => showHover(ev, p));
    c.addEventListener("mouseleave", () => { $("hover").hidden = true; });
    c.addEventListener("click", () => onMapClick(i));
    vps.appendChild(c);
  });
}

function showHover(ev, p) {
  const h = $("hover");
  h.textContent = `${p.id} · ${p.room_name || "unknown room"}`;
  const box = $("map-wrap").getBoundingClientRect();
  h.style.left = `${ev.clientX - box.left + 12}px`;
  h.style.top = `${ev.clientY - box.top + 12}px`;
  h.hidden = false;
}

function polyline(group, pts, attrs) {
  if (pts.length < 1) return;
  group.appendChild(svg("polyline", {points: pts.map(([x, y]) => `${mx(x)},${my(y)}`).join(" "), fill: "none",
    "stroke-linejoin": "round", "stroke-linecap": "round", ...attrs}));
}

function drawEpisodeLayers() {
  const ep = S.episode;
  const goal = $("g-goal"), ref = $("g-ref");
  goal.replaceChildren(); ref.replaceChildren();
  if (ep.goal !== null) {
    const gp = vp(ep.goal);
    goal.appendChild(svg("circle", {cx: mx(gp.x), cy: my(gp.y), r: ep.success_radius * MAP.scale, fill: "#f59f00",
      "fill-opacity": 0.08, stroke: "#f59f00", "stroke-width": 1.6, "stroke-dasharray": "5 4", id: "success-circle"}));
    ref.appendChild(svg("path", {d: star(mx(gp.x), my(gp.y), 9, 4), fill: "#f59f00", stroke: "#7a4d00",
      "stroke-width": 0.8}));
  }
  polyline(ref, ep.path.map((v) => [vp(v).x, vp(v).y]), {stroke: "#1f9d55", "stroke-width": 4, "stroke-opacity": 0.75,
    id: "ref-path"});
  const sp = vp(ep.start);
  ref.appendChild(svg("circle", {cx: mx(sp.x), cy: my(sp.y), r: 7, fill: "#fff", stroke: "#1f9d55", "stroke-width": 2.5}));
}

function star(cx, cy, r1, r2) {
  let d = "";
  for (let i = 0; i < 10; i++) {
    const r = i % 2 ? r2 : r1, a = -Math.PI / 2 + i * Math.PI / 5;
    d += `${i ? "L" : "M"}${cx + r * Math.cos(a)},${cy + r * Math.sin(a)}`;
  }
  return d + "Z";
}

function drawAgentLayers() {
  const agent = $("g-agent"), robot = $("g-robot"), mem = $("g-memory"), marker = $("g-marker");
  agent.replaceChildren(); robot.replaceChildren(); mem.replaceChildren(); marker.replaceChildren();
  const pose = currentPose();
  if (!pose) return;
  let nodes, track = null, hits = [];
  if (S.mode === "replay" && S.replay.data) {
    const steps = S.replay.data.steps.slice(0, S.replay.step + 1);
    nodes = steps.map((s) => s.node);
    if (S.replay.data.env === "robot") {
      track = steps.map((s) => [s.pose[0], s.pose[1]]);
      hits = steps.filter((s) => s.collided).map((s) => [s.pose[0], s.pose[1]]);
    }
    const dec = S.replay.data.steps[S.replay.step].decision;
    if (dec && dec.memory) drawMemory(mem, dec.memory);
  } else {
    nodes = S.walk.path;
  }
  const pts = [];
  for (const v of nodes) if (!pts.length || pts[pts.length - 1] !== v) pts.push(v);
  polyline(agent, pts.map((v) => [vp(v).x, vp(v).y]), {stroke: "#d6336c", "stroke-width": track ? 2 : 3.2,
    "stroke-opacity": track ? 0.45 : 0.9, id: "agent-path", "stroke-dasharray": track ? "4 3" : "none"});
  for (const id of ["legend-robot", "legend-robot-t"]) $(id).hidden = !track;
  if (track) {
    polyline(robot, track, {stroke: "#1c7ed6", "stroke-width": 2.6, id: "robot-path"});
    for (const [x, y] of hits) {
      const a = mx(x), b = my(y);
      robot.appendChild(svg("path", {d: `M${a - 5},${b - 5}L${a + 5},${b + 5}M${a - 5},${b + 5}L${a + 5},${b - 5}`,
        stroke: "#000", "stroke-width": 2.2, class: "collision"}));
    }
  }
  // the agent: a field-of-view wedge and a dot
  const hfov = (S.info ? S.info.hfov_deg[S.view.size] : 75) * Math.PI / 180;
  const r = 2.2 * MAP.scale, cx = mx(pose.x), cy = my(pose.y);
  const p1 = [cx + r * Math.sin(pose.heading - hfov / 2), cy - r * Math.cos(pose.heading - hfov / 2)];
  const p2 = [cx + r * Math.sin(pose.heading + hfov / 2), cy - r * Math.cos(pose.heading + hfov / 2)];
  marker.appendChild(svg("path", {d: `M${cx},${cy}L${p1[0]},${p1[1]}A${r},${r} 0 0 1 ${p2[0]},${p2[1]}Z`,
    fill: "#ffd43b", "fill-opacity": 0.35, stroke: "#e8a200", "stroke-width": 1}));
  marker.appendChild(svg("circle", {cx, cy, r: 6.5, fill: "#d6336c", stroke: "#fff", "stroke-width": 2, id: "agent-dot",
    "data-node": pose.node}));
  // neighbours: clickable in walk mode
  const nb = new Set(S.mode === "walk" ? S.house.neighbours[pose.node] : []);
  const visited = new Set(nodes);
  document.querySelectorAll("#g-vps .vp").forEach((c) => {
    const i = Number(c.dataset.node);
    c.classList.toggle("nbr", nb.has(i));
    c.classList.toggle("visited", visited.has(i) && !nb.has(i));
    c.setAttribute("r", nb.has(i) ? 6 : 4);
  });
}

function drawMemory(g, mem) {
  for (const v of mem.visited) {
    g.appendChild(svg("circle", {cx: mx(vp(v).x), cy: my(vp(v).y), r: 9, fill: "#495057", "fill-opacity": 0.18,
      stroke: "#495057", "stroke-width": 1}));
  }
  for (const f of mem.frontier || []) {
    const c = svg("circle", {cx: mx(vp(f.node).x), cy: my(vp(f.node).y), r: 9, fill: "none", stroke: "#f08c00",
      "stroke-width": 2, "stroke-dasharray": "3 2", class: "frontier"});
    const t = svg("title"); t.textContent = `frontier ${vp(f.node).id}: score ${f.score.toFixed(3)}`; c.appendChild(t);
    g.appendChild(c);
  }
  if (mem.target !== undefined && mem.target >= 0) {
    g.appendChild(svg("circle", {cx: mx(vp(mem.target).x), cy: my(vp(mem.target).y), r: 13, fill: "none",
      stroke: "#e8590c", "stroke-width": 2.5}));
  }
}

function onMapClick(node) {
  if (S.mode !== "walk" || !S.walk) return;
  const here = S.walk.path[S.walk.path.length - 1];
  if (S.house.neighbours[here].includes(node)) moveTo(node);
}

