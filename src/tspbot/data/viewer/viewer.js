// TSP-Bot 3D cell viewer: plays a motion plan in its cell with three.js (inlined by tspbot.sim.animate).
// Expects THREE, OrbitControls and D (the data of tspbot.sim.viewer.viewer_data) in scope.
// World frame: metres, z up. Joint keyframes on a uniform grid, interpolated linearly.
// Made to play smoothly in a software WebGL (headless browsers, machines without a GPU), where every
// pixel, triangle and draw call costs CPU time: a frame redraws only the screen rectangles that
// changed, the ink picture filters its own mipmaps over the changed tiles, fixed solids are merged
// into one mesh per material, the page text changes only when its content does, and the resolution
// drops while playing where frames still come slowly (benchmarks/bench_viewer.py measures it).
"use strict";

const KIND_COLOURS = ["#2e7d32", "#90a4ae", "#f9a825", "#d7ccc8", "#6a1b9a"];
const PAPER = 0xffffff, BG = 0xeef1f4;

function decode(p) {
  const bin = atob(p.b64), u8 = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) u8[i] = bin.charCodeAt(i);
  const T = { u1: Uint8Array, i1: Int8Array, u2: Uint16Array, i2: Int16Array, f4: Float32Array }[p.dtype];
  return new T(u8.buffer);
}
function mat(rows) { return new THREE.Matrix4().set(...rows); }
function upperBound(a, x) {  // first index with a[i] > x
  let lo = 0, hi = a.length;
  while (lo < hi) { const m = (lo + hi) >> 1; if (a[m] <= x) lo = m + 1; else hi = m; }
  return lo;
}
function fmtTime(s) {
  const m = Math.floor(s / 60), r = s - 60 * m;
  return m > 0 ? `${m} min ${r.toFixed(1).padStart(4, "0")} s` : `${r.toFixed(1)} s`;
}
const $ = (id) => document.getElementById(id);

// ---------------------------------------------------------------------------------------------- scene
const view = $("view");
// the view's CSS size, read on resize only: reading it in a frame after the status text changed
// would make the browser lay the page out again there and then
const viewSize = { w: view.clientWidth, h: view.clientHeight };
// a software WebGL (SwiftShader, llvmpipe: headless browsers, machines without a GPU) pays for every
// pixel on the CPU: it draws without multisampling
const softwareGL = (() => {
  try {
    const gl = document.createElement("canvas").getContext("webgl2");
    const ext = gl && gl.getExtension("WEBGL_debug_renderer_info");
    const name = ext ? String(gl.getParameter(ext.UNMASKED_RENDERER_WEBGL)) : "";
    if (gl) gl.getExtension("WEBGL_lose_context")?.loseContext();
    return /swiftshader|llvmpipe|software/i.test(name);
  } catch (e) {
    return false;
  }
})();
// preserveDrawingBuffer: a frame redraws only the screen rectangles where something changed (see
// "drawing only what changed"); the rest of the picture stays from the frame before
const renderer = new THREE.WebGLRenderer({ canvas: view, antialias: !softwareGL, preserveDrawingBuffer: true });
const fullRatio = Math.min(window.devicePixelRatio || 1, 2);
renderer.setPixelRatio(fullRatio);
// while playing, the resolution drops where frames come slower than ~30 fps (software WebGL, a weak GPU)
// and comes back when they are fast again; a paused picture is always drawn at full resolution
const dyn = { ratio: fullRatio, ema: 16, lastMs: null };
function setRatio(r) {
  if (Math.abs(r - renderer.getPixelRatio()) < 1e-3) return;
  renderer.setPixelRatio(r);
  renderer.setSize(viewSize.w, viewSize.h, false);
  damage.full = true;  // a new drawing buffer: nothing of the last frame is kept
}
const scene = new THREE.Scene();
scene.background = new THREE.Color(BG);
const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 200);
camera.up.set(0, 0, 1);
scene.add(new THREE.HemisphereLight(0xffffff, 0x8a8a80, 2.0));
const sun = new THREE.DirectionalLight(0xffffff, 1.6);
sun.position.set(2, -3, 5);
scene.add(sun);
scene.add(sun.target);

const lo = new THREE.Vector3(...D.scene.lo), hi = new THREE.Vector3(...D.scene.hi);
const centre = lo.clone().add(hi).multiplyScalar(0.5);
const radius = Math.max(0.4, lo.distanceTo(hi) / 2);

// floor grid under the cell
{
  const size = Math.ceil(radius * 3 / 0.5) * 0.5;
  const grid = new THREE.GridHelper(size, Math.round(size / 0.25), 0xb8bec6, 0xd3d8de);
  grid.rotation.x = Math.PI / 2;
  grid.position.set(centre.x, centre.y, D.scene.floor_z - 0.001);
  scene.add(grid);
}

const matCache = new Map();
function material(colour, opts = {}) {
  const key = colour + JSON.stringify(opts);
  if (!matCache.has(key)) matCache.set(key, new THREE.MeshLambertMaterial({ color: colour, ...opts }));
  return matCache.get(key);
}
function penColour(i) { return i >= 0 && i < D.pens.length ? D.pens[i].color : "#777777"; }

// fixed boxes: table, walls, floor, dock holders, the pens in the docks; the mobile base rides with its arm
const dockPens = [];
const BOX_STYLE = { obstacle: ["#c8b79a", {}], holder: ["#5d6d7e", {}], mobile_base: ["#3b3f45", {}] };
function boxMesh(b) {
  const [sx, sy, sz] = b.size;
  let mesh;
  if (b.kind === "dock_pen") {
    const g = new THREE.CylinderGeometry(sx / 2, sx / 2, sz, 16);
    g.rotateX(Math.PI / 2);  // cylinder axis along the box z
    mesh = new THREE.Mesh(g, material(penColour(b.pen)));
    mesh.visible = b.pen >= 0;
    dockPens.push({ mesh, pen: b.pen, dock: b.dock });
  } else {
    const lname = b.name.toLowerCase();
    let [c, o] = BOX_STYLE[b.kind] || ["#aaaaaa", {}];
    if (lname.includes("wall")) c = "#e4e1da";
    if (lname.includes("floor")) c = "#d9d9d4";
    mesh = new THREE.Mesh(new THREE.BoxGeometry(sx, sy, sz), material(c, o));
  }
  mesh.matrixAutoUpdate = false;
  mesh.matrix.copy(mat(b.pose));
  mesh.name = b.name;
  return mesh;
}

