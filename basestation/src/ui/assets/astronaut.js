// The astronaut's panel (thesis 7.1): Help, Need a tool, Leave plan / Rejoin, the
// planned actions with their expected times and a Done button, and the approval
// dialog with the rover's picture. Every button posts one command; the page then
// shows what the base station says, never what it hopes happened.
"use strict";

(() => {
  const { el, clock } = RT;
  const name = decodeURIComponent(location.pathname.split("/").filter(Boolean).pop() || "");
  const tokenKey = `panel-token:${name}`;
  let view = null;
  let me = null;
  let shownApproval = null;
  let toastTimer = null;

  // A token in the address is kept for this tab and taken out of the address bar.
  const params = new URLSearchParams(location.search);
  if (params.get("token")) {
    sessionStorage.setItem(tokenKey, params.get("token"));
    history.replaceState(null, "", location.pathname);
  }
  const token = () => sessionStorage.getItem(tokenKey);

  document.getElementById("who").textContent = name;
  document.title = `${name}: astronaut panel`;

  function toast(text, bad) {
    const t = document.getElementById("toast");
    t.textContent = text;
    t.classList.toggle("bad", !!bad);
    t.classList.remove("hidden");
    clearTimeout(toastTimer);
    toastTimer = setTimeout(() => t.classList.add("hidden"), 4000);
  }

  async function send(command) {
    const r = await RT.post(`/api/astronaut/${encodeURIComponent(name)}/command`, command, token());
    if (r.ok) {
      toast(r.body.done || "sent");
    } else {
      toast(`Refused: ${r.body.error || `HTTP ${r.status}`}`, true);
      if (r.status === 401 || r.status === 403) document.getElementById("token-box").classList.remove("hidden");
    }
    return r.ok;
  }

  function stateLine(v) {
    if (!me) return "This mission has no astronaut of that name.";
    if (v.finished) return "The mission is over.";
    if (me.link !== "connected") return `Your radio is ${me.link}.`;
    const rescuer = v.agents.find((a) => a.current && a.current.kind === "rescue" && a.current.target === name);
    if (me.holding) return "Help is with you.";
    if (me.help === "emergency") {
      return rescuer ? `EMERGENCY: ${rescuer.id} is on its way (planned arrival ${clock(rescuer.current.planned_end_s)}).`
        : "EMERGENCY: help requested, waiting for a rescuer.";
    }
    if (me.help) return rescuer ? `${rescuer.id} brings ${me.help} (planned arrival ${clock(rescuer.current.planned_end_s)}).` : `Asked for ${me.help}.`;
    if (me.left) return "You have left the plan.";
    if (me.current) return `Now: ${me.current.label}.`;
    return me.queue.length ? "Waiting for your next action." : "Nothing planned for you.";
  }

  function step(s, current, now) {
    const times = `${clock(s.planned_start_s)}\u2013${clock(s.planned_end_s)}`;
    const due = s.planned_start_s > now ? ` (in ${clock(s.planned_start_s - now)})` : "";
    const li = el("li", { class: current ? "current" : "" },
      el("span", { class: "t", text: times }), " ", el("span", { class: "what", text: s.label + due }));
    if (s.kind === "task") {
      const done = el("button", { type: "button", class: "done", text: "Done", disabled: !current,
        onclick: () => send({ command: "done", task: s.task_id }) });
      li.append(done);
    }
    return li;
  }

  function showApproval(v) {
    const mine = v.approvals.find((a) => a.astronaut === name);
    const modal = document.getElementById("approval");
    if (!mine) { modal.classList.add("hidden"); shownApproval = null; return; }
    if (shownApproval !== mine.task) {
      shownApproval = mine.task;
      document.getElementById("approval-title").textContent = `Approve ${mine.task} ${mine.type}?`;
      const img = document.getElementById("approval-image");
      if (mine.image_url) { img.src = `${mine.image_url}?t=${Date.now()}`; img.classList.remove("hidden"); }
      else img.classList.add("hidden");
      document.getElementById("approval-from").textContent = mine.image_from
        ? `Picture from ${mine.image_from}` : "No picture came with this result.";
    }
    modal.classList.remove("hidden");
  }

  function onSnapshot(v) {
    view = v;
    me = v.agents.find((a) => a.id === name) || null;
    document.getElementById("clock").textContent = clock(v.mission_s);
    document.getElementById("state").textContent = stateLine(v);
    document.body.dataset.state = me ? me.state : "unknown";
    const help = document.getElementById("help");
    const helping = me && me.help;
    help.textContent = helping ? "Cancel help request" : "HELP";
    help.classList.toggle("danger", !helping);
    const leave = document.getElementById("leave");
    leave.textContent = me && me.left ? "Rejoin plan" : "Leave plan";
    const tool = document.getElementById("tool");
    if (tool.options.length !== v.tools.length) {
      tool.replaceChildren(...v.tools.map((t) => el("option", { value: t, text: t })));
    }
    const list = document.getElementById("actions");
    const steps = me ? [me.current, ...me.queue].filter(Boolean) : [];
    list.replaceChildren(...steps.map((s, i) => step(s, i === 0 && me.current === s, v.mission_s)));
    if (!steps.length) list.append(el("li", { class: "none", text: "No actions planned." }));
    showApproval(v);
  }

  document.getElementById("help").addEventListener("click", () =>
    send(me && me.help ? { command: "cancel_help" } : { command: "help" }));
  document.getElementById("ask-tool").addEventListener("click", () => {
    const c = document.getElementById("tool").value;
    if (c) send({ command: "tool", competence: c });
  });
  document.getElementById("leave").addEventListener("click", () =>
    send({ command: me && me.left ? "rejoin" : "leave" }));
  const answer = (yes) => () => {
    if (shownApproval) send({ command: "answer", task: shownApproval, yes });
  };
  document.getElementById("approve-yes").addEventListener("click", answer(true));
  document.getElementById("approve-no").addEventListener("click", answer(false));
  document.getElementById("save-token").addEventListener("click", () => {
    sessionStorage.setItem(tokenKey, document.getElementById("token").value.trim());
    document.getElementById("token-box").classList.add("hidden");
  });
  RT.live(onSnapshot, () => {});
  window.panelView = () => view;
})();
