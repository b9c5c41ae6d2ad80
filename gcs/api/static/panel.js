// The side panel and the status line: vehicle list, honest status, threats in the operator's
// words, the latest decision in a sentence, the route. Pure rendering from a snapshot.
"use strict";

function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) if (v !== undefined && v !== null) e.setAttribute(k, v);
  for (const c of children) if (c !== undefined && c !== null && c !== "") e.append(c);
  return e;
}
// a cost the API sends as null is not finite (an unreachable UAV): shown as ∞
const fmt = (x, d = 1, scale = 1) => (x === null || x === undefined ? "∞" : (Number(x) * scale).toFixed(d));
const grams = (kg, d = 2) => `${(kg * 1000).toFixed(d)} g`;
function duration(s) {
  if (s === null || s === undefined || !isFinite(s)) return "–";
  s = Math.max(0, Math.round(s));
  return s < 90 ? `${s} s` : `${Math.floor(s / 60)}:${String(s % 60).padStart(2, "0")} min`;
}

// ---- the status line: coverage now, over the last minute, team vs the chapter's minimum ------
const FORMED = new Set(["escorting", "holding"]);
function statusOf(s, staleS) {
  const p = s.protection;
  if (staleS !== null) {
    return { cls: "grey", text: `no data from the station for ${duration(staleS)}: coverage unknown (last known: ${p.covered_now ? "covered" : "NOT covered"})` };
  }
  if (!FORMED.has(s.phase)) {
    const why = s.phase === "idle" ? "waiting for Start escort" : s.phase === "launching" ? "team forming (UAVs launching)" : s.phase;
    return { cls: "grey", text: `no team yet · ${why} · ${p.covered_now ? "a UAV over the convoy now" : "convoy not covered now"}` };
  }
  const frac = p.covered_last_min_frac;
  const minute = frac === null || frac === undefined ? "last minute –" : `${Math.round(100 * frac)} % covered over the last minute`;
  const team = `team ${p.team_present} of ${p.team_needed} needed (${p.mode})`;
  const now = p.covered_now ? "covered now" : "NOT covered now";
  const short = p.team_present < p.team_needed;
  // red: not covered now; amber: below the minimum team or gaps in the last minute; green: none
  let cls = "green";
  if (!p.covered_now) cls = "red";
  else if (short || (frac !== null && frac !== undefined && frac < 0.95)) cls = "amber";
  const gap = p.team_needed - p.team_present;
  const note = short ? ` · ${gap} UAV${gap > 1 ? "s" : ""} short of the chapter's minimum: gaps expected` : "";
  return { cls, text: `${now} · ${minute} · ${team}${note}` };
}

function renderStatus(s, staleS) {
  const st = statusOf(s, staleS);
  const box = document.querySelector("#status");
  box.className = `status ${st.cls}`;
  box.textContent = st.text;
  box.dataset.level = st.cls;
}

// ---- the vehicle list (QGC style): one row per UAV, one for the convoy ---------------------
const KIND_ICON = { plane: "✈", copter: "✚", rover: "▣" };
// Rows are built once per vehicle and updated in place: a row under the mouse stays the same
// element, so a click on it always lands (a list re-built at 10 Hz loses clicks).
const CELLS = ["id", "mode", "armed", "fuel-cell", "alt", "speed", "link", "task"];
let rowCache = { key: "", rows: new Map() };

function setText(node, text) { if (node.textContent !== text) node.textContent = text; }
function setAttr(node, name, value) { if (node.getAttribute(name) !== value) node.setAttribute(name, value); }

// the task column: where the UAV goes and when it gets there ("→ T1, 23 s")
function taskText(u) {
  if (u.taken_over) return "TAKEN OVER (pilot / failsafe)";
  const eta = u.task_eta_s === null || u.task_eta_s === undefined ? "" : `, ${duration(u.task_eta_s)}`;
  if ((u.role === "dispatched" || u.role === "returning") && u.task_target) return `→ ${u.task_target}${eta}`;
  if (u.role === "inspecting" && u.task_target) return `inspecting ${u.task_target}${eta ? `${eta} left` : ""}`;
  if (u.role === "escorting") return "escorting";
  return u.task || u.role;
}

