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
  draw(snap) {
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
    this._drawRoutes(snap.convoy);
    this._drawThreats(snap);
    this._drawConvoy(snap);
    for (const u of snap.uavs) this._drawUav(u, snap.protection.camera_radius_m);
    this._drawScaleBar(w, h);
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
      ctx.fillText(`W${i}`, s.x + 6, s.y - 6);
    });
  }

  _drawConvoy(snap) {
    const ctx = this.ctx, s = this.pt(snap.convoy.position.coordinates);
    const r = snap.protection.camera_radius_m / this.mPerPx;
    const covered = snap.protection.covered_now;
    ctx.fillStyle = covered ? "#2fbf7140" : "#e5484d40";
    ctx.strokeStyle = covered ? "#2fbf71" : "#e5484d"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.arc(s.x, s.y, Math.max(r, 3), 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
    ctx.fillStyle = "#e6edf3"; ctx.fillRect(s.x - 5, s.y - 5, 10, 10);
    ctx.font = "12px system-ui"; ctx.fillText("convoy", s.x + 8, s.y + 16);
  }

  _drawUav(u, camR) {
    const ctx = this.ctx, s = this.pt(u.position.coordinates);
    const colour = ROLE_COLOURS[u.role] || "#e6edf3";
    ctx.fillStyle = colour + "22"; ctx.strokeStyle = colour + "88"; ctx.lineWidth = 1;
    ctx.beginPath(); ctx.arc(s.x, s.y, Math.max(camR / this.mPerPx, 2), 0, 2 * Math.PI);
    ctx.fill(); ctx.stroke();
    const a = (u.heading_deg * Math.PI) / 180;  // compass: clockwise from north
    const fx = Math.sin(a), fy = -Math.cos(a);  // screen direction of the heading
    ctx.fillStyle = colour; ctx.strokeStyle = "#0d1218"; ctx.lineWidth = 1;
    ctx.beginPath();
    ctx.moveTo(s.x + fx * 11, s.y + fy * 11);
    ctx.lineTo(s.x - fx * 7 - fy * 6, s.y - fy * 7 + fx * 6);
    ctx.lineTo(s.x - fx * 7 + fy * 6, s.y - fy * 7 - fx * 6);
    ctx.closePath(); ctx.fill(); ctx.stroke();
    ctx.fillStyle = "#e6edf3"; ctx.font = "11px system-ui"; ctx.fillText(u.id, s.x + 10, s.y - 8);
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
      ctx.fillStyle = "#e6edf3"; ctx.font = "11px system-ui";
      ctx.fillText(`${t.id} ${t.state}`, s.x + 10, s.y + 4);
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
