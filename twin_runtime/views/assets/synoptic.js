// The synoptic page of pneumatic_twins (twin_runtime/views/synoptic_server.py serves it).
// Data: a WebSocket at /ws sends {type: "config"} then {type: "samples"} messages
// (twin_runtime/views/synoptic_data.py). At time t every element shows the last sample at or
// before t: live, t is the latest sample received; replay, t is the playhead (slider, play/pause,
// speed), all in the page. The page sends nothing to the server.
"use strict";
(function () {
  const SVGNS = "http://www.w3.org/2000/svg";
  const S = {                       // window.synoptic: the page's state, read by the tests
    config: null, series: {}, now: null, playing: false, speed: 1, fps: 0, frameMs: 0, frames: 0,
    connected: false, valueAt: null, timeOf: null, latestT: null, x_px: null,
  };
  window.synoptic = S;
  const $ = (id) => document.getElementById(id);
  const els = {};                   // role -> [{el, fmt}] updated each frame
  let charts = [];
  let lastChart = 0;

  // ------------------------------------------------------------------ data
  function addSamples(samples) {
    for (const role in samples) {
      const [t, v] = samples[role];
      let s = S.series[role];
      if (!s) { s = S.series[role] = { t: [], v: [] }; }
      for (let i = 0; i < t.length; i++) { s.t.push(t[i]); s.v.push(v[i]); }
      if (t.length && (S.latestT === null || t[t.length - 1] > S.latestT)) {
        S.latestT = t[t.length - 1];
      }
    }
    if (S.config && S.config.mode === "live") { trim(); }
  }
  function trim() {                 // live: keep twice the charts' window
    const keep = S.latestT - 2 * S.config.window_s;
    for (const role in S.series) {
      const s = S.series[role];
      let i = 0;
      while (i < s.t.length - 1 && s.t[i] < keep) { i++; }
      if (i > 0) { s.t.splice(0, i); s.v.splice(0, i); }
    }
  }
  function indexAt(s, t) {          // last index with s.t[i] <= t, -1 if none
    let lo = 0, hi = s.t.length - 1, r = -1;
    while (lo <= hi) {
      const m = (lo + hi) >> 1;
      if (s.t[m] <= t) { r = m; lo = m + 1; } else { hi = m - 1; }
    }
    return r;
  }
  function valueAt(role, t) {
    const s = S.series[role];
    if (!s || t === null) { return null; }
    const i = indexAt(s, t);
    return i < 0 ? null : s.v[i];
  }
  function timeOf(role, t) {
    const s = S.series[role];
    if (!s || t === null) { return null; }
    const i = indexAt(s, t);
    return i < 0 ? null : s.t[i];
  }
  S.valueAt = valueAt;
  S.timeOf = timeOf;

  // ------------------------------------------------------------------ drawing helpers
  function el(tag, attrs, parent, text) {
    const e = document.createElementNS(SVGNS, tag);
    for (const k in attrs) { e.setAttribute(k, attrs[k]); }
    if (text !== undefined) { e.textContent = text; }
    (parent || $("plant")).appendChild(e);
    return e;
  }
  function fmt(scale, digits, unit) {
    return (v) => (v === null || v === undefined) ? "-" :
      (typeof v === "string" ? v : (v * scale).toFixed(digits) + (unit ? " " + unit : ""));
  }
  function bind(role, e, f, attr) {
    (els[role] = els[role] || []).push({ el: e, fmt: f, attr: attr || null });
  }
  function valueText(role, x, y, f, label) {
    if (label) { el("text", { x: x, y: y - 14 }, null, label); }
    const t = el("text", { x: x, y: y, class: "value", id: "v-" + role }, null, "-");
    bind(role, t, f);
    return t;
  }
  function openingColor(o) {
    if (o === null || o === undefined || typeof o !== "number") { return "#8c8c99"; }
    const c = Math.min(1, Math.max(0, o));
    const r = Math.round(255 * (1 - c)), g = Math.round(255 * (0.2 + 0.6 * c));
    return "rgb(" + r + "," + g + ",38)";
  }
  function valve(role, cx, cy, label, left) {
    const g = el("g", { id: "valve-" + role });
    const body = el("polygon", { points: (cx - 9) + "," + (cy - 7) + " " + (cx + 9) + "," +
      (cy + 7) + " " + (cx + 9) + "," + (cy - 7) + " " + (cx - 9) + "," + (cy + 7),
      class: "valve", stroke: "#dde3ea" }, g);
    const tx = left ? cx - 48 : cx + 13;
    el("text", { x: tx, y: cy - 2 }, g, label);
    const t = el("text", { x: tx, y: cy + 12, class: "value", id: "v-" + role }, g, "-");
    bind(role, body, openingColor, "fill");
    bind(role, t, fmt(100, 0, "%"));
  }

  // ------------------------------------------------------------------ the Aeromovel
  function drawAeromovel(geo) {
    const x0 = geo.pipe_end_gasometro_m !== undefined ? geo.pipe_end_gasometro_m : -5;
    const x1 = geo.pipe_end_fazenda_m !== undefined ? geo.pipe_end_fazenda_m : 960;
    const px = (x) => 40 + (x - x0) / (x1 - x0) * 920;     // the line to scale
    S.x_px = px;
    const yLine = 110;
    el("text", { x: 40, y: 24 }, null, "Aeromovel line (to scale, " +
      Math.round(x1 - x0) + " m of pipe)");
    // the two chambers: the pipe on each side of the vehicle, coloured by pressure
    const c1 = el("rect", { x: px(x0), y: yLine - 8, width: 0, height: 16, id: "chamber1",
      fill: "#335" });
    const c2 = el("rect", { x: px(x0), y: yLine - 8, width: px(x1) - px(x0), height: 16,
      id: "chamber2", fill: "#335" });
    el("rect", { x: px(x0), y: yLine - 8, width: px(x1) - px(x0), height: 16, class: "pipe",
      fill: "none" });
    for (const [k, name] of [["gasometro_m", "Gasometro"], ["fazenda_m", "Fazenda"]]) {
      if (geo[k] === undefined) { continue; }
      el("rect", { x: px(geo[k]) - 18, y: yLine + 12, width: 36, height: 22, class: "box",
        id: "station-" + name.toLowerCase() });
      el("text", { x: px(geo[k]) - 30, y: yLine + 50 }, null, name);
    }
    const ppu = geo.ppu_m;
    if (ppu !== undefined) {
      el("rect", { x: px(ppu) - 60, y: yLine + 50, width: 120, height: 46, class: "box",
        id: "ppu" });
      el("text", { x: px(ppu) - 56, y: yLine + 66 }, null, "PPU (blower)");
      el("line", { x1: px(ppu) - 20, y1: yLine + 8, x2: px(ppu) - 20, y2: yLine + 50,
        class: "pipe" });
      el("line", { x1: px(ppu) + 20, y1: yLine + 8, x2: px(ppu) + 20, y2: yLine + 50,
        class: "pipe" });
      valve("vp1", px(ppu) - 20, yLine + 30, "Vp1", true);
      valve("vp2", px(ppu) + 20, yLine + 30, "Vp2");
      valueText("ppu_mode", px(ppu) - 20, yLine + 88, fmt(1, 0, ""));
    }
    for (const v of ["va1", "va2"]) {
      const k = v + "_m";
      if (geo[k] === undefined) { continue; }
      el("line", { x1: px(geo[k]), y1: yLine - 8, x2: px(geo[k]), y2: yLine - 60,
        class: "pipe" });
      valve(v, px(geo[k]), yLine - 66, v === "va1" ? "Va1" : "Va2");
    }
    const veh = el("rect", { x: 0, y: yLine - 13, width: 16, height: 26, id: "vehicle",
      fill: "#f2bf1a", stroke: "#fff", "data-x-m": "" });
    const speedT = el("text", { x: 0, y: yLine - 20, class: "value", id: "vehicle-speed" },
      null, "");
    // the panel of values
    const y = 250;
    valueText("p1", 40, y, fmt(1e-3, 3, "kPa"), "chamber 1 p1al");
    valueText("p2", 190, y, fmt(1e-3, 3, "kPa"), "chamber 2 p2al");
    valueText("speed", 340, y, fmt(1, 2, "m/s"), "speed");
    valueText("position", 460, y, fmt(1, 1, "m"), "position");
    valueText("blower_speed", 580, y, fmt(1, 1, "rad/s"), "blower speed");
    valueText("blower_power", 710, y, fmt(1e-3, 1, "kW"), "blower power");
    valueText("brake_pressure", 840, y, fmt(1e-5, 1, "bar"), "brake");
    valueText("ppu_outlet", 40, y + 46, fmt(1e-3, 2, "kPa"), "PPU outlet p0");
    valueText("ppu_inlet", 190, y + 46, fmt(1e-3, 2, "kPa"), "PPU inlet p-1");
    const pcolor = (p) => {
      if (typeof p !== "number") { return "#335"; }
      const d = Math.max(-1, Math.min(1, (p - 101325) / 8000));
      return d >= 0 ? "rgb(" + Math.round(60 + 180 * d) + ",60,90)" :
        "rgb(60,90," + Math.round(90 + 150 * -d) + ")";
    };
    return function update(t) {
      const x = valueAt("position", t);
      if (typeof x === "number") {
        const xp = px(x);
        veh.setAttribute("x", (xp - 8).toFixed(2));
        veh.setAttribute("data-x-m", String(x));
        veh.setAttribute("data-t", String(timeOf("position", t)));
        speedT.setAttribute("x", (xp - 20).toFixed(1));
        const v = valueAt("speed", t);
        speedT.textContent = typeof v === "number" ? v.toFixed(2) + " m/s" : "";
        c1.setAttribute("width", Math.max(0, xp - px(x0)).toFixed(2));
        c2.setAttribute("x", xp.toFixed(2));
        c2.setAttribute("width", Math.max(0, px(x1) - xp).toFixed(2));
      }
      c1.setAttribute("fill", pcolor(valueAt("p1", t)));
      c2.setAttribute("fill", pcolor(valueAt("p2", t)));
    };
  }

  // ------------------------------------------------------------------ the anti-stall valve
  function drawAntistall() {
    el("text", { x: 40, y: 24 }, null, "Anti-stall valve command system");
    const box = (x, y, w, h, name, id) => {
      el("rect", { x: x, y: y, width: w, height: h, class: "box", id: id });
      el("text", { x: x + 6, y: y + 16 }, null, name);
    };
    box(30, 50, 170, 90, "Compressor", "compressor");
    valueText("p2", 40, 100, fmt(1e-5, 4, "bar"), "p2*");
    valueText("ph", 110, 132, fmt(1e-5, 4, "bar"));
    el("text", { x: 40, y: 132 }, null, "ambient");
    box(250, 50, 170, 90, "Distributor", "distributor");
    valueText("pc", 260, 100, fmt(1e-5, 4, "bar"), "command p_C");
    valueText("flap", 330, 132, fmt(1e3, 3, "mm"));
    el("text", { x: 260, y: 132 }, null, "flap x");
    box(470, 40, 180, 110, "Sylphons", "sylphons");
    valueText("pa", 480, 95, fmt(1e-5, 4, "bar"), "chamber A p_A");
    valueText("pb", 480, 138, fmt(1e-5, 4, "bar"), "chamber B p_B");
    box(700, 40, 270, 110, "Actuator and valve", "actuator");
    el("rect", { x: 720, y: 70, width: 120, height: 30, fill: "none", stroke: "#7d8894" });
    const rod = el("rect", { x: 720, y: 80, width: 10, height: 10, id: "rod", fill: "#f2bf1a",
      "data-value": "" });
    valueText("rod", 860, 90, fmt(1e3, 3, "mm"), "rod y");
    valueText("opening", 720, 140, fmt(100, 1, "%"), "valve opening");
    valueText("bleed", 860, 140, fmt(1, 4, "kg/s"), "bleed flow");
    for (const [xa, xb] of [[200, 250], [420, 470], [650, 700]]) {
      el("line", { x1: xa, y1: 95, x2: xb, y2: 95, class: "pipe", "stroke-width": 3 });
    }
    valueText("stall_margin", 40, 220, fmt(1, 4, ""), "stall margin");
    valueText("rod_speed", 250, 220, fmt(1e3, 2, "mm/s"), "rod speed");
    let yMax = 1e-9;
    return function update(t) {
      const y = valueAt("rod", t);
      if (typeof y === "number") {
        yMax = Math.max(yMax, Math.abs(y));
        rod.setAttribute("width", (10 + 110 * Math.abs(y) / yMax).toFixed(2));
        rod.setAttribute("data-value", String(y));
      }
    };
  }

  // ------------------------------------------------------------------ charts
  function makeCharts(cfg) {
    const host = $("charts");
    const w = Math.max(300, Math.floor((host.clientWidth || 960) / cfg.charts.length) - 12);
    charts = cfg.charts.map(([title, lines]) => {
      const div = document.createElement("div");
      div.className = "chart";
      host.appendChild(div);
      const colors = ["#1f77b4", "#d62728", "#2ca02c"];
      const opts = {
        title: title, width: w, height: 200,
        scales: { x: { time: false } },
        series: [{ label: "t [s]" }].concat(lines.map(([role, label, scale, unit], i) => (
          { label: label + " [" + unit + "]", stroke: colors[i % 3], width: 1.5,
            scale: lines.length > 1 && unit !== lines[0][3] ? "y2" : "y" }))),
        axes: [{}, { scale: "y" }].concat(lines.some((l) => l[3] !== lines[0][3]) ?
          [{ scale: "y2", side: 1, grid: { show: false } }] : []),
      };
      const plot = new uPlot(opts, [[]].concat(lines.map(() => [])), div);
      return { plot: plot, lines: lines };
    });
  }
  function updateCharts(t) {
    const span = S.config.window_s;
    for (const c of charts) {
      // the time base: the first line's samples in (t - span, t]; the others sampled at them
      const base = S.series[c.lines[0][0]];
      if (!base) { continue; }
      const i1 = indexAt(base, t);
      let i0 = indexAt(base, t - span) + 1;
      if (i1 < 0) { continue; }
      const step = Math.max(1, Math.floor((i1 - i0 + 1) / 600));
      const ts = [];
      for (let i = i0; i <= i1; i += step) { ts.push(base.t[i]); }
      const data = [ts];
      for (const [role, , scale] of c.lines) {
        data.push(ts.map((tt) => { const v = valueAt(role, tt);
          return typeof v === "number" ? v * scale : null; }));
      }
      c.plot.setData(data);
    }
  }

  // ------------------------------------------------------------------ frame loop
  let update = null;
  let lastFrame = null;
  let fpsFrames = 0, fpsT0 = performance.now();
  function shownTime() {
    if (!S.config) { return null; }
    if (S.config.mode === "live") { return S.latestT; }
    return S.now;
  }
  let workMs = 0;
  function frame(ts) {
    const w0 = performance.now();
    if (S.config) {
      if (S.config.mode === "replay" && S.playing && lastFrame !== null) {
        S.now = Math.min(S.config.t_end, S.now + (ts - lastFrame) / 1000 * S.speed);
        $("slider").value = String(S.now);
        if (S.now >= S.config.t_end) { S.playing = false; $("play").textContent = "play"; }
      }
      const t = shownTime();
      if (t !== null) {
        const tEl = $("time");
        tEl.textContent = t.toFixed(2);
        tEl.setAttribute("data-t", String(t));
        for (const role in els) {
          const v = valueAt(role, t);
          for (const b of els[role]) {
            if (b.v === v && b.drawn) { continue; }      // the DOM is written on change only
            const text = b.fmt(v);
            if (b.attr) { b.el.setAttribute(b.attr, text); } else { b.el.textContent = text; }
            b.el.setAttribute("data-value", v === null ? "" : String(v));
            b.v = v;
            b.drawn = true;
          }
        }
        const ph = valueAt("phase", t), st = valueAt("status", t);
        $("phase").textContent = ph === null ? "-" : ph;
        $("status").textContent = st === null ? "-" : st;
        $("status-box").classList.toggle("fault", typeof st === "string" && st !== "ok");
        if (update) { update(t); }
        if (ts - lastChart > 100) { updateCharts(t); lastChart = ts; }
      }
    }
    lastFrame = ts;
    S.frames++;
    fpsFrames++;
    workMs += performance.now() - w0;
    if (ts - fpsT0 >= 1000) {      // frames/s and the page's own work per frame [ms], each second
      S.fps = fpsFrames * 1000 / (ts - fpsT0);
      S.frameMs = workMs / fpsFrames;
      fpsFrames = 0; fpsT0 = ts; workMs = 0;
    }
    requestAnimationFrame(frame);
  }

  // ------------------------------------------------------------------ set-up
  function configure(cfg) {
    S.config = cfg;
    $("title").textContent = cfg.twin + (cfg.mode === "live" ? " (live)" : " (replay)");
    document.title = "pneumatic_twins: " + cfg.twin;
    update = cfg.twin === "aeromovel" ? drawAeromovel(cfg.geometry || {}) : drawAntistall();
    if (!cfg.roles.phase) { $("phase-box").hidden = true; }
    if (!cfg.roles.status) { $("status-box").hidden = true; }
    makeCharts(cfg);
    if (cfg.mode === "replay") {
      const sl = $("slider");
      $("controls").hidden = false;
      sl.min = String(cfg.t_start);
      sl.max = String(cfg.t_end);
      sl.value = String(cfg.t_start);
      S.now = cfg.t_start;
      $("span").textContent = cfg.t_start.toFixed(2) + " .. " + cfg.t_end.toFixed(2) + " s";
      sl.addEventListener("input", () => { S.now = parseFloat(sl.value); });
      $("play").addEventListener("click", () => {
        if (!S.playing && S.now >= cfg.t_end) { S.now = cfg.t_start; }
        S.playing = !S.playing;
        $("play").textContent = S.playing ? "pause" : "play";
      });
      $("speed").addEventListener("change", () => { S.speed = parseFloat($("speed").value); });
    }
  }
  function connect() {
    const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") +
      location.host + "/ws");
    ws.onopen = () => { S.connected = true; $("conn").textContent = "connected"; };
    ws.onclose = () => { S.connected = false; $("conn").textContent = "disconnected"; };
    ws.onmessage = (ev) => {
      const msg = JSON.parse(ev.data);
      if (msg.type === "config") { configure(msg); }
      else if (msg.type === "samples") { addSamples(msg.samples); }
    };
  }
  connect();
  requestAnimationFrame(frame);
})();
