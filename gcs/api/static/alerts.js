// Alerts that stay until the operator acknowledges them (QGC-style). Two sources:
// * conditions read from every snapshot (link lost, team below minimum, fuel reserve, a threat
//   awaiting the verdict or not inspected in time, a vehicle taken over): raised while true,
//   shown as "resolved" when they end, and kept until acknowledged;
// * events (vehicle errors, a station restart): raised once, kept until acked;
// * geofence clamps (events, at most one per UAV per 10 s while its setpoints are pulled in):
//   raised by the first, active while they keep coming, resolved after GEOFENCE_QUIET_S of
//   mission time without one; so one acknowledged while it lasts comes back if it happens again.
"use strict";

const GEOFENCE_QUIET_S = 25;  // mission seconds without a clamp: that UAV's clamping has ended
const RESOLVED_NOTE = { "link:": "link back", "fuel:": "on the ground", "geofence:": "no clamp since" };

class GcsAlerts {
  constructor(box) {
    this.box = box;
    this.items = new Map();  // key -> {key, level, text, since, active, acked, actions}
    this.levelPrefixes = ["link:", "team", "fuel:", "verdict:", "missed:", "takeover:"];
    this.clamps = new Map();  // uav id -> {count, last} of its geofence clamps (mission time)
  }

  clear() { this.items.clear(); this.clamps.clear(); this.render(); }

  raise(key, level, text, since, actions) {
    const a = this.items.get(key);
    if (a && a.active) {
      const same = a.text === text && a.level === level;
      a.text = text; a.level = level; a.actions = actions || a.actions;
      if (!same) this.render();
      return;
    }
    this.items.set(key, { key, level, text, since, active: true, acked: false, actions: actions || [] });
    this.render();
  }

  resolve(key, note) {
    const a = this.items.get(key);
    if (!a || !a.active) return;
    if (a.acked) { this.items.delete(key); } else { a.active = false; a.resolvedNote = note || "resolved"; }
    this.render();
  }

  ack(key) {
    const a = this.items.get(key);
    if (!a) return;
    if (a.active) a.acked = true; else this.items.delete(key);
    this.render();
  }

  // The level-triggered conditions of one snapshot.
  fromSnapshot(s, api) {
    const now = new Map();
    const formed = s.phase === "escorting" || s.phase === "holding";
    for (const u of s.uavs) {
      if (!u.link_ok) now.set(`link:${u.id}`, ["critical", `${u.id}: link lost (last message ${u.telemetry_age_s === null || u.telemetry_age_s === undefined ? "?" : u.telemetry_age_s.toFixed(1)} s ago): out of protection and dispatch`]);
      if (u.fuel_reserve !== undefined && u.fuel_reserve !== null && u.in_air && u.fuel_left <= u.fuel_reserve) {
        // a steady text (the fuel left is in the vehicle list): re-drawn only when it changes
        const g = (kg, d) => `${(kg * 1000).toFixed(d)} g`;
        now.set(`fuel:${u.id}`, ["warn", `${u.id}: fuel reserve reached (${g(u.fuel_reserve, 2)} or less left of ${g(u.fuel_capacity, 1)}): returning to launch`]);
      }
      if (u.taken_over) {
        const release = { label: "Release to station", fn: () => api("POST", `/api/fleet/${u.id}/release`).catch(() => {}) };
        now.set(`takeover:${u.id}`, ["critical", `${u.id} taken over (a pilot or the autopilot's failsafe): the station does not command it`, [release]]);
      }
    }
    for (const rid of (s.convoy && s.convoy.taken_over) || []) {
      const release = { label: "Release to station", fn: () => api("POST", `/api/convoy/rovers/${rid}/release`).catch(() => {}) };
      now.set(`takeover:${rid}`, ["critical", `convoy rover ${rid} taken over (its driver, another ground station or its failsafe): the station does not command it`, [release]]);
    }
    const p = s.protection;
    if (formed && p.team_present < p.team_needed) {
      now.set("team", ["warn", `team below the chapter's minimum: ${p.team_present} of ${p.team_needed} UAVs for ${p.mode} protection; the convoy is uncovered at times`]);
    }
    for (const t of s.threats) {
      if (t.awaiting_verdict) now.set(`verdict:${t.id}`, ["warn", `threat ${t.id} inspected: give your verdict (Cleared or Persistent in the threat list)`]);
      if (t.state === "not-inspected-in-time") now.set(`missed:${t.id}`, ["critical", `threat ${t.id} cannot be inspected in time: no UAV reaches it before the convoy; its route keeps out of it`]);
    }
    for (const [key, [level, text, actions]] of now) this.raise(key, level, text, s.time_s, actions);
    for (const [key, a] of this.items) {
      const prefix = this.levelPrefixes.find((p) => key.startsWith(p));
      if (a.active && !now.has(key) && prefix) this.resolve(key, RESOLVED_NOTE[prefix]);
    }
    for (const [uav, c] of this.clamps) {
      if (s.time_s - c.last > GEOFENCE_QUIET_S) {
        this.clamps.delete(uav);
        this.resolve(`geofence:${uav}`, `${RESOLVED_NOTE["geofence:"]} ${c.last.toFixed(0)} s`);
      }
    }
  }

