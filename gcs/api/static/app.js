// The dashboard: live stream, stale-data watchdog, station-restart reset, safe operator input.
// API errors are always shown (except the transient 503s of a station still starting).
"use strict";

const $ = (sel) => document.querySelector(sel);
const STALE_AFTER_S = 2.0;  // no snapshot for this long: the data on screen is stale
const state = {
  mission: null, snapshot: null, events: [], ws: null, connected: false, missionId: null,
  lastSnapWall: 0, staleS: null, selected: null, pin: null, started: false,
  loadingEvents: false, heldEvents: [],
};
window.gcsState = state;
const map = new GcsMap($("#map"));
window.gcsMap = map;
const alerts = new GcsAlerts($("#alerts"));
window.gcsAlerts = alerts;
let shown = {};  // what each list shows now (re-built only when it changes)
$("#follow").addEventListener("change", (e) => { map.follow = e.target.checked; });
map.onPan = () => { $("#follow").checked = false; };
$("#fit").addEventListener("click", () => map.fitMission(state.snapshot));

// ---- the operator token: checked when entered, kept for this browser session ---------------
function token() { return sessionStorage.getItem("gcs-token") || ""; }
function showTokenState(text, cls) {
  $("#token-state").textContent = text || (token() ? "token set" : "no token");
  $("#token-state").className = cls || (token() ? "" : "muted");
}
// true: accepted, false: refused, null: not known (the station does not answer)
async function checkToken(value) {
  for (let attempt = 0; attempt < 10; attempt++) {
    const resp = await fetch("/api/token", { headers: { Authorization: `Bearer ${value}` } });
    if (resp.status === 204) return true;
    if (resp.status === 401) return false;
    if (resp.status !== 503) return null;
    await new Promise((r) => setTimeout(r, 1000));  // busy or starting: it asks for a retry
  }
  return null;
}
$("#token-form").addEventListener("submit", async (e) => {
  e.preventDefault();
  const value = $("#token").value.trim();
  $("#token").value = "";
  if (!value) { sessionStorage.removeItem("gcs-token"); showTokenState(); return; }
  let ok = null;
  tokenShown = true;
  showTokenState("checking the token…", "muted");
  try { ok = await checkToken(value); } catch (err) { ok = null; }
  if (ok === false) {
    showTokenState("token rejected", "bad-text");
    showError("the operator token was not accepted: use the one gcs serve printed");
    return;
  }
  sessionStorage.setItem("gcs-token", value);
  showTokenState(ok ? "token accepted" : "token set (unchecked)", ok ? "ok-text" : "warn-text");
  if (state.started) connect(); else start();
});

// ---- errors: every failed call ends up here, visibly ---------------------------------------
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

async function api(method, path, body, opts) {
  const o = opts || {};
  const headers = { ...(o.headers || {}) };
  if (token()) headers.Authorization = `Bearer ${token()}`;
  if (body !== undefined) headers["Content-Type"] = "application/json";
  let resp;
  try {
    resp = await fetch(path, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  } catch (err) {
    if (!o.quiet) showError(`${method} ${path}: the server did not answer (${err.message})`);
    throw err;
  }
  const data = resp.status === 204 ? null : await resp.json().catch(() => null);
  if (!resp.ok) {
    const detail = (data && (data.detail || data.title)) || resp.statusText;
    if (!(o.quiet && resp.status === 503)) showError(`${method} ${path}: ${resp.status} ${detail}`);
    if (resp.status === 401) { showTokenState("token needed / rejected", "bad-text"); $("#token").focus(); }
    const err = new Error(detail);
    err.status = resp.status;
    throw err;
  }
  return data;
}

// a confirmation in the page's own dialog (resolves true for OK)
function confirmAction(text, okLabel) {
  const dlg = $("#confirm");
  $("#confirm-text").textContent = text;
  $("#confirm-ok").textContent = okLabel || "OK";
  return new Promise((resolve) => {
    dlg.addEventListener("close", () => resolve(dlg.returnValue === "ok"), { once: true });
    dlg.returnValue = "cancel";
    dlg.showModal();
  });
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
    if (m.type === "snapshot") onSnapshot(m.data);
    else if (m.type === "event") addEvent(m.data);
  };
  ws.onclose = (e) => {
    state.connected = false;
    if (e.code === 4401) showError("the live stream needs the operator token: enter it above");
    retryTimer = setTimeout(connect, 1500);
  };
}

function onSnapshot(s) {
  if (s.mission_id && state.missionId && s.mission_id !== state.missionId) {
    resetForNewMission(s.mission_id);
    return;  // the next snapshot is drawn once the new mission is loaded
  }
  if (state.resetting) return;
  state.missionId = s.mission_id || state.missionId;
  const first = state.snapshot === null;
  state.snapshot = s;
  state.connected = true;
  state.lastSnapWall = performance.now();
  if (state.staleS !== null || first) { state.staleS = null; applyStale(); }
  alerts.fromSnapshot(s, api);
  renderPanel();
}