function newRow(id, onSelect) {
  const tr = el("tr", { "data-uav": id }, ...CELLS.map((c) => el("td", { class: c })));
  const idCell = tr.querySelector("td.id");
  idCell.append(el("span", { class: "kind" }), el("span", { class: "dot" }), el("span", { class: "name" }, id));
  const fill = el("span", {}), mark = el("i", {});
  tr.querySelector("td.fuel-cell").append(el("span", { class: "fuel" }, el("span", { class: "bar" }, fill, mark), el("span", { class: "pct" })));
  tr.addEventListener("click", () => onSelect(id));
  return tr;
}

function updateUavRow(tr, u, staleS, selected) {
  const q = (sel) => tr.querySelector(sel);
  setAttr(tr, "class", [u.id === selected ? "selected" : "", u.link_ok ? "" : "lost"].join(" ").trim());
  setAttr(tr, "title", `${u.id} (${u.kind}) · ${u.role} · layer ${u.altitude_layer_m} m`);
  setText(q(".kind"), KIND_ICON[u.kind] || "?"); setAttr(q(".kind"), "title", u.kind);
  setAttr(q(".dot"), "class", `dot role-${u.link_ok ? u.role : "lost"}`);
  setText(q("td.mode"), u.mode);
  setText(q("td.armed"), u.armed === null || u.armed === undefined ? "–" : u.armed ? (u.in_air ? "air" : "armed") : "disarmed");
  // fuel left against the capacity, with the reserve marked
  const cap = u.fuel_capacity || 1e-12;
  const leftFrac = Math.max(0, Math.min(1, u.fuel_left / cap));
  const reserveFrac = u.fuel_reserve !== undefined && u.fuel_reserve !== null ? u.fuel_reserve / cap : 0.1;
  const fill = q(".bar > span"), mark = q(".bar > i");
  setAttr(fill, "class", leftFrac <= reserveFrac ? "reserve" : leftFrac <= reserveFrac + 0.15 ? "low" : "");
  const width = `${(100 * leftFrac).toFixed(1)}%`;
  if (fill.style.width !== width) fill.style.width = width;  // CSSOM: CSP-safe
  mark.style.left = `${(100 * reserveFrac).toFixed(1)}%`;
  setText(q(".pct"), `${Math.round(100 * leftFrac)}%`);
  const batt = u.battery_remaining_frac === null || u.battery_remaining_frac === undefined
    ? "" : ` · battery ${Math.round(100 * u.battery_remaining_frac)} %`;
  setAttr(q(".fuel"), "title", `${grams(u.fuel_left, 2)} left of ${grams(u.fuel_capacity, 1)} (used ${grams(u.fuel_used, 2)}; returns to launch at ${grams(u.fuel_reserve || 0, 1)} left)${batt}`);
  setText(q("td.alt"), u.altitude_m.toFixed(1));
  setText(q("td.speed"), u.speed_m_s.toFixed(1));
  // the link and the age of its last message (counting on while the stream is stale)
  const age = u.telemetry_age_s === null || u.telemetry_age_s === undefined ? null : u.telemetry_age_s + (staleS || 0);
  const ageText = age === null ? "–" : `${age.toFixed(age < 10 ? 1 : 0)} s`;
  const link = q("td.link");
  setText(link, u.link_ok ? `ok ${ageText}` : `LOST ${ageText}`);
  setAttr(link, "class", `link ${!u.link_ok ? "bad-text" : age > 1.5 || staleS !== null ? "warn-text" : "ok-text"}`);
  const task = q("td.task");
  setText(task, taskText(u));
  setAttr(task, "title", `${u.role}: ${u.task || ""}`);
}

function updateConvoyRow(tr, cv, staleS, selected) {
  const q = (sel) => tr.querySelector(sel);
  setAttr(tr, "class", `rover${selected === "convoy" ? " selected" : ""}`);
  setText(q(".kind"), KIND_ICON.rover);
  setText(q(".name"), cv.rover_ids.join(", "));
  const left = Math.max(0, cv.route_length_m - cv.progress_m);
  const pct = cv.route_length_m > 0 ? Math.round((100 * cv.progress_m) / cv.route_length_m) : 0;
  const what = cv.arrived ? "arrived" : cv.holding ? "holding" : `${pct} % · ${Math.round(left)} m left, ETA ${duration(left / Math.max(cv.cruise_speed_m_s, 0.1))}`;
  setText(q("td.mode"), cv.holding ? "HOLD" : cv.arrived ? "–" : "AUTO");
  setText(q("td.armed"), "–");
  q(".bar").style.visibility = "hidden";
  setText(q(".pct"), "");
  setText(q("td.alt"), "0");
  setText(q("td.speed"), cv.speed_m_s.toFixed(1));
  setText(q("td.link"), staleS !== null ? "stale" : "–");
  setText(q("td.task"), what);
  setAttr(q("td.task"), "title", `convoy: ${what}`);
}

