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
  let cls = "green";
  if (short) cls = "amber";
  else if (!p.covered_now || (frac !== null && frac !== undefined && frac < 0.95)) cls = "red";
  const note = short ? ` · ${p.team_needed - p.team_present} UAV short of the chapter's minimum: gaps expected` : "";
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
function fuelCell(u) {
  const cap = u.fuel_capacity || 1e-12;
  const leftFrac = Math.max(0, Math.min(1, u.fuel_left / cap));
  const reserveFrac = u.fuel_reserve !== undefined && u.fuel_reserve !== null ? u.fuel_reserve / cap : 0.1;
  const fill = el("span", { class: leftFrac <= reserveFrac ? "reserve" : leftFrac <= reserveFrac + 0.15 ? "low" : "" });
  fill.style.width = `${(100 * leftFrac).toFixed(1)}%`;  // CSSOM: CSP-safe
  const mark = el("i", {});
  mark.style.left = `${(100 * reserveFrac).toFixed(1)}%`;
  const batt = u.battery_remaining_frac === null || u.battery_remaining_frac === undefined
    ? "" : ` · batt ${Math.round(100 * u.battery_remaining_frac)} %`;
  return el("span", {
    class: "fuel", "data-fuel-left": u.fuel_left,
    title: `${grams(u.fuel_left, 2)} left of ${grams(u.fuel_capacity, 1)} (used ${grams(u.fuel_used, 2)}; returns to launch at ${grams(u.fuel_reserve || 0, 1)} left)${batt}`,
  }, el("span", { class: "bar" }, fill, mark), `${Math.round(100 * leftFrac)}%`);
}
function linkCell(u, staleS) {
  const age = u.telemetry_age_s;
  const extra = staleS !== null ? staleS : 0;
  const ageText = age === null || age === undefined ? "–" : `${(age + extra).toFixed(age + extra < 10 ? 1 : 0)} s`;
  if (!u.link_ok) return el("span", { class: "bad-text" }, `LOST ${ageText}`);
  return el("span", { class: age > 1.5 || staleS !== null ? "warn-text" : "ok-text" }, `ok ${ageText}`);
}
// the task column: where the UAV goes and when it gets there ("→ T1, 23 s")
function taskText(u) {
  if (u.taken_over) return "TAKEN OVER (pilot / failsafe)";
  const eta = u.task_eta_s === null || u.task_eta_s === undefined ? "" : `, ${duration(u.task_eta_s)}`;
  if ((u.role === "dispatched" || u.role === "returning") && u.task_target) return `→ ${u.task_target}${eta}`;
  if (u.role === "inspecting" && u.task_target) return `inspecting ${u.task_target}${eta ? `${eta} left` : ""}`;
  if (u.role === "escorting") return "escorting";
  return u.task || u.role;
}

function renderVehicles(s, staleS, selected, onSelect) {
  const body = document.querySelector("#vehicles tbody");
  const rows = s.uavs.map((u) => {
    const armed = u.armed === null || u.armed === undefined ? "–" : u.armed ? (u.in_air ? "air" : "armed") : "disarmed";
    const tr = el("tr", {
      "data-uav": u.id, class: [u.id === selected ? "selected" : "", u.link_ok ? "" : "lost"].join(" ").trim(),
      title: `${u.id} (${u.kind}) · layer ${u.altitude_layer_m} m · heading ${Math.round(u.heading_deg)}°`,
    },
    el("td", { class: "id" }, el("span", { class: "kind", title: u.kind }, KIND_ICON[u.kind] || "?"),
      el("span", { class: `dot role-${u.link_ok ? u.role : "lost"}`, title: u.role }), u.id),
    el("td", { class: "mode" }, u.mode),
    el("td", { class: "armed" }, armed),
    el("td", { class: "fuel-cell" }, fuelCell(u)),
    el("td", { class: "alt" }, u.altitude_m.toFixed(1)),
    el("td", { class: "speed" }, u.speed_m_s.toFixed(1)),
    el("td", { class: "link" }, linkCell(u, staleS)),
    el("td", { class: "task", title: `${u.role}: ${u.task || ""}` }, taskText(u)));
    tr.addEventListener("click", () => onSelect(u.id));
    return tr;
  });
  const cv = s.convoy;
  const left = Math.max(0, cv.route_length_m - cv.progress_m);
  const pct = cv.route_length_m > 0 ? Math.round((100 * cv.progress_m) / cv.route_length_m) : 0;
  const what = cv.arrived ? "arrived" : cv.holding ? "holding" : `${pct} % · ${Math.round(left)} m left, ETA ${duration(left / Math.max(cv.cruise_speed_m_s, 0.1))}`;
  const rover = el("tr", { "data-uav": "convoy", class: `rover ${selected === "convoy" ? "selected" : ""}` },
    el("td", {}, el("span", { class: "kind", title: "rover" }, KIND_ICON.rover), el("span", { class: "dot" }), cv.rover_ids.join(", ")),
    el("td", {}, cv.holding ? "HOLD" : cv.arrived ? "–" : "AUTO"), el("td", {}, "–"), el("td", {}, "–"),
    el("td", {}, "0"), el("td", { class: "speed" }, cv.speed_m_s.toFixed(1)), el("td", {}, staleS !== null ? "stale" : "–"),
    el("td", { title: what }, what));
  rover.addEventListener("click", () => onSelect("convoy"));
  rows.push(rover);
  body.replaceChildren(...rows);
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