// the canvas plane and the paper (the placed canvas rectangle), drawn a little above the plane
const C = D.canvas, canvasM = mat(C.pose);
// the ink: drawn as it is laid down into a picture of the paper (pen colours and widths to scale),
// which the paper shows as its texture: one textured rectangle however many strokes
// The picture's mipmap levels are 2D canvases of their own: new ink is filtered down level by level
// over its own rectangle only, where the GPU's generateMipmap redoes the whole chain (100-200 ms a
// time for a 1260 x 980 picture in SwiftShader, which stalled playing a few times a second).
const ink = (() => {
  const maxPx = 2048, ppm = Math.min(4, maxPx / Math.max(C.w, C.h));
  const W = Math.max(2, Math.round(C.w * ppm)), H = Math.max(2, Math.round(C.h * ppm));
  const levels = [];
  for (let w = W, h = H; ; w = Math.max(1, w >> 1), h = Math.max(1, h >> 1)) {  // GL's level sizes
    const cv = document.createElement("canvas");
    cv.width = w;
    cv.height = h;
    const g = cv.getContext("2d", { willReadFrequently: true });
    g.fillStyle = "#ffffff";
    g.fillRect(0, 0, w, h);
    g.imageSmoothingEnabled = true;
    g.imageSmoothingQuality = "low";  // bilinear: a 2:1 draw averages each 2 x 2 block
    levels.push({ cv, g });
    if (Math.max(w, h) <= 16) break;  // texture storage of these levels only is complete
  }
  const cv = levels[0].cv, g = levels[0].g;
  g.lineCap = "round";
  g.lineJoin = "round";
  const texture = new THREE.Texture(cv);
  texture.mipmaps = levels.map((l) => l.cv);
  texture.generateMipmaps = false;
  texture.minFilter = THREE.LinearMipmapLinearFilter;
  texture.colorSpace = THREE.SRGBColorSpace;
  texture.anisotropy = softwareGL ? 1 : 4;  // anisotropic taps cost per pixel on the CPU
  texture.flipY = false;  // row 0 of the picture is the canvas's y0 edge, as the plane's v = 0
  texture.needsUpdate = true;
  // what changed since the last upload, as 32 x 32 px tiles: two arms inking far apart upload (and
  // redraw on screen) two small patches, not the rectangle spanning both
  const tile = 32, tx = Math.ceil(W / tile), ty = Math.ceil(H / tile);
  return { cv, g, levels, ppm, texture, arms: [], t: -1, dirty: true, lastUpload: -1e9,
    tile, tx, ty, tiles: new Uint8Array(tx * ty).fill(1) };
})();

function onCanvas(xmm, ymm, lift) {
  return new THREE.Vector3(xmm * 1e-3, ymm * 1e-3, lift).applyMatrix4(canvasM);
}
{
  const paper = new THREE.Mesh(new THREE.PlaneGeometry(C.w * 1e-3, C.h * 1e-3),
    new THREE.MeshLambertMaterial({ map: ink.texture, side: THREE.DoubleSide,
      polygonOffset: true, polygonOffsetFactor: -1, polygonOffsetUnits: -1 }));
  paper.matrixAutoUpdate = false;
  const m = canvasM.clone().multiply(new THREE.Matrix4().makeTranslation(
    (C.x0 + C.w / 2) * 1e-3, (C.y0 + C.h / 2) * 1e-3, 0.0004));
  paper.matrix.copy(m);
  paper.name = "paper";
  scene.add(paper);
  const corners = [[C.x0, C.y0], [C.x0 + C.w, C.y0], [C.x0 + C.w, C.y0 + C.h], [C.x0, C.y0 + C.h], [C.x0, C.y0]];
  const edge = new THREE.Line(new THREE.BufferGeometry().setFromPoints(corners.map(([x, y]) => onCanvas(x, y, 0.0006))),
    new THREE.LineBasicMaterial({ color: 0x555555 }));
  scene.add(edge);
  const plane = [[0, 0], [C.max_w, 0], [C.max_w, C.max_h], [0, C.max_h], [0, 0]];
  scene.add(new THREE.Line(new THREE.BufferGeometry().setFromPoints(plane.map(([x, y]) => onCanvas(x, y, 0.0003))),
    new THREE.LineDashedMaterial({ color: 0x8899aa, dashSize: 0.02, gapSize: 0.015 })).computeLineDistances());
}
const statics = [];  // fixed solids, merged below into one mesh per material
for (const b of D.boxes) {
  if (b.kind === "dock_pen") scene.add(boxMesh(b));  // shown or not as the arms take them
  else if (b.kind !== "mobile_base") statics.push(boxMesh(b));
}
// shown, not checked (tspbot.sim.viewer.cell_solids): table legs; a mobile base's chassis and wheels
const SOLIDS = D.solids || [];
function solidMesh(s) {
  let geo;
  if (s.shape === "cylinder") {
    geo = new THREE.CylinderGeometry(s.radius, s.radius, s.length, 20);
    geo.rotateX(Math.PI / 2);  // the cylinder's axis along its local z
  } else geo = new THREE.BoxGeometry(...s.size);
  const mesh = new THREE.Mesh(geo, material(s.color));
  mesh.matrixAutoUpdate = false;
  mesh.matrix.copy(mat(s.pose));
  mesh.name = s.name;
  return mesh;
}
for (const s of SOLIDS) if (!s.arm) statics.push(solidMesh(s));
// one draw per material for the fixed solids: a draw call costs SwiftShader about as much as
// hundreds of triangles; each part's name stays in the merged mesh's userData.parts
function mergeMeshes(meshes) {
  const parts = meshes.map((m) => {  // m.matrix is the part's pose (set, not composed)
    const g = m.geometry.clone();
    g.applyMatrix4(m.matrix);
    if (!g.index) g.setIndex([...Array(g.attributes.position.count).keys()]);
    return g;
  });
  const nv = parts.reduce((n, g) => n + g.attributes.position.count, 0);
  const ni = parts.reduce((n, g) => n + g.index.count, 0);
  const pos = new Float32Array(3 * nv), nor = new Float32Array(3 * nv), idx = new Uint32Array(ni);
  let v = 0, i = 0;
  for (const g of parts) {
    pos.set(g.attributes.position.array, 3 * v);
    nor.set(g.attributes.normal.array, 3 * v);
    for (const k of g.index.array) idx[i++] = k + v;
    v += g.attributes.position.count;
  }
  const geo = new THREE.BufferGeometry();
  geo.setAttribute("position", new THREE.BufferAttribute(pos, 3));
  geo.setAttribute("normal", new THREE.BufferAttribute(nor, 3));
  geo.setIndex(new THREE.BufferAttribute(idx, 1));
  const mesh = new THREE.Mesh(geo, meshes[0].material);
  mesh.name = meshes.length === 1 ? meshes[0].name : `fixed solids ${meshes[0].material.color.getHexString()}`;
  mesh.userData.parts = meshes.map((m) => m.name);
  return mesh;
}
{
  const byMat = new Map();
  for (const m of statics) {
    if (!byMat.has(m.material)) byMat.set(m.material, []);
    byMat.get(m.material).push(m);
  }
  for (const list of byMat.values()) scene.add(mergeMeshes(list));
}

