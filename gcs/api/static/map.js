// The map: a scaled plane (local metres east/north of the mission origin) with a grid and a
// scale bar; slippy-map tiles underneath only when the server has a tile URL configured.
"use strict";

const EARTH_R_M = 6378137.0;
const ROLE_COLOURS = {
  escorting: "#4ea1ff", dispatched: "#f5a524", inspecting: "#c27cff", returning: "#30c8c8",
  lost: "#8b98a5", "returning-to-launch": "#8b98a5", standby: "#5d6b78", launching: "#9fb3c8",
};
const THREAT_STYLE = {
  reported: { colour: "#f5a524", fill: false }, detected: { colour: "#f5a524", fill: true },
  assigned: { colour: "#ffd84d", fill: true }, inspecting: { colour: "#c27cff", fill: true },
  cleared: { colour: "#2fbf71", fill: false }, persistent: { colour: "#e5484d", fill: true },
  "not-inspected-in-time": { colour: "#a8323a", fill: true },
  "avoided-by-replan": { colour: "#e5484d", fill: false }, withdrawn: { colour: "#5d6b78", fill: false },
};

class GcsMap {
  constructor(canvas) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.origin = null;     // {lat_deg, lon_deg}
    this.centre = { x: 0, y: 0 };
    this.mPerPx = 2.0;
    this.tileUrl = null;
    this.tiles = new Map();
    this._fitted = false;
    this.follow = false;  // keep the convoy in the middle of the map
    this.onPan = null;
    this._installPanZoom();
  }

  setMission(mission) {
    this.origin = mission.origin;
    this.tileUrl = mission.tile_url;
    this.fence = mission.geofence.coordinates[0].map((c) => this.toLocal(c[1], c[0]));
    this.fenceAlt = [mission.geofence_min_alt_m, mission.geofence_max_alt_m];
    this.detectionRangeM = mission.detection_range_m || null;
  }

  refit() { this._fitted = false; }

  // Fit-to-mission: the geofence, the routes and the fleet.
  fitMission(snap) {
    const pts = [...(this.fence || [])];
    if (snap) {
      for (const c of snap.convoy.route.coordinates) pts.push(this.toLocal(c[1], c[0]));
      for (const u of snap.uavs) pts.push(this.toLocal(u.position.coordinates[1], u.position.coordinates[0]));
    }
    this.follow = false;
    if (this.onPan) this.onPan();
    this.fit(pts);
  }

  // The UAV (or "convoy") drawn within 16 px of a screen point, or null.
  pick(snap, sx, sy) {
    if (!snap) return null;
    let best = null, bestD = 16;
    const cands = snap.uavs.map((u) => [u.id, u.position.coordinates]);
    cands.push(["convoy", snap.convoy.position.coordinates]);
    for (const [id, c] of cands) {
      const p = this.pt(c), d = Math.hypot(p.x - sx, p.y - sy);
      if (d < bestD) { best = id; bestD = d; }
    }
    return best;
  }

  // The first view: the convoy's route with a margin (the whole geofence if there is none).
  fitOnce(snap) {
    if (this._fitted || !snap) return;
    const pts = snap.convoy.route.coordinates.map((c) => this.toLocal(c[1], c[0]));
    if (pts.length < 2) { this.fit(this.fence); } else {
      const xs = pts.map((p) => p.x), ys = pts.map((p) => p.y), m = 120;
      this.fit([{ x: Math.min(...xs) - m, y: Math.min(...ys) - m }, { x: Math.max(...xs) + m, y: Math.max(...ys) + m }]);
    }
    this._fitted = true;
  }

  // ---- projections: WGS84 <-> local metres (equirectangular about the origin) <-> screen ----
  toLocal(lat, lon) {
    const k = Math.PI / 180 * EARTH_R_M;
    return { x: (lon - this.origin.lon_deg) * k * Math.cos(this.origin.lat_deg * Math.PI / 180),
             y: (lat - this.origin.lat_deg) * k };
  }
  toGeo(x, y) {
    const k = Math.PI / 180 * EARTH_R_M;
    return { lat_deg: this.origin.lat_deg + y / k,
             lon_deg: this.origin.lon_deg + x / (k * Math.cos(this.origin.lat_deg * Math.PI / 180)) };
  }
  localToScreen(p) {
    const w = this.canvas.clientWidth, h = this.canvas.clientHeight;
    return { x: w / 2 + (p.x - this.centre.x) / this.mPerPx, y: h / 2 - (p.y - this.centre.y) / this.mPerPx };
  }
  screenToLocal(sx, sy) {
    const w = this.canvas.clientWidth, h = this.canvas.clientHeight;
    return { x: this.centre.x + (sx - w / 2) * this.mPerPx, y: this.centre.y - (sy - h / 2) * this.mPerPx };
  }
  toScreen(lat, lon) { return this.localToScreen(this.toLocal(lat, lon)); }
  pt(coords) { return this.localToScreen(this.toLocal(coords[1], coords[0])); }

  fit(points) {
    if (!points.length) return;
    const xs = points.map((p) => p.x), ys = points.map((p) => p.y);
    const minX = Math.min(...xs), maxX = Math.max(...xs), minY = Math.min(...ys), maxY = Math.max(...ys);
    this.centre = { x: (minX + maxX) / 2, y: (minY + maxY) / 2 };
    const w = Math.max(this.canvas.clientWidth, 100), h = Math.max(this.canvas.clientHeight, 100);
    this.mPerPx = Math.max((maxX - minX) / (w - 40), (maxY - minY) / (h - 40), 0.05);
  }

  _installPanZoom() {
    let drag = null;
    this.moved = false;
    this.canvas.addEventListener("mousedown", (e) => { drag = { x: e.clientX, y: e.clientY }; this.moved = false; });
    window.addEventListener("mouseup", () => { drag = null; });
    window.addEventListener("mousemove", (e) => {
      if (!drag) return;
      const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
      if (Math.abs(dx) + Math.abs(dy) > 3) this.moved = true;
      if (!this.moved) return;
      this.centre.x -= dx * this.mPerPx; this.centre.y += dy * this.mPerPx;
      this.follow = false;
      if (this.onPan) this.onPan();
      drag = { x: e.clientX, y: e.clientY };
    });
    this.canvas.addEventListener("wheel", (e) => {
      e.preventDefault();
      const r = this.canvas.getBoundingClientRect();
      const before = this.screenToLocal(e.clientX - r.left, e.clientY - r.top);
      this.mPerPx *= e.deltaY > 0 ? 1.2 : 1 / 1.2;
      this.mPerPx = Math.min(Math.max(this.mPerPx, 0.05), 200);
      const after = this.screenToLocal(e.clientX - r.left, e.clientY - r.top);
      this.centre.x += before.x - after.x; this.centre.y += before.y - after.y;
    }, { passive: false });
  }

  // ---- drawing ---------------------------------------------------------------------------
  draw(snap, opts) {
    const o = opts || {};
    const c = this.canvas, ctx = this.ctx, dpr = window.devicePixelRatio || 1;
    const w = c.clientWidth, h = c.clientHeight;
    if (c.width !== Math.round(w * dpr) || c.height !== Math.round(h * dpr)) {
      c.width = Math.round(w * dpr); c.height = Math.round(h * dpr);
    }
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, w, h);
    if (!this.origin) return;
    if (this.tileUrl) this._drawTiles(w, h);
    this._drawGrid(w, h);
    this._drawFence();
    if (!snap) return;
    this.fitOnce(snap);
    if (this.follow) {
      const c0 = snap.convoy.position.coordinates;
      this.centre = this.toLocal(c0[1], c0[0]);
    }
    this.labels = [];  // placed after everything else, without overlaps
    this.ctx.globalAlpha = o.stale !== null && o.stale !== undefined ? 0.45 : 1;
    this._drawHome();
    this._drawRoutes(snap.convoy);
    this._drawDetectionRange(snap);
    this._drawThreats(snap);
    this._drawConvoy(snap, o.selected === "convoy");
    this._drawReferences(snap);
    for (const u of snap.uavs) this._drawUav(u, snap.protection.camera_radius_m, o.selected === u.id);
    if (o.pin) this._drawPin(o.pin);
    this._placeLabels();
    this.ctx.globalAlpha = 1;
    this._drawScaleBar(w, h);
  }

  // ---- labels: each tried at a few offsets, dropped if it would cover one already placed ----
  _label(text, x, y, priority, colour) { this.labels.push({ text, x, y, priority, colour }); }
  _placeLabels() {
    const ctx = this.ctx, placed = [];
    ctx.font = "11px system-ui";
    this.labels.sort((a, b) => b.priority - a.priority);
    const offsets = [[9, -7], [9, 13], [-9, -7], [-9, 13], [0, -14], [0, 22]];
    for (const l of this.labels) {
      const w = ctx.measureText(l.text).width, h = 12;
      for (const [dx, dy] of offsets) {
        const x = dx >= 0 ? l.x + dx : l.x + dx - w, y = l.y + dy;
        const box = { x0: x - 1, y0: y - h + 2, x1: x + w + 1, y1: y + 3 };
        if (placed.some((b) => box.x0 < b.x1 && box.x1 > b.x0 && box.y0 < b.y1 && box.y1 > b.y0)) continue;
        placed.push(box);
        ctx.fillStyle = "#0d1218b0"; ctx.fillRect(box.x0, box.y0, box.x1 - box.x0, box.y1 - box.y0);
        ctx.fillStyle = l.colour || "#e6edf3"; ctx.fillText(l.text, x, y);
        break;
      }
    }
  }

  _drawHome() {
    const ctx = this.ctx, s = this.localToScreen({ x: 0, y: 0 });
    ctx.strokeStyle = "#e6edf3"; ctx.fillStyle = "#2fbf71"; ctx.lineWidth = 1.5;
    ctx.beginPath(); ctx.arc(s.x, s.y, 7, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
    ctx.fillStyle = "#0d1218"; ctx.font = "bold 10px system-ui"; ctx.fillText("H", s.x - 3.5, s.y + 3.5);
    this._label("home", s.x, s.y, 5, "#8fe3b2");
  }

  // The detection range D ahead of the convoy along the route it drives.
  _drawDetectionRange(snap) {
    const d = snap.detection_range_m || this.detectionRangeM;
    if (!d) return;
    const pts = snap.convoy.route.coordinates.map((c) => this.toLocal(c[1], c[0]));
    if (pts.length < 2) return;
    let s0 = snap.convoy.progress_m, s1 = s0 + d, acc = 0;
    const out = [];
    for (let i = 1; i < pts.length; i++) {
      const a = pts[i - 1], b = pts[i], seg = Math.hypot(b.x - a.x, b.y - a.y);
      if (seg <= 0) continue;
      const lo = Math.max(s0, acc), hi = Math.min(s1, acc + seg);
      if (hi > lo) {
        const p = (t) => ({ x: a.x + ((b.x - a.x) * (t - acc)) / seg, y: a.y + ((b.y - a.y) * (t - acc)) / seg });
        if (!out.length) out.push(p(lo));
        out.push(p(hi));
      }
      acc += seg;
    }
    if (out.length < 2) return;
    const ctx = this.ctx;
    ctx.strokeStyle = "#f5a52455"; ctx.lineWidth = 12; ctx.lineCap = "round";
    ctx.beginPath();
    out.forEach((q, i) => { const sc = this.localToScreen(q); i ? ctx.lineTo(sc.x, sc.y) : ctx.moveTo(sc.x, sc.y); });
    ctx.stroke(); ctx.lineCap = "butt";
    const end = this.localToScreen(out[out.length - 1]);
    ctx.strokeStyle = "#f5a524"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.arc(end.x, end.y, 5, 0, 2 * Math.PI); ctx.stroke();
    this._label(`D = ${Math.round(d)} m`, end.x, end.y, 4, "#f5a524");
  }

  // Each escort's protection reference (where the chapter's schedule wants it now) and, when
  // the snapshot carries one, its reference orbit (centre, radius, direction).
  _drawReferences(snap) {
    const ctx = this.ctx;
    const uavs = Object.fromEntries(snap.uavs.map((u) => [u.id, u]));
    for (const sl of snap.protection.slots || []) {
      const r = this.pt(sl.reference.coordinates), u = uavs[sl.uav_id];
      ctx.strokeStyle = "#9fb3c8aa"; ctx.lineWidth = 1;
      ctx.beginPath(); ctx.arc(r.x, r.y, 4, 0, 2 * Math.PI); ctx.stroke();
      if (u) {
        const p = this.pt(u.position.coordinates);
        ctx.setLineDash([2, 3]); ctx.beginPath(); ctx.moveTo(p.x, p.y); ctx.lineTo(r.x, r.y); ctx.stroke(); ctx.setLineDash([]);
      }
    }
    for (const u of snap.uavs) {
      const orbit = u.orbit || u.reference_orbit;
      if (!orbit) continue;
      const c = orbit.centre || orbit.center;
      const coords = c && (c.coordinates || c);
      const radius = orbit.radius_m;
      if (!coords || !radius) continue;
      const sc = this.pt(coords), rpx = radius / this.mPerPx;
      const colour = ROLE_COLOURS[u.role] || "#9fb3c8";
      ctx.strokeStyle = colour + "99"; ctx.lineWidth = 1.2; ctx.setLineDash([6, 4]);
      ctx.beginPath(); ctx.arc(sc.x, sc.y, rpx, 0, 2 * Math.PI); ctx.stroke(); ctx.setLineDash([]);
      // an arrowhead at the top of the circle shows the direction it is flown
      const cw = orbit.clockwise !== undefined ? orbit.clockwise : orbit.direction === "cw" || orbit.direction === "clockwise" || orbit.direction === 1;
      const dir = cw ? 1 : -1, ax = sc.x, ay = sc.y - rpx;
      ctx.fillStyle = colour;
      ctx.beginPath(); ctx.moveTo(ax + dir * 7, ay); ctx.lineTo(ax - dir * 2, ay - 5); ctx.lineTo(ax - dir * 2, ay + 5); ctx.closePath(); ctx.fill();
    }
  }

  _drawPin(geo) {
    const ctx = this.ctx, s = this.toScreen(geo.lat_deg, geo.lon_deg);
    ctx.fillStyle = "#f5a524"; ctx.strokeStyle = "#0d1218"; ctx.lineWidth = 1.5;
    ctx.beginPath(); ctx.moveTo(s.x, s.y); ctx.lineTo(s.x - 7, s.y - 16); ctx.arc(s.x, s.y - 18, 7, Math.PI * 0.83, Math.PI * 0.17);
    ctx.closePath(); ctx.fill(); ctx.stroke();
    this._label("new threat?", s.x, s.y - 10, 10, "#f5a524");
  }

  _niceStep(targetM) {
    const p = Math.pow(10, Math.floor(Math.log10(targetM)));
    for (const m of [1, 2, 5, 10]) if (m * p >= targetM) return m * p;
    return 10 * p;
  }

  _drawGrid(w, h) {
    const ctx = this.ctx, step = this._niceStep(this.mPerPx * 80);
    const a = this.screenToLocal(0, h), b = this.screenToLocal(w, 0);
    ctx.lineWidth = 1;
    for (let x = Math.ceil(a.x / step) * step; x <= b.x; x += step) {
      const s = this.localToScreen({ x, y: 0 }).x;
      ctx.strokeStyle = Math.abs(x) < 1e-6 ? "#33475c" : "#1c2631";
      ctx.beginPath(); ctx.moveTo(s, 0); ctx.lineTo(s, h); ctx.stroke();
    }
    for (let y = Math.ceil(a.y / step) * step; y <= b.y; y += step) {
      const s = this.localToScreen({ x: 0, y }).y;
      ctx.strokeStyle = Math.abs(y) < 1e-6 ? "#33475c" : "#1c2631";
      ctx.beginPath(); ctx.moveTo(0, s); ctx.lineTo(w, s); ctx.stroke();
    }
    // coordinates: local metres east / north of home (the events speak in them)
    ctx.fillStyle = "#6b7b8c"; ctx.font = "10px system-ui";
    for (let x = Math.ceil(a.x / step) * step; x <= b.x; x += step) {
      const s = this.localToScreen({ x, y: 0 }).x;
      ctx.fillText(`${x >= 0 ? "E" : "W"} ${Math.abs(Math.round(x))}`, s + 2, 11);
    }
    for (let y = Math.ceil(a.y / step) * step; y <= b.y; y += step) {
      const s = this.localToScreen({ x: 0, y }).y;
      ctx.fillText(`${y >= 0 ? "N" : "S"} ${Math.abs(Math.round(y))}`, 2, s - 2);
    }
  }

  _drawScaleBar(w, h) {
    const ctx = this.ctx, lenM = this._niceStep(this.mPerPx * 120), px = lenM / this.mPerPx;
    const x0 = 16, y0 = h - 18;
    ctx.fillStyle = "#10151ccc"; ctx.fillRect(x0 - 6, y0 - 18, px + 60, 28);
    ctx.strokeStyle = "#e6edf3"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(x0, y0 - 5); ctx.lineTo(x0, y0); ctx.lineTo(x0 + px, y0);
    ctx.lineTo(x0 + px, y0 - 5); ctx.stroke();
    ctx.fillStyle = "#e6edf3"; ctx.font = "12px system-ui";
    ctx.fillText(lenM >= 1000 ? `${lenM / 1000} km` : `${lenM} m`, x0 + px + 6, y0);
    ctx.fillText("N ↑", x0, y0 - 8);
  }

  _drawFence() {
    if (!this.fence) return;
    const ctx = this.ctx;
    ctx.strokeStyle = "#f5a52480"; ctx.setLineDash([8, 6]); ctx.lineWidth = 1.5;
    ctx.beginPath();
    this.fence.forEach((p, i) => { const s = this.localToScreen(p); i ? ctx.lineTo(s.x, s.y) : ctx.moveTo(s.x, s.y); });
    ctx.closePath(); ctx.stroke(); ctx.setLineDash([]);
    const top = this.fence.reduce((p, q) => (q.y > p.y || (q.y === p.y && q.x < p.x) ? q : p));
    const s = this.localToScreen(top), alt = this.fenceAlt || [];
    const w = this.canvas.clientWidth, h = this.canvas.clientHeight;
    // at its top-left corner, kept in view when the corner is not
    const x = Math.min(Math.max(s.x + 4, 60), w - 180), y = Math.min(Math.max(s.y + 13, 26), h - 30);
    ctx.fillStyle = "#f5a524cc"; ctx.font = "11px system-ui";
    ctx.fillText(`geofence${alt.length ? ` (alt ${alt[0]}-${alt[1]} m)` : ""}`, x, y);
  }

  _line(coords) {
    const ctx = this.ctx;
    ctx.beginPath();
    coords.forEach((c, i) => { const s = this.pt(c); i ? ctx.lineTo(s.x, s.y) : ctx.moveTo(s.x, s.y); });
    ctx.stroke();
  }

  _drawRoutes(convoy) {
    const ctx = this.ctx;
    ctx.lineWidth = 2; ctx.strokeStyle = "#8b98a5"; ctx.setLineDash([6, 5]);
    this._line(convoy.original_route.coordinates); ctx.setLineDash([]);
    ctx.lineWidth = 3; ctx.strokeStyle = "#4ea1ffaa";
    this._line(convoy.route.coordinates);
    ctx.fillStyle = "#e6edf3"; ctx.font = "11px system-ui";
    convoy.original_route.coordinates.forEach((c, i) => {
      const s = this.pt(c);
      ctx.beginPath(); ctx.arc(s.x, s.y, 4, 0, 2 * Math.PI); ctx.fill();
      this._label(`W${i}`, s.x, s.y, 2);
    });
  }

  _drawConvoy(snap, selected) {
    const ctx = this.ctx, s = this.pt(snap.convoy.position.coordinates);
    const r = snap.protection.camera_radius_m / this.mPerPx;
    const covered = snap.protection.covered_now;
    ctx.fillStyle = covered ? "#2fbf7140" : "#e5484d40";
    ctx.strokeStyle = covered ? "#2fbf71" : "#e5484d"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.arc(s.x, s.y, Math.max(r, 3), 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
    ctx.fillStyle = "#e6edf3"; ctx.fillRect(s.x - 5, s.y - 5, 10, 10);
    if (selected) this._ring(s, 14);
    this._label("convoy", s.x, s.y, selected ? 9 : 6);
  }

  _ring(s, r) {
    const ctx = this.ctx;
    ctx.strokeStyle = "#ffffff"; ctx.lineWidth = 2; ctx.setLineDash([3, 3]);
    ctx.beginPath(); ctx.arc(s.x, s.y, r, 0, 2 * Math.PI); ctx.stroke(); ctx.setLineDash([]);
  }

  _drawUav(u, camR, selected) {
    const ctx = this.ctx, s = this.pt(u.position.coordinates);
    const colour = u.link_ok ? ROLE_COLOURS[u.role] || "#e6edf3" : "#8b98a5";
    ctx.fillStyle = colour + "22"; ctx.strokeStyle = colour + "88"; ctx.lineWidth = 1;
    ctx.beginPath(); ctx.arc(s.x, s.y, Math.max(camR / this.mPerPx, 2), 0, 2 * Math.PI);
    ctx.fill(); ctx.stroke();
    const a = (u.heading_deg * Math.PI) / 180;  // compass: clockwise from north
    ctx.save(); ctx.translate(s.x, s.y); ctx.rotate(a);  // drawn nose up (north), turned to heading
    ctx.fillStyle = colour; ctx.strokeStyle = "#0d1218"; ctx.lineWidth = 1;
    if (u.kind === "plane") {  // a fixed wing: fuselage, wings and tail
      ctx.beginPath();
      ctx.moveTo(0, -12); ctx.lineTo(2, -4); ctx.lineTo(12, 0); ctx.lineTo(12, 3); ctx.lineTo(2, 2);
      ctx.lineTo(1.5, 8); ctx.lineTo(5, 11); ctx.lineTo(5, 13); ctx.lineTo(0, 11.5); ctx.lineTo(-5, 13);
      ctx.lineTo(-5, 11); ctx.lineTo(-1.5, 8); ctx.lineTo(-2, 2); ctx.lineTo(-12, 3); ctx.lineTo(-12, 0);
      ctx.lineTo(-2, -4); ctx.closePath(); ctx.fill(); ctx.stroke();
    } else {  // a copter: four rotors on an X and a nose mark
      ctx.strokeStyle = colour; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.moveTo(-7, -7); ctx.lineTo(7, 7); ctx.moveTo(7, -7); ctx.lineTo(-7, 7); ctx.stroke();
      ctx.lineWidth = 1;
      for (const [x, y] of [[-7, -7], [7, -7], [7, 7], [-7, 7]]) {
        ctx.beginPath(); ctx.arc(x, y, 3.5, 0, 2 * Math.PI); ctx.stroke();
      }
      ctx.beginPath(); ctx.moveTo(0, -13); ctx.lineTo(4, -5); ctx.lineTo(-4, -5); ctx.closePath(); ctx.fill();
    }
    ctx.restore();
    if (selected) this._ring(s, 17);
    if (u.taken_over) { ctx.strokeStyle = "#e5484d"; ctx.lineWidth = 2; ctx.beginPath(); ctx.arc(s.x, s.y, 20, 0, 2 * Math.PI); ctx.stroke(); }
    this._label(u.link_ok ? u.id : `${u.id} LOST`, s.x, s.y, selected ? 9 : 7, u.link_ok ? "#e6edf3" : "#ff9a9d");
  }

  _drawThreats(snap) {
    const ctx = this.ctx;
    const uavs = Object.fromEntries(snap.uavs.map((u) => [u.id, u]));
    for (const t of snap.threats) {
      const st = THREAT_STYLE[t.state] || THREAT_STYLE.reported, s = this.pt(t.position.coordinates);
      if (t.keep_out_radius_m > 0) {
        ctx.strokeStyle = "#e5484d"; ctx.setLineDash([4, 4]); ctx.lineWidth = 1.5;
        ctx.beginPath(); ctx.arc(s.x, s.y, t.keep_out_radius_m / this.mPerPx, 0, 2 * Math.PI);
        ctx.stroke(); ctx.setLineDash([]);
      }
      const u = t.assigned_uav_id && uavs[t.assigned_uav_id];
      if (u && (t.state === "assigned" || t.state === "inspecting")) {
        const su = this.pt(u.position.coordinates);
        ctx.strokeStyle = "#ffd84d88"; ctx.lineWidth = 1; ctx.setLineDash([2, 4]);
        ctx.beginPath(); ctx.moveTo(su.x, su.y); ctx.lineTo(s.x, s.y); ctx.stroke(); ctx.setLineDash([]);
      }
      ctx.strokeStyle = st.colour; ctx.fillStyle = st.colour; ctx.lineWidth = 2;
      ctx.beginPath();
      ctx.moveTo(s.x, s.y - 8); ctx.lineTo(s.x + 8, s.y); ctx.lineTo(s.x, s.y + 8); ctx.lineTo(s.x - 8, s.y);
      ctx.closePath(); st.fill ? ctx.fill() : ctx.stroke();
      const open = ["reported", "detected", "assigned", "inspecting"].includes(t.state);
      this._label(t.awaiting_verdict ? `${t.id} verdict?` : `${t.id} ${t.state}`, s.x, s.y, open ? 8 : 1, t.awaiting_verdict ? "#ffd27a" : undefined);
    }
  }

  // Web-mercator tiles (only when configured): zoom picked from the current scale.
  _drawTiles(w, h) {
    const lat0 = this.origin.lat_deg * Math.PI / 180;
    const z = Math.max(0, Math.min(19, Math.round(Math.log2(156543.03 * Math.cos(lat0) / this.mPerPx))));
    const n = 2 ** z;
    const tileOf = (lat, lon) => ({
      x: ((lon + 180) / 360) * n,
      y: ((1 - Math.log(Math.tan(lat * Math.PI / 180) + 1 / Math.cos(lat * Math.PI / 180)) / Math.PI) / 2) * n,
    });
    const lonOf = (x) => (x / n) * 360 - 180;
    const latOf = (y) => (Math.atan(Math.sinh(Math.PI * (1 - (2 * y) / n))) * 180) / Math.PI;
    const nw = this.screenToLocal(0, 0), se = this.screenToLocal(w, h);
    const gnw = this.toGeo(nw.x, nw.y), gse = this.toGeo(se.x, se.y);
    const a = tileOf(gnw.lat_deg, gnw.lon_deg), b = tileOf(gse.lat_deg, gse.lon_deg);
    for (let tx = Math.floor(a.x); tx <= Math.floor(b.x); tx++) {
      for (let ty = Math.floor(a.y); ty <= Math.floor(b.y); ty++) {
        if (tx < 0 || ty < 0 || tx >= n || ty >= n) continue;
        const url = this.tileUrl.replace("{z}", z).replace("{x}", tx).replace("{y}", ty);
        let img = this.tiles.get(url);
        if (!img) { img = new Image(); img.src = url; this.tiles.set(url, img); }
        if (!img.complete || !img.naturalWidth) continue;
        const p0 = this.toScreen(latOf(ty), lonOf(tx)), p1 = this.toScreen(latOf(ty + 1), lonOf(tx + 1));
        this.ctx.globalAlpha = 0.6;
        this.ctx.drawImage(img, p0.x, p0.y, p1.x - p0.x, p1.y - p0.y);
        this.ctx.globalAlpha = 1;
      }
    }
    if (this.tiles.size > 500) this.tiles.clear();
  }
}

window.GcsMap = GcsMap;