// The station restarted (a new mission id): forget the old mission and load the new one.
async function resetForNewMission(newId) {
  if (state.resetting) return;
  state.resetting = true;
  const oldId = state.missionId;
  state.snapshot = null; state.events = []; state.pin = null; state.selected = null;
  state.loadingEvents = true; state.heldEvents = [];  // the new station's events wait for its history
  shown = {};
  $("#events").replaceChildren();
  $("#threats").replaceChildren("none"); $("#threats").className = "muted";
  $("#decision").replaceChildren("none yet"); $("#decision").className = "muted";
  $("#pin-form").hidden = true;
  alerts.clear();
  try {
    state.mission = await api("GET", "/api/mission", undefined, { quiet: true });
  } catch (err) {
    state.resetting = false;
    setTimeout(() => resetForNewMission(newId), 1000);
    return;
  }
  map.setMission(state.mission);
  map.refit();
  state.missionId = state.mission.mission_id || newId;
  alerts.raise("restart", "info", `the station restarted (mission ${oldId} → ${state.missionId}): the page was reset to the new mission`, state.mission.time_s);
  const history = loadEvents();
  if (token()) {
    const ok = await checkToken(token()).catch(() => null);
    if (ok === false) {
      sessionStorage.removeItem("gcs-token");
      showTokenState("token rejected by the restarted station: enter the new one", "bad-text");
    }
  }
  await history;
  state.resetting = false;
}

// The recent history, then the events the stream brought meanwhile (in seq order, once each).
// A busy station sheds reads (503, Retry-After: 1 s): the history is asked for again, for up to
// HISTORY_RETRIES s (the stream's events wait meanwhile), not dropped at the first refusal.
const HISTORY_RETRIES = 15;
async function loadEvents() {
  const since = Math.max(0, state.mission.time_s - 600);
  state.loadingEvents = true;
  let evs = [];
  for (let attempt = 0; attempt <= HISTORY_RETRIES; attempt++) {
    try {
      evs = await api("GET", `/api/events?since_s=${since}&limit=1000`, undefined, { quiet: true });
      break;
    } catch (err) {
      if (err.status !== 503) break;  // no answer, or refused: the stream brings the next ones
      await new Promise((r) => setTimeout(r, 1000));
    }
  }
  state.loadingEvents = false;
  const all = [...evs.slice(-100), ...state.heldEvents].sort((a, b) => a.seq - b.seq);
  state.heldEvents = [];
  all.forEach(addEvent);
}

const EVENT_LEVEL = {
  "link-lost": "bad-text", "team-below-minimum": "warn-text", "fuel-reserve": "warn-text",
  "not-inspected-in-time": "bad-text", "geofence-clamped": "warn-text", "vehicle-error": "warn-text",
  takeover: "bad-text", "link-restored": "ok-text", released: "ok-text", landed: "ok-text",
  "loitering-at-home": "ok-text",
};
function addEvent(ev) {
  if (state.loadingEvents) { state.heldEvents.push(ev); return; }  // after the page of history
  if (state.events.length && ev.seq <= state.events[state.events.length - 1].seq) return;
  state.events.push(ev);
  if (state.events.length > 200) state.events.shift();
  alerts.fromEvent(ev);
  const li = document.createElement("li");
  li.dataset.kind = ev.kind;
  const t = document.createElement("span");
  t.className = "t"; t.textContent = `${ev.time_s.toFixed(1)} s`;
  const k = document.createElement("span");
  k.className = EVENT_LEVEL[ev.kind] || "";
  k.textContent = `${ev.kind}: `;
  li.append(t, k, document.createTextNode(ev.message));
  $("#events").prepend(li);
  while ($("#events").children.length > 200) $("#events").lastChild.remove();
}

// ---- stale data: greyed, with its age, when the stream stops --------------------------------
function applyStale() {
  const stale = state.staleS !== null;
  document.body.classList.toggle("stale", stale);
  const badge = $("#link");
  if (!state.snapshot) {
    badge.textContent = state.connected ? "live" : "connecting…";
    badge.className = "badge bad";
  } else if (stale) {
    badge.textContent = `no data ${GcsPanel.duration(state.staleS)}`;
    badge.className = "badge bad";
  } else {
    badge.textContent = "live";
    badge.className = "badge ok";
  }
  const banner = $("#stale-banner");
  banner.hidden = !stale;
  if (stale) banner.textContent = `STALE: no data from the station for ${GcsPanel.duration(state.staleS)} — the map shows the last known state`;
  if (state.snapshot) renderPanel();
}
setInterval(() => {
  if (!state.snapshot) { applyStale(); return; }
  const age = (performance.now() - state.lastSnapWall) / 1000;
  const staleS = age > STALE_AFTER_S ? Math.floor(age) : null;
  if (staleS !== state.staleS) { state.staleS = staleS; applyStale(); }
}, 250);