// ------------------------------------------------------------------------------------------------ arms
function capsuleMesh(c, colour) {
  const a = new THREE.Vector3(...c.p0), b = new THREE.Vector3(...c.p1);
  const len = a.distanceTo(b);
  // fewer facets in a software WebGL, where every triangle costs CPU time (40 % of the arms' frame)
  const geo = len > 1e-6 ? new THREE.CapsuleGeometry(c.r, len, softwareGL ? 3 : 4, softwareGL ? 10 : 14)
    : new THREE.SphereGeometry(c.r, softwareGL ? 10 : 14, softwareGL ? 7 : 10);
  const mesh = new THREE.Mesh(geo, material(colour));
  mesh.position.copy(a).add(b).multiplyScalar(0.5);
  if (len > 1e-6) mesh.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), b.clone().sub(a).normalize());
  mesh.name = c.name;
  return mesh;
}

const arms = D.arms.map((A) => {
  const root = new THREE.Group();
  root.matrixAutoUpdate = false;
  root.matrix.copy(mat(A.base));
  scene.add(root);
  const frames = [root], joints = [];
  let parent = root;
  A.chain.pre.forEach((rows, k) => {
    const pre = new THREE.Group();
    pre.matrixAutoUpdate = false;
    pre.matrix.copy(mat(rows));
    parent.add(pre);
    const j = new THREE.Group();
    pre.add(j);
    joints.push({ group: j, axis: new THREE.Vector3(...A.chain.axes[k]) });
    frames.push(j);
    parent = j;
  });
  const flange = new THREE.Group();
  flange.matrixAutoUpdate = false;
  flange.matrix.copy(mat(A.chain.tip));
  parent.add(flange);
  const dark = "#444a52", tool = "#2b2b2b";
  const stateful = [];
  let penMesh = null;
  A.capsules.forEach((c, i) => {
    const colour = c.state === "pen" ? "#777777" : c.tool ? tool : (i % 2 ? A.color : dark);
    // neighbouring links' capsules share their end spheres: draw every other one a hair thinner so
    // that their surfaces do not fight in the depth buffer
    const mesh = capsuleMesh(i % 2 && !c.tool ? { ...c, r: c.r * 0.985 } : c, colour);
    (c.frame >= 0 ? frames[c.frame] : flange).add(mesh);
    if (c.state !== "always") stateful.push({ mesh, state: c.state });
    if (c.state === "pen") { penMesh = mesh; mesh.material = mesh.material.clone(); }
  });
  // the pen tip: a small dark cone below the pen capsule down to the tcp (z forward of the flange)
  const tipMark = new THREE.Mesh(new THREE.SphereGeometry(0.004, 10, 8), material("#d32f2f"));
  tipMark.position.set(0, 0, 0);
  const tcp = new THREE.Group();
  flange.add(tcp);
  const penCap = A.capsules.find((c) => c.state === "pen");
  if (penCap) tcp.position.set(0, 0, Math.max(penCap.p0[2], penCap.p1[2]) + penCap.r + 0.02);
  tcp.add(tipMark);
  // the mobile base: its chassis on wheels where the data give them, else its collision box
  const riding = SOLIDS.filter((s) => s.arm === A.name);
  for (const s of riding) root.add(solidMesh(s));
  if (!riding.some((s) => s.kind === "chassis")) {
    for (const b of D.boxes) if (b.kind === "mobile_base" && b.arm === A.name) root.add(boxMesh(b));
  }
  const q = decode(A.q), dof = A.joints.length;
  const st = A.stages;
  const arm = {
    A, root, joints, stateful, penMesh, tcp, q, dof, qScale: A.q.scale,
    stT0: decode(st.t0), stKind: decode(st.kind), stPen: decode(st.pen),
    holdT: A.holding.map((h) => h[0]),
  };
  if (A.base_track) {
    arm.regions = A.regions.map(mat);
    arm.bRegion = decode(A.base_track.region);
    arm.bXYZ = decode(A.base_track.xyz);
  }
  return arm;
});

