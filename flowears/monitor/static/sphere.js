// The unit sphere around the array, drawn on a 2-D canvas: an orthographic view turned by dragging.
// Directions are unit vectors in the array's frame (x forward, y left, z up, as the array files);
// the microphones are drawn at their positions scaled into the sphere (the array is far smaller).
"use strict";

class Sphere {
  constructor(canvas) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.yaw = -1.2;     // radians about z: x (the array's front) towards the viewer, y to the right
    this.pitch = 0.35;   // radians of tilt towards the viewer
    this.mics = [];
    this.drawn = { tracks: [], potentials: 0 };   // what the last draw showed (read by the tests)
    let last = null;
    canvas.addEventListener("pointerdown", (e) => { last = [e.clientX, e.clientY]; canvas.setPointerCapture(e.pointerId); });
    canvas.addEventListener("pointerup", () => { last = null; });
    canvas.addEventListener("pointermove", (e) => {
      if (!last) return;
      this.yaw += (e.clientX - last[0]) * 0.01;
      this.pitch = Math.max(-1.5, Math.min(1.5, this.pitch + (e.clientY - last[1]) * 0.01));
      last = [e.clientX, e.clientY];
      if (this.onturn) this.onturn();
    });
  }

  setArray(positions) {
    const r = Math.max(1e-9, ...positions.map((p) => Math.hypot(p[0], p[1], p[2])));
    this.mics = positions.map((p) => p.map((v) => (v / r) * 0.35));
  }

  // screen x, y and depth (negative: in front) of a point of the array's frame
  project(p) {
    const c = Math.cos(this.yaw), s = Math.sin(this.yaw);
    const x1 = c * p[0] - s * p[1], y1 = s * p[0] + c * p[1], z1 = p[2];
    const cp = Math.cos(this.pitch), sp = Math.sin(this.pitch);
    const y2 = cp * y1 - sp * z1, z2 = sp * y1 + cp * z1;
    const w = this.canvas.width, h = this.canvas.height, R = Math.min(w, h) * 0.4;
    return [w / 2 + R * x1, h / 2 - R * z2, y2];
  }

  line(points, color, width) {
    const ctx = this.ctx;
    for (let i = 1; i < points.length; i++) {
      const a = this.project(points[i - 1]), b = this.project(points[i]);
      ctx.strokeStyle = color;
      ctx.globalAlpha = (a[2] + b[2]) / 2 > 0 ? 0.18 : 0.55;
      ctx.lineWidth = width;
      ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(b[0], b[1]); ctx.stroke();
    }
    ctx.globalAlpha = 1;
  }

  // tracks: [{id, xyz, color}]; potentials: [{xyz, shade}] with shade in [0, 1]
  draw(tracks, potentials) {
    const ctx = this.ctx, w = this.canvas.width, h = this.canvas.height, R = Math.min(w, h) * 0.4;
    ctx.clearRect(0, 0, w, h);
    ctx.strokeStyle = "#999"; ctx.lineWidth = 1;
    ctx.beginPath(); ctx.arc(w / 2, h / 2, R, 0, 2 * Math.PI); ctx.stroke();
    const rad = Math.PI / 180;
    for (let lat = -60; lat <= 60; lat += 30) {
      const pts = [];
      for (let lon = 0; lon <= 360; lon += 10) {
        pts.push([Math.cos(lat * rad) * Math.cos(lon * rad), Math.cos(lat * rad) * Math.sin(lon * rad), Math.sin(lat * rad)]);
      }
      this.line(pts, lat === 0 ? "#555" : "#999", lat === 0 ? 1.2 : 0.8);
    }
    for (let lon = 0; lon < 360; lon += 30) {
      const pts = [];
      for (let lat = -90; lat <= 90; lat += 10) {
        pts.push([Math.cos(lat * rad) * Math.cos(lon * rad), Math.cos(lat * rad) * Math.sin(lon * rad), Math.sin(lat * rad)]);
      }
      this.line(pts, "#999", 0.8);
    }
    [["x", [1.15, 0, 0], "#c0392b"], ["y", [0, 1.15, 0], "#27ae60"], ["z", [0, 0, 1.15], "#2c6fbb"]].forEach(([name, tip, color]) => {
      const o = this.project([0, 0, 0]), t = this.project(tip);
      ctx.strokeStyle = color; ctx.lineWidth = 1.5; ctx.globalAlpha = 0.8;
      ctx.beginPath(); ctx.moveTo(o[0], o[1]); ctx.lineTo(t[0], t[1]); ctx.stroke();
      ctx.fillStyle = color; ctx.font = "11px sans-serif"; ctx.fillText(name, t[0] + 3, t[1] - 3);
      ctx.globalAlpha = 1;
    });
    ctx.fillStyle = "#333";
    for (const m of this.mics) {
      const p = this.project(m);
      ctx.fillRect(p[0] - 2.5, p[1] - 2.5, 5, 5);
    }
    for (const q of potentials) {
      const p = this.project(q.xyz);
      ctx.fillStyle = `rgba(40, 40, 40, ${0.15 + 0.75 * q.shade})`;
      ctx.beginPath(); ctx.arc(p[0], p[1], p[2] > 0 ? 2 : 3, 0, 2 * Math.PI); ctx.fill();
    }
    // back to front, so a source in front covers one behind it
    const order = tracks.map((t) => [t, this.project(t.xyz)]).sort((a, b) => b[1][2] - a[1][2]);
    for (const [t, p] of order) {
      ctx.globalAlpha = p[2] > 0 ? 0.45 : 1;
      ctx.fillStyle = t.color; ctx.strokeStyle = "#fff"; ctx.lineWidth = 1.5;
      ctx.beginPath(); ctx.arc(p[0], p[1], 8, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
      ctx.fillStyle = "#fff"; ctx.font = "bold 10px sans-serif"; ctx.textAlign = "center"; ctx.textBaseline = "middle";
      ctx.fillText(String(t.id), p[0], p[1] + 0.5);
      ctx.textAlign = "start"; ctx.textBaseline = "alphabetic";
    }
    ctx.globalAlpha = 1;
    this.drawn = { tracks: tracks.map((t) => t.id), potentials: potentials.length };
  }
}

window.Sphere = Sphere;