// ---- the side panel --------------------------------------------------------------------
function select(id) {
  state.selected = state.selected === id ? null : id;
  renderPanel();
  const row = document.querySelector(`#vehicles tr[data-uav="${state.selected}"]`);
  if (row) row.scrollIntoView({ block: "nearest" });
}
window.gcsSelect = select;

function renderPanel() {
  const s = state.snapshot;
  if (!s) return;
  const P = GcsPanel;
  $("#phase").textContent = s.phase;
  $("#clock").textContent = `t = ${s.time_s.toFixed(0)} s · re-plans ${s.replans}`;
  const cv = s.convoy, left = Math.max(0, cv.route_length_m - cv.progress_m);
  const pct = cv.route_length_m > 0 ? Math.round((100 * cv.progress_m) / cv.route_length_m) : 0;
  $("#convoy-line").textContent = `convoy ${cv.speed_m_s.toFixed(1)} m/s · ${pct} % · ETA ${cv.arrived ? "arrived" : P.duration(left / Math.max(cv.cruise_speed_m_s, 0.1))}`;
  P.renderStatus(s, state.staleS);
  P.renderVehicles(s, state.staleS, state.selected, select);
  P.renderDecision(s.last_decision, shown);
  P.renderThreats(s, api, shown);
  P.renderRoute(s.convoy.original_route.coordinates, api, confirmAction, shown);
}

// ---- operator input: look (default), report a threat (preview pin first), add a waypoint ----
function mode() { return document.querySelector("input[name=mode]:checked").value; }
function syncMode() {
  document.body.className = document.body.className.replace(/\bmode-\S+/g, "").trim();
  document.body.classList.add(`mode-${mode()}`);
  if (mode() !== "threat") cancelPin();
}
for (const r of document.querySelectorAll("input[name=mode]")) r.addEventListener("change", syncMode);
syncMode();

function cancelPin() { state.pin = null; $("#pin-form").hidden = true; }
function placePin(sx, sy, geo) {
  state.pin = geo;
  const form = $("#pin-form"), wrap = $("#map-wrap");
  $("#pin-where").textContent = `${geo.lat_deg.toFixed(6)}, ${geo.lon_deg.toFixed(6)}`;
  $("#pin-note").value = "";
  form.hidden = false;
  form.style.left = `${Math.min(sx + 14, wrap.clientWidth - 260)}px`;
  form.style.top = `${Math.min(sy + 14, wrap.clientHeight - 130)}px`;
  $("#pin-note").focus();
}
$("#pin-cancel").addEventListener("click", cancelPin);
document.addEventListener("keydown", (e) => { if (e.key === "Escape") cancelPin(); });
$("#pin-form").addEventListener("submit", async (e) => {
  e.preventDefault();
  if (!state.pin) return;
  const note = $("#pin-note").value.trim();
  const key = `dash-${Date.now()}-${Math.random().toString(36).slice(2)}`;
  const body = { ...state.pin, ...(note ? { note } : {}) };
  try {
    await api("POST", "/api/threats", body, { headers: { "Idempotency-Key": key } });
    cancelPin();
  } catch (err) { /* shown; the pin stays for another try */ }
});

$("#map").addEventListener("click", async (e) => {
  if (map.moved || !state.mission) return;
  const r = $("#map").getBoundingClientRect();
  const sx = e.clientX - r.left, sy = e.clientY - r.top;
  const local = map.screenToLocal(sx, sy);
  const geo = map.toGeo(local.x, local.y);
  const m = mode();
  if (m === "look") {
    const hit = map.pick(state.snapshot, sx, sy);
    state.selected = hit;
    renderPanel();
    const row = hit && document.querySelector(`#vehicles tr[data-uav="${hit}"]`);
    if (row) row.scrollIntoView({ block: "nearest" });
  } else if (m === "threat") {
    placePin(sx, sy, geo);
  } else if (m === "waypoint") {
    await api("POST", "/api/convoy/route/waypoints", geo).catch(() => {});
  }
});

for (const b of document.querySelectorAll("button[data-command]")) {
  b.addEventListener("click", async () => {
    if (b.dataset.command === "return-all" && !(await confirmAction(
      "Return ALL UAVs to launch? The convoy loses its protection; the escort cannot be resumed from here.", "Return all"))) return;
    api("POST", "/api/mission/commands", { command: b.dataset.command }).catch(() => {});
  });
}

function frame() {
  if (!state.resetting) map.draw(state.snapshot, { selected: state.selected, stale: state.staleS, pin: state.pin });
  requestAnimationFrame(frame);
}

let tokenShown = false;
async function start() {
  if (!tokenShown) { showTokenState(); tokenShown = true; }
  applyStale();
  try {
    state.mission = await api("GET", "/api/mission", undefined, { quiet: true });
  } catch (err) {
    if (err.status !== 401) setTimeout(start, 1000);  // 503 / no answer: a station still starting
    return;
  }
  if (state.started) return;
  state.started = true;
  state.missionId = state.mission.mission_id || null;
  map.setMission(state.mission);
  connect();
  loadEvents();  // holds the stream's events until the history is in
  requestAnimationFrame(frame);
}
start();
