"""HTML/JavaScript text of the standalone 3D animation (no network, no libraries)."""

from __future__ import annotations

ANIMATION_TEMPLATE = r"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>__TITLE__</title>
<style>
 body { margin: 0; font: 14px sans-serif; background: #f4f4f4; color: #222; }
 #bar { padding: 6px 10px; display: flex; gap: 10px; align-items: center; background: #e6e6e6; }
 #slider { flex: 1; }
 canvas { display: block; width: 100vw; height: calc(100vh - 42px); background: #fbfbfb; }
 #hint { color: #666; font-size: 12px; }
</style>
</head>
<body>
<div id="bar">
 <button id="play">Pause</button>
 <select id="speed"><option value="1">1x</option><option value="4">4x</option>
  <option value="16" selected>16x</option><option value="64">64x</option><option value="256">256x</option></select>
 <input id="slider" type="range" min="0" max="0" value="0">
 <span id="time">0 s</span>
 <span id="hint">drag: orbit, shift-drag: pan, wheel: zoom</span>
</div>
<canvas id="view"></canvas>
<script>
"use strict";
const D = __DATA__;
const cv = document.getElementById("view"), ctx = cv.getContext("2d");
const slider = document.getElementById("slider"), playBtn = document.getElementById("play");
const nF = D.times.length;
slider.max = String(nF - 1);
let frame = 0, playing = true, simT = 0, lastMs = null;
let az = D.view.az, el = D.view.el, dist = D.view.dist, target = D.view.target.slice();
function resize() { cv.width = cv.clientWidth * devicePixelRatio; cv.height = cv.clientHeight * devicePixelRatio; }
window.addEventListener("resize", () => { resize(); draw(); });
resize();
function basis() {
  const ca = Math.cos(az), sa = Math.sin(az), ce = Math.cos(el), se = Math.sin(el);
  const back = [ce * ca, ce * sa, se];            // from target towards the eye
  const right = [-sa, ca, 0];
  const up = [-se * ca, -se * sa, ce];
  return { back, right, up };
}
function project(B, p) {
  const eye = [target[0] + B.back[0] * dist, target[1] + B.back[1] * dist, target[2] + B.back[2] * dist];
  const v = [p[0] - eye[0], p[1] - eye[1], p[2] - eye[2]];
  const z = -(v[0] * B.back[0] + v[1] * B.back[1] + v[2] * B.back[2]);
  if (z <= 1e-6) return null;
  const f = 0.9 * Math.min(cv.width, cv.height) / z;
  return [cv.width / 2 + f * (v[0] * B.right[0] + v[1] * B.right[1] + v[2] * B.right[2]),
          cv.height / 2 - f * (v[0] * B.up[0] + v[1] * B.up[1] + v[2] * B.up[2]), f];
}
function canvasPt(x, y) {  // canvas mm -> world m
  const P = D.canvas.pose, a = x * 1e-3, b = y * 1e-3;
  return [P[0][3] + a * P[0][0] + b * P[0][1], P[1][3] + a * P[1][0] + b * P[1][1], P[2][3] + a * P[2][0] + b * P[2][1]];
}
function line(B, a, b, color, width) {
  const p = project(B, a), q = project(B, b);
  if (!p || !q) return;
  ctx.strokeStyle = color; ctx.lineWidth = width;
  ctx.beginPath(); ctx.moveTo(p[0], p[1]); ctx.lineTo(q[0], q[1]); ctx.stroke();
}
function draw() {
  const B = basis();
  ctx.clearRect(0, 0, cv.width, cv.height);
  ctx.lineCap = "round"; ctx.lineJoin = "round";
  // floor grid (world z = 0)
  const g = D.view.grid;
  for (let i = -g.n; i <= g.n; i++) {
    line(B, [g.cx + i * g.step, g.cy - g.n * g.step, 0], [g.cx + i * g.step, g.cy + g.n * g.step, 0], "#e3e3e3", 1);
    line(B, [g.cx - g.n * g.step, g.cy + i * g.step, 0], [g.cx + g.n * g.step, g.cy + i * g.step, 0], "#e3e3e3", 1);
  }
  // the canvas
  const X = D.canvas.x0, Y = D.canvas.y0, W = X + D.canvas.w, H = Y + D.canvas.h;
  const c = [canvasPt(X, Y), canvasPt(W, Y), canvasPt(W, H), canvasPt(X, H)];
  const pc = c.map(p => project(B, p));
  if (pc.every(p => p)) {
    ctx.fillStyle = "#ffffff"; ctx.strokeStyle = "#999"; ctx.lineWidth = 1;
    ctx.beginPath(); ctx.moveTo(pc[0][0], pc[0][1]);
    for (let k = 1; k < 4; k++) ctx.lineTo(pc[k][0], pc[k][1]);
    ctx.closePath(); ctx.fill(); ctx.stroke();
  }
  // the ink drawn so far
  for (const arm of D.arms) {
    const tr = arm.trace, n = tr.f.length;
    let open = false, col = -1;
    for (let i = 0; i < n && tr.f[i] <= frame; i++) {
      const p = project(B, canvasPt(tr.x[i] * 0.1, tr.y[i] * 0.1));
      if (!p) { open = false; continue; }
      if (tr.b[i] || !open || tr.c[i] !== col) {
        if (open) ctx.stroke();
        col = tr.c[i];
        ctx.strokeStyle = D.pens[col].color;
        ctx.lineWidth = Math.max(1, D.pens[col].width_mm * 1e-3 * p[2]);
        ctx.beginPath(); ctx.moveTo(p[0], p[1]); open = true;
      } else ctx.lineTo(p[0], p[1]);
    }
    if (open) ctx.stroke();
  }
  // the arms: base, joint frames, pen tip
  for (const arm of D.arms) {
    const L = arm.links[frame];
    const pts = [];
    for (let k = 0; k < L.length; k += 3) pts.push([L[k] * 1e-3, L[k + 1] * 1e-3, L[k + 2] * 1e-3]);
    for (let k = 0; k + 1 < pts.length; k++) {
      const last = k + 2 === pts.length;
      line(B, pts[k], pts[k + 1], last ? "#333" : arm.color, last ? 3 : 9);
    }
    for (let k = 0; k < pts.length; k++) {
      const p = project(B, pts[k]);
      if (!p) continue;
      ctx.fillStyle = k === pts.length - 1 ? (arm.pen[frame] ? "#d00" : "#555") : "#222";
      ctx.beginPath(); ctx.arc(p[0], p[1], k === pts.length - 1 ? 4 : 5, 0, 2 * Math.PI); ctx.fill();
    }
  }
  document.getElementById("time").textContent = D.times[frame].toFixed(1) + " s / " + D.times[nF - 1].toFixed(1) + " s";
  slider.value = String(frame);
}
function tick(ms) {
  if (playing && nF > 1) {
    if (lastMs !== null) simT += (ms - lastMs) * 1e-3 * Number(document.getElementById("speed").value);
    if (simT > D.times[nF - 1]) simT = D.times[0];
    let lo = 0, hi = nF - 1;
    while (lo < hi) { const m = (lo + hi + 1) >> 1; if (D.times[m] <= simT) lo = m; else hi = m - 1; }
    frame = lo; draw();
  }
  lastMs = ms; requestAnimationFrame(tick);
}
playBtn.onclick = () => { playing = !playing; playBtn.textContent = playing ? "Pause" : "Play"; };
slider.oninput = () => { frame = Number(slider.value); simT = D.times[frame]; draw(); };
let drag = null;
cv.onmousedown = e => { drag = [e.clientX, e.clientY, e.shiftKey]; };
window.onmouseup = () => { drag = null; };
window.onmousemove = e => {
  if (!drag) return;
  const dx = e.clientX - drag[0], dy = e.clientY - drag[1];
  if (drag[2]) {
    const B = basis(), s = dist * 0.002;
    for (let k = 0; k < 3; k++) target[k] -= s * (dx * B.right[k] - dy * B.up[k]);
  } else { az -= dx * 0.01; el = Math.max(-1.5, Math.min(1.5, el + dy * 0.01)); }
  drag[0] = e.clientX; drag[1] = e.clientY; draw();
};
cv.onwheel = e => { e.preventDefault(); dist *= Math.exp(e.deltaY * 0.001); draw(); };
draw();
requestAnimationFrame(tick);
</script>
</body>
</html>
"""
