// The dashboard: live stream, side panel, operator actions. API errors are always shown.
"use strict";

const $ = (sel) => document.querySelector(sel);
const state = { mission: null, snapshot: null, events: [], ws: null, connected: false };
window.gcsState = state;
const map = new GcsMap($("#map"));
window.gcsMap = map;
$("#follow").addEventListener("change", (e) => { map.follow = e.target.checked; });
map.onPan = () => { $("#follow").checked = false; };

// ---- the operator token: entered once, kept for this browser session ----------------------
function token() { return sessionStorage.getItem("gcs-token") || ""; }
function showTokenState() {
  $("#token-state").textContent = token() ? "token set" : "no token";
  $("#token-state").className = token() ? "" : "muted";
}
$("#token-form").addEventListener("submit", (e) => {
  e.preventDefault();
  const value = $("#token").value.trim();
  if (value) sessionStorage.setItem("gcs-token", value); else sessionStorage.removeItem("gcs-token");
  $("#token").value = "";
  showTokenState();
  if (state.mission) connect(); else start();
});

// ---- errors: every failed call ends up here, visibly ------------------------------------
function showError(text) {
  const div = document.createElement("div");
  div.className = "error";
  div.textContent = text;
  div.title = "click to dismiss";
  div.addEventListener("click", () => div.remove());
  $("#errors").appendChild(div);
  setTimeout(() => div.remove(), 12000);
  while ($("#errors").children.length > 4) $("#errors").firstChild.remove();
}

