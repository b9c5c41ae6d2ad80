// The map's overlays (mixed into GcsMap): labels placed without overlaps, the detection range D
// ahead of the convoy, each escort's protection reference and reference orbit, the pending pin.
"use strict";

Object.assign(GcsMap.prototype, {
  // ---- labels: each tried at a few offsets, dropped if it would cover one already placed ----
  _label(text, x, y, priority, colour) { this.labels.push({ text, x, y, priority, colour }); },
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
  },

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
  },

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
  },

  _drawPin(geo) {
    const ctx = this.ctx, s = this.toScreen(geo.lat_deg, geo.lon_deg);
    ctx.fillStyle = "#f5a524"; ctx.strokeStyle = "#0d1218"; ctx.lineWidth = 1.5;
    ctx.beginPath(); ctx.moveTo(s.x, s.y); ctx.lineTo(s.x - 7, s.y - 16); ctx.arc(s.x, s.y - 18, 7, Math.PI * 0.83, Math.PI * 0.17);
    ctx.closePath(); ctx.fill(); ctx.stroke();
    this._label("new threat?", s.x, s.y - 10, 10, "#f5a524");
  },
});