function renderVehicles(s, staleS, selected, onSelect) {
  const body = document.querySelector("#vehicles tbody");
  const key = JSON.stringify([s.mission_id, s.uavs.map((u) => u.id)]);
  if (rowCache.key !== key || body.children.length !== s.uavs.length + 1) {
    rowCache = { key, rows: new Map() };
    for (const u of s.uavs) rowCache.rows.set(u.id, newRow(u.id, onSelect));
    rowCache.rows.set("convoy", newRow("convoy", onSelect));
    body.replaceChildren(...rowCache.rows.values());
  }
  for (const u of s.uavs) updateUavRow(rowCache.rows.get(u.id), u, staleS, selected);
  updateConvoyRow(rowCache.rows.get("convoy"), s.convoy, staleS, selected);
}

// ---- threats in the operator's words, with the reason a threat waits -----------------------
const OPEN = new Set(["reported", "detected", "assigned", "inspecting"]);
function threatWords(t, uavs) {
  const u = t.assigned_uav_id && uavs[t.assigned_uav_id];
  switch (t.state) {
    case "reported": return "reported, not yet in range";
    case "detected": return "detected: waiting for a UAV";
    case "assigned": return `${t.assigned_uav_id} on its way${u && u.task_eta_s !== null && u.task_eta_s !== undefined ? `, ${duration(u.task_eta_s)}` : ""}`;
    case "inspecting": return t.awaiting_verdict ? "inspected: awaiting your verdict" : `${t.assigned_uav_id} inspecting${u && u.task_eta_s ? ` (${duration(u.task_eta_s)} left)` : ""}`;
    case "cleared": return "cleared";
    case "persistent": return "persistent: the route keeps out of it";
    case "not-inspected-in-time": return "not inspected in time: no UAV could reach it first";
    case "avoided-by-replan": return "avoided by the re-planned route";
    case "withdrawn": return "withdrawn";
    default: return t.state;
  }
}

function renderThreats(s, api, shown) {
  const key = JSON.stringify(s.threats.map((t) => [t.id, t.state, t.assigned_uav_id, t.awaiting_verdict, t.waiting_reason]));
  if (shown.threats === key) return;
  shown.threats = key;
  const box = document.querySelector("#threats");
  if (!s.threats.length) { box.className = "muted"; box.replaceChildren("none"); return; }
  box.className = "";
  const uavs = Object.fromEntries(s.uavs.map((u) => [u.id, u]));
  const sorted = [...s.threats].sort((a, b) => (b.awaiting_verdict - a.awaiting_verdict) || (OPEN.has(b.state) - OPEN.has(a.state)) || b.reported_at_s - a.reported_at_s);
  box.replaceChildren(...sorted.slice(0, 30).map((t) => {
    const div = el("div", { class: `threat${t.awaiting_verdict ? " waiting-operator" : ""}`, "data-threat": t.id, "data-state": t.state },
      el("span", {}, `${t.id} `), el("span", { class: "state" }, threatWords(t, uavs)),
      t.waiting_reason ? el("div", { class: "why" }, t.waiting_reason) : "",
      t.note ? el("div", { class: "muted" }, `note: ${t.note}`) : "");
    if (OPEN.has(t.state)) {
      const act = (label, fn, title) => { const b = el("button", { title }, label); b.addEventListener("click", fn); return b; };
      div.append(el("div", {},
        act("Cleared", () => api("POST", `/api/threats/${t.id}/inspection`, { persistent: false }).catch(() => {}), "the inspection found nothing"),
        act("Persistent", () => api("POST", `/api/threats/${t.id}/inspection`, { persistent: true }).catch(() => {}), "it stays: re-plan the route around it"),
        act("Withdraw", () => api("DELETE", `/api/threats/${t.id}`).catch(() => {}), "the report was a mistake")));
    }
    return div;
  }));
}