async function api(method, path, body, extraHeaders) {
  const headers = { ...(extraHeaders || {}) };
  if (token()) headers.Authorization = `Bearer ${token()}`;
  if (body !== undefined) headers["Content-Type"] = "application/json";
  let resp;
  try {
    resp = await fetch(path, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  } catch (err) {
    showError(`${method} ${path}: the server did not answer (${err.message})`);
    throw err;
  }
  const data = await resp.json().catch(() => null);
  if (!resp.ok) {
    const detail = (data && (data.detail || data.title)) || resp.statusText;
    showError(`${method} ${path}: ${resp.status} ${detail}`);
    if (resp.status === 401) $("#token").focus();
    const err = new Error(detail);
    err.status = resp.status;
    throw err;
  }
  return data;
}

// ---- the live stream -------------------------------------------------------------------
let retryTimer = null;
function connect() {
  if (state.ws) { state.ws.onclose = null; state.ws.close(); }
  clearTimeout(retryTimer);
  const ws = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/api/stream`);
  state.ws = ws;
  ws.onopen = () => { if (token()) ws.send(JSON.stringify({ type: "auth", token: token() })); };
  ws.onmessage = (msg) => {
    const m = JSON.parse(msg.data);
    if (m.type === "snapshot") { state.snapshot = m.data; setLink(true); renderPanel(); }
    else if (m.type === "event") addEvent(m.data);
  };
  ws.onclose = (e) => {
    setLink(false);
    if (e.code === 4401) showError("the live stream needs the operator token: enter it above");
    retryTimer = setTimeout(connect, 1500);
  };
}
function setLink(ok) {
  state.connected = ok;
  $("#link").textContent = ok ? "live" : "offline";
  $("#link").className = `badge ${ok ? "ok" : "bad"}`;
}

function addEvent(ev) {
  if (state.events.length && ev.seq <= state.events[state.events.length - 1].seq) return;
  state.events.push(ev);
  if (state.events.length > 200) state.events.shift();
  const li = document.createElement("li");
  const t = document.createElement("span");
  t.className = "t"; t.textContent = `${ev.time_s.toFixed(1)} s`;
  li.append(t, document.createTextNode(`${ev.kind}: ${ev.message}`));
  $("#events").prepend(li);
  while ($("#events").children.length > 200) $("#events").lastChild.remove();
}

// ---- the side panel --------------------------------------------------------------------
function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  for (const c of children) e.append(c);
  return e;
}
// a cost the API sends as null is not finite (an unreachable UAV): shown as ∞
const fmt = (x, d = 1, scale = 1) => (x === null || x === undefined ? "∞" : (Number(x) * scale).toFixed(d));

function renderPanel() {
  const s = state.snapshot;
  if (!s) return;
  $("#phase").textContent = s.phase;
  $("#clock").textContent = `t = ${s.time_s.toFixed(1)} s · re-plans ${s.replans}`;
  const p = s.protection;
  $("#protection").replaceChildren(
    el("div", {}, `team needed ${p.team_needed} · present ${p.team_present} · ${p.mode}`),
    el("div", { class: p.covered_now ? "covered" : "uncovered", id: "covered" },
       p.covered_now ? "convoy covered now" : "convoy NOT covered now"),
  );
  // bars relative to the UAV that used most: the balance the chapter's dispatch optimises
  const maxFuel = Math.max(...s.uavs.map((u) => u.fuel_used), 1e-12);
  $("#fuel").replaceChildren(...s.uavs.map((u) => {
    const fill = el("span", {});
    fill.style.width = `${Math.min(100, (100 * u.fuel_used) / maxFuel).toFixed(1)}%`;  // CSSOM: CSP-safe
    fill.style.background = ROLE_COLOURS[u.role] || "#4ea1ff";
    const bar = el("div", { class: "bar" }, fill);
    return el("div", { class: "fuel-row", "data-uav": u.id }, u.id, bar,
              el("span", { class: "muted", title: `${(u.fuel_left * 1000).toFixed(1)} g left of ${(u.fuel_capacity * 1000).toFixed(0)} g` },
                 `${(u.fuel_used * 1000).toFixed(2)} g · ${u.role}`));
  }));
  renderDecision(s.last_decision);
  renderThreats(s.threats);
  renderRoute(s.convoy.original_route.coordinates);
}

// Re-build a list only when what it shows changed (so its buttons stay put under the cursor).
const shown = {};
function changed(name, value) {
  const key = JSON.stringify(value);
  if (shown[name] === key) return false;
  shown[name] = key;
  return true;
}

function renderRoute(coords) {
  if (!changed("route", coords)) return;
  $("#route").replaceChildren(...coords.map((c, i) => {
    const b = el("button", { title: `remove waypoint W${i}` }, "×");
    b.addEventListener("click", () => api("DELETE", `/api/convoy/route/waypoints/${i}`).catch(() => {}));
    return el("div", { class: "waypoint", "data-index": String(i) },
              `W${i} ${c[1].toFixed(5)}, ${c[0].toFixed(5)} `, b);
  }));
}

function renderDecision(d) {
  if (!d) return;
  const rows = d.costs.map((c) => el("tr", { class: c.uav_id === d.chosen_uav_id ? "chosen" : "" },
    el("td", {}, c.uav_id), el("td", {}, fmt(c.fuel_now, 2, 1000)), el("td", {}, fmt(c.time_to_clear_s)),
    el("td", {}, fmt(c.projected_fuel_if_chosen, 2, 1000)), el("td", {}, fmt(c.projected_max_fuel_if_chosen, 2, 1000)),
    el("td", {}, c.can_reach_in_time ? "yes" : "no")));
  $("#decision").className = "";
  $("#decision").replaceChildren(
    el("div", {}, `${d.id} at ${d.time_s.toFixed(1)} s: threat ${d.threat_id} → ${d.chosen_uav_id || "none"} (${d.policy})`),
    el("div", { class: "muted" }, d.reason),
    el("table", {}, el("tr", {}, el("th", {}, "UAV"), el("th", {}, "f now g"), el("th", {}, "T_i s"),
      el("th", {}, "P g"), el("th", {}, "P1 g"), el("th", {}, "reach")), ...rows));
}

const OPEN = new Set(["reported", "detected", "assigned", "inspecting"]);
function renderThreats(threats) {
  if (!threats.length || !changed("threats", threats.map((t) => [t.id, t.state, t.assigned_uav_id]))) return;
  $("#threats").className = "";
  const sorted = [...threats].sort((a, b) => OPEN.has(b.state) - OPEN.has(a.state) || b.reported_at_s - a.reported_at_s);
  $("#threats").replaceChildren(...sorted.slice(0, 30).map((t) => {
    const who = t.assigned_uav_id ? ` · assigned to ${t.assigned_uav_id}` : "";
    const div = el("div", { class: "threat", "data-threat": t.id, "data-state": t.state },
      el("span", {}, `${t.id} `), el("span", { class: "state" }, t.state), who,
      t.note ? el("div", { class: "muted" }, t.note) : "");
    if (OPEN.has(t.state)) {
      const act = (label, fn) => { const b = el("button", {}, label); b.addEventListener("click", fn); return b; };
      div.append(el("div", {},
        act("Cleared", () => api("POST", `/api/threats/${t.id}/inspection`, { persistent: false })),
        act("Persistent", () => api("POST", `/api/threats/${t.id}/inspection`, { persistent: true })),
        act("Withdraw", () => api("DELETE", `/api/threats/${t.id}`))));
    }
    return div;
  }));
}

// ---- operator actions on the map and the command buttons --------------------------------
$("#map").addEventListener("click", async (e) => {
  if (map.moved || !state.mission) return;
  const mode = document.querySelector("input[name=mode]:checked").value;
  const r = $("#map").getBoundingClientRect();
  const local = map.screenToLocal(e.clientX - r.left, e.clientY - r.top);
  const geo = map.toGeo(local.x, local.y);
  if (mode === "threat") {
    const key = `dash-${Date.now()}-${Math.random().toString(36).slice(2)}`;
    await api("POST", "/api/threats", geo, { "Idempotency-Key": key }).catch(() => {});
  } else if (mode === "waypoint") {
    await api("POST", "/api/convoy/route/waypoints", geo).catch(() => {});
  }
});
for (const b of document.querySelectorAll("button[data-command]")) {
  b.addEventListener("click", () => api("POST", "/api/mission/commands", { command: b.dataset.command }).catch(() => {}));
}

function frame() { map.draw(state.snapshot); requestAnimationFrame(frame); }

async function start() {
  showTokenState();
  try {
    state.mission = await api("GET", "/api/mission");
  } catch (err) {
    if (err.status !== 401) setTimeout(start, 2000);  // 401: wait for the token form
    return;
  }
  if (state.started) return;
  state.started = true;
  map.setMission(state.mission);
  const since = Math.max(0, state.mission.time_s - 600);
  api("GET", `/api/events?since_s=${since}&limit=1000`).then((evs) => evs.slice(-100).forEach(addEvent)).catch(() => {});
  connect();
  requestAnimationFrame(frame);
}
start();
