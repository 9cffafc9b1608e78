(function () {
  'use strict';
  var D = JSON.parse(document.getElementById('ssvplan-data').textContent);
  var U = D.unit;
  var $ = function (id) { return document.getElementById(id); };
  var canvas = $('view'), ctx = canvas.getContext('2d');
  var spark = $('spark'), sctx = spark.getContext('2d');
  var slider = $('slider'), playBtn = $('play'), runSel = $('run');
  var speedSel = $('speed'), trailsBox = $('trails');
  var STEPS_PER_SECOND = 4;

  // ---- state (the URL hash may set run=N, frame=N, pause) ----
  var hash = {};
  location.hash.replace(/^#/, '').split('&').forEach(function (kv) {
    var p = kv.split('=');
    if (p[0]) hash[p[0]] = p.length > 1 ? decodeURIComponent(p[1]) : '1';
  });
  var runIndex = Math.min(Number(hash.run) || D.default_run || 0, Math.max(D.runs.length - 1, 0));
  var frame = 0, playing = D.runs.length > 0 && !hash.pause, speed = 1, hold = 0;
  var lastTime = null, dirty = true, firstDrawn = false;
  var W = 1, H = 1, DPR = 1;
  var B = D.bounds;
  var cam = {};
  function resetCamera() {
    cam.az = -1.05; cam.el = 0.42; cam.fov = 40 * Math.PI / 180;
    cam.target = [B.center[0], B.center[1], B.center[2]];
    cam.dist = B.radius / Math.sin(cam.fov / 2) * 1.05;
    dirty = true;
  }
  resetCamera();
  function run() { return D.runs[runIndex] || null; }
  function nFrames() { var r = run(); return r ? r.frames : 1; }

  // ---- colours ----
  function hexRgb(h) {
    var v = parseInt(h.slice(1), 16);
    return [(v >> 16) & 255, (v >> 8) & 255, v & 255];
  }
  function rgb(c, a) {
    var s = Math.round(c[0]) + ',' + Math.round(c[1]) + ',' + Math.round(c[2]);
    return a === undefined ? 'rgb(' + s + ')' : 'rgba(' + s + ',' + a + ')';
  }
  function mix(c, d, t) {
    return [c[0] + (d[0] - c[0]) * t, c[1] + (d[1] - c[1]) * t, c[2] + (d[2] - c[2]) * t];
  }
  var WHITE = [255, 255, 255], BLACK = [0, 0, 0], OBST = [138, 148, 166];
  var armRgb = D.arms.map(function (a) { return hexRgb(a.colour); });

  // ---- camera: orbit about a target, z up, perspective ----
  var eye, fwd, right, up, focal, NEAR = 0.02;
  function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
  function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
  function cross(a, b) {
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  }
  function norm(a) { var n = Math.sqrt(dot(a, a)) || 1; return [a[0] / n, a[1] / n, a[2] / n]; }
  function setupCamera() {
    var ce = Math.cos(cam.el), se = Math.sin(cam.el);
    var back = [ce * Math.cos(cam.az), ce * Math.sin(cam.az), se];
    eye = [0, 1, 2].map(function (i) { return cam.target[i] + cam.dist * back[i]; });
    fwd = [-back[0], -back[1], -back[2]];
    right = norm(cross(fwd, [0, 0, 1]));
    up = cross(right, fwd);
    focal = (Math.min(W, H) / 2) / Math.tan(cam.fov / 2);
  }
  function project(p) {
    var d = sub(p, eye), z = dot(d, fwd), zz = Math.max(z, NEAR);
    return [W / 2 + focal * dot(d, right) / zz, H / 2 - focal * dot(d, up) / zz, z];
  }
  function pt(arr, i) { return [arr[i] * U, arr[i + 1] * U, arr[i + 2] * U]; }
  function onFloor(p) { return [p[0], p[1], B.floor]; }

  // ---- primitives, painted far to near ----
  var prims = [];
  function addCapsule(a, b, r, colour) {
    var pa = project(a), pb = project(b);
    if (pa[2] < NEAR || pb[2] < NEAR) return;
    prims.push({ kind: 'cap', z: (pa[2] + pb[2]) / 2, a: pa, b: pb, r: r, c: colour });
  }
  function addSphere(c, r, colour) {
    var p = project(c);
    if (p[2] < NEAR) return;
    prims.push({ kind: 'sph', z: p[2], p: p, r: r, c: colour });
  }
  function addPoly(points, colour, alpha) {
    var ps = points.map(project), z = 0;
    for (var i = 0; i < ps.length; i++) { if (ps[i][2] < NEAR) return; z += ps[i][2]; }
    var n = norm(cross(sub(points[1], points[0]), sub(points[2], points[0])));
    var k = Math.abs(dot(n, norm([-0.4, -0.5, 0.77])));
    prims.push({ kind: 'poly', z: z / ps.length, ps: ps, c: mix(colour, WHITE, 0.3 * k),
                 alpha: alpha });
  }
  function strokeSeg(a, b, width, style, ox, oy) {
    var dx = b[0] - a[0], dy = b[1] - a[1];
    ctx.beginPath();
    if (dx * dx + dy * dy < 0.25) {
      ctx.fillStyle = style;
      ctx.arc(a[0] + ox, a[1] + oy, width / 2, 0, 2 * Math.PI);
      ctx.fill();
    } else {
      ctx.strokeStyle = style; ctx.lineWidth = width;
      ctx.moveTo(a[0] + ox, a[1] + oy); ctx.lineTo(b[0] + ox, b[1] + oy);
      ctx.stroke();
    }
  }
  function drawCapsule(q) {
    var w = Math.max(2 * q.r * focal / Math.max((q.a[2] + q.b[2]) / 2, NEAR), 0.3), c = q.c;
    ctx.lineCap = 'round';
    strokeSeg(q.a, q.b, w + 2, rgb(mix(c, BLACK, 0.45)), 0, 0);
    strokeSeg(q.a, q.b, w, rgb(c), 0, 0);
    strokeSeg(q.a, q.b, w * 0.55, rgb(mix(c, WHITE, 0.18)), -w * 0.1, -w * 0.1);
    strokeSeg(q.a, q.b, w * 0.22, rgb(mix(c, WHITE, 0.5)), -w * 0.2, -w * 0.2);
  }
  function drawSphere(q) {
    var x = q.p[0], y = q.p[1], rr = q.r * focal / Math.max(q.p[2], NEAR);
    var g = ctx.createRadialGradient(x - rr * 0.35, y - rr * 0.35, rr * 0.1, x, y, rr);
    g.addColorStop(0, rgb(mix(q.c, WHITE, 0.55), 0.9));
    g.addColorStop(1, rgb(mix(q.c, BLACK, 0.25), 0.85));
    ctx.fillStyle = g;
    ctx.beginPath(); ctx.arc(x, y, rr, 0, 2 * Math.PI); ctx.fill();
    ctx.strokeStyle = rgb(mix(q.c, BLACK, 0.4), 0.8); ctx.lineWidth = 1; ctx.stroke();
  }
  function drawPoly(q) {
    ctx.beginPath();
    ctx.moveTo(q.ps[0][0], q.ps[0][1]);
    for (var i = 1; i < q.ps.length; i++) ctx.lineTo(q.ps[i][0], q.ps[i][1]);
    ctx.closePath();
    ctx.fillStyle = rgb(q.c, q.alpha); ctx.fill();
    ctx.strokeStyle = rgb(mix(q.c, BLACK, 0.45), 0.9); ctx.lineWidth = 1; ctx.stroke();
  }

  // ---- floor, axes and shadows ----
  function line3(a, b, style, width) {
    var pa = project(a), pb = project(b);
    if (pa[2] < NEAR || pb[2] < NEAR) return;
    ctx.strokeStyle = style; ctx.lineWidth = width;
    ctx.beginPath(); ctx.moveTo(pa[0], pa[1]); ctx.lineTo(pb[0], pb[1]); ctx.stroke();
  }
  function drawFloor() {
    var z = B.floor, span = Math.max(B.hi[0] - B.lo[0], B.hi[1] - B.lo[1]) * 0.6 + 0.4;
    var step = span > 3 ? 0.5 : 0.25, n = Math.ceil(span / step);
    var cx = Math.round(B.center[0] / step) * step, cy = Math.round(B.center[1] / step) * step;
    ctx.lineCap = 'butt';
    for (var i = -n; i <= n; i++) {
      var x = cx + i * step, y = cy + i * step;
      var mx = Math.abs(x - Math.round(x)) < 1e-6, my = Math.abs(y - Math.round(y)) < 1e-6;
      line3([x, cy - n * step, z], [x, cy + n * step, z], mx ? '#c3c8d2' : '#dde0e6', 1);
      line3([cx - n * step, y, z], [cx + n * step, y, z], my ? '#c3c8d2' : '#dde0e6', 1);
    }
    var L = 0.3, o = [0, 0, z], axes = [[[L, 0, z], '#dc2626', 'x'], [[0, L, z], '#16a34a', 'y'],
                                       [[0, 0, z + L], '#2563eb', 'z']];
    ctx.lineCap = 'round';
    ctx.font = '11px system-ui, sans-serif'; ctx.textAlign = 'center';
    ctx.textBaseline = 'middle';
    axes.forEach(function (a) {
      line3(o, a[0], a[1], 2.5);
      var p = project([a[0][0] * 1.15, a[0][1] * 1.15, z + (a[0][2] - z) * 1.15]);
      if (p[2] > NEAR) { ctx.fillStyle = a[1]; ctx.fillText(a[2], p[0], p[1]); }
    });
  }
  function drawShadows(r, f) {
    var style = 'rgba(30,40,60,0.10)';
    ctx.lineCap = 'round';
    function cap(a, b, rad) {
      if (a[2] < B.floor && b[2] < B.floor) return;
      var pa = project(onFloor(a)), pb = project(onFloor(b));
      if (pa[2] < NEAR || pb[2] < NEAR) return;
      strokeSeg(pa, pb, 2 * rad * focal / ((pa[2] + pb[2]) / 2), style, 0, 0);
    }
    D.obstacles.forEach(function (o) {
      if (o.type === 'sphere') cap(pt(o.c, 0), pt(o.c, 0), o.r * U);
      else if (o.type === 'capsule') cap(pt(o.a, 0), pt(o.b, 0), o.r * U);
      else {
        var f0 = o.faces[4];
        var ps = [0, 3, 6, 9].map(function (i) { return project(onFloor(pt(f0, i))); });
        ctx.beginPath(); ctx.moveTo(ps[0][0], ps[0][1]);
        for (var i = 1; i < 4; i++) ctx.lineTo(ps[i][0], ps[i][1]);
        ctx.closePath(); ctx.fillStyle = style; ctx.fill();
      }
    });
    if (!r) return;
    D.arms.forEach(function (arm, k) {
      var seg = r.seg[k];
      if (!seg || !seg.length) return;
      var K = arm.radii.length, base = f * K * 6;
      for (var j = 0; j < K; j++) {
        cap(pt(seg, base + j * 6), pt(seg, base + j * 6 + 3), arm.radii[j] * U);
      }
    });
  }
  function frameIndex() { return Math.max(0, Math.min(nFrames() - 1, Math.round(frame))); }

  // ---- one picture ----
  function draw() {
    setupCamera();
    ctx.setTransform(DPR, 0, 0, DPR, 0, 0);
    ctx.fillStyle = '#f3f4f6';
    ctx.fillRect(0, 0, W, H);
    var r = run(), f = frameIndex();
    drawFloor();
    drawShadows(r, f);
    prims = [];
    D.obstacles.forEach(function (o) {
      if (o.type === 'sphere') addSphere(pt(o.c, 0), o.r * U, OBST);
      else if (o.type === 'capsule') addCapsule(pt(o.a, 0), pt(o.b, 0), o.r * U, OBST);
      else {
        o.faces.forEach(function (q) {
          addPoly([pt(q, 0), pt(q, 3), pt(q, 6), pt(q, 9)], OBST, 0.55);
        });
      }
    });
    if (r) {
      D.arms.forEach(function (arm, k) {
        var seg = r.seg[k];
        if (!seg || !seg.length) return;
        var K = arm.radii.length, base = f * K * 6;
        for (var j = 0; j < K; j++) {
          var i = base + j * 6;
          addCapsule(pt(seg, i), pt(seg, i + 3), arm.radii[j] * U, armRgb[k]);
        }
      });
    }
    prims.sort(function (a, b) { return b.z - a.z; });
    var drawn = 0;
    prims.forEach(function (q) {
      if (q.kind === 'cap') { drawCapsule(q); drawn += 1; }
      else if (q.kind === 'sph') drawSphere(q);
      else drawPoly(q);
    });
    drawTrails(r, f);
    drawLabels();
    updateReadout(f);
    drawSpark(f);
    var info = { frames: nFrames(), ready: true, drawnSegments: drawn, frame: f,
                 run: r ? r.key : null };
    window.ssvplanViewer = info;
    if (!firstDrawn) {
      firstDrawn = true;
      var st = $('ssvplan-status');
      st.setAttribute('data-drawn-segments', String(drawn));
      st.setAttribute('data-ready', 'true');
      st.setAttribute('data-frames', String(nFrames()));
      st.textContent = 'ready: drawn ' + drawn + ' segments, ' + nFrames() + ' frames';
    }
  }
  function drawTrails(r, f) {
    ctx.lineCap = 'round'; ctx.lineJoin = 'round';
    D.arms.forEach(function (arm, k) {
      var c = armRgb[k];
      if (r && trailsBox.checked && r.ee[k] && r.ee[k].length) {
        var ee = r.ee[k], started = false;
        ctx.strokeStyle = rgb(mix(c, BLACK, 0.2), 0.9); ctx.lineWidth = 2.5;
        ctx.beginPath();
        for (var t = 0; t <= f; t++) {
          var p = project(pt(ee, t * 3));
          if (p[2] < NEAR) { started = false; continue; }
          if (started) ctx.lineTo(p[0], p[1]); else { ctx.moveTo(p[0], p[1]); started = true; }
        }
        ctx.stroke();
      }
      [['start', arm.start], ['goal', arm.goal]].forEach(function (m) {
        if (!m[1]) return;
        var p = project(pt(m[1], 0)), x = p[0], y = p[1];
        if (p[2] < NEAR) return;
        ctx.lineWidth = 2; ctx.strokeStyle = '#111827'; ctx.fillStyle = rgb(c);
        ctx.beginPath();
        if (m[0] === 'start') {
          ctx.arc(x, y, 5, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
        } else {
          ctx.rect(x - 5, y - 5, 10, 10); ctx.fill(); ctx.stroke();
          ctx.beginPath(); ctx.moveTo(x - 5, y - 5); ctx.lineTo(x + 5, y + 5);
          ctx.moveTo(x + 5, y - 5); ctx.lineTo(x - 5, y + 5); ctx.stroke();
        }
      });
    });
  }
  function drawLabels() {
    ctx.font = '11px system-ui, sans-serif'; ctx.textAlign = 'center';
    ctx.textBaseline = 'middle'; ctx.fillStyle = '#374151';
    D.obstacles.forEach(function (o) {
      var c = o.type === 'capsule' ? o.a.map(function (v, i) { return (v + o.b[i]) / 2; }) : o.c;
      var p = project(pt(c, 0));
      if (p[2] > NEAR && o.name) ctx.fillText(o.name, p[0], p[1]);
    });
  }

  // ---- HUD ----
  function esc(s) {
    var map = { '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;' };
    return String(s).replace(/[&<>"]/g, function (ch) { return map[ch]; });
  }
  function buildLegend() {
    var st = D.status || 'unknown';
    var cls = st === 'coordinated' ? 'ok' : (st === 'failed' ? 'bad' : 'other');
    var h = '<h1>' + esc(D.scenario || 'planner result') + '</h1><div class="sub">' +
      esc((D.algorithm || '').toUpperCase()) + ' &middot; <span class="badge ' + cls + '">' +
      esc(st) + '</span>';
    if (D.clearance_mm !== null) h += ' &middot; clearance ' + D.clearance_mm + ' mm';
    h += '</div>';
    if (D.failure) {
      h += '<div class="fail">' + esc(D.failure.message) + '</div>';
    }
    D.arms.forEach(function (arm) {
      var info = [];
      if (arm.length_mm.path !== undefined) {
        info.push('path ' + Math.round(arm.length_mm.path) + ' mm');
      }
      if (arm.length_mm.uncoordinated !== undefined) {
        info.push('uncoord. ' + Math.round(arm.length_mm.uncoordinated) + ' mm');
      }
      arm.metrics.forEach(function (m) { info.push(esc(m[0]) + ' ' + esc(m[1])); });
      h += '<div class="arm"><span class="sw" style="background:' + arm.colour + '"></span>' +
        '<span><b>' + esc(arm.name) + '</b>' +
        (info.length ? '<br><span class="small">' + info.join(', ') + '</span>' : '') +
        '</span></div>';
    });
    h += '<div class="small">&#9679; start &nbsp;&#9746; goal (end effector) &middot; ' +
      'drag: orbit, shift/right-drag: pan, wheel: zoom</div>';
    $('legend').innerHTML = h;
    runSel.innerHTML = '';
    D.runs.forEach(function (r, i) {
      var o = document.createElement('option');
      o.value = String(i); o.textContent = r.label + ' paths';
      runSel.appendChild(o);
    });
    if (!D.runs.length) {
      var o = document.createElement('option');
      o.textContent = 'no paths'; runSel.appendChild(o); runSel.disabled = true;
    }
    runSel.value = String(runIndex);
  }
  function updateReadout(f) {
    var r = run(), h, spe = D.steps_per_edge;
    $('stepinfo').textContent = r ? 'step ' + (f / spe).toFixed(2) + ' / ' + (r.steps - 1)
                                  : 'no path';
    if (r && r.dist) {
      var d = r.dist[f] * U * 1000, coll = d < 0;
      h = '<div>' + esc(r.label) + ' paths</div><div class="dist' + (coll ? ' coll' : '') +
        '">min arm-arm ' + d.toFixed(0) + ' mm' + (coll ? ' &mdash; collision' : '') + '</div>';
    } else {
      h = '<div>' + (r ? esc(r.label) + ' paths' : 'no path in the result') + '</div>';
    }
    $('readout').innerHTML = h;
    if (String(slider.value) !== String(f)) slider.value = String(f);
  }
  function drawSpark(f) {
    var w = spark.clientWidth || 300, h = spark.clientHeight || 38, i;
    if (spark.width !== Math.round(w * DPR) || spark.height !== Math.round(h * DPR)) {
      spark.width = Math.round(w * DPR); spark.height = Math.round(h * DPR);
    }
    sctx.setTransform(DPR, 0, 0, DPR, 0, 0);
    sctx.clearRect(0, 0, w, h);
    sctx.font = '10px system-ui, sans-serif'; sctx.textBaseline = 'top';
    var r = run();
    if (!r || !r.dist) {
      sctx.fillStyle = '#6b7280';
      sctx.fillText('minimum arm-arm distance: needs two arms with paths', 4, 2);
      return;
    }
    var ds = r.dist, lo = 0, hi = 0, pad = 3;
    for (i = 0; i < ds.length; i++) { lo = Math.min(lo, ds[i]); hi = Math.max(hi, ds[i]); }
    if (hi - lo < 1) hi = lo + 1;
    var X = function (j) { return pad + (w - 2 * pad) * j / Math.max(ds.length - 1, 1); };
    var Y = function (v) { return 13 + (h - 13 - pad) * (hi - v) / (hi - lo); };
    sctx.fillStyle = 'rgba(220,38,38,0.12)';
    sctx.fillRect(0, Y(0), w, h - Y(0));
    sctx.strokeStyle = '#111827'; sctx.lineWidth = 1;
    sctx.beginPath(); sctx.moveTo(0, Y(0)); sctx.lineTo(w, Y(0)); sctx.stroke();
    if (D.clearance_mm) {
      var yc = Y(D.clearance_mm / 1000 / U);
      sctx.setLineDash([3, 3]); sctx.strokeStyle = '#6b7280';
      sctx.beginPath(); sctx.moveTo(0, yc); sctx.lineTo(w, yc); sctx.stroke();
      sctx.setLineDash([]);
    }
    sctx.strokeStyle = r.key === 'path' ? '#15803d' : '#dc2626'; sctx.lineWidth = 1.5;
    sctx.beginPath();
    for (i = 0; i < ds.length; i++) {
      if (i) sctx.lineTo(X(i), Y(ds[i])); else sctx.moveTo(X(i), Y(ds[i]));
    }
    sctx.stroke();
    if (D.failure && D.failure.step !== null && r.key === 'path') {
      var xf = X(Math.min(D.failure.step * D.steps_per_edge, ds.length - 1));
      sctx.strokeStyle = '#b91c1c'; sctx.setLineDash([2, 2]);
      sctx.beginPath(); sctx.moveTo(xf, 0); sctx.lineTo(xf, h); sctx.stroke();
      sctx.setLineDash([]);
    }
    sctx.strokeStyle = '#1f2937'; sctx.lineWidth = 1.5;
    sctx.beginPath(); sctx.moveTo(X(f), 0); sctx.lineTo(X(f), h); sctx.stroke();
    sctx.fillStyle = '#4b5563';
    sctx.fillText('min arm-arm distance over time (' + Math.round(lo * U * 1000) + ' .. ' +
                  Math.round(hi * U * 1000) + ' mm; red: collision)', 6, 1);
  }

  // ---- sizing, input, animation ----
  function resize() {
    DPR = window.devicePixelRatio || 1;
    W = Math.max(window.innerWidth, 1); H = Math.max(window.innerHeight, 1);
    canvas.width = Math.round(W * DPR); canvas.height = Math.round(H * DPR);
    dirty = true;
  }
  function setPlaying(p) {
    playing = p && D.runs.length > 0;
    playBtn.innerHTML = playing ? '&#10074;&#10074;' : '&#9654;';
    lastTime = null;
  }
  function setRun(i) {
    runIndex = i; frame = 0; hold = 0;
    slider.max = String(nFrames() - 1);
    dirty = true;
  }
  function stepBy(n) {
    setPlaying(false);
    frame = Math.max(0, Math.min(nFrames() - 1, frameIndex() + n));
    dirty = true;
  }
  playBtn.addEventListener('click', function () {
    if (!playing && frameIndex() >= nFrames() - 1) frame = 0;
    setPlaying(!playing);
  });
  slider.addEventListener('input', function () {
    frame = Number(slider.value); setPlaying(false); dirty = true;
  });
  speedSel.addEventListener('change', function () { speed = Number(speedSel.value) || 1; });
  runSel.addEventListener('change', function () { setRun(Number(runSel.value) || 0); });
  trailsBox.addEventListener('change', function () { dirty = true; });
  $('reset').addEventListener('click', resetCamera);
  canvas.addEventListener('dblclick', resetCamera);
  canvas.addEventListener('contextmenu', function (e) { e.preventDefault(); });
  var drag = null;
  canvas.addEventListener('pointerdown', function (e) {
    drag = { x: e.clientX, y: e.clientY, pan: e.button === 2 || e.shiftKey };
    canvas.classList.add('dragging');
    if (canvas.setPointerCapture) canvas.setPointerCapture(e.pointerId);
  });
  canvas.addEventListener('pointermove', function (e) {
    if (!drag) return;
    var dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX; drag.y = e.clientY;
    if (drag.pan) {
      var s = cam.dist / focal;
      for (var i = 0; i < 3; i++) cam.target[i] += (-dx * right[i] + dy * up[i]) * s;
    } else {
      cam.az -= dx * 0.008;
      cam.el = Math.max(-1.5, Math.min(1.5, cam.el + dy * 0.008));
    }
    dirty = true;
  });
  function endDrag() { drag = null; canvas.classList.remove('dragging'); }
  canvas.addEventListener('pointerup', endDrag);
  canvas.addEventListener('pointercancel', endDrag);
  canvas.addEventListener('wheel', function (e) {
    e.preventDefault();
    cam.dist = Math.max(0.2, Math.min(100, cam.dist * Math.exp(e.deltaY * 0.0012)));
    dirty = true;
  }, { passive: false });
  window.addEventListener('keydown', function (e) {
    var tag = e.target && e.target.tagName;
    if (tag === 'SELECT' || (tag === 'INPUT' && e.target.type !== 'range')) return;
    if (e.key === ' ') { e.preventDefault(); playBtn.click(); }
    else if (e.key === 'ArrowRight') stepBy(1);
    else if (e.key === 'ArrowLeft') stepBy(-1);
  });
  window.addEventListener('resize', resize);

  function tick(now) {
    if (playing) {
      if (lastTime !== null) {
        var dt = Math.min((now - lastTime) / 1000, 0.25), last = nFrames() - 1;
        if (frame >= last) {
          hold += dt;
          if (hold > 1.2) { frame = 0; hold = 0; }
        } else {
          frame = Math.min(last, frame + dt * STEPS_PER_SECOND * D.steps_per_edge * speed);
        }
        dirty = true;
      }
      lastTime = now;
    }
    if (dirty) { dirty = false; draw(); }
    window.requestAnimationFrame(tick);
  }

  buildLegend();
  resize();
  setRun(runIndex);
  if (hash.frame !== undefined) {
    frame = Math.max(0, Math.min(nFrames() - 1, Number(hash.frame) || 0));
  }
  setPlaying(playing);
  draw();
  dirty = false;
  window.requestAnimationFrame(tick);
})();