// ---------------------------------------------------------------------------------------------- the ink
// per arm: its ink points (paper px) in drawing order with the time each is drawn
for (const A of D.arms) {
  const xy = decode(A.ink.xy), tt = decode(A.ink.t), fl = decode(A.ink.flags);
  const s = A.ink.xy.scale, [ox, oy] = A.ink.xy.offset, n = tt.length, k = ink.ppm;
  const px = new Float32Array(2 * n);
  for (let i = 0; i < n; i++) {
    px[2 * i] = (ox + xy[2 * i] * s - C.x0) * k;
    px[2 * i + 1] = (oy + xy[2 * i + 1] * s - C.y0) * k;
  }
  ink.arms.push({ px, t: tt, flags: fl, done: 0 });
}
function inkUpTo(t, now) {
  const g = ink.g;
  if (t < ink.t) {  // back in time: start again from white paper
    g.fillStyle = "#ffffff";
    g.fillRect(0, 0, ink.cv.width, ink.cv.height);
    for (const a of ink.arms) a.done = 0;
    ink.dirty = true;
    ink.tiles.fill(1);
  } else if (ink.t < 0) {
    g.fillStyle = "#ffffff";
    g.fillRect(0, 0, ink.cv.width, ink.cv.height);
  }
  ink.t = t;
  for (const a of ink.arms) {
    const end = upperBound(a.t, t);
    if (end <= a.done) continue;
    let pen = -1, m = 2;
    g.beginPath();
    for (let i = Math.max(a.done, 1); i < end; i++) {
      if (a.flags[i] & 128) continue;  // a new run starts at i
      const c = a.flags[i] & 127;
      if (c !== pen) {
        if (pen >= 0) g.stroke();
        pen = c;
        g.strokeStyle = penColour(c);
        g.lineWidth = Math.max(1, (D.pens[c] ? D.pens[c].width_mm : 0.3) * ink.ppm);
        m = g.lineWidth / 2 + 2;  // the line's half width and its anti-aliased edge
        g.beginPath();
      }
      const xa = a.px[2 * i - 2], ya = a.px[2 * i - 1], xb = a.px[2 * i], yb = a.px[2 * i + 1];
      g.moveTo(xa, ya);
      g.lineTo(xb, yb);
      markTiles(Math.min(xa, xb) - m, Math.min(ya, yb) - m, Math.max(xa, xb) + m, Math.max(ya, yb) + m);
    }
    if (pen >= 0) g.stroke();
    if (end > a.done) ink.dirty = true;
    a.done = end;
  }
  // while playing, the picture goes to the GPU a few times a second; at once when paused
  if (ink.dirty && (!state.playing || now - ink.lastUpload > 200)) {
    uploadInk();
    ink.dirty = false;
    ink.lastUpload = now;
  }
}
function markTiles(x0, y0, x1, y1) {
  const s = ink.tile;
  const i0 = Math.max(0, Math.floor(x0 / s)), i1 = Math.min(ink.tx - 1, Math.floor(x1 / s));
  const j0 = Math.max(0, Math.floor(y0 / s)), j1 = Math.min(ink.ty - 1, Math.floor(y1 / s));
  for (let j = j0; j <= j1; j++) for (let i = i0; i <= i1; i++) ink.tiles[j * ink.tx + i] = 1;
}
// only the tiles of the picture that changed go to the GPU, at every level, and are redrawn on screen
function uploadInk() {
  const glTex = renderer.properties.get(ink.texture).__webglTexture;
  const W = ink.cv.width, H = ink.cv.height, s = ink.tile, { tx, ty, tiles } = ink;
  const gl = renderer.getContext();
  if (glTex) {
    renderer.state.bindTexture(gl.TEXTURE_2D, glTex);
    gl.pixelStorei(gl.UNPACK_FLIP_Y_WEBGL, false);
    gl.pixelStorei(gl.UNPACK_PREMULTIPLY_ALPHA_WEBGL, false);
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 4);
  }
  for (let j = 0; j < ty; j++) {  // each run of changed tiles along a row of tiles: one rectangle
    for (let i = 0; i < tx; i++) {
      if (!tiles[j * tx + i]) continue;
      let e = i;
      while (e + 1 < tx && tiles[j * tx + e + 1]) e++;
      tiles.fill(0, j * tx + i, j * tx + e + 1);
      uploadRect(i * s, j * s, Math.min(W, (e + 1) * s), Math.min(H, (j + 1) * s), glTex, gl);
      i = e;
    }
  }
  if (!glTex) ink.texture.needsUpdate = true;  // not on the GPU yet: three uploads every level
}
function uploadRect(x0, y0, x1, y1, glTex, gl) {
  const L = ink.levels;
  damagePaper(x0, y0, x1, y1);
  for (let k = 0; k < L.length; k++) {
    if (k > 0) {  // level k from level k - 1 over the rectangle, grown to whole 2 x 2 blocks
      const nx0 = x0 >> 1, ny0 = y0 >> 1;
      const nx1 = Math.min(L[k].cv.width, (x1 + 1) >> 1), ny1 = Math.min(L[k].cv.height, (y1 + 1) >> 1);
      if (nx1 <= nx0 || ny1 <= ny0) break;
      L[k].g.drawImage(L[k - 1].cv, 2 * nx0, 2 * ny0, 2 * (nx1 - nx0), 2 * (ny1 - ny0),
        nx0, ny0, nx1 - nx0, ny1 - ny0);
      x0 = nx0; y0 = ny0; x1 = nx1; y1 = ny1;
    }
    if (glTex) {
      gl.texSubImage2D(gl.TEXTURE_2D, k, x0, y0, gl.RGBA, gl.UNSIGNED_BYTE,
        L[k].g.getImageData(x0, y0, x1 - x0, y1 - y0));
    }
  }
}