// ---- the latest decision: a sentence first, the table below ---------------------------------
function decisionSentence(d) {
  if (!d.chosen_uav_id) return `No UAV can inspect threat ${d.threat_id} in time.`;
  const p1 = d.policy === "P1";
  const metric = (c) => (p1 ? c.projected_max_fuel_if_chosen : c.projected_fuel_if_chosen);
  const chosen = d.costs.find((c) => c.uav_id === d.chosen_uav_id);
  const others = d.costs.filter((c) => c.uav_id !== d.chosen_uav_id).map(metric).filter((x) => x !== null);
  const what = p1 ? "lowest team maximum of fuel after the inspection" : "lowest fuel after the inspection";
  let vs = "";
  if (others.length) {
    const lo = Math.min(...others), hi = Math.max(...others);
    vs = ` vs ${lo === hi ? fmt(lo, 2, 1000) : `${fmt(lo, 2, 1000)}-${fmt(hi, 2, 1000)}`} g`;
  }
  const cannot = d.costs.filter((c) => !c.can_reach_in_time).map((c) => c.uav_id);
  const reach = cannot.length ? `${cannot.join(", ")} cannot reach it in time` : "all can reach it in time";
  return `${d.chosen_uav_id} → ${d.threat_id}: ${what}, ${chosen ? fmt(metric(chosen), 2, 1000) : "?"} g${vs}; ${reach}.`;
}

function renderDecision(d, shown) {
  if (!d || shown.decision === d.id) return;
  shown.decision = d.id;
  const rows = d.costs.map((c) => el("tr", { class: c.uav_id === d.chosen_uav_id ? "chosen" : "" },
    el("td", {}, c.uav_id), el("td", {}, fmt(c.fuel_now, 2, 1000)), el("td", {}, fmt(c.time_to_clear_s)),
    el("td", {}, fmt(c.projected_fuel_if_chosen, 2, 1000)), el("td", {}, fmt(c.projected_max_fuel_if_chosen, 2, 1000)),
    el("td", {}, c.can_reach_in_time ? "yes" : "no")));
  const box = document.querySelector("#decision");
  box.className = "";
  box.replaceChildren(
    el("div", { class: "sentence" }, decisionSentence(d)),
    el("div", { class: "muted" }, `${d.id} at ${d.time_s.toFixed(1)} s, policy ${d.policy}: ${d.reason}`),
    el("table", {}, el("tr", {}, el("th", {}, "UAV"),
      el("th", { title: "f_i: fuel this UAV has used so far" }, "f now g"),
      el("th", { title: "T_i: time to fly to the threat at Va, inspect it, and fly back to the convoy" }, "T_i s"),
      el("th", { title: "P (Lemma 3.1): this UAV's fuel after the inspection, f_i + Q(Va)·T_i; the lowest is chosen" }, "P g"),
      el("th", { title: "P1 (Eq. 24): the team's largest fuel if this UAV is chosen; the lowest is chosen when P is not certified" }, "P1 g"),
      el("th", { title: "reaches the threat before the convoy does" }, "in time")), ...rows));
}

function renderRoute(coords, api, confirmFn, shown) {
  const key = JSON.stringify(coords);
  if (shown.route === key) return;
  shown.route = key;
  document.querySelector("#route").replaceChildren(...coords.map((c, i) => {
    const b = el("button", { title: `remove waypoint W${i} (asks first)` }, "×");
    b.addEventListener("click", async () => {
      if (await confirmFn(`Remove waypoint W${i} (${c[1].toFixed(5)}, ${c[0].toFixed(5)}) from the convoy's route? The route is re-planned and uploaded to the rovers.`, "Remove")) {
        api("DELETE", `/api/convoy/route/waypoints/${i}`).catch(() => {});
      }
    });
    return el("div", { class: "waypoint", "data-index": String(i) }, `W${i} ${c[1].toFixed(5)}, ${c[0].toFixed(5)} `, b);
  }));
}

window.GcsPanel = { el, fmt, duration, statusOf, renderStatus, renderVehicles, renderThreats, renderDecision, renderRoute, decisionSentence, OPEN };
