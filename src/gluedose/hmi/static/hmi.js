"use strict";
// The operator screen: faceplates, the live trend (uPlot), the alarm list and the station mimic.
// Data: GET /api/loops once, then the websocket /ws pushes samples (every period), views (2 Hz),
// alarms (on change) and the station (1 Hz, on change). Writes: POST /api/write (common.js).
(async function main() {
  const G = window.gluedose;
  const marks = {start: performance.now()};
  // both requests at once: the page's first state costs one round trip
  const loopsReq = fetch("/api/loops", {credentials: "same-origin"});
  const me = await G.loadMe();
  marks.me = performance.now();
  document.getElementById("top").append(G.header("gluedose"));
  const I = Object.fromEntries(me.fields.map((f, i) => [f, i]));
  const BITS = Object.entries(me.bits).map(([b, n]) => [Number(b), n]);
  const LIVE_SPAN = 600;  // [s] the live trend shows the last 10 minutes
  const MAX_HISTORY_COLUMNS = 4000;

  // What tests and benchmarks read (no effect on the page).
  const hmi = window.hmi = {
    latencies: [], samples: 0, messages: 0, draws: 0, lastDrawT: null, ready: false,
    history: null, connected: false, marks: marks,
  };

  const views = {};        // loop -> last LoopView json
  const fp = {};           // loop -> faceplate elements
  const live = {};         // loop -> {t, sp, pv, cv, backfilled}
  let period = {};         // loop -> T [s] (from the samples)

  function bitWords(status) {
    const w = BITS.filter(([b]) => status & b).map(([, n]) => n);
    return w.length ? w.join(", ") : "ok";
  }

  function say(text, isError) {
    const p = document.getElementById("write-result");
    p.textContent = text;
    p.className = "status-line" + (isError ? " error" : "");
  }

  async function doWrite(target, value) {
    const r = await G.write(target, value);
    const b = r.body;
    if (r.status === 200 && b.ok) say(target + " = " + JSON.stringify(value) + ": accepted", false);
    else say(target + ": refused (" + (b.code || r.status) + ") " + (b.message || b.error || ""), true);
    return r;
  }

  function numberInput(testid, placeholder) {
    return G.el("input", {testid: testid, type: "number", step: "any", placeholder: placeholder,
                          inputmode: "decimal"});
  }

  // -- faceplates --------------------------------------------------------------------------
  function buildFaceplate(v) {
    const name = v.name;
    const T = "Loops/" + name + "/";
    const pv = G.el("span", {class: "big", testid: "pv"}, "—");
    const sp = G.el("span", {class: "mid", testid: "sp"}, "—");
    const cv = G.el("span", {class: "mid", testid: "cv"}, "—");
    const mode = G.el("span", {class: "mode", testid: "mode"}, v.mode);
    const status = G.el("span", {class: "status-words", testid: "status"}, "ok");
    const latched = G.el("span", {class: "muted", testid: "latched"}, "");
    const manualNow = G.el("span", {testid: "manual-value"}, G.fmt(v.manual_value));
    const spIn = numberInput("sp-input", "new SP");
    const manIn = numberInput("manual-input", "manual value");
    const can = me.rights.operate;
    const btn = (testid, label, fn) => G.el("button", {testid: testid, disabled: !can, onclick: fn}, label);
    const modeAuto = btn("mode-auto", "Auto", () => doWrite(T + "Mode", "auto"));
    const modeManual = btn("mode-manual", "Manual", () => doWrite(T + "Mode", "manual"));
    const spApply = btn("sp-apply", "Apply", () => {
      const x = parseFloat(spIn.value);
      if (!Number.isFinite(x)) { say("setpoint: enter a number", true); return; }
      doWrite(T + "Setpoint", x);
    });
    const manApply = btn("manual-apply", "Apply", () => {
      const x = parseFloat(manIn.value);
      if (!Number.isFinite(x)) { say("manual value: enter a number", true); return; }
      doWrite(T + "ManualValue", x);
    });
    const signals = G.el("tbody", {});
    const tuning = G.el("tbody", {});
    const limits = G.el("span", {class: "muted", testid: "limits"}, "");
    const el = G.el("article", {class: "faceplate", testid: "loop-" + name},
      G.el("h2", {}, name, " ", G.el("span", {class: "muted", testid: "kind"}, v.kind)),
      G.el("div", {class: "values"},
        G.el("div", {class: "value pv"}, G.el("span", {class: "label"}, "PV"), pv,
             G.el("span", {class: "unit"}, v.pv_unit)),
        G.el("div", {class: "value"}, G.el("span", {class: "label"}, "SP"), sp,
             G.el("span", {class: "unit"}, v.pv_unit)),
        G.el("div", {class: "value"}, G.el("span", {class: "label"}, "CV"), cv,
             G.el("span", {class: "unit"}, v.cv_unit))),
      G.el("div", {class: "row"}, G.el("span", {class: "label"}, "Mode"), mode, modeAuto, modeManual),
      G.el("div", {class: "row"}, G.el("span", {class: "label"}, "SP"), spIn, spApply),
      G.el("div", {class: "row"}, G.el("span", {class: "label"}, "Manual"), manIn, manApply,
           G.el("span", {class: "muted"}, "now "), manualNow),
      G.el("div", {class: "row"}, G.el("span", {class: "label"}, "Status"), status),
      G.el("div", {class: "row"}, G.el("span", {class: "label"}, "Latched"), latched,
           btn("status-ack", "Acknowledge", () => doWrite(T + "Acknowledge", true))),
      G.el("div", {class: "row"}, limits),
      G.el("details", {open: true}, G.el("summary", {}, "Controller signals"),
           G.el("table", {class: "kv", testid: "signals"}, signals)),
      G.el("details", {}, G.el("summary", {}, "Tuning"),
           G.el("table", {class: "kv", testid: "tuning"}, tuning)));
    fp[name] = {el, pv, sp, cv, mode, status, latched, manualNow, signals, tuning, limits,
                tuningKeys: "", signalKeys: "", modeAuto, modeManual};
    return el;
  }

  function fillTuning(f, v) {
    const keys = Object.keys(v.tuning).join(",");
    if (keys === f.tuningKeys) {
      for (const [k, x] of Object.entries(v.tuning)) {
        const cell = f.tuning.querySelector('[data-testid="tuning-value-' + k + '"]');
        if (cell) cell.textContent = G.fmt(x, 4);
      }
      return;
    }
    f.tuningKeys = keys;
    f.tuning.replaceChildren();
    for (const [k, x] of Object.entries(v.tuning)) {
      const inp = numberInput("tuning-input-" + k, "new");
      inp.disabled = !me.rights.tune;
      const apply = G.el("button", {class: "small", testid: "tuning-apply-" + k, disabled: !me.rights.tune,
        onclick: () => {
          const y = parseFloat(inp.value);
          if (!Number.isFinite(y)) { say(k + ": enter a number", true); return; }
          doWrite("Loops/" + v.name + "/Tuning/" + k, y);
        }}, "Set");
      f.tuning.append(G.el("tr", {}, G.el("th", {}, k),
        G.el("td", {testid: "tuning-value-" + k}, G.fmt(x, 4)), G.el("td", {}, inp, apply)));
    }
  }

  function fillSignals(f, v) {
    const keys = Object.keys(v.signals).join(",");
    if (keys !== f.signalKeys) {
      f.signalKeys = keys;
      f.signals.replaceChildren(...Object.keys(v.signals).map((k) => G.el("tr", {},
        G.el("th", {}, k), G.el("td", {testid: "signal-" + k}, ""))));
    }
    for (const [k, x] of Object.entries(v.signals)) {
      const cell = f.signals.querySelector('[data-testid="signal-' + k + '"]');
      if (cell) cell.textContent = G.fmt(x, 3);
    }
  }

  function onView(v) {
    views[v.name] = v;
    const f = fp[v.name];
    if (!f) return;
    f.manualNow.textContent = G.fmt(v.manual_value);
    f.latched.textContent = v.latched_names.length ? v.latched_names.join(", ") : "—";
    const L = v.limits;
    const lim = [];
    if (Number.isFinite(L.sp_min) || Number.isFinite(L.sp_max)) lim.push("SP " + G.fmt(L.sp_min, 2) + " … " + G.fmt(L.sp_max, 2) + " " + v.pv_unit);
    if (Number.isFinite(L.u_min) || Number.isFinite(L.u_max)) lim.push("pump " + G.fmt(L.u_min, 2) + " … " + G.fmt(L.u_max, 2) + " " + v.cv_unit);
    f.limits.textContent = lim.join(" · ");
    fillSignals(f, v);
    fillTuning(f, v);
    if (hmi.lastDrawT === null) showRow(v.name, null, v);
  }

  function showRow(name, row, v) {
    const f = fp[name];
    if (!f) return;
    const sp = row ? row[I.sp] : v.sp, pv = row ? row[I.pv] : v.pv;
    const cv = row ? row[I.cv_applied] : v.cv_applied;
    const mode = row ? row[I.mode] : v.mode, status = row ? row[I.status] : v.status;
    f.pv.textContent = G.fmt(pv);
    f.sp.textContent = G.fmt(sp);
    f.cv.textContent = G.fmt(cv);
    if (f.mode.textContent !== mode) {
      f.mode.textContent = mode;
      f.el.dataset.mode = mode;
    }
    f.status.textContent = bitWords(status);
    f.status.classList.toggle("bad", status !== 0);
  }

  // -- trend -------------------------------------------------------------------------------
  const trendBox = document.getElementById("trend");
  const tr = {loop: null, live: true, v0: 0, v1: LIVE_SPAN, u: null, pending: false,
              pendingWall: null};

  function fmtT(s) {
    if (s === null || !Number.isFinite(s)) return "";
    const neg = s < 0; s = Math.abs(s);
    const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), x = s % 60;
    const mm = String(m).padStart(2, "0"), ss = x.toFixed(x % 1 ? 1 : 0).padStart(2, "0");
    return (neg ? "-" : "") + (h ? h + ":" + mm + ":" + ss : m + ":" + ss);
  }

  function limitsOf(name) {
    const L = (views[name] || {}).limits || {};
    return [Number.isFinite(L.u_min) ? L.u_min : null, Number.isFinite(L.u_max) ? L.u_max : null];
  }

  function makeTrend(name) {
    const v = views[name] || {};
    const [umin, umax] = limitsOf(name);
    if (tr.u) { tr.u.destroy(); tr.u = null; }
    const size = trendSize();
    const pad = (umin !== null && umax !== null) ? 0.05 * (umax - umin) : 0;
    const opts = {
      width: size.width, height: size.height, pxAlign: 0,
      scales: {
        x: {time: false, range: (u, dmin, dmax) => tr.live
          ? [Math.max(0, (dmax ?? 0) - LIVE_SPAN), Math.max(LIVE_SPAN, dmax ?? 0)] : [tr.v0, tr.v1]},
        pv: {auto: true},
        cv: (umin !== null && umax !== null) ? {auto: false, range: [umin - pad, umax + pad]} : {auto: true},
      },
      series: [
        {label: "t", value: (u, x) => fmtT(x)},
        {label: "SP", scale: "pv", stroke: "#1565c0", width: 1.5, dash: [6, 3], points: {show: false}},
        {label: "PV", scale: "pv", stroke: "#111", width: 1.5, points: {show: false}},
        {label: "CV", scale: "cv", stroke: "#c62828", width: 1, points: {show: false}},
        {label: "pump min", scale: "cv", stroke: "#c62828", width: 1, dash: [2, 4], points: {show: false}},
        {label: "pump max", scale: "cv", stroke: "#c62828", width: 1, dash: [2, 4], points: {show: false}},
      ],
      axes: [
        {values: (u, splits) => splits.map(fmtT)},
        {scale: "pv", label: "PV, SP [" + (v.pv_unit || "") + "]"},
        {scale: "cv", side: 1, label: "CV [" + (v.cv_unit || "") + "]", grid: {show: false}},
      ],
      cursor: {drag: {x: true, y: false, setScale: false}},
      legend: {live: true},
      hooks: {setSelect: [(u) => {
        if (u.select.width < 4) return;
        const a = u.posToVal(u.select.left, "x"), b = u.posToVal(u.select.left + u.select.width, "x");
        u.setSelect({left: 0, top: 0, width: 0, height: 0}, false);
        showWindow(a, b);
      }]},
    };
    tr.u = new uPlot(opts, emptyData(), trendBox);
  }

  function emptyData() { return [[], [], [], [], [], []]; }

  function trendSize() {
    const w = Math.max(320, trendBox.clientWidth || 600);
    const h = Math.max(200, Math.min(420, window.innerHeight * 0.42));
    return {width: w, height: h};
  }

  function withLimits(name, t, sp, pv, cv) {
    const [umin, umax] = limitsOf(name);
    return [t, sp, pv, cv, t.map(() => umin), t.map(() => umax)];
  }

  function drawLive(wall) {
    if (!tr.u || !tr.live) return;
    const b = live[tr.loop];
    if (!b) return;
    tr.u.setData(withLimits(tr.loop, b.t, b.sp, b.pv, b.cv));
    hmi.draws++;
    if (b.t.length && marks.firstData === undefined) marks.firstData = performance.now();
    hmi.lastDrawT = b.t.length ? b.t[b.t.length - 1] : null;
    trendBox.dataset.lastT = hmi.lastDrawT === null ? "" : String(hmi.lastDrawT);
    trendBox.dataset.points = String(b.t.length);
    if (wall !== null) {
      const lat = Date.now() - wall * 1000;
      hmi.latencies.push(lat);
      if (hmi.latencies.length > 5000) hmi.latencies.splice(0, 1000);
    }
    const n = b.t.length;
    if (n) setCsv(Math.max(0, b.t[n - 1] - LIVE_SPAN), b.t[n - 1]);
    document.getElementById("trend-info").textContent = "live · last 10 min at the loop rate" +
      (period[tr.loop] ? " (" + period[tr.loop] + " s)" : "");
  }

  function scheduleDraw(wall) {
    tr.pendingWall = wall;
    if (tr.pending) return;
    tr.pending = true;
    requestAnimationFrame(() => {
      tr.pending = false;
      drawLive(tr.pendingWall);
    });
  }

  function setCsv(t0, t1) {
    const a = document.getElementById("trend-csv");
    a.href = "/api/history.csv?loop=" + encodeURIComponent(tr.loop) + "&t0=" + t0.toFixed(3) + "&t1=" + t1.toFixed(3);
  }

  async function fetchWindow(name, t0, t1, columns) {
    const q = "/api/history?loop=" + encodeURIComponent(name) + "&t0=" + t0 + "&t1=" + t1 +
              "&columns=" + Math.max(1, Math.min(MAX_HISTORY_COLUMNS, Math.round(columns)));
    const r = await fetch(q, {credentials: "same-origin"});
    if (!r.ok) throw new Error("history: " + r.status);
    return r.json();
  }

  function latestT() {
    const b = live[tr.loop];
    if (b && b.t.length) return b.t[b.t.length - 1];
    return (views[tr.loop] || {}).t || 0;
  }

  async function showWindow(t0, t1) {
    const now = latestT();
    t0 = Math.max(0, t0);
    t1 = Math.min(Math.max(t1, t0 + 1), Math.max(now, t0 + 1));
    if (t1 >= now && t1 - t0 >= LIVE_SPAN - 1e-6 && t1 - t0 <= LIVE_SPAN + 1e-6) { goLive(); return; }
    tr.live = false;
    tr.v0 = t0; tr.v1 = t1;
    const started = performance.now();
    const w = await fetchWindow(tr.loop, t0, t1, tr.u ? tr.u.bbox.width / devicePixelRatio : 1000);
    if (tr.live) return;  // went live meanwhile
    tr.u.setData(withLimits(tr.loop, w.t, w.sp, w.pv, w.cv));
    setCsv(t0, t1);
    document.getElementById("trend-info").textContent = "history " + fmtT(t0) + " – " + fmtT(t1) +
      " · " + (w.raw ? "raw, " + w.resolution + " s" : "min/max per column of " + w.resolution.toFixed(2) + " s") +
      " · " + w.samples + " samples";
    requestAnimationFrame(() => {
      hmi.history = {t0, t1, raw: w.raw, resolution: w.resolution, samples: w.samples,
                     points: w.t.length, ms: performance.now() - started};
      trendBox.dataset.mode = "history";
    });
  }

  function goLive() {
    tr.live = true;
    trendBox.dataset.mode = "live";
    drawLive(null);
  }

  function span() { return tr.live ? LIVE_SPAN : tr.v1 - tr.v0; }
  function viewStart() { return tr.live ? Math.max(0, latestT() - LIVE_SPAN) : tr.v0; }

  document.getElementById("trend-back").onclick = () => {
    const s = span(), a = viewStart() - s / 2;
    showWindow(a, a + s);
  };
  document.getElementById("trend-forward").onclick = () => {
    if (tr.live) return;
    const s = span(), a = tr.v0 + s / 2;
    if (a + s >= latestT()) { goLive(); return; }
    showWindow(a, a + s);
  };
  document.getElementById("trend-zoom-in").onclick = () => {
    const s = span(), c = viewStart() + s / 2;
    showWindow(c - s / 4, c + s / 4);
  };
  document.getElementById("trend-zoom-out").onclick = () => {
    const s = span(), c = viewStart() + s / 2;
    showWindow(c - s, c + s);
  };
  document.getElementById("trend-live").onclick = goLive;
  window.addEventListener("resize", () => { if (tr.u) tr.u.setSize(trendSize()); });
  // for the benchmark: draw any window through the same path the buttons use
  hmi.showWindow = (a, b) => showWindow(a, b);

  async function backfill(name) {
    const b = live[name];
    if (!b || b.backfilled) return;
    b.backfilled = true;
    const now = b.t.length ? b.t[0] : ((views[name] || {}).t || 0);
    if (now <= 0) return;
    const w = await fetchWindow(name, Math.max(0, now - LIVE_SPAN), now, MAX_HISTORY_COLUMNS);
    const first = b.t.length ? b.t[0] : Infinity;
    let n = 0;
    while (n < w.t.length && w.t[n] < first) n++;
    b.t.unshift(...w.t.slice(0, n)); b.sp.unshift(...w.sp.slice(0, n));
    b.pv.unshift(...w.pv.slice(0, n)); b.cv.unshift(...w.cv.slice(0, n));
    if (name === tr.loop) drawLive(null);
  }

  function selectTrend(name) {
    tr.loop = name;
    tr.live = true;
    makeTrend(name);
    backfill(name).catch((e) => say(String(e), true));
    drawLive(null);
  }

  // -- samples -----------------------------------------------------------------------------
  function onSamples(name, rows) {
    hmi.samples += rows.length;
    const b = live[name] || (live[name] = {t: [], sp: [], pv: [], cv: [], backfilled: false});
    for (const r of rows) {
      b.t.push(r[I.t]); b.sp.push(r[I.sp]); b.pv.push(r[I.pv]); b.cv.push(r[I.cv_applied]);
    }
    const n = b.t.length;
    if (n >= 2 && !period[name]) {
      const p = (b.t[n - 1] - b.t[0]) / (n - 1);
      if (p > 0) period[name] = Number(p.toPrecision(3));
    }
    // keep the last LIVE_SPAN seconds (trimmed in one splice, not per sample)
    if (n > 64 && b.t[0] < b.t[n - 1] - LIVE_SPAN * 1.02) {
      let cut = 0;
      const edge = b.t[n - 1] - LIVE_SPAN;
      while (cut < n && b.t[cut] < edge) cut++;
      b.t.splice(0, cut); b.sp.splice(0, cut); b.pv.splice(0, cut); b.cv.splice(0, cut);
    }
    const last = rows[rows.length - 1];
    showRow(name, last, null);
    if (name === tr.loop && tr.live) scheduleDraw(last[I.wall]);
  }

  // -- alarms ------------------------------------------------------------------------------
  const ORDER = {"unack": 0, "rtn-unack": 1, "ack": 2, "shelved": 3, "normal": 4};
  const PRIO = {"critical": 0, "high": 1, "medium": 2, "low": 3};

  function onAlarms(list) {
    const tbody = document.querySelector("#alarm-list tbody");
    const shown = list.filter((a) => a.state !== "normal")
      .sort((a, b) => (ORDER[a.state] - ORDER[b.state]) || (PRIO[a.priority] - PRIO[b.priority]) || (b.since - a.since));
    const unack = shown.filter((a) => a.state === "unack" || a.state === "rtn-unack").length;
    document.getElementById("alarm-count").textContent = shown.length ? shown.length + " (" + unack + " unacknowledged)" : "none";
    document.body.classList.toggle("has-unack", unack > 0);
    tbody.replaceChildren(...shown.map(alarmRow));
  }

  function alarmRow(a) {
    const key = a.area + "-" + a.id;
    const can = me.rights.acknowledge;
    const act = G.el("td", {class: "actions"});
    if ((a.state === "unack" || a.state === "rtn-unack") && can) {
      act.append(G.el("button", {class: "small", testid: "ack-" + key,
        onclick: () => doWrite(a.target + "/Acknowledge", true)}, "Ack"));
    }
    if (a.state === "shelved" && can) {
      act.append(G.el("button", {class: "small", testid: "unshelve-" + key,
        onclick: () => doWrite(a.target + "/Unshelve", true)}, "Unshelve"));
    } else if (can) {
      const reason = G.el("input", {testid: "shelve-reason-" + key, placeholder: "reason", size: 10});
      const mins = G.el("input", {testid: "shelve-minutes-" + key, type: "number", value: "60", min: "1", max: "1440", size: 4});
      act.append(G.el("details", {class: "shelve"}, G.el("summary", {}, "Shelve"), reason, mins, " min ",
        G.el("button", {class: "small", testid: "shelve-" + key, onclick: () => {
          const m = parseFloat(mins.value);
          if (!reason.value.trim() || !(m > 0)) { say("shelving needs a reason and a duration", true); return; }
          doWrite(a.target + "/Shelve", {reason: reason.value.trim(), duration: m * 60});
        }}, "OK")));
    }
    let what = a.message;
    if (a.state === "shelved") {
      what += " — shelved: " + a.shelve_reason + (a.shelved_until !== null ? ", until " + fmtT(a.shelved_until) : "");
    }
    return G.el("tr", {class: "alarm state-" + a.state + " prio-" + a.priority, testid: "alarm-" + key,
                       "data-state": a.state},
      G.el("td", {class: "state", testid: "alarm-state"}, a.state),
      G.el("td", {}, a.priority), G.el("td", {}, a.area), G.el("td", {}, a.id + ": " + what),
      G.el("td", {}, fmtT(a.since)), act);
  }

  // -- websocket ---------------------------------------------------------------------------
  const conn = document.querySelector('[data-testid="connection"]');
  let backoff = 500;
  function connect() {
    const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
    ws.onopen = () => { backoff = 500; hmi.connected = true; conn.textContent = "connected"; conn.className = "conn ok"; };
    ws.onclose = (ev) => {
      hmi.connected = false;
      conn.textContent = "disconnected — reconnecting"; conn.className = "conn bad";
      if (ev.code === 4401) { location.assign("/login"); return; }
      setTimeout(connect, backoff);
      backoff = Math.min(backoff * 2, 10000);
    };
    ws.onmessage = (ev) => {
      hmi.messages++;
      const m = JSON.parse(ev.data);
      if (m.type === "samples") onSamples(m.loop, m.rows);
      else if (m.type === "views") m.loops.forEach(onView);
      else if (m.type === "alarms") onAlarms(m.alarms);
      else if (m.type === "station") G.drawStation(document.getElementById("station"), m.station);
      else if (m.type === "error") say(m.error, true);
    };
    hmi.ws = ws;
  }

  // -- start -------------------------------------------------------------------------------
  const first = await (await loopsReq).json();
  marks.loops = performance.now();
  const box = document.getElementById("faceplates");
  const select = document.getElementById("trend-loop");
  for (const v of first.loops) {
    box.append(buildFaceplate(v));
    select.append(G.el("option", {value: v.name}, v.name));
    live[v.name] = {t: [], sp: [], pv: [], cv: [], backfilled: false};
    onView(v);
    showRow(v.name, null, v);
  }
  select.onchange = () => selectTrend(select.value);
  connect();
  if (first.loops.length) selectTrend(first.loops[0].name);
  marks.ready = performance.now();
  hmi.ready = true;
  document.body.dataset.ready = "1";
})().catch((e) => {
  if (String(e).includes("not logged in")) return;
  const p = document.getElementById("write-result");
  if (p) { p.textContent = "HMI error: " + e; p.className = "status-line error"; }
});