// ------------------------------------------------------------------------- drawing only what changed
// A software WebGL (SwiftShader) pays for every pixel on the CPU: a 1280 x 800 frame of this scene
// costs it 40-80 ms, too slow for 30 fps. Playing, most of the picture does not change, so a frame
// redraws only the screen rectangles of what changed: each arm where it was and where it is, a dock
// pen taken or put back, the paper where new ink went to the GPU. The rest stays from the frame before
// (preserveDrawingBuffer). A camera move, a resize, a resolution change or shadows redraw everything.
const damage = { full: true, rects: [] };
const _box = new THREE.Box3(), _p = new THREE.Vector3();
function screenRect(box) {  // [x0, y0, x1, y1] CSS px, y down, of a world box; null: redraw all
  if (box.isEmpty()) return [0, 0, 0, 0];
  const W = viewSize.w, H = viewSize.h;
  let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
  for (let i = 0; i < 8; i++) {
    _p.set(i & 1 ? box.max.x : box.min.x, i & 2 ? box.max.y : box.min.y, i & 4 ? box.max.z : box.min.z);
    _p.applyMatrix4(camera.matrixWorldInverse);
    if (_p.z > -camera.near) return null;  // a corner behind the camera: no sound rectangle
    _p.applyMatrix4(camera.projectionMatrix);
    const sx = (_p.x + 1) / 2 * W, sy = (1 - _p.y) / 2 * H;
    x0 = Math.min(x0, sx); x1 = Math.max(x1, sx); y0 = Math.min(y0, sy); y1 = Math.max(y1, sy);
  }
  return [Math.floor(x0) - 2, Math.floor(y0) - 2, Math.ceil(x1) + 2, Math.ceil(y1) + 2];
}
function damageRect(r) {
  if (r === null) damage.full = true;
  else if (!damage.full) damage.rects.push(r);
}
function damageObject(obj) {
  obj.updateWorldMatrix(true, false);
  camera.updateMatrixWorld();
  damageRect(screenRect(_box.setFromObject(obj)));
}
function damagePaper(x0, y0, x1, y1) {  // a rectangle of the ink picture (level 0 px)
  const k = 1 / ink.ppm;
  _box.makeEmpty();
  for (const [x, y] of [[x0, y0], [x1, y0], [x0, y1], [x1, y1]]) {
    for (const z of [0, 0.001]) _box.expandByPoint(onCanvas(C.x0 + x * k, C.y0 + y * k, z));
  }
  camera.updateMatrixWorld();
  damageRect(screenRect(_box));
}
const area = (r) => Math.max(0, r[2] - r[0]) * Math.max(0, r[3] - r[1]);
function mergedRects() {  // the damaged rectangles inside the view, overlapping ones merged
  const W = viewSize.w, H = viewSize.h, out = [];
  for (const r of damage.rects) {
    const c = [Math.max(0, r[0]), Math.max(0, r[1]), Math.min(W, r[2]), Math.min(H, r[3])];
    if (area(c) > 0) out.push(c);
  }
  // each rectangle is a pass over what the camera sees of it: merge the pair that grows the least
  // while that is little, or while there are more than 6
  for (;;) {
    let bi = -1, bj = -1, best = Infinity, bu = null;
    for (let i = 0; i < out.length; i++) {
      for (let j = i + 1; j < out.length; j++) {
        const a = out[i], b = out[j];
        const u = [Math.min(a[0], b[0]), Math.min(a[1], b[1]), Math.max(a[2], b[2]), Math.max(a[3], b[3])];
        const grow = area(u) - area(a) - area(b);
        if (grow < best) { best = grow; bi = i; bj = j; bu = u; }
      }
    }
    if (bi < 0 || !(best <= 0.3 * (area(out[bi]) + area(out[bj])) + 400 || out.length > 6)) break;
    out[bi] = bu;
    out.splice(bj, 1);
  }
  return out;
}
function draw() {
  const W = viewSize.w, H = viewSize.h;
  const rects = damage.full || shadows.on ? null : mergedRects();
  let px = W * H;
  if (rects && rects.reduce((s, r) => s + area(r), 0) < 0.7 * W * H) {
    px = 0;
    renderer.setScissorTest(true);
    // the whole view in device pixels as three sets its viewport (rounded, where the canvas's
    // size is floored): the mapping of a whole-view frame
    const k = renderer.getPixelRatio(), BW = Math.round(W * k), BH = Math.round(H * k);
    const aspect = camera.aspect;  // setViewOffset sets it to fullWidth / fullHeight: keep the view's
    for (const r of rects) {
      // the camera's view of this rectangle only: its frustum culls what lies outside it (the
      // other arm); the rectangle in whole device pixels, so that viewport, scissor and
      // view offset put every pixel where a whole-view frame has it, at any pixel ratio
      const x0 = Math.max(0, Math.floor(r[0] * BW / W)), x1 = Math.min(BW, Math.ceil(r[2] * BW / W));
      const y0 = Math.max(0, Math.floor(r[1] * BH / H)), y1 = Math.min(BH, Math.ceil(r[3] * BH / H));
      if (x1 <= x0 || y1 <= y0) continue;
      camera.setViewOffset(BW, BH, x0, y0, x1 - x0, y1 - y0);
      camera.aspect = aspect;
      camera.updateProjectionMatrix();
      // three takes CSS px and multiplies them by the pixel ratio; GL's y runs up
      renderer.setViewport(x0 / k, (BH - y1) / k, (x1 - x0) / k, (y1 - y0) / k);
      renderer.setScissor(x0 / k, (BH - y1) / k, (x1 - x0) / k, (y1 - y0) / k);
      renderer.render(scene, camera);
      px += area(r);
    }
    camera.aspect = aspect;
    camera.clearViewOffset();
    renderer.setViewport(0, 0, W, H);
    renderer.setScissorTest(false);
  } else {
    renderer.render(scene, camera);
  }
  stats.drawnShare = 0.9 * stats.drawnShare + 0.1 * px / Math.max(1, W * H);
  stats.lastRects = px < W * H ? rects : null;
  damage.full = false;
  damage.rects.length = 0;
}

// ----------------------------------------------------------------------------------------- shadows
// The sun casts the arms' shadows onto the table, the docks and the paper. A moving shadow falls
// outside its arm's rectangle, so with shadows every frame is drawn whole: off by default in a
// software WebGL (measured there: see benchmarks/bench_viewer.py), on with a GPU; key s toggles.
const shadows = { on: false };
function setShadows(on) {
  shadows.on = on;
  renderer.shadowMap.enabled = on;
  renderer.shadowMap.type = THREE.PCFShadowMap;
  sun.castShadow = on;
  if (on) {
    const c = lo.clone().add(hi).multiplyScalar(0.5), r = radius * 1.1;
    sun.target.position.copy(c);
    sun.position.copy(c).add(new THREE.Vector3(0.35, -0.5, 1).normalize().multiplyScalar(4 * r));
    const cam = sun.shadow.camera;
    cam.left = -r; cam.right = r; cam.top = r; cam.bottom = -r; cam.near = 0.1; cam.far = 8 * r;
    cam.updateProjectionMatrix();
    sun.shadow.mapSize.set(1024, 1024);
    sun.shadow.bias = -0.0005;
  }
  scene.traverse((o) => {
    if (!o.isMesh) return;
    o.castShadow = on && o.name !== "paper";
    o.receiveShadow = on;
  });
  for (const m of matCache.values()) m.needsUpdate = true;
  for (const arm of arms) if (arm.penMesh) arm.penMesh.material.needsUpdate = true;
  scene.getObjectByName("paper").material.needsUpdate = true;
  if ($("shadows")) $("shadows").checked = on;
  damage.full = true;
  state.dirty = true;
}

