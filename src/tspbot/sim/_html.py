"""HTML of the 3D cell viewer page; the scripts (three.js, OrbitControls, viewer.js) are inlined."""

from __future__ import annotations

VIEWER_TEMPLATE = r"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>__TITLE__</title>
<style>
 html, body { margin: 0; height: 100%; font: 14px/1.35 system-ui, sans-serif; color: #222; background: #eef1f4; }
 #app { display: grid; grid-template-rows: auto 1fr auto; height: 100vh; }
 header { display: flex; gap: 12px; align-items: center; padding: 6px 10px; background: #fff; border-bottom: 1px solid #d5d9de; flex-wrap: wrap; }
 header h1 { font-size: 15px; margin: 0 8px 0 0; }
 #cams button, #play { margin-right: 4px; }
 button, select { font: inherit; padding: 2px 8px; }
 #stage { position: relative; min-height: 0; }
 #view { display: block; width: 100%; height: 100%; touch-action: none; outline: none; }
 #legend { position: absolute; top: 8px; left: 8px; background: rgba(255,255,255,.9); border: 1px solid #d5d9de;
   border-radius: 4px; padding: 6px 9px; font-size: 12px; max-height: calc(100% - 30px); overflow: auto; }
 .lgh { font-weight: 600; margin-top: 4px; }
 .lg { display: flex; align-items: center; gap: 6px; white-space: nowrap; }
 .sw { display: inline-block; width: 12px; height: 12px; border: 1px solid #0003; vertical-align: -2px; margin-right: 3px; }
 .sw.round { border-radius: 50%; }
 #status { position: absolute; top: 8px; right: 8px; background: rgba(255,255,255,.9); border: 1px solid #d5d9de;
   border-radius: 4px; padding: 6px 9px; font-size: 13px; }
 #help { display: none; position: absolute; bottom: 8px; right: 8px; background: rgba(255,255,255,.95);
   border: 1px solid #d5d9de; border-radius: 4px; padding: 6px 10px; font-size: 12px; }
 #help.show { display: block; }
 footer { background: #fff; border-top: 1px solid #d5d9de; padding: 6px 10px; }
 #controls { display: flex; gap: 10px; align-items: center; }
 #slider { flex: 1; }
 #time { font-variant-numeric: tabular-nums; min-width: 15em; text-align: right; }
 #tl { position: relative; margin-top: 4px; }
 .strip { display: flex; align-items: center; height: 16px; margin: 2px 0; }
 .slabel { width: 70px; padding-left: 4px; font-size: 12px; overflow: hidden; }
 .strip canvas { flex: 1; height: 14px; min-width: 0; cursor: pointer; background: #f5f5f5; }
 #cursorbox { position: absolute; left: 74px; right: 0; top: 0; bottom: 0; pointer-events: none; }
 #cursor { position: absolute; top: 0; bottom: 0; width: 2px; background: #c62828; }
 #err { display: none; position: absolute; inset: 30% 20%; background: #fff3f3; border: 1px solid #c62828; padding: 1em; }
</style>
</head>
<body>
<div id="app">
<header>
 <h1>__TITLE__</h1>
 <span>camera:</span><span id="cams"></span>
 <button id="helpbtn" title="keyboard and mouse (h)">?</button>
</header>
<div id="stage">
 <canvas id="view" tabindex="0" aria-label="3D view of the cell"></canvas>
 <div id="legend"></div>
 <div id="status"></div>
 <div id="help"><b>Mouse / touch</b>: drag or one finger: orbit · right-drag, shift-drag or two fingers: pan ·
  wheel or pinch: zoom<br><b>Keys</b>: space play/pause · ← → step (shift: ×10) · + − speed · Home/End ·
  1–9 camera presets · h this help</div>
 <div id="err"></div>
</div>
<footer>
 <div id="controls">
  <button id="play">❚❚ Pause</button>
  <label>speed <select id="speed"></select></label>
  <input id="slider" type="range" min="0" max="0" value="0" aria-label="time">
  <span id="time">0 s</span>
 </div>
 <div id="tl"><div id="strips"></div><div id="cursorbox"><div id="cursor"></div></div></div>
</footer>
</div>
<script type="application/json" id="tsp-data">__DATA__</script>
<script>
(function () {
"use strict";
document.getElementById("helpbtn").onclick = () => document.getElementById("help").classList.toggle("show");
try {
const D = JSON.parse(document.getElementById("tsp-data").textContent);
const THREE = (function () {
__THREE__
})();
const OrbitControls = (function (THREE) {
__ORBIT__
})(THREE);
__VIEWER__
} catch (e) {
  const box = document.getElementById("err");
  box.style.display = "block";
  box.textContent = "The 3D view could not start: " + e.message +
    " (it needs WebGL: a browser with hardware or software WebGL enabled).";
  console.error(e);
}
})();
</script>
</body>
</html>
"""
