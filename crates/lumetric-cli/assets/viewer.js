// lumetric report viewer: a small raw-WebGL point and surface viewer, no dependencies.
// Data comes from <script type="text/plain" id="..."> blocks holding base64 little-endian
// arrays: pts-xyz (float32 x,y,z in mm, camera frame x right, y down, z forward),
// pts-rgb (uint8 r,g,b), and optionally mesh-xyz, mesh-rgb, mesh-tri (uint32 indices).
// Left-drag orbits, right-drag or shift-drag pans, the wheel zooms, double-click resets;
// the points are shown first (the surface is a choice in the 'show' menu).
// After the first frame is drawn the page title ends with "drawn N points" and
// document.body gets data-drawn="N" (what the headless-browser test waits for).
(function () {
  'use strict';
  function blob(id) {
    var el = document.getElementById(id);
    if (!el) return null;
    var s = atob(el.textContent.replace(/\s+/g, ''));
    var b = new Uint8Array(s.length);
    for (var i = 0; i < s.length; i++) b[i] = s.charCodeAt(i);
    return b;
  }
  var status = document.getElementById('view-status');
  function say(t) { if (status) status.textContent = t; }
  var canvas = document.getElementById('view');
  if (!canvas) return;
  var ptsB = blob('pts-xyz'), rgbB = blob('pts-rgb');
  if (!ptsB || !rgbB) { say('no points to show'); return; }
  var pts = new Float32Array(ptsB.buffer), rgb = rgbB;
  var nPts = Math.floor(pts.length / 3);
  var meshB = blob('mesh-xyz'), meshC = blob('mesh-rgb'), triB = blob('mesh-tri');
  var mv = meshB ? new Float32Array(meshB.buffer) : null;
  var tri = triB ? new Uint32Array(triB.buffer) : null;

  var gl = canvas.getContext('webgl2', { antialias: true }) || canvas.getContext('webgl', { antialias: true });
  if (!gl) { say('this browser gives no WebGL context: the 3D view cannot be drawn'); return; }
  var uintIdx = (typeof WebGL2RenderingContext !== 'undefined' && gl instanceof WebGL2RenderingContext) ||
    !!gl.getExtension('OES_element_index_uint');

  function shader(type, src) {
    var s = gl.createShader(type);
    gl.shaderSource(s, src);
    gl.compileShader(s);
    if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
    return s;
  }
  function program(vs, fs) {
    var p = gl.createProgram();
    gl.attachShader(p, shader(gl.VERTEX_SHADER, vs));
    gl.attachShader(p, shader(gl.FRAGMENT_SHADER, fs));
    gl.linkProgram(p);
    if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(p));
    return p;
  }
  var pointProg = program(
    'attribute vec3 p; attribute vec3 c; uniform mat4 m; uniform float s; varying vec3 v;' +
    'void main(){ gl_Position = m * vec4(p, 1.0); gl_PointSize = s; v = c; }',
    'precision mediump float; varying vec3 v; void main(){ gl_FragColor = vec4(v, 1.0); }');
  var meshProg = program(
    'attribute vec3 p; attribute vec3 c; attribute vec3 n; uniform mat4 m; uniform mat3 r; varying vec3 v;' +
    'void main(){ gl_Position = m * vec4(p, 1.0); vec3 e = normalize(r * n);' +
    ' float l = abs(e.z); v = c * (0.25 + 0.75 * l); }',
    'precision mediump float; varying vec3 v; void main(){ gl_FragColor = vec4(v, 1.0); }');

  function buffer(target, data) {
    var b = gl.createBuffer();
    gl.bindBuffer(target, b);
    gl.bufferData(target, data, gl.STATIC_DRAW);
    return b;
  }
  var pBuf = buffer(gl.ARRAY_BUFFER, pts), cBuf = buffer(gl.ARRAY_BUFFER, rgb);

  // Bounds of the points: the orbit centre and the distance that fits them.
  var lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
  for (var i = 0; i < nPts; i++) for (var k = 0; k < 3; k++) {
    var x = pts[3 * i + k];
    if (x < lo[k]) lo[k] = x;
    if (x > hi[k]) hi[k] = x;
  }
  if (nPts === 0) { lo = [0, 0, 0]; hi = [1, 1, 1]; }
  var centre = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2];
  var radius = Math.max(1e-6, 0.5 * Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]));
  var fov = 40 * Math.PI / 180;

  // The surface: per-vertex normals from the triangles (area-weighted, two-sided shading).
  var mesh = null;
  if (mv && meshC && tri && tri.length >= 3 && uintIdx) {
    var nrm = new Float32Array(mv.length);
    for (var t = 0; t + 2 < tri.length; t += 3) {
      var a = 3 * tri[t], b = 3 * tri[t + 1], c = 3 * tri[t + 2];
      var ux = mv[b] - mv[a], uy = mv[b + 1] - mv[a + 1], uz = mv[b + 2] - mv[a + 2];
      var wx = mv[c] - mv[a], wy = mv[c + 1] - mv[a + 1], wz = mv[c + 2] - mv[a + 2];
      var nx = uy * wz - uz * wy, ny = uz * wx - ux * wz, nz = ux * wy - uy * wx;
      var o = [a, b, c];
      for (var q = 0; q < 3; q++) { nrm[o[q]] += nx; nrm[o[q] + 1] += ny; nrm[o[q] + 2] += nz; }
    }
    mesh = {
      p: buffer(gl.ARRAY_BUFFER, mv), c: buffer(gl.ARRAY_BUFFER, meshC), n: buffer(gl.ARRAY_BUFFER, nrm),
      i: buffer(gl.ELEMENT_ARRAY_BUFFER, tri), count: tri.length
    };
  }
  var mode = 'points';
  var modeSel = document.getElementById('view-mode');
  if (modeSel) {
    if (!mesh) modeSel.style.display = 'none';
    modeSel.onchange = function () { mode = modeSel.value; draw(); };
  }
  var sizeIn = document.getElementById('view-size');
  var pointSize = 2;
  if (sizeIn) sizeIn.oninput = function () { pointSize = +sizeIn.value; draw(); };

  var cam;
  // The first view: turned a little from the camera's so the relief shows.
  function reset() {
    var aspect = canvas.clientWidth / Math.max(1, canvas.clientHeight);
    var fit = radius / Math.tan(fov / 2) * (aspect < 1 ? 1 / aspect : 1) * 0.9;
    cam = { yaw: -0.4, pitch: 0.3, dist: fit, target: centre.slice() };
  }
  reset();

  function mul(a, b) { // column-major 4x4
    var r = new Float32Array(16);
    for (var i = 0; i < 4; i++) for (var j = 0; j < 4; j++) {
      var s = 0;
      for (var k = 0; k < 4; k++) s += a[k * 4 + j] * b[i * 4 + k];
      r[i * 4 + j] = s;
    }
    return r;
  }
  // The rotation from the camera frame (x right, y down, z forward) to the GL eye frame.
  function rotation() {
    var cy = Math.cos(cam.yaw), sy = Math.sin(cam.yaw), cp = Math.cos(cam.pitch), sp = Math.sin(cam.pitch);
    // R = diag(1,-1,-1) * Rx(pitch) * Ry(yaw), rows listed.
    var ry = [[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]];
    var rx = [[1, 0, 0], [0, cp, -sp], [0, sp, cp]];
    var m = [[0, 0, 0], [0, 0, 0], [0, 0, 0]];
    for (var i = 0; i < 3; i++) for (var j = 0; j < 3; j++)
      for (var k = 0; k < 3; k++) m[i][j] += rx[i][k] * ry[k][j];
    m[1] = m[1].map(function (x) { return -x; });
    m[2] = m[2].map(function (x) { return -x; });
    return m;
  }
  function matrices() {
    var R = rotation(), t = cam.target;
    var view = new Float32Array(16);
    for (var i = 0; i < 3; i++) {
      for (var j = 0; j < 3; j++) view[j * 4 + i] = R[i][j];
      view[12 + i] = -(R[i][0] * t[0] + R[i][1] * t[1] + R[i][2] * t[2]);
    }
    view[14] -= cam.dist;
    view[15] = 1;
    var aspect = canvas.width / Math.max(1, canvas.height);
    var near = Math.max(cam.dist - 3 * radius, cam.dist * 0.01), far = cam.dist + 3 * radius;
    var f = 1 / Math.tan(fov / 2);
    var proj = new Float32Array([f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) / (near - far), -1,
      0, 0, 2 * far * near / (near - far), 0]);
    var r3 = new Float32Array([R[0][0], R[1][0], R[2][0], R[0][1], R[1][1], R[2][1], R[0][2], R[1][2], R[2][2]]);
    return { mvp: mul(proj, view), rot: r3, R: R };
  }
  function attrib(prog, name, buf, size, type, norm) {
    var loc = gl.getAttribLocation(prog, name);
    if (loc < 0) return;
    gl.bindBuffer(gl.ARRAY_BUFFER, buf);
    gl.enableVertexAttribArray(loc);
    gl.vertexAttribPointer(loc, size, type, norm, 0, 0);
  }
  function resize() {
    var dpr = window.devicePixelRatio || 1;
    var w = Math.max(1, Math.round(canvas.clientWidth * dpr)), h = Math.max(1, Math.round(canvas.clientHeight * dpr));
    if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
  }
  var drawn = false;
  function draw() {
    resize();
    var m = matrices();
    gl.viewport(0, 0, canvas.width, canvas.height);
    gl.clearColor(0.125, 0.141, 0.165, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.enable(gl.DEPTH_TEST);
    for (var l = 0; l < 3; l++) gl.disableVertexAttribArray(l);
    if (mode === 'surface' && mesh) {
      gl.useProgram(meshProg);
      attrib(meshProg, 'p', mesh.p, 3, gl.FLOAT, false);
      attrib(meshProg, 'c', mesh.c, 3, gl.UNSIGNED_BYTE, true);
      attrib(meshProg, 'n', mesh.n, 3, gl.FLOAT, false);
      gl.uniformMatrix4fv(gl.getUniformLocation(meshProg, 'm'), false, m.mvp);
      gl.uniformMatrix3fv(gl.getUniformLocation(meshProg, 'r'), false, m.rot);
      gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, mesh.i);
      gl.drawElements(gl.TRIANGLES, mesh.count, gl.UNSIGNED_INT, 0);
    } else {
      gl.useProgram(pointProg);
      attrib(pointProg, 'p', pBuf, 3, gl.FLOAT, false);
      attrib(pointProg, 'c', cBuf, 3, gl.UNSIGNED_BYTE, true);
      gl.uniformMatrix4fv(gl.getUniformLocation(pointProg, 'm'), false, m.mvp);
      gl.uniform1f(gl.getUniformLocation(pointProg, 's'), pointSize * (window.devicePixelRatio || 1));
      gl.drawArrays(gl.POINTS, 0, nPts);
    }
    if (!drawn) {
      drawn = true;
      var n = mode === 'surface' && mesh ? mesh.count / 3 : nPts;
      var what = mode === 'surface' && mesh ? ' triangles' : ' points';
      document.body.setAttribute('data-drawn', String(n));
      document.title = document.title + ' \u2014 drawn ' + n + what;
      say('');
    }
  }
  var pending = false;
  function redraw() { if (!pending) { pending = true; requestAnimationFrame(function () { pending = false; draw(); }); } }

  var drag = null;
  canvas.addEventListener('contextmenu', function (e) { e.preventDefault(); });
  canvas.addEventListener('mousedown', function (e) {
    drag = { x: e.clientX, y: e.clientY, pan: e.button === 2 || e.shiftKey };
    e.preventDefault();
  });
  window.addEventListener('mouseup', function () { drag = null; });
  window.addEventListener('mousemove', function (e) {
    if (!drag) return;
    var dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX; drag.y = e.clientY;
    if (drag.pan) {
      // Move the target in the view plane: eye x right, eye y up.
      var R = matrices().R, s = 2 * cam.dist * Math.tan(fov / 2) / Math.max(1, canvas.clientHeight);
      for (var k = 0; k < 3; k++) cam.target[k] += (-dx * R[0][k] + dy * R[1][k]) * s;
    } else {
      cam.yaw -= dx * 0.008;
      cam.pitch = Math.max(-1.55, Math.min(1.55, cam.pitch - dy * 0.008));
    }
    redraw();
  });
  canvas.addEventListener('wheel', function (e) {
    e.preventDefault();
    cam.dist *= Math.exp(Math.max(-1, Math.min(1, e.deltaY * 0.001)));
    redraw();
  }, { passive: false });
  canvas.addEventListener('dblclick', function () { reset(); redraw(); });
  window.addEventListener('resize', redraw);
  try { draw(); } catch (err) { say('the 3D view failed: ' + err.message); }
})();
