// Shared by the mission view and the astronaut panel: the live link to the base
// station (a WebSocket that reconnects by itself and says when it is down), small DOM
// helpers, and the words for executive events.
"use strict";

const RT = (() => {
  const SVG_NS = "http://www.w3.org/2000/svg";
  // The server sends a heartbeat every second: this long without any message means
  // the link is gone, even if the socket has not noticed yet.
  const SILENCE_MS = 4000;
  const LOST = "Connection to the base station lost: this picture is not live. Reconnecting\u2026";

  function el(tag, attrs, ...children) {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (v === null || v === undefined || v === false) continue;
      if (k === "text") e.textContent = v;
      else if (k === "class") e.className = v;
      else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
      else e.setAttribute(k, v === true ? "" : String(v));
    }
    for (const c of children) if (c !== null && c !== undefined) e.append(c);
    return e;
  }

  function svg(tag, attrs, ...children) {
    const e = document.createElementNS(SVG_NS, tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (v === null || v === undefined) continue;
      if (k === "text") e.textContent = v;
      else e.setAttribute(k, String(v));
    }
    for (const c of children) if (c) e.append(c);
    return e;
  }

  // Mission seconds as m:ss.
  function clock(s) {
    if (typeof s !== "number" || !isFinite(s)) return "-";
    const neg = s < 0;
    s = Math.abs(Math.round(s));
    const t = `${Math.floor(s / 60)}:${String(s % 60).padStart(2, "0")}`;
    return neg ? `-${t}` : t;
  }

  const REASONS = {
    initial: "first plan", emergency: "emergency", tool_help: "tool request",
    help_cancelled: "help cancelled", astronaut_left: "astronaut left",
    astronaut_rejoined: "astronaut rejoined", task_failed: "task failed",
    agent_lost: "agent lost", agent_back: "agent back", late: "running late",
  };
  const reason = (r) => REASONS[r] || String(r);

  // An event as {text, kind}; kind is one of help, plan, lost, fail, approval,
  // done, link, routine.
  function describe(e) {
    switch (e.kind) {
      case "help_requested":
        return { kind: "help", text: e.help === "emergency"
          ? `${e.astronaut} calls for EMERGENCY help` : `${e.astronaut} asks for a rover with ${e.help}` };
      case "helper_sent": return { kind: "help", text: `${e.agent} sent to ${e.target} (${e.latency_ms.toFixed(1)} ms after the call)` };
      case "help_arrived": return { kind: "help", text: `${e.agent} reached ${e.target} after ${e.wait_s.toFixed(1)} s` };
      case "help_cancelled": return { kind: "help", text: `${e.astronaut} withdrew the help request` };
      case "plan_started": return { kind: "plan", text: `re-planning: ${reason(e.reason)}, ${e.budget_s} s budget` };
      case "plan_applied": return { kind: "plan", text: `plan (${reason(e.reason)}): ${e.tasks} tasks, makespan ${e.makespan_s.toFixed(1)} s, found in ${e.planning_ms.toFixed(0)} ms` };
      case "plan_failed": return { kind: "fail", text: `planning: ${e.error}` };
      case "agent_lost": return { kind: "lost", text: `${e.agent} lost (silent)` };
      case "agent_back": return { kind: "lost", text: `${e.agent} is back` };
      case "agent_connected": return { kind: "link", text: `${e.agent} connected` };
      case "agent_disconnected": return { kind: "link", text: `${e.agent} disconnected: ${e.reason}` };
      case "link_refused": return { kind: "link", text: `link refused (${e.peer}): ${e.reason}` };
      case "astronaut_left": return { kind: "lost", text: `${e.astronaut} left the plan` };
      case "astronaut_rejoined": return { kind: "lost", text: `${e.astronaut} rejoined the plan` };
      case "task_failed": return { kind: "fail", text: `${e.task} failed (${e.agent}, attempt ${e.attempt}): ${e.reason}` };
      case "task_abandoned": return { kind: "fail", text: `${e.task} given up` };
      case "task_done": return { kind: "done", text: `${e.task} done (planned end ${clock(e.planned_end_s)})` };
      case "task_started": return { kind: "routine", text: `${e.task} started by ${e.agents.join(", ")}` };
      case "approval_requested": return { kind: "approval", text: `${e.astronaut} asked to approve ${e.task}` };
      case "approval_answered": return { kind: "approval", text: `${e.task} ${e.yes ? "approved" : "refused"}` };
      case "approval_skipped": return { kind: "approval", text: `${e.task} accepted: no astronaut could answer` };
      case "approval_withdrawn": return { kind: "approval", text: `${e.task}: ${e.astronaut} can no longer answer (${e.reason})` };
      case "late": return { kind: "fail", text: `${e.agent} ${e.delay_s.toFixed(1)} s late: ${e.action}` };
      case "mission_complete": return { kind: "done", text: `mission complete: ${e.tasks_done} of ${e.tasks_total} tasks` };
      case "dispatched": return { kind: "routine", text: `${e.agent}: ${e.command}` };
      case "arrived": return { kind: "routine", text: `${e.agent} arrived` };
      default: return { kind: "routine", text: `${e.kind}` };
    }
  }

  // The live link: calls onSnapshot(view, first) (first: the first snapshot of a new
  // connection, which carries the recent events) and onEvent(event); shows the
  // banner while it is down and reconnects by itself.
  function live(onSnapshot, onEvent) {
    const banner = document.getElementById("link-banner");
    let ws = null;
    let last = 0;
    let up = false;
    let retry = 500;
    let timer = null;

    function show(down) {
      up = !down;
      banner.classList.toggle("hidden", !down);
      document.body.classList.toggle("stale", down);
    }

    function reconnect() {
      if (timer) return;
      timer = setTimeout(() => { timer = null; connect(); }, retry);
      retry = Math.min(retry * 2, 4000);
    }

    function lost() {
      show(true);
      if (ws) { try { ws.close(); } catch (_) { /* already closed */ } ws = null; }
      reconnect();
    }

    function connect() {
      const url = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/api/events`;
      let sock;
      try { sock = new WebSocket(url); } catch (_) { lost(); return; }
      ws = sock;
      last = Date.now();
      let first = true;
      sock.onmessage = (m) => {
        if (sock !== ws) return;
        last = Date.now();
        let msg;
        try { msg = JSON.parse(m.data); } catch (_) { return; }
        if (!up) {
          show(false);
          // From now on the banner means a link that was up is gone.
          banner.textContent = LOST;
        }
        retry = 500;
        if (msg.type === "snapshot") { onSnapshot(msg.snapshot, first); first = false; }
        else if (msg.type === "event") onEvent(msg.event);
      };
      sock.onclose = () => { if (sock === ws) lost(); };
      sock.onerror = () => { if (sock === ws) lost(); };
    }

    setInterval(() => {
      if (ws && Date.now() - last > SILENCE_MS) lost();
    }, 500);
    show(true);
    banner.textContent = "Connecting to the base station\u2026";
    connect();
  }

  async function post(url, body, token) {
    const headers = { "Content-Type": "application/json" };
    if (token) headers.Authorization = `Bearer ${token}`;
    let r;
    try {
      r = await fetch(url, { method: "POST", headers, body: JSON.stringify(body) });
    } catch (e) {
      return { ok: false, status: 0, body: { error: "the base station cannot be reached" } };
    }
    let parsed = {};
    try { parsed = await r.json(); } catch (_) { /* not JSON */ }
    return { ok: r.ok, status: r.status, body: parsed };
  }

  return { el, svg, clock, describe, live, post, reason };
})();