// ------------------------------------------------------------------------------------------ the state
const nF = D.frames, dt = D.dt, T = D.duration;
const state = { t: 0, playing: true, speed: 16, dirty: true };

function stageAt(arm, t) {
  const i = Math.max(0, upperBound(arm.stT0, t) - 1);
  if (!arm.stT0.length || t > arm.A.stages.end + 1e-6) return { kind: -1, pen: -1 };
  return { kind: arm.stKind[i], pen: arm.stPen[i] };
}
function holdingAt(arm, t) {  // [pen index (-2: none), fingers closed, dock the pen came from]
  const i = upperBound(arm.holdT, t) - 1;
  if (i < 0) return [-2, 0, -1];
  const h = arm.A.holding[i];
  return [h[2], h[3], h[4]];
}
const _v = new THREE.Vector3();
function pose(t, now = performance.now()) {
  const f = Math.min(Math.max(t / dt, 0), nF - 1), i = Math.min(Math.floor(f), nF - 2), w = f - i;
  for (const arm of arms) {
    const { q, dof, qScale } = arm;
    for (let k = 0; k < dof; k++) {
      const a = q[i * dof + k], b = q[(i + 1) * dof + k];
      arm.joints[k].group.quaternion.setFromAxisAngle(arm.joints[k].axis, (a + (b - a) * w) * qScale);
    }
    if (arm.regions) {
      const j = w < 0.5 ? i : i + 1;
      const m = arm.root.matrix.copy(arm.regions[arm.bRegion[j]]);
      const x = arm.bXYZ;
      m.setPosition(x[3 * i] + (x[3 * i + 3] - x[3 * i]) * w, x[3 * i + 1] + (x[3 * i + 4] - x[3 * i + 1]) * w,
        x[3 * i + 2] + (x[3 * i + 5] - x[3 * i + 2]) * w);
      arm.root.matrixWorldNeedsUpdate = true;
    }
    const [pen, closed, dock] = holdingAt(arm, t);
    arm.holding = pen;
    arm.dock = pen === -2 ? -1 : dock;
    for (const s of arm.stateful) {
      s.mesh.visible = s.state === "pen" ? pen !== -2 : (s.state === "closed") === (closed === 1);
    }
    if (arm.penMesh && pen !== -2) arm.penMesh.material.color.set(penColour(pen));
  }
  const taken = new Set(arms.map((a) => a.dock));
  for (const d of dockPens) {
    const v = d.pen >= 0 && !taken.has(d.dock);
    if (v !== d.mesh.visible) { d.mesh.visible = v; damageObject(d.mesh); }
  }
  inkUpTo(t, now);
  // the arms' screen boxes where they were and where they are now
  scene.updateMatrixWorld();
  camera.updateMatrixWorld();
  for (const arm of arms) {
    const r = screenRect(_box.setFromObject(arm.root));
    if (arm.rect) damageRect(arm.rect);
    damageRect(r);
    arm.rect = r;
  }
}

// -------------------------------------------------------------------------------------------- camera
const controls = new OrbitControls(camera, view);
controls.enableDamping = false;
controls.screenSpacePanning = true;
controls.addEventListener("change", () => { state.dirty = true; damage.full = true; });
const up = new THREE.Vector3(0, 0, 1);
function canvasNormal() { return new THREE.Vector3().setFromMatrixColumn(canvasM, 2).normalize(); }
function canvasCentre() { return onCanvas(C.x0 + C.w / 2, C.y0 + C.h / 2, 0); }
function frame(target, dir, r) {
  const fov = THREE.MathUtils.degToRad(camera.fov) / 2;
  const fit = Math.min(Math.tan(fov), Math.tan(fov) * camera.aspect);
  const dist = 0.95 * r / Math.sin(Math.atan(fit));
  controls.target.copy(target);
  camera.position.copy(target).addScaledVector(dir.clone().normalize(), dist);
  camera.near = Math.max(0.005, dist / 500);
  camera.far = dist * 50;
  camera.updateProjectionMatrix();
  controls.update();
  state.dirty = true;
  damage.full = true;
}
function overviewDir() {
  const n = canvasNormal(), h = n.clone().sub(up.clone().multiplyScalar(n.dot(up)));
  let fwd;
  if (h.length() > 0.5) fwd = h.normalize();  // a wall canvas: look from its front
  else {  // a table canvas: from beyond the canvas, facing the arms
    const armsAt = new THREE.Vector3();
    for (const a of arms) armsAt.add(new THREE.Vector3().setFromMatrixPosition(a.root.matrix));
    armsAt.multiplyScalar(1 / Math.max(1, arms.length));
    fwd = canvasCentre().sub(armsAt);
    fwd.z = 0;
    if (fwd.length() < 1e-6) fwd.set(0, -1, 0);
    fwd.normalize();
  }
  const el = h.length() > 0.5 ? 0.5 : 0.75;
  return fwd.applyAxisAngle(up, 0.45).multiplyScalar(Math.cos(el)).add(up.clone().multiplyScalar(Math.sin(el)));
}
const presets = [
  { name: "Overview", go: () => frame(centre, overviewDir(), radius * (canvasNormal().z > 0.7 ? 1 : 1.25)) },
  { name: "Canvas", go: () => {
    // square on to the canvas, its x axis across the screen and y down it (as the drawing's)
    const n = canvasNormal(), ydir = new THREE.Vector3().setFromMatrixColumn(canvasM, 1).normalize();
    const dir = n.clone().addScaledVector(ydir, 0.04);
    frame(canvasCentre(), dir, 0.55 * Math.hypot(C.w, C.h) * 1e-3);
  } },
  ...arms.map((arm) => ({ name: arm.A.name, go: () => {
    const p = new THREE.Vector3().setFromMatrixPosition(arm.root.matrix).add(new THREE.Vector3(0, 0, 0.35));
    const out = p.clone().sub(centre); out.z = 0;
    if (out.length() < 1e-6) out.set(1, 0, 0);
    frame(p, out.normalize().applyAxisAngle(up, -0.6).add(new THREE.Vector3(0, 0, 0.7)), 0.75);
  } })),
];

