// The mission view: map (tasks by type and state, agents with pose and state,
// planned traverses and paths driven), the agents, the event log, the schedule
// planned against actual (thesis Figures 4.5 and 7.2) and the energy planned against
// reported (Figure 4.6), all live over the WebSocket.
"use strict";

(() => {
  const { el, svg, clock, describe } = RT;
  const PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22"];
  const TASK_FILL = { pending: "#c8c8c8", running: "#f2b134", awaiting_approval: "#a65fd6", done: "#3fae5a", abandoned: "#d64545" };
  const STEP_COLOR = { goto: "#4c86c6", task: "#3fae5a", rescue: "#d64545" };
  const SHAPES = ["circle", "square", "diamond", "triangle", "hexagon", "star"];
  const MAX_EVENTS = 200;

  let bounds = null;
  let view = null;
  const colors = {};

  const color = (id) => colors[id] || "#555";

  function shapeOf(kind, types) {
    return SHAPES[Math.max(0, types.indexOf(kind)) % SHAPES.length];
  }

  function marker(shape, x, y, r, attrs) {
    const pts = (n, rot) => Array.from({ length: n }, (_, i) => {
      const a = rot + (2 * Math.PI * i) / n;
      return `${x + r * Math.cos(a)},${y + r * Math.sin(a)}`;
    }).join(" ");
    switch (shape) {
      case "square": return svg("rect", { x: x - r * 0.85, y: y - r * 0.85, width: 1.7 * r, height: 1.7 * r, ...attrs });
      case "diamond": return svg("polygon", { points: pts(4, 0), ...attrs });
      case "triangle": return svg("polygon", { points: pts(3, -Math.PI / 2), ...attrs });
      case "hexagon": return svg("polygon", { points: pts(6, 0), ...attrs });
      case "star": {
        const p = Array.from({ length: 10 }, (_, i) => {
          const a = -Math.PI / 2 + (Math.PI * i) / 5;
          const rr = i % 2 ? r * 0.45 : r;
          return `${x + rr * Math.cos(a)},${y + rr * Math.sin(a)}`;
        }).join(" ");
        return svg("polygon", { points: p, ...attrs });
      }
      default: return svg("circle", { cx: x, cy: y, r, ...attrs });
    }
  }

  // Where an agent plans to go: its position, then each traverse's goal.
  function plannedPoints(a, byId) {
    const pts = [a.position];
    for (const s of [a.current, ...a.queue]) {
      if (!s) continue;
      if (s.kind === "goto") pts.push(s.to);
      else if (s.kind === "rescue" && byId[s.target]) pts.push(byId[s.target].position);
    }
    return pts;
  }

  function grow(b, p) {
    if (!p || !isFinite(p[0]) || !isFinite(p[1])) return b;
    if (!b) return { x0: p[0], x1: p[0], y0: p[1], y1: p[1] };
    return { x0: Math.min(b.x0, p[0]), x1: Math.max(b.x1, p[0]), y0: Math.min(b.y0, p[1]), y1: Math.max(b.y1, p[1]) };
  }

  function drawMap(v) {
    const map = document.getElementById("map");
    const byId = Object.fromEntries(v.agents.map((a) => [a.id, a]));
    // The frame only grows, so the map does not jump as agents move.
    let b = bounds;
    for (const t of v.tasks) b = grow(b, t.position);
    for (const a of v.agents) {
      b = grow(b, a.position);
      for (const p of a.trail) b = grow(b, p);
      for (const p of plannedPoints(a, byId)) b = grow(b, p);
    }
    if (!b) return;
    bounds = b;
    const pad = 3;
    const x0 = b.x0 - pad, y1 = b.y1 + pad;
    const w = Math.max(b.x1 - b.x0 + 2 * pad, 10), h = Math.max(b.y1 - b.y0 + 2 * pad, 10);
    const X = (p) => (p[0] - x0).toFixed(2);
    const Y = (p) => (y1 - p[1]).toFixed(2);
    const line = (pts) => pts.map((p) => `${X(p)},${Y(p)}`).join(" ");
    const unit = Math.max(w, h) / 100;
    map.setAttribute("viewBox", `0 0 ${w.toFixed(2)} ${h.toFixed(2)}`);
    map.replaceChildren();
    // A grid every 5 or 10 m.
    const step = Math.max(w, h) > 60 ? 10 : 5;
    const grid = svg("g", { class: "grid" });
    for (let gx = Math.ceil(x0 / step) * step; gx <= x0 + w; gx += step) {
      grid.append(svg("line", { x1: gx - x0, y1: 0, x2: gx - x0, y2: h, "stroke-width": unit * 0.1 }));
      grid.append(svg("text", { x: gx - x0 + unit * 0.4, y: h - unit * 0.6, "font-size": unit * 2, text: `${gx} m` }));
    }
    for (let gy = Math.ceil((y1 - h) / step) * step; gy <= y1; gy += step) {
      grid.append(svg("line", { x1: 0, y1: y1 - gy, x2: w, y2: y1 - gy, "stroke-width": unit * 0.1 }));
    }
    map.append(grid);
    // Paths driven, then planned traverses, under the markers.
    for (const a of v.agents) {
      if (a.trail.length > 1) {
        map.append(svg("polyline", { class: "trail", points: line(a.trail), stroke: color(a.id), "stroke-width": unit * 0.45, fill: "none" }));
      }
    }
    for (const a of v.agents) {
      const pts = plannedPoints(a, byId);
      if (pts.length > 1) {
        map.append(svg("polyline", { class: "planned", "data-agent": a.id, points: line(pts), stroke: color(a.id), "stroke-width": unit * 0.3, "stroke-dasharray": `${unit * 1.2} ${unit * 0.8}`, fill: "none" }));
      }
    }
    const types = [...new Set(v.tasks.map((t) => t.type))].sort();
    for (const t of v.tasks) {
      const g = svg("g", { class: "task", id: `task-${t.id}`, "data-status": t.status });
      g.append(marker(shapeOf(t.type, types), +X(t.position), +Y(t.position), unit * 1.6,
        { fill: TASK_FILL[t.status] || "#ccc", stroke: "#333", "stroke-width": unit * 0.15 }));
      g.append(svg("text", { x: +X(t.position) + unit * 2, y: +Y(t.position) + unit * 0.7, "font-size": unit * 2.2, text: t.id }));
      g.append(svg("title", { text: `${t.id} ${t.type} (${t.status})` }));
      map.append(g);
    }
    for (const a of v.agents) {
      const deg = (-a.heading * 180) / Math.PI;
      const g = svg("g", {
        class: `agent state-${a.state}`, id: `agent-${a.id}`, "data-x": a.position[0], "data-y": a.position[1],
        "data-state": a.state, transform: `translate(${X(a.position)} ${Y(a.position)})`,
      });
      g.append(svg("circle", { class: "ring", r: unit * 2.6, fill: "none", "stroke-width": unit * 0.5 }));
      const body = svg("g", { transform: `rotate(${deg.toFixed(1)})` });
      if (a.kind === "rover") {
        body.append(svg("polygon", { points: `${unit * 2.2},0 ${-unit * 1.4},${unit * 1.3} ${-unit * 0.8},0 ${-unit * 1.4},${-unit * 1.3}`, fill: color(a.id), stroke: "#111", "stroke-width": unit * 0.15 }));
      } else {
        body.append(svg("circle", { r: unit * 1.4, fill: color(a.id), stroke: "#111", "stroke-width": unit * 0.15 }));
        body.append(svg("line", { x1: 0, y1: 0, x2: unit * 2.4, y2: 0, stroke: "#111", "stroke-width": unit * 0.35 }));
      }
      g.append(body);
      g.append(svg("text", { x: unit * 2.6, y: -unit * 2, "font-size": unit * 2.4, class: "label", text: a.id }));
      g.append(svg("title", { text: `${a.id}: ${a.state}` }));
      map.append(g);
    }
    const legend = document.getElementById("legend");
    legend.replaceChildren(
      ...types.map((ty) => {
        const s = svg("svg", { viewBox: "-2 -2 4 4", width: 14, height: 14 });
        s.append(marker(shapeOf(ty, types), 0, 0, 1.6, { fill: "#fff", stroke: "#333", "stroke-width": 0.3 }));
        return el("span", { class: "key" }, s, ` ${ty}`);
      }),
      ...Object.entries(TASK_FILL).map(([st, c]) => {
        const s = svg("svg", { viewBox: "0 0 4 4", width: 12, height: 12 });
        s.append(svg("rect", { width: 4, height: 4, fill: c }));
        return el("span", { class: "key" }, s, ` ${st.replace("_", " ")}`);
      }),
      el("span", { class: "key" }, "dashed: planned, solid: driven"),
    );
  }

  function drawAgents(v) {
    const body = document.querySelector("#agents tbody");
    body.replaceChildren(...v.agents.map((a) => {
      const now = a.current ? a.current.label : "-";
      const late = a.delay_s > 0.5 ? ` (+${a.delay_s.toFixed(1)} s)` : "";
      const planned = a.energy_planned_end == null ? "" : ` \u2192 ${a.energy_planned_end.toFixed(0)} planned`;
      return el("tr", { id: `row-${a.id}`, "data-state": a.state },
        el("td", {}, el("span", { class: "dot", "data-color": a.id }), a.id),
        el("td", {}, el("span", { class: `badge state-${a.state}`, text: a.state.replace("_", " ") })),
        el("td", { text: a.link }),
        el("td", { text: `${a.energy.toFixed(0)}${planned}` }),
        el("td", { class: "now", text: now + late }));
    }));
    for (const d of body.querySelectorAll(".dot")) d.style.background = color(d.dataset.color);
    const box = document.getElementById("approvals");
    box.replaceChildren(...v.approvals.map((p) =>
      el("p", { class: "approval" }, `${p.task} ${p.type}: waiting for ${p.astronaut}'s answer`)));
  }

  function niceStep(span) {
    const raw = span / 8;
    const mag = Math.pow(10, Math.floor(Math.log10(raw)));
    return [1, 2, 5, 10].map((k) => k * mag).find((s) => s >= raw) || mag * 10;
  }

  function axis(g, t0, t1, x, y, h) {
    const step = niceStep(Math.max(t1 - t0, 1));
    for (let t = 0; t <= t1; t += step) {
      g.append(svg("line", { x1: x(t), y1: y, x2: x(t), y2: y + h, class: "tick" }));
      g.append(svg("text", { x: x(t), y: y + h + 14, "text-anchor": "middle", class: "axis", text: clock(t) }));
    }
  }

  function timeSpan(v) {
    let t1 = v.mission_s;
    for (const row of v.schedule) for (const s of row.steps) {
      t1 = Math.max(t1, s.planned_end_s, s.actual_end_s || 0);
    }
    return Math.max(10, t1 * 1.05);
  }

  function drawGantt(v) {
    const g = document.getElementById("gantt");
    const W = 1000, L = 110, rowH = 30, top = 6;
    const H = top + rowH * v.schedule.length + 24;
    const t1 = timeSpan(v);
    const x = (t) => L + ((W - L - 10) * Math.max(0, t)) / t1;
    g.setAttribute("viewBox", `0 0 ${W} ${H}`);
    g.replaceChildren();
    axis(g, 0, t1, x, top, rowH * v.schedule.length);
    v.schedule.forEach((row, i) => {
      const y = top + i * rowH;
      g.append(svg("text", { x: 4, y: y + 19, class: "row-label", text: row.agent }));
      g.append(svg("line", { x1: L, y1: y + rowH, x2: W - 10, y2: y + rowH, class: "row-line" }));
      for (const s of row.steps) {
        const c = STEP_COLOR[s.kind] || "#888";
        const tip = `${row.agent}: ${s.label}\nplanned ${clock(s.planned_start_s)}-${clock(s.planned_end_s)}` +
          (s.actual_start_s != null ? `\nactual ${clock(s.actual_start_s)}-${s.actual_end_s != null ? clock(s.actual_end_s) : "now"}` : "");
        const p = svg("rect", { x: x(s.planned_start_s), y: y + 4, width: Math.max(1, x(s.planned_end_s) - x(s.planned_start_s)), height: 10, fill: c, "fill-opacity": 0.18, stroke: c, class: "planned-bar" });
        p.append(svg("title", { text: tip }));
        g.append(p);
        if (s.actual_start_s != null) {
          const end = s.actual_end_s != null ? s.actual_end_s : v.mission_s;
          const a = svg("rect", { x: x(s.actual_start_s), y: y + 16, width: Math.max(1, x(end) - x(s.actual_start_s)), height: 10, fill: c, class: s.actual_end_s == null ? "actual-bar ongoing" : "actual-bar" });
          a.append(svg("title", { text: tip }));
          g.append(a);
        }
      }
    });
    g.append(svg("line", { x1: x(v.mission_s), y1: top, x2: x(v.mission_s), y2: top + rowH * v.schedule.length, class: "now-line" }));
  }

  function drawEnergy(v) {
    const g = document.getElementById("energy");
    const W = 1000, H = 240, L = 110, top = 10, h = H - 40;
    const t1 = timeSpan(v);
    let lo = Infinity, hi = -Infinity;
    for (const r of v.energy) for (const p of [...r.planned, ...r.actual]) { lo = Math.min(lo, p[1]); hi = Math.max(hi, p[1]); }
    if (!isFinite(lo)) { lo = 0; hi = 1; }
    const span = Math.max(hi - lo, 1);
    lo -= span * 0.05; hi += span * 0.05;
    const x = (t) => L + ((W - L - 10) * Math.max(0, t)) / t1;
    const y = (e) => top + (h * (hi - e)) / (hi - lo);
    g.setAttribute("viewBox", `0 0 ${W} ${H}`);
    g.replaceChildren();
    axis(g, 0, t1, x, top, h);
    for (let k = 0; k <= 4; k++) {
      const e = lo + ((hi - lo) * k) / 4;
      g.append(svg("text", { x: L - 6, y: y(e) + 4, "text-anchor": "end", class: "axis", text: e.toFixed(0) }));
    }
    v.energy.forEach((r, i) => {
      const pts = (list) => list.map((p) => `${x(p[0]).toFixed(1)},${y(p[1]).toFixed(1)}`).join(" ");
      if (r.planned.length > 1) g.append(svg("polyline", { points: pts(r.planned), stroke: color(r.agent), fill: "none", "stroke-dasharray": "6 4", "stroke-width": 1.5 }));
      if (r.actual.length > 1) g.append(svg("polyline", { points: pts(r.actual), stroke: color(r.agent), fill: "none", "stroke-width": 2 }));
      g.append(svg("text", { x: 4, y: top + 16 + i * 16, fill: color(r.agent), class: "row-label", text: r.agent }));
    });
  }

  function addEvent(e, top) {
    const list = document.getElementById("events");
    const d = describe(e);
    const item = el("li", { class: `ev ${d.kind}`, "data-kind": e.kind }, el("span", { class: "t", text: clock(e.t_s) }), " ", d.text);
    if (top) list.prepend(item); else list.append(item);
    while (list.children.length > MAX_EVENTS) list.lastChild.remove();
  }

  function header(v) {
    document.getElementById("scenario").textContent = v.scenario;
    document.getElementById("clock").textContent = clock(v.mission_s);
    const status = [];
    if (v.speedup !== 1) status.push(`${v.speedup}x`);
    if (v.planning) status.push("planning\u2026");
    if (v.finished) status.push("mission complete");
    document.getElementById("status").textContent = status.join(" \u00b7 ");
    const nav = document.getElementById("panels");
    if (!nav.children.length) {
      nav.replaceChildren(...v.agents.filter((a) => a.kind === "astronaut").map((a) =>
        el("a", { href: `/astronaut/${encodeURIComponent(a.id)}`, text: `${a.id}'s panel` })));
    }
  }

  function onSnapshot(v, first) {
    view = v;
    v.agents.forEach((a, i) => { if (!colors[a.id]) colors[a.id] = PALETTE[i % PALETTE.length]; });
    header(v);
    drawMap(v);
    drawAgents(v);
    drawGantt(v);
    drawEnergy(v);
    if (first) {
      document.getElementById("events").replaceChildren();
      for (const e of v.events) addEvent(e, true);
    }
  }

  document.getElementById("routine").addEventListener("change", (e) => {
    document.getElementById("events").classList.toggle("show-routine", e.target.checked);
  });
  RT.live(onSnapshot, (e) => addEvent(e, true));
  window.missionView = () => view;
})();
