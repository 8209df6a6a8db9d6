// swarmcov replay: draws a recorded mission on a canvas from the JSON embedded in the page
// (element #replay-data, written by swarmcov.replay). Plain JavaScript, no library, no network.
(function () {
  "use strict";

  // ------------------------------------------------------------------ data
  const DATA = JSON.parse(document.getElementById("replay-data").textContent);
  const TYPES = {
    uint8: Uint8Array, int8: Int8Array, uint16: Uint16Array, int16: Int16Array,
    int32: Int32Array, float32: Float32Array,
  };

  function base64Bytes(text) {
    if (typeof Uint8Array.fromBase64 === "function") return Uint8Array.fromBase64(text);
    const bin = atob(text);
    const out = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out;
  }

  // An encoded array -> a typed array (value = stored * scale + offset).
  function decode(obj) {
    const T = TYPES[obj.dtype];
    const bytes = base64Bytes(obj.b64);
    const stored = new T(bytes.buffer, bytes.byteOffset, bytes.byteLength / T.BYTES_PER_ELEMENT);
    if (obj.scale === undefined && obj.offset === undefined) return stored;
    const s = obj.scale === undefined ? 1 : obj.scale;
    const o = obj.offset === undefined ? 0 : obj.offset;
    const out = new Float32Array(stored.length);
    for (let i = 0; i < stored.length; i++) out[i] = stored[i] * s + o;
    return out;
  }

  const [XMIN, XMAX, YMIN, YMAX] = DATA.domain;
  const NX = DATA.grid.nx, NY = DATA.grid.ny, SPACING = DATA.grid.spacing;
  const CELLS = NX * NY;
  const N = DATA.robots.count, RADIUS = DATA.robots.radius, CLEARANCE = DATA.robots.clearance;
  const K = DATA.iterations;
  const FREE = decode(DATA.free);
  const TRUTH = decode(DATA.truth);
  const FR = {
    step: decode(DATA.frames.step), time: decode(DATA.frames.time),
    iteration: decode(DATA.frames.iteration), positions: decode(DATA.frames.positions),
    speed: decode(DATA.frames.speed),
    heading: DATA.frames.heading ? decode(DATA.frames.heading) : null,
  };
  const F = FR.step.length;
  const H = {};
  for (const key of Object.keys(DATA.history)) H[key] = decode(DATA.history[key]);

  const EXPLORE = "#ff7f0e", EXPLOIT = "#1f77b4";
  const FIELD_LAYERS = ["estimate", "variance", "truth"];
  const LAYERS = ["estimate", "variance", "truth", "cells", "routes", "clearance"];

  // ------------------------------------------------------------- colour maps
  const VIRIDIS = ["#440154", "#482475", "#414487", "#355f8d", "#2a788e", "#21918c",
                   "#22a884", "#44bf70", "#7ad151", "#bddf26", "#fde725"];
  const PURPLES = ["#fcfbfd", "#efedf5", "#dadaeb", "#bcbddc", "#9e9ac8", "#807dba",
                   "#6a51a3", "#54278f", "#3f007d"];
  function lut(stops) {
    const rgb = stops.map((h) => [1, 3, 5].map((k) => parseInt(h.slice(k, k + 2), 16)));
    const out = new Uint8ClampedArray(256 * 3);
    for (let i = 0; i < 256; i++) {
      const x = (i / 255) * (rgb.length - 1), j = Math.min(Math.floor(x), rgb.length - 2);
      const f = x - j;
      for (let c = 0; c < 3; c++) out[3 * i + c] = rgb[j][c] * (1 - f) + rgb[j + 1][c] * f;
    }
    return out;
  }
  const MAPS = { field: lut(VIRIDIS), variance: lut(PURPLES) };
  const PANEL = {
    estimate: { title: "estimate (posterior mean)", map: "field", range: DATA.ranges.field },
    variance: {
      title: "variance (log scale)", map: "variance", log: DATA.ranges.variance[1] > 0,
      range: [Math.max(DATA.ranges.variance[0], DATA.ranges.variance[1] * 1e-6),
              DATA.ranges.variance[1]],
    },
    truth: { title: "truth", map: "field", range: DATA.ranges.field },
  };
  // Position of a value on a panel's colour scale, in [0, 1].
  function level(info, v) {
    const [lo, hi] = info.range;
    if (!info.log) return (v - lo) / (hi - lo);
    return (Math.log(Math.max(v, lo)) - Math.log(lo)) / (Math.log(hi) - Math.log(lo));
  }

  // ---------------------------------------------------------------- state
  const state = {
    frame: 0, playing: false, speed: 10, clock: 0, last: null,
    layers: {}, mouse: null, hover: -1, firstMs: null, paintedMs: null,
  };
  const canvas = document.getElementById("view");
  const ctx = canvas.getContext("2d");
  const slider = document.getElementById("slider");
  const playButton = document.getElementById("play");
  const speedSelect = document.getElementById("speed");
  const readout = document.getElementById("readout");
  const tooltip = document.getElementById("tooltip");
  const checkboxes = {};
  for (const box of document.querySelectorAll("#layers input[data-layer]")) {
    checkboxes[box.dataset.layer] = box;
    state.layers[box.dataset.layer] = box.checked;
  }
  document.getElementById("notes").textContent = DATA.notes.join(" ");
  slider.max = String(F - 1);

  // ------------------------------------------------------------- rasters
  // An offscreen canvas of NX x NY pixels, image row 0 the top grid row (largest y).
  function raster(fill) {
    const c = document.createElement("canvas");
    c.width = NX; c.height = NY;
    const g = c.getContext("2d"), img = g.createImageData(NX, NY), px = img.data;
    for (let j = 0; j < NY; j++) {
      for (let i = 0; i < NX; i++) fill(j * NX + i, 4 * ((NY - 1 - j) * NX + i), px);
    }
    g.putImageData(img, 0, 0);
    return c;
  }
  const cache = new Map();
  function cached(key, make) {
    if (!cache.has(key)) {
      if (cache.size > 300) cache.delete(cache.keys().next().value);
      cache.set(key, make());
    }
    return cache.get(key);
  }
  function fieldRaster(layer, k) {
    return cached(layer + ":" + (layer === "truth" ? 0 : k), () => {
      const p = PANEL[layer], map = MAPS[p.map];
      const values = layer === "truth" ? TRUTH
        : (layer === "estimate" ? H.mean : H.variance).subarray((k - 1) * CELLS, k * CELLS);
      return raster((cell, o, px) => {
        if (!FREE[cell]) return;
        const t = Math.max(0, Math.min(255, Math.round(level(p, values[cell]) * 255)));
        px[o] = map[3 * t]; px[o + 1] = map[3 * t + 1]; px[o + 2] = map[3 * t + 2]; px[o + 3] = 255;
      });
    });
  }
  const blocked = raster((cell, o, px) => {
    if (FREE[cell]) return;
    px[o] = 150; px[o + 1] = 150; px[o + 2] = 150; px[o + 3] = 255;
  });
  // Voronoi cell boundaries of iteration k, in grid units (x right, y down from the top row).
  function cellPath(k) {
    return cached("cells:" + k, () => {
      const lab = H.labels.subarray((k - 1) * CELLS, k * CELLS), path = new Path2D();
      for (let j = 0; j < NY; j++) {
        const top = NY - 1 - j;
        for (let i = 0; i < NX; i++) {
          const a = lab[j * NX + i];
          if (a < 0) continue;
          if (i + 1 < NX) {
            const b = lab[j * NX + i + 1];
            if (b >= 0 && b !== a) { path.moveTo(i + 1, top); path.lineTo(i + 1, top + 1); }
          }
          if (j + 1 < NY) {
            const b = lab[(j + 1) * NX + i];
            if (b >= 0 && b !== a) { path.moveTo(i, top); path.lineTo(i + 1, top); }
          }
        }
      }
      return path;
    });
  }

  // --------------------------------------------------------------- layout
  const TITLE_H = 20, BAR_H = 34, GAP = 16;
  let panels = [];
  function layout() {
    const fields = FIELD_LAYERS.filter((l) => state.layers[l]);
    const kinds = fields.length ? fields : [null];
    const aspect = (YMAX - YMIN) / (XMAX - XMIN);
    const avail = Math.max(240, document.documentElement.clientWidth - 30);
    let w = (avail - GAP * (kinds.length - 1)) / kinds.length;
    const top = canvas.getBoundingClientRect().top + window.scrollY;
    const maxH = Math.max(220, window.innerHeight - top - TITLE_H - BAR_H - 50);
    let h = w * aspect;
    if (h > maxH) { h = maxH; w = h / aspect; }
    w = Math.floor(w); h = Math.floor(w * aspect);
    panels = kinds.map((field, p) => ({ field, x0: p * (w + GAP), y0: TITLE_H, w, h }));
    const cssW = kinds.length * w + GAP * (kinds.length - 1), cssH = TITLE_H + h + BAR_H;
    const dpr = window.devicePixelRatio || 1;
    canvas.style.width = cssW + "px"; canvas.style.height = cssH + "px";
    canvas.width = Math.round(cssW * dpr); canvas.height = Math.round(cssH * dpr);
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  }
  const px = (p, x) => p.x0 + ((x - XMIN) / (XMAX - XMIN)) * p.w;
  const py = (p, y) => p.y0 + ((YMAX - y) / (YMAX - YMIN)) * p.h;
  const scaleOf = (p) => p.w / (XMAX - XMIN);

  // ---------------------------------------------------------------- draw
  function position(f, i) {
    const o = 2 * (f * N + i);
    return [FR.positions[o], FR.positions[o + 1]];
  }
  const exploring = (k, i) => H.explore[(k - 1) * N + i] === 1;

  function drawPanel(p, f, k) {
    const s = scaleOf(p);
    ctx.save();
    ctx.beginPath(); ctx.rect(p.x0, p.y0, p.w, p.h); ctx.clip();
    ctx.fillStyle = "#ffffff"; ctx.fillRect(p.x0, p.y0, p.w, p.h);
    // the grid covers [XMIN, XMIN + NX * SPACING] x [YMIN, YMIN + NY * SPACING]
    const gx = px(p, XMIN), gy = py(p, YMIN + NY * SPACING);
    const gw = NX * SPACING * s, gh = NY * SPACING * s;
    ctx.imageSmoothingEnabled = false;
    if (p.field) ctx.drawImage(fieldRaster(p.field, k), gx, gy, gw, gh);
    ctx.drawImage(blocked, gx, gy, gw, gh);
    ctx.strokeStyle = "#333333"; ctx.lineWidth = 1.2;
    for (const [x, y, r] of DATA.obstacles) {
      ctx.beginPath(); ctx.arc(px(p, x), py(p, y), r * s, 0, 2 * Math.PI); ctx.stroke();
    }
    if (state.layers.cells) {
      ctx.save();
      ctx.translate(gx, gy); ctx.scale(gw / NX, gh / NY);
      ctx.strokeStyle = p.field && p.field !== "variance" ? "#ffffff" : "#333333";
      ctx.lineWidth = 1.3 / (gw / NX);
      ctx.stroke(cellPath(k));
      ctx.restore();
      ctx.strokeStyle = "#222222"; ctx.lineWidth = 1.2;
      const gen = H.generators;
      for (let i = 0; i < N; i++) {
        const o = 2 * ((k - 1) * N + i), x = px(p, gen[o]), y = py(p, gen[o + 1]);
        ctx.beginPath();
        ctx.moveTo(x - 3, y - 3); ctx.lineTo(x + 3, y + 3);
        ctx.moveTo(x - 3, y + 3); ctx.lineTo(x + 3, y - 3);
        ctx.stroke();
      }
    }
    if (state.layers.routes) {
      const off = H.route_offsets, pts = H.route_points;
      ctx.lineWidth = 1.5; ctx.setLineDash([5, 3]);
      for (let i = 0; i < N; i++) {
        const a = off[(k - 1) * N + i], b = off[(k - 1) * N + i + 1];
        ctx.strokeStyle = exploring(k, i) ? EXPLORE : EXPLOIT;
        ctx.beginPath();
        for (let q = a; q < b; q++) {
          const x = px(p, pts[2 * q]), y = py(p, pts[2 * q + 1]);
          if (q === a) ctx.moveTo(x, y); else ctx.lineTo(x, y);
        }
        ctx.stroke();
      }
      ctx.setLineDash([]);
      for (let i = 0; i < N; i++) {
        const o = 2 * ((k - 1) * N + i);
        star(px(p, H.goals[o]), py(p, H.goals[o + 1]), 7, exploring(k, i) ? EXPLORE : EXPLOIT);
      }
    }
    if (state.layers.clearance) {
      ctx.fillStyle = "rgba(214, 39, 40, 0.12)"; ctx.strokeStyle = "rgba(214, 39, 40, 0.85)";
      ctx.lineWidth = 1; ctx.setLineDash([3, 2]);
      for (let i = 0; i < N; i++) {
        const [x, y] = position(f, i);
        ctx.beginPath(); ctx.arc(px(p, x), py(p, y), (RADIUS + CLEARANCE) * s, 0, 2 * Math.PI);
        ctx.fill(); ctx.stroke();
      }
      ctx.setLineDash([]);
    }
    for (let i = 0; i < N; i++) {
      const [x, y] = position(f, i);
      ctx.beginPath(); ctx.arc(px(p, x), py(p, y), Math.max(RADIUS * s, 2.5), 0, 2 * Math.PI);
      ctx.fillStyle = exploring(k, i) ? EXPLORE : EXPLOIT; ctx.fill();
      ctx.lineWidth = i === state.hover ? 3 : 1;
      ctx.strokeStyle = i === state.hover ? "#000000" : "#222222"; ctx.stroke();
      if (FR.heading) {  // a unicycle's heading: a tick from the centre to the rim
        const th = FR.heading[f * N + i], r = Math.max(RADIUS * s, 2.5);
        ctx.beginPath(); ctx.moveTo(px(p, x), py(p, y));
        ctx.lineTo(px(p, x) + r * Math.cos(th), py(p, y) - r * Math.sin(th)); ctx.stroke();
      }
    }
    ctx.restore();
    ctx.strokeStyle = "#333333"; ctx.lineWidth = 1;
    ctx.strokeRect(p.x0 + 0.5, p.y0 + 0.5, p.w - 1, p.h - 1);
    ctx.fillStyle = "#222222"; ctx.font = "13px system-ui, sans-serif"; ctx.textBaseline = "middle";
    const name = p.field ? PANEL[p.field].title : "world";
    ctx.fillText(p.field === "truth" ? name : name + ", iteration " + k, p.x0, TITLE_H / 2);
    if (p.field) colourBar(p);
  }

  function star(x, y, r, colour) {
    ctx.beginPath();
    for (let q = 0; q < 10; q++) {
      const a = -Math.PI / 2 + (q * Math.PI) / 5, rr = q % 2 ? r * 0.45 : r;
      ctx.lineTo(x + rr * Math.cos(a), y + rr * Math.sin(a));
    }
    ctx.closePath();
    ctx.fillStyle = colour; ctx.fill();
    ctx.strokeStyle = "#222222"; ctx.lineWidth = 0.8; ctx.stroke();
  }

  function colourBar(p) {
    const info = PANEL[p.field], map = MAPS[info.map], y = p.y0 + p.h + 6, w = p.w, h = 9;
    const c = cached("bar:" + info.map, () => {
      const b = document.createElement("canvas");
      b.width = 256; b.height = 1;
      const g = b.getContext("2d"), img = g.createImageData(256, 1);
      for (let i = 0; i < 256; i++) {
        img.data.set([map[3 * i], map[3 * i + 1], map[3 * i + 2], 255], 4 * i);
      }
      g.putImageData(img, 0, 0);
      return b;
    });
    ctx.imageSmoothingEnabled = true;
    ctx.drawImage(c, p.x0, y, w, h);
    ctx.strokeStyle = "#555555"; ctx.lineWidth = 1; ctx.strokeRect(p.x0 + 0.5, y + 0.5, w - 1, h);
    ctx.fillStyle = "#333333"; ctx.font = "12px system-ui, sans-serif"; ctx.textBaseline = "top";
    const [lo, hi] = info.range;
    ctx.textAlign = "left"; ctx.fillText(fmt(lo), p.x0, y + h + 3);
    ctx.textAlign = "right"; ctx.fillText(fmt(hi), p.x0 + w, y + h + 3);
    ctx.textAlign = "left";
  }
  const fmt = (v) => (Math.abs(v) >= 100 || v === 0 ? v.toFixed(0) : v.toPrecision(3));

  function draw() {
    const f = state.frame, k = FR.iteration[f];
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    for (const p of panels) drawPanel(p, f, k);
    let explorers = 0;
    for (let i = 0; i < N; i++) explorers += exploring(k, i) ? 1 : 0;
    readout.textContent =
      "step " + FR.step[f].toLocaleString("en-US") + " of " +
      DATA.frames.steps.toLocaleString("en-US") + " \u00b7 t = " + FR.time[f].toFixed(2) +
      " s \u00b7 iteration " + k + " of " + K + " \u00b7 " + explorers + " explore, " +
      (N - explorers) + " exploit";
    updateTooltip();
    if (state.firstMs === null) {
      state.firstMs = performance.now();
      requestAnimationFrame(() => setTimeout(() => {
        state.paintedMs = performance.now(); report();
      }, 0));
    }
    report();
  }

  // What the page shows, for scripts and tests (a hidden element, JSON).
  function report() {
    const rect = canvas.getBoundingClientRect();
    const status = {
      rendered: true, render_ms: state.firstMs, painted_ms: state.paintedMs,
      frame: state.frame, frames: F, step: FR.step[state.frame],
      iteration: FR.iteration[state.frame], playing: state.playing, layers: state.layers,
      panels: panels.map((p) => ({
        field: p.field, left: rect.left + window.scrollX + p.x0,
        top: rect.top + window.scrollY + p.y0, width: p.w, height: p.h,
      })),
    };
    document.getElementById("replay-status").textContent = JSON.stringify(status);
    document.documentElement.dataset.rendered = "1";
  }

  // ------------------------------------------------------------- tooltip
  function robotAt(mx, my) {
    for (const p of panels) {
      if (mx < p.x0 || mx > p.x0 + p.w || my < p.y0 || my > p.y0 + p.h) continue;
      const s = scaleOf(p), reach = Math.max((RADIUS + CLEARANCE) * s, 6);
      let best = -1, bestD = reach;
      for (let i = 0; i < N; i++) {
        const [x, y] = position(state.frame, i);
        const d = Math.hypot(px(p, x) - mx, py(p, y) - my);
        if (d <= bestD) { best = i; bestD = d; }
      }
      return best;
    }
    return -1;
  }
  function updateTooltip() {
    const m = state.mouse;
    const i = m ? robotAt(m.x, m.y) : -1;
    if (i < 0) { tooltip.hidden = true; return; }
    const f = state.frame, k = FR.iteration[f];
    tooltip.textContent = "robot " + i + " \u00b7 " + (exploring(k, i) ? "explore" : "exploit") +
      " \u00b7 speed " + FR.speed[f * N + i].toFixed(3) + " /s";
    tooltip.hidden = false;
    tooltip.style.left = m.x + 14 + "px"; tooltip.style.top = m.y + 10 + "px";
  }
  canvas.addEventListener("mousemove", (e) => {
    const r = canvas.getBoundingClientRect();
    state.mouse = { x: e.clientX - r.left, y: e.clientY - r.top };
    const hover = robotAt(state.mouse.x, state.mouse.y);
    if (hover !== state.hover) { state.hover = hover; draw(); } else updateTooltip();
  });
  canvas.addEventListener("mouseleave", () => {
    state.mouse = null; state.hover = -1; draw();
  });

  // ------------------------------------------------------------- controls
  function setFrame(f) {
    state.frame = Math.max(0, Math.min(F - 1, f | 0));
    state.clock = FR.time[state.frame];
    slider.value = String(state.frame);
    draw();
  }
  function frameAtTime(t) {  // last frame whose time is <= t
    let lo = 0, hi = F - 1;
    while (lo < hi) {
      const mid = (lo + hi + 1) >> 1;
      if (FR.time[mid] <= t) lo = mid; else hi = mid - 1;
    }
    return lo;
  }
  function frameAtStep(step) {  // the shown frame nearest to a navigation step
    let lo = 0, hi = F - 1;
    while (lo < hi) {
      const mid = (lo + hi) >> 1;
      if (FR.step[mid] < step) lo = mid + 1; else hi = mid;
    }
    if (lo > 0 && Math.abs(FR.step[lo - 1] - step) <= Math.abs(FR.step[lo] - step)) lo -= 1;
    return lo;
  }
  function setPlaying(on) {
    state.playing = on && F > 1;
    playButton.textContent = state.playing ? "Pause" : "Play";
    state.last = null;
    if (state.playing) {
      if (state.frame >= F - 1) setFrame(0);
      requestAnimationFrame(tick);
    } else {
      syncHash();
    }
    report();
  }
  function tick(now) {
    if (!state.playing) return;
    if (state.last !== null) {
      state.clock += ((now - state.last) / 1000) * state.speed;
      const f = frameAtTime(state.clock);
      if (f !== state.frame) {
        state.frame = f; slider.value = String(f); draw();
      }
      if (f >= F - 1) { setPlaying(false); return; }
    }
    state.last = now;
    requestAnimationFrame(tick);
  }
  playButton.addEventListener("click", () => setPlaying(!state.playing));
  slider.addEventListener("input", () => setFrame(Number(slider.value)));
  slider.addEventListener("change", syncHash);
  speedSelect.addEventListener("change", () => { state.speed = Number(speedSelect.value); });
  state.speed = Number(speedSelect.value);
  for (const name of Object.keys(checkboxes)) {
    checkboxes[name].addEventListener("change", () => {
      state.layers[name] = checkboxes[name].checked;
      const relayout = FIELD_LAYERS.includes(name);
      if (relayout) layout();
      draw(); syncHash();
    });
  }
  document.addEventListener("keydown", (e) => {
    if (e.target instanceof HTMLSelectElement) return;
    if (e.key === " ") { e.preventDefault(); setPlaying(!state.playing); }
    else if (e.key === "ArrowRight" && e.target !== slider) setFrame(state.frame + 1);
    else if (e.key === "ArrowLeft" && e.target !== slider) setFrame(state.frame - 1);
  });
  window.addEventListener("resize", () => { layout(); draw(); });

  // ------------------------------------------------ the address fragment
  // #t=STEP (nearest shown frame) or #frame=K, optionally &layers=a,b,... and &play=1.
  function readHash() {
    const params = new URLSearchParams(location.hash.replace(/^#/, ""));
    if (params.has("layers")) {
      const on = params.get("layers").split(",").map((s) => s.trim());
      for (const name of LAYERS) {
        state.layers[name] = on.includes(name);
        checkboxes[name].checked = state.layers[name];
      }
    }
    layout();
    if (params.has("frame")) state.frame = Math.max(0, Math.min(F - 1, Number(params.get("frame")) | 0));
    else if (params.has("t")) state.frame = frameAtStep(Number(params.get("t")) || 0);
    setFrame(state.frame);
    if (params.get("play") === "1") setPlaying(true);
  }
  let writingHash = false;
  function syncHash() {
    if (!history.replaceState) return;
    const on = LAYERS.filter((l) => state.layers[l]).join(",");
    writingHash = true;
    try { history.replaceState(null, "", "#t=" + FR.step[state.frame] + "&layers=" + (on || "none")); }
    catch (err) { /* some browsers refuse replaceState on file: pages */ }
    writingHash = false;
  }
  window.addEventListener("hashchange", () => { if (!writingHash) readHash(); });

  readHash();
})();