// ---------------------------------------------------------------------------------------------- the UI
const slider = $("slider"), playBtn = $("play"), speedSel = $("speed"), timeEl = $("time");
slider.max = String(T);
slider.step = String(Math.max(dt / 4, 0.01));
const camBar = $("cams");
presets.forEach((p, i) => {
  const b = document.createElement("button");
  b.textContent = p.name;
  b.title = `camera: ${p.name} (key ${i + 1})`;
  b.onclick = () => p.go();
  camBar.appendChild(b);
});
$("help").append(" · s shadows");
{
  const lab = document.createElement("label"), box = document.createElement("input");
  box.type = "checkbox";
  box.id = "shadows";
  box.onchange = () => setShadows(box.checked);
  lab.title = "the sun's shadows (key s); slow in a software WebGL";
  lab.append(box, document.createTextNode(" shadows"));
  camBar.after(lab);
}
// legend: arms, pens, stages
{
  const lg = $("legend");
  const row = (swatch, text, round) => {
    const r = document.createElement("div");
    r.className = "lg";
    const s = document.createElement("span");
    s.className = round ? "sw round" : "sw";
    s.style.background = swatch;
    r.append(s, document.createTextNode(text));
    lg.appendChild(r);
  };
  const h = (text) => { const e = document.createElement("div"); e.className = "lgh"; e.textContent = text; lg.appendChild(e); };
  h("Arms");
  for (const A of D.arms) row(A.color, `${A.name} (${A.model})`);
  h("Pens (ink)");
  D.pens.forEach((p) => row(p.color, `${p.name}, ${p.width_mm} mm`, true));
  h("Stages");
  D.kinds.forEach((k, i) => row(KIND_COLOURS[i], k));
  row("#d32f2f", "pen tip", true);
}
// per arm: the status line and the stage strip of the timeline
const strips = arms.map((arm) => {
  const wrap = document.createElement("div");
  wrap.className = "strip";
  const label = document.createElement("span");
  label.className = "slabel";
  label.textContent = arm.A.name;
  label.style.borderLeft = `6px solid ${arm.A.color}`;
  const cv = document.createElement("canvas");
  cv.height = 14;
  wrap.append(label, cv);
  $("strips").appendChild(wrap);
  const status = document.createElement("div");
  status.className = "status";
  $("status").appendChild(status);
  cv.addEventListener("pointerdown", (e) => {
    const r = cv.getBoundingClientRect();
    seek(T * (e.clientX - r.left) / r.width);
  });
  return { cv, status, arm };
});
function drawStrips() {
  for (const { cv, arm } of strips) {
    cv.width = Math.max(100, Math.floor(cv.clientWidth * (window.devicePixelRatio || 1)));
    const g = cv.getContext("2d"), W = cv.width, H = cv.height, n = arm.stT0.length;
    g.clearRect(0, 0, W, H);
    for (let i = 0; i < n; i++) {
      const a = arm.stT0[i], b = i + 1 < n ? arm.stT0[i + 1] : arm.A.stages.end;
      g.fillStyle = KIND_COLOURS[arm.stKind[i]] || "#999";
      const x0 = Math.floor(W * a / T), x1 = Math.max(x0 + 1, Math.ceil(W * b / T));
      g.fillRect(x0, 0, x1 - x0, H);
      if (arm.stKind[i] === 0 && arm.stPen[i] >= 0) {  // drawing: the pen's colour along the bottom
        g.fillStyle = penColour(arm.stPen[i]);
        g.fillRect(x0, H - 4, x1 - x0, 4);
      }
    }
  }
}
// the page's text and timeline cursor change only where their content does: each change costs the
// browser a style, layout and paint pass on the CPU besides the 3D view
const cursorEl = $("cursor");
let shownTime = "";
function updateUI() {
  const tt = `${fmtTime(state.t)} / ${fmtTime(T)}`;
  if (tt !== shownTime) { timeEl.textContent = tt; shownTime = tt; }
  if (document.activeElement !== slider) slider.value = String(state.t);
  const left = `${(100 * state.t / Math.max(T, 1e-9)).toFixed(2)}%`;
  if (cursorEl.style.left !== left) cursorEl.style.left = left;
  for (const strip of strips) {
    const { status, arm } = strip;
    const s = stageAt(arm, state.t), pen = arm.holding;
    const key = `${s.kind} ${pen}`;
    if (key === strip.shown) continue;
    strip.shown = key;
    const stage = s.kind >= 0 ? D.kinds[s.kind] : "done";
    const penTxt = pen >= 0 ? D.pens[pen].name : pen === -1 ? "a pen" : "none";
    status.innerHTML = "";
    const sw = document.createElement("span");
    sw.className = "sw round";
    sw.style.background = pen >= 0 ? penColour(pen) : "transparent";
    const b = document.createElement("b");
    b.textContent = arm.A.name;
    b.style.color = arm.A.color;
    status.append(b, document.createTextNode(`: ${stage} · pen `), sw, document.createTextNode(penTxt));
  }
}
function seek(t) {
  state.t = Math.min(Math.max(t, 0), T);
  state.dirty = true;
}
function setPlaying(p) {
  state.playing = p;
  state.dirty = true;  // a paused picture gets the ink at once
  playBtn.textContent = p ? "❚❚ Pause" : "▶ Play";
  state.last = null;
}
const SPEEDS = [0.25, 1, 4, 16, 64, 256];
for (const s of SPEEDS) {
  const o = document.createElement("option");
  o.value = String(s);
  o.textContent = `${s}×`;
  if (s === state.speed) o.selected = true;
  speedSel.appendChild(o);
}
speedSel.onchange = () => { state.speed = Number(speedSel.value); };
function stepSpeed(d) {
  const i = Math.min(SPEEDS.length - 1, Math.max(0, SPEEDS.indexOf(state.speed) + d));
  state.speed = SPEEDS[i];
  speedSel.value = String(state.speed);
}
playBtn.onclick = () => setPlaying(!state.playing);
slider.oninput = () => seek(Number(slider.value));
window.addEventListener("keydown", (e) => {
  if (e.target && e.target.tagName === "SELECT") return;
  const k = e.key;
  if (k === " " || k === "k") { setPlaying(!state.playing); e.preventDefault(); }
  else if (k === "ArrowRight") { seek(state.t + (e.shiftKey ? 10 : 1) * Math.max(1, state.speed / 16)); e.preventDefault(); }
  else if (k === "ArrowLeft") { seek(state.t - (e.shiftKey ? 10 : 1) * Math.max(1, state.speed / 16)); e.preventDefault(); }
  else if (k === "+" || k === "=" || k === "]") stepSpeed(1);
  else if (k === "-" || k === "[") stepSpeed(-1);
  else if (k === "Home") seek(0);
  else if (k === "End") seek(T);
  else if (k === "h" || k === "?") $("help").classList.toggle("show");
  else if (k === "s") setShadows(!shadows.on);
  else if (/^[1-9]$/.test(k) && Number(k) <= presets.length) presets[Number(k) - 1].go();
});

