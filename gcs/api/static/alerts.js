// Alerts that stay until the operator acknowledges them (QGC-style). Two sources:
// * conditions read from every snapshot (link lost, team below minimum, fuel reserve, a threat
//   awaiting the verdict or not inspected in time, a vehicle taken over): raised while true,
//   shown as "resolved" when they end, and kept until acknowledged;
// * events (geofence clamps, vehicle errors, a station restart): raised once, kept until acked.
"use strict";

class GcsAlerts {
  constructor(box) {
    this.box = box;
    this.items = new Map();  // key -> {key, level, text, since, active, acked, actions}
    this.levelPrefixes = ["link:", "team", "fuel:", "verdict:", "missed:", "takeover:"];
  }

  clear() { this.items.clear(); this.render(); }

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
        now.set(`fuel:${u.id}`, ["warn", `${u.id}: fuel reserve reached (${(u.fuel_left * 1000).toFixed(2)} g left of ${(u.fuel_capacity * 1000).toFixed(1)} g): returning to launch`]);
      }
      if (u.taken_over) {
        const release = { label: "Release to station", fn: () => api("POST", `/api/fleet/${u.id}/release`).catch(() => {}) };
        now.set(`takeover:${u.id}`, ["critical", `${u.id} taken over (a pilot or the autopilot's failsafe): the station does not command it`, [release]]);
      }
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
      if (a.active && !now.has(key) && this.levelPrefixes.some((p) => key.startsWith(p))) this.resolve(key);
    }
  }

  fromEvent(ev) {
    const d = ev.data || {};
    if (ev.kind === "geofence-clamped") this.raise(`geofence:${d.uav_id || d.vehicle_id || ev.seq}`, "warn", ev.message, ev.time_s);
    else if (ev.kind === "vehicle-error") this.raise(`error:${ev.seq}`, "warn", ev.message, ev.time_s);
    else if (ev.kind === "takeover") this.raise(`takeover-ev:${d.uav_id || ev.seq}`, "critical", ev.message, ev.time_s);
    else if (ev.kind === "released") this.resolve(`takeover-ev:${d.uav_id || ""}`, "released to the station");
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