  // A geofence clamp of one UAV: which UAV, what was done, how often, where the setpoint was.
  geofenceClamp(ev) {
    const d = ev.data || {};
    const uav = d.uav_id || d.vehicle_id || `#${ev.seq}`;
    const key = `geofence:${uav}`;
    const a = this.items.get(key);
    const c = (a && a.active && this.clamps.get(uav)) || { count: 0, last: ev.time_s };
    c.count += 1; c.last = Math.max(c.last, ev.time_s);
    this.clamps.set(uav, c);
    const where = typeof d.x_m === "number" && typeof d.y_m === "number"
      ? `at (${d.x_m.toFixed(0)} m, ${d.y_m.toFixed(0)} m)` : "";
    const times = c.count > 1 ? `${c.count} times, last at ${c.last.toFixed(0)} s` : "";
    const more = [where, times].filter(Boolean).join("; ");
    this.raise(key, "warn", `geofence: ${ev.message}${more ? ` (${more})` : ""}`, ev.time_s);
  }

  fromEvent(ev) {
    const d = ev.data || {};
    if (ev.kind === "geofence-clamped") this.geofenceClamp(ev);
    else if (ev.kind === "vehicle-error") this.raise(`error:${ev.seq}`, "warn", ev.message, ev.time_s);
    else if (ev.kind === "takeover") this.raise(`takeover-ev:${d.uav_id || d.vehicle_id || ev.seq}`, "critical", ev.message, ev.time_s);
    else if (ev.kind === "released") this.resolve(`takeover-ev:${d.uav_id || d.vehicle_id || ""}`, "released to the station");
  }

  render() {
    const shown = [...this.items.values()].filter((a) => !(a.active && a.acked));
    const order = { critical: 0, warn: 1, info: 2 };
    shown.sort((a, b) => (b.active - a.active) || order[a.level] - order[b.level] || a.since - b.since);
    this.box.replaceChildren(...shown.map((a) => {
      const div = document.createElement("div");
      div.className = `alert ${a.level}${a.active ? "" : " resolved"}`;
      div.dataset.key = a.key;
      const t = document.createElement("span");
      t.className = "t"; t.textContent = `${(a.since || 0).toFixed(0)} s`;
      const text = document.createElement("span");
      text.className = "text";
      text.textContent = a.active ? a.text : `${a.text} — ${a.resolvedNote}`;
      text.title = text.textContent;
      div.append(t, text);
      for (const act of a.actions || []) {
        const b = document.createElement("button");
        b.textContent = act.label; b.className = "primary";
        b.addEventListener("click", act.fn);
        div.append(b);
      }
      const ack = document.createElement("button");
      ack.textContent = "Acknowledge"; ack.className = "ack";
      ack.addEventListener("click", () => this.ack(a.key));
      div.append(ack);
      return div;
    }));
  }
}

window.GcsAlerts = GcsAlerts;