function resize() {
  const w = view.clientWidth, h = view.clientHeight;
  viewSize.w = w;
  viewSize.h = h;
  renderer.setSize(w, h, false);
  camera.aspect = w / Math.max(h, 1);
  camera.updateProjectionMatrix();
  drawStrips();
  state.dirty = true;
  damage.full = true;
}
window.addEventListener("resize", resize);

// ------------------------------------------------------------------------------------------- the loop
const stats = { frames: 0, renders: 0, startMs: performance.now(), readyMs: null, drawnShare: 1 };
function adapt(ms) {
  if (!state.playing) {
    dyn.lastMs = null;
    if (dyn.ratio !== fullRatio) { dyn.ratio = fullRatio; setRatio(fullRatio); state.dirty = true; }
    return;
  }
  if (dyn.lastMs != null) {
    dyn.ema = 0.8 * dyn.ema + 0.2 * (ms - dyn.lastMs);
    if (dyn.ema > 36 && dyn.ratio > 0.3) { dyn.ratio = Math.max(0.3, dyn.ratio * 0.8); dyn.ema = 30; }
    else if (dyn.ema < 20 && dyn.ratio < fullRatio) { dyn.ratio = Math.min(fullRatio, dyn.ratio * 1.1); dyn.ema = 24; }
    setRatio(dyn.ratio);
  }
  dyn.lastMs = ms;
}
function tick(ms) {
  adapt(ms);
  if (state.playing && T > 0) {
    if (state.last != null) {
      state.t += (ms - state.last) * 1e-3 * state.speed;
      if (state.t > T) state.t = 0;
    }
    state.last = ms;
    state.dirty = true;
  }
  if (state.dirty) {
    pose(state.t, ms);
    updateUI();
    draw();
    state.dirty = false;
    stats.renders++;
  }
  stats.frames++;
  requestAnimationFrame(tick);
}

resize();
setShadows(!softwareGL);
pose(0);
presets[0].go();
setPlaying(true);
stats.readyMs = performance.now() - stats.startMs;
// for tests and scripts: the state, the camera presets and where the paper is on the screen
window.tspViewer = {
  state, stats, dyn, softwareGL, scene, renderer, camera3d: camera, presets: presets.map((p) => p.name),
  play: () => setPlaying(true), pause: () => setPlaying(false), seek: (t) => { seek(t); },
  camera: (i) => presets[i].go(), shadows: (on) => setShadows(on), redrawAll: () => { damage.full = true; },
  // the names of the solids drawn (those merged into one mesh by their own names), with their mesh
  solids: () => {
    const out = [];
    scene.traverse((o) => {
      if (o.isMesh) for (const n of o.userData.parts || [o.name]) out.push({ name: n, mesh: o.name, visible: o.visible });
    });
    return out;
  },
  // ms per frame of n frames played from the current time at the current speed and 30 frames/s,
  // as the loop draws them: pose, ink and status (JS), then drawing (finished by a pixel read)
  bench: (n = 30, { full = false } = {}) => {
    const gl = renderer.getContext(), px = new Uint8Array(4), was = state.playing;
    state.playing = true;  // ink goes to the GPU as while playing (a few times a second)
    let a = 0, b = 0, t = state.t, clock = performance.now();
    for (let i = 0; i < n; i++) {
      t = (t + state.speed / 30) % Math.max(T, 1e-9);
      clock += 1000 / 30;
      const t0 = performance.now();
      pose(t, clock); state.t = t; updateUI();
      const t1 = performance.now();
      if (full) damage.full = true;
      draw();
      gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
      a += t1 - t0; b += performance.now() - t1;
    }
    state.playing = was;
    state.dirty = true;
    return { pose_ms: a / n, render_ms: b / n };
  },
  paperRect: () => {
    const r = view.getBoundingClientRect(), out = { x0: 1e9, y0: 1e9, x1: -1e9, y1: -1e9 };
    for (const [x, y] of [[C.x0, C.y0], [C.x0 + C.w, C.y0], [C.x0 + C.w, C.y0 + C.h], [C.x0, C.y0 + C.h]]) {
      const p = onCanvas(x, y, 0).project(camera);
      const sx = r.left + (p.x + 1) / 2 * r.width, sy = r.top + (1 - p.y) / 2 * r.height;
      out.x0 = Math.min(out.x0, sx); out.x1 = Math.max(out.x1, sx);
      out.y0 = Math.min(out.y0, sy); out.y1 = Math.max(out.y1, sy);
    }
    return out;
  },
};
requestAnimationFrame(tick);
