(function () {
  'use strict';
  var D = JSON.parse(document.getElementById('ssvplan-data').textContent);
  var U = D.unit;
  var ROOT = 'ssvplan';
  var $ = function (id) { return document.getElementById(id); };
  var slider = $('slider'), playBtn = $('play'), runSel = $('run'), speedSel = $('speed');
  var meshesBox = $('meshes'), capsulesBox = $('capsules'), trailsBox = $('trails');
  var spark = $('spark'), sctx = spark.getContext('2d');

  // ---- state (the URL hash may set run=N, t=SECONDS, frame=N, speed=X, capsules, pause) ----
  var hash = {};
  location.hash.replace(/^#/, '').split('&').forEach(function (kv) {
    var p = kv.split('=');
    if (p[0]) hash[p[0]] = p.length > 1 ? decodeURIComponent(p[1]) : '1';
  });
  function clamp(v, lo, hi) { return Math.max(lo, Math.min(hi, v)); }
  var runIndex = clamp(Number(hash.run) || D.default_run || 0, 0, Math.max(D.runs.length - 1, 0));
  var time = 0, hold = 0, last = null, speed = 1;
  var playing = D.runs.length > 0 && hash.pause === undefined;
  function run() { return D.runs[runIndex] || null; }
  function duration() { var r = run(); return r ? r.duration : 0; }
  function frameAt(t) {
    var r = run();
    return r ? clamp(Math.round(t * r.fps), 0, Math.max(r.frames - 1, 0)) : 0;
  }

  // ---- meshcat: the viewer, and the scene built in Python ----
  if (typeof MeshCat === 'undefined' || !MeshCat.Viewer) {
    throw new Error('the meshcat viewer bundle did not load');
  }
  function bytes(b64) {
    var s = atob(b64), n = s.length, out = new Uint8Array(n);
    for (var i = 0; i < n; i++) out[i] = s.charCodeAt(i);
    return out;
  }
  function split(path) { return path.split('/').filter(function (s) { return s.length > 0; }); }
  var viewer = new MeshCat.Viewer($('meshcat-pane'));
  D.scene.forEach(function (cmd) { viewer.handle_command_bytearray(bytes(cmd)); });
  function hideAnimationControls() {
    // the page drives meshcat's animation itself (clock, speed, slider)
    var f = viewer.animator && viewer.animator.folder;
    if (f && f.domElement && f.domElement.parentElement) {
      f.domElement.parentElement.style.display = 'none';
    }
  }
  hideAnimationControls();
  function setVisible(path, v) { viewer.set_property(split(path), 'visible', !!v); }
  function countObjects() {
    var n = 0;
    viewer.scene_tree.find([ROOT]).object.traverse(function (o) {
      if (o.isMesh || o.isLine || o.isPoints) n += 1;
    });
    return n;
  }

  // ---- camera: orbit about the middle of the scene, z up ----
  function resetCamera() {
    var B = D.bounds, c = B.center, fov = 40;
    var az = -1.05, el = 0.42, dist = B.radius / Math.sin(fov / 2 * Math.PI / 180) * 1.2;
    var back = [Math.cos(el) * Math.cos(az), Math.cos(el) * Math.sin(az), Math.sin(el)];
    var eye = [0, 1, 2].map(function (i) { return c[i] + dist * back[i]; });
    viewer.camera.fov = fov;
    viewer.camera.far = Math.max(100, 4 * dist);
    // three.js is y up: world (x, y, z) is (x, z, -y) there
    viewer.set_property(['Cameras', 'default', 'rotated', '<object>'], 'position',
                        [eye[0], eye[2], -eye[1]]);
    viewer.controls.target.set(c[0], c[2], -c[1]);
    viewer.controls.update();
    viewer.set_dirty();
  }

  // ---- layers and replays ----
  function applyLayers() {
    var r = run();
    D.arms.forEach(function (arm, k) {
      arm.visual.forEach(function (p) { setVisible(p, meshesBox.checked); });
      arm.capsules.forEach(function (p) {
        setVisible(p, capsulesBox.checked || !arm.visual.length);
      });
      setVisible(arm.node, r ? r.moving[k] : false);
    });
    D.runs.forEach(function (rr, i) {
      rr.trails.forEach(function (p) { setVisible(p, i === runIndex && trailsBox.checked); });
    });
    var st = $('ssvplan-status');
    st.setAttribute('data-meshes', String(meshesBox.checked));
    st.setAttribute('data-capsules', String(capsulesBox.checked));
    st.setAttribute('data-trails', String(trailsBox.checked));
    viewer.set_dirty();
  }
  function setRun(i) {
    runIndex = i; time = 0; hold = 0;
    var r = run();
    if (r) {
      viewer.handle_command_bytearray(bytes(r.animation));
      viewer.animator.actions.forEach(function (a) { a.play(); a.paused = true; });
      slider.max = String(Math.round(r.duration * 1000));
    }
    hideAnimationControls();
    applyLayers();
    updateTiming();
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
    if (D.cycle_time_s !== null) h += ' &middot; cycle time ' + D.cycle_time_s.toFixed(3) + ' s';
    if (D.timing) h += ' (' + esc(D.timing) + ')';
    h += '</div>';
    if (D.failure) h += '<div class="fail">' + esc(D.failure.message) + '</div>';
    if (!D.timed) {
      h += '<div class="note">No trajectory in this result: the lockstep rows are replayed ' +
        'at a nominal 1 tick = 1 s.</div>';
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
      if (arm.visual.length) {
        info.push(esc(arm.robot) + ' visual ' + arm.faces + ' triangles' +
                  (arm.source_faces > arm.faces ? ' (of ' + arm.source_faces + ')' : ''));
      } else {
        info.push(esc(arm.robot) + ': no visual geometry, capsules shown');
      }
      arm.notes.forEach(function (n) { info.push('<i>' + esc(n) + '</i>'); });
      h += '<div class="arm"><span class="sw" style="background:' + esc(arm.colour) +
        '"></span><span><b>' + esc(arm.name) + '</b>' +
        (info.length ? '<br><span class="small">' + info.join(', ') + '</span>' : '') +
        '</span></div>';
    });
    h += '<div class="small">&#9679; start &nbsp;&#9632; goal (end effector) &middot; ' +
      'drag: orbit, right-drag: pan, wheel: zoom</div>';
    $('legend').innerHTML = h;
    runSel.innerHTML = '';
    D.runs.forEach(function (r, i) {
      var o = document.createElement('option');
      o.value = String(i); o.textContent = r.label;
      runSel.appendChild(o);
    });
    if (!D.runs.length) {
      var o = document.createElement('option');
      o.textContent = 'no motion'; runSel.appendChild(o); runSel.disabled = true;
    }
    runSel.value = String(runIndex);
  }
  function updateTiming() {
    var r = run(), el = $('timing');
    if (!el) return;
    if (!r) { el.textContent = 'no motion in the result'; el.className = 'nominal'; return; }
    if (r.timed) {
      el.textContent = 'real time (trajectory)';
      el.className = '';
    } else {
      el.textContent = 'nominal time: 1 tick = 1 s' +
        (D.cycle_time_s !== null ? ' (lockstep rows, not the trajectory)'
                                 : ' (the result has no trajectory)');
      el.className = 'nominal';
    }
  }
  function updateClock() {
    var r = run();
    $('clock').textContent = r ? 't = ' + time.toFixed(2) + ' s / ' + r.duration.toFixed(2) +
      ' s' + (r.timed ? '' : ' (' + (r.ticks - 1) + ' ticks)') : 'no motion';
  }
  function updateReadout() {
    var r = run(), f = frameAt(time), h;
    if (r && r.dist) {
      var d = r.dist[f] * U * 1000, coll = d < 0;
      h = '<div>' + esc(r.label) + '</div><div class="dist' + (coll ? ' coll' : '') +
        '">min arm-arm ' + d.toFixed(0) + ' mm' + (coll ? ' &mdash; collision' : '') +
        '</div><div class="small">(capsule model)</div>';
    } else if (r) {
      h = '<div>' + esc(r.label) + '</div>';
    } else {
      h = '<div>no motion in the result</div>';
    }
    $('readout').innerHTML = h + '<div id="timing"></div>';
    updateTiming();
  }
  function drawSpark() {
    var DPR = window.devicePixelRatio || 1, i;
    var w = spark.clientWidth || 300, h = spark.clientHeight || 38;
    if (spark.width !== Math.round(w * DPR) || spark.height !== Math.round(h * DPR)) {
      spark.width = Math.round(w * DPR); spark.height = Math.round(h * DPR);
    }
    sctx.setTransform(DPR, 0, 0, DPR, 0, 0);
    sctx.clearRect(0, 0, w, h);
    sctx.font = '10px system-ui, sans-serif'; sctx.textBaseline = 'top';
    var r = run();
    if (!r || !r.dist) {
      sctx.fillStyle = '#6b7280';
      sctx.fillText('minimum arm-arm distance: needs two arms in motion', 4, 2);
      return;
    }
    var ds = r.dist, lo = 0, hi = 0, pad = 3, T = Math.max(r.duration, 1e-9);
    for (i = 0; i < ds.length; i++) { lo = Math.min(lo, ds[i]); hi = Math.max(hi, ds[i]); }
    if (hi - lo < 1) hi = lo + 1;
    var X = function (t) { return pad + (w - 2 * pad) * t / T; };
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
    sctx.strokeStyle = r.key === 'uncoordinated' ? '#dc2626' : '#15803d'; sctx.lineWidth = 1.5;
    sctx.beginPath();
    for (i = 0; i < ds.length; i++) {
      var x = X(i / r.fps);
      if (i) sctx.lineTo(x, Y(ds[i])); else sctx.moveTo(x, Y(ds[i]));
    }
    sctx.stroke();
    if (D.failure && D.failure.step !== null && r.key === 'path') {
      var xf = X(Math.min(D.failure.step, r.duration));
      sctx.strokeStyle = '#b91c1c'; sctx.setLineDash([2, 2]);
      sctx.beginPath(); sctx.moveTo(xf, 0); sctx.lineTo(xf, h); sctx.stroke();
      sctx.setLineDash([]);
    }
    sctx.strokeStyle = '#1f2937'; sctx.lineWidth = 1.5;
    sctx.beginPath(); sctx.moveTo(X(time), 0); sctx.lineTo(X(time), h); sctx.stroke();
    sctx.fillStyle = '#4b5563';
    sctx.fillText('min arm-arm capsule distance over time (' + Math.round(lo * U * 1000) +
                  ' .. ' + Math.round(hi * U * 1000) + ' mm; red: collision)', 6, 1);
  }

  // ---- one picture ----
  function show() {
    var r = run();
    if (r && viewer.animator.actions.length) viewer.animator.seek(time);
    viewer.set_dirty();
    updateClock();
    updateReadout();
    drawSpark();
    var v = String(Math.round(time * 1000));
    if (slider.value !== v) slider.value = v;
    // the pose the animation gave the last moving joint of the first arm [m], for the tests
    var probe = D.arms.length && D.arms[0].probe ? viewer.scene_tree.find(split(D.arms[0].probe))
      .object.position : null;
    $('ssvplan-status').setAttribute('data-probe', probe ? [probe.x, probe.y, probe.z].map(
      function (x) { return x.toFixed(6); }).join(',') : '');
    if (window.ssvplanViewer) {
      window.ssvplanViewer.time = time;
      window.ssvplanViewer.frame = frameAt(time);
      window.ssvplanViewer.run = r ? r.key : null;
    }
  }
  function markReady() {
    viewer.render();  // the first picture, now
    var r = run(), n = countObjects();
    var net = (performance.getEntriesByType ? performance.getEntriesByType('resource') : [])
      .filter(function (e) { return /^(https?|wss?):/i.test(e.name); }).length;
    var frames = r ? r.frames : 1;
    window.ssvplanViewer = {
      frames: frames, ready: true, sceneObjects: n, duration: duration(),
      run: r ? r.key : null, time: time, frame: frameAt(time), network: net, viewer: viewer
    };
    var st = $('ssvplan-status');
    st.setAttribute('data-scene-objects', String(n));
    st.setAttribute('data-frames', String(frames));
    st.setAttribute('data-duration', duration().toFixed(6));
    st.setAttribute('data-run', r ? r.key : '');
    st.setAttribute('data-network', String(net));
    st.setAttribute('data-ready', 'true');
    st.textContent = 'ready: ' + n + ' scene objects, ' + frames + ' keyframes';
  }

  // ---- input, animation ----
  function setPlaying(p) {
    playing = p && D.runs.length > 0;
    playBtn.innerHTML = playing ? '&#10074;&#10074;' : '&#9654;';
    last = null;
  }
  function stepBy(n) {
    var r = run();
    if (!r) return;
    setPlaying(false);
    time = clamp((frameAt(time) + n) / r.fps, 0, r.duration);
    show();
  }
  playBtn.addEventListener('click', function () {
    if (!playing && time >= duration()) time = 0;
    setPlaying(!playing);
  });
  slider.addEventListener('input', function () {
    time = clamp(Number(slider.value) / 1000, 0, duration()); setPlaying(false); show();
  });
  speedSel.addEventListener('change', function () { speed = Number(speedSel.value) || 1; });
  runSel.addEventListener('change', function () { setRun(Number(runSel.value) || 0); show(); });
  [meshesBox, capsulesBox, trailsBox].forEach(function (box) {
    box.addEventListener('change', function () { applyLayers(); show(); });
  });
  $('reset').addEventListener('click', resetCamera);
  window.addEventListener('keydown', function (e) {
    var tag = e.target && e.target.tagName;
    if (tag === 'SELECT' || (tag === 'INPUT' && e.target.type !== 'range')) return;
    if (e.key === ' ') { e.preventDefault(); playBtn.click(); }
    else if (e.key === 'ArrowRight') stepBy(1);
    else if (e.key === 'ArrowLeft') stepBy(-1);
  });
  window.addEventListener('resize', function () { drawSpark(); });

  function tick(now) {
    if (playing) {
      if (last !== null) {
        var dt = Math.min((now - last) / 1000, 0.25), T = duration();
        if (time >= T) {
          hold += dt;
          if (hold > 1.0) { time = 0; hold = 0; }
        } else {
          time = Math.min(T, time + dt * speed);
        }
        show();
      }
      last = now;
    } else {
      last = null;
    }
    window.requestAnimationFrame(tick);
  }

  buildLegend();
  if (hash.speed !== undefined && Number(hash.speed) > 0) {
    speed = Number(hash.speed); speedSel.value = String(speed);
  }
  if (hash.capsules !== undefined) capsulesBox.checked = hash.capsules !== '0';
  resetCamera();
  setRun(runIndex);
  if (hash.t !== undefined) time = clamp(Number(hash.t) || 0, 0, duration());
  if (hash.frame !== undefined && run()) {
    time = clamp((Number(hash.frame) || 0) / run().fps, 0, duration());
  }
  setPlaying(playing);
  show();
  markReady();
  window.requestAnimationFrame(tick);
})();
