// rths console page: polls the console's JSON API (decimated on the server) and draws uPlot
// strip charts. No framework, no network beyond this server.
"use strict";
(function () {
  const POLL_MS = 250;
  const WINDOW_S = 30; // strip chart window [s]
  const $ = (id) => document.getElementById(id);
  const state = { layout: null, columns: null, cols: {}, rowCursor: 0, evCursor: 0,
    rowsReceived: 0, charts: [], xy: [], snapshot: null, built: false, ground: false,
    figuresShown: false };
  window.rthsConsole = state; // read by the tests (rows received, values)

  // tick labels with enough digits for small ranges (uPlot's default rounds 0.0004 to 0)
  function ticks(u, vals) {
    const span = Math.max(...vals.map(Math.abs)) || 1;
    const d = Math.max(0, Math.min(6, 2 - Math.floor(Math.log10(span))));
    return vals.map((v) => v.toFixed(d));
  }
  function fmt(v, d) { return v === null || v === undefined || Number.isNaN(v) ? "—" : v.toFixed(d); }
  function esc(s) { return String(s).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;",
    ">": "&gt;", '"': "&quot;", "'": "&#39;" }[c])); }
  function col(name) { return state.cols[name] || []; }

  async function getJSON(url) {
    const r = await fetch(url, { cache: "no-store", credentials: "same-origin" });
    if (!r.ok) throw new Error(url + ": " + r.status);
    return r.json();
  }

  // ---- charts ----------------------------------------------------------------------------
  const COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2"];
  function chartBox(parent, title, unit) {
    const box = document.createElement("div");
    box.className = "chartbox";
    box.innerHTML = `<h3>${esc(title)} <span class="muted">[${esc(unit)}]</span></h3>`;
    const el = document.createElement("div");
    el.className = "chart";
    box.appendChild(el);
    parent.appendChild(box);
    return el;
  }
  // series: [{label, col, scale, color, dash, constant}]
  function strip(parent, title, unit, series) {
    const el = chartBox(parent, title, unit);
    const width = Math.max(520, el.clientWidth || 560);
    const counts = series.some((s) => s.axis === "count"); // e.g. misses: a right-hand axis
    const axes = [{ label: "t [s]" }, { label: unit, size: 64, values: ticks }];
    if (counts) axes.push({ scale: "count", side: 1, label: "count", size: 50, grid: { show: false } });
    const opts = { width, height: 210, cursor: { drag: { x: false, y: false } },
      scales: { x: { time: false }, ...(counts ? { count: { range: (u, lo, hi) => [0, Math.max(1, hi)] } } : {}) },
      legend: { live: true }, axes,
      series: [{ label: "t [s]", value: (u, v) => fmt(v, 2) }].concat(series.map((s, i) => ({
        label: s.label, stroke: s.color || COLORS[i % COLORS.length], width: s.width || 1.5,
        dash: s.dash, points: { show: false }, ...(s.axis === "count" ? { scale: "count" } : {}),
        value: (u, v) => fmt(v, s.digits === undefined ? 3 : s.digits) }))) };
    const u = new uPlot(opts, [[]].concat(series.map(() => [])), el);
    state.charts.push({ u, series });
    return u;
  }
  function updateCharts() {
    const t = col("t_s");
    if (!t.length) return;
    const tEnd = t[t.length - 1];
    let i0 = 0;
    while (i0 < t.length && t[i0] < tEnd - WINDOW_S) i0++;
    const tw = t.slice(i0);
    for (const c of state.charts) {
      const data = [tw];
      for (const s of c.series) {
        if (s.constant !== undefined) data.push(tw.map(() => s.constant));
        else data.push(col(s.col).slice(i0).map((v) => (v === null ? null : v * (s.scale || 1))));
      }
      c.u.setData(data);
    }
    for (const x of state.xy) drawXY(x);
  }
  function xyBox(parent, title, xcol, ycol, xunit, yunit, xs, ys) {
    const box = document.createElement("div");
    box.className = "chartbox";
    box.innerHTML = `<h3>${esc(title)} <span class="muted">[${esc(xunit)} vs ${esc(yunit)}]</span></h3>`;
    const cv = document.createElement("canvas");
    cv.className = "xy";
    box.appendChild(cv);
    parent.appendChild(box);
    state.xy.push({ cv, xcol, ycol, xs, ys, xunit, yunit });
  }
  function drawXY(x) {
    const cv = x.cv, w = (cv.width = cv.clientWidth || 560), h = (cv.height = cv.clientHeight || 260);
    const ctx = cv.getContext("2d");
    const xs = col(x.xcol), ys = col(x.ycol);
    const pts = [];
    for (let i = 0; i < xs.length; i++) if (xs[i] !== null && ys[i] !== null) pts.push([xs[i] * x.xs, ys[i] * x.ys]);
    ctx.clearRect(0, 0, w, h);
    ctx.font = "12px system-ui"; ctx.fillStyle = "#5b6470";
    if (!pts.length) { ctx.fillText("no data yet", 10, 20); return; }
    let xm = 1e-9, ym = 1e-9;
    for (const p of pts) { xm = Math.max(xm, Math.abs(p[0])); ym = Math.max(ym, Math.abs(p[1])); }
    const L = 56, B = 24, px = (v) => L + (v / xm + 1) / 2 * (w - L - 10), py = (v) => (1 - (v / ym + 1) / 2) * (h - B - 10) + 5;
    ctx.strokeStyle = "#ccc"; ctx.beginPath(); ctx.moveTo(px(0), py(-ym)); ctx.lineTo(px(0), py(ym));
    ctx.moveTo(px(-xm), py(0)); ctx.lineTo(px(xm), py(0)); ctx.stroke();
    ctx.fillText(`${(-xm).toFixed(2)}`, L, h - 6); ctx.fillText(`${xm.toFixed(2)} ${x.xunit}`, w - 90, h - 6);
    ctx.fillText(`${ym.toFixed(1)} ${x.yunit}`, 2, 14); ctx.fillText(`${(-ym).toFixed(1)}`, 2, h - B);
    ctx.strokeStyle = "#1f77b4"; ctx.lineWidth = 1.2; ctx.beginPath();
    pts.forEach((p, i) => (i ? ctx.lineTo(px(p[0]), py(p[1])) : ctx.moveTo(px(p[0]), py(p[1]))));
    ctx.stroke();
    const last = pts[pts.length - 1];
    ctx.fillStyle = "#d62728"; ctx.beginPath(); ctx.arc(px(last[0]), py(last[1]), 4, 0, 7); ctx.fill();
  }

  function buildCharts(lay) {
    const sites = $("site-charts"), stories = $("story-charts");
    const dl = lay.deadline_ms;
    for (const s of lay.sites) {
      const n = s.name;
      const what = s.kind === "table" ? "table displacement" : "specimen deformation";
      strip(sites, `${n}: ${what}, target vs measured`, "mm", [
        { label: "target", col: `${n}.target_m`, scale: 1e3 },
        { label: "measured", col: `${n}.meas_m`, scale: 1e3 }]);
      strip(sites, `${n}: tracking error (measured − target)`, "mm", [
        { label: "error", col: `${n}.error_m`, scale: 1e3, digits: 4 }]);
      strip(sites, `${n}: force, measured and corrected`, "kN", [
        { label: "raw", col: `${n}.force_raw_n`, scale: 1e-3 },
        { label: "corrected", col: `${n}.force_corr_n`, scale: 1e-3 }]);
      strip(sites, `${n}: round trip vs deadline ${dl.toFixed(2)} ms, and misses per chart point`, "ms", [
        { label: "RTT (worst of point)", col: `${n}.rtt_ms`, digits: 3 },
        { label: "deadline", constant: dl, color: "#c62828", dash: [6, 4] },
        { label: "misses (right axis)", col: `${n}.misses`, color: "#ff7f0e", digits: 0, axis: "count" }]);
      if (s.kind === "table") {
        const ls = s.amd_limit_sensor_m * 1e3, st = s.amd_stopper_m * 1e3;
        strip(sites, `${n}: AMD stroke vs limit sensor ±${ls.toFixed(0)} mm, stoppers ±${st.toFixed(0)} mm`, "mm", [
          { label: "stroke", col: `${n}.amd_stroke_m`, scale: 1e3, digits: 1 },
          { label: "+limit", constant: ls, color: "#ff7f0e", dash: [6, 4] },
          { label: "−limit", constant: -ls, color: "#ff7f0e", dash: [6, 4] },
          { label: "+stopper", constant: st, color: "#c62828", dash: [2, 3] },
          { label: "−stopper", constant: -st, color: "#c62828", dash: [2, 3] }]);
      } else {
        xyBox(sites, `${n}: hysteresis (force vs deformation)`, `${n}.meas_m`, `${n}.force_raw_n`,
          "mm", "kN", 1e3, 1e-3);
      }
    }
    const drifts = [], accels = [];
    for (let j = 1; j <= lay.n_dof; j++) {
      drifts.push({ label: `story ${j}`, col: `story${j}.drift_m`, scale: 1e3 });
      accels.push({ label: `floor ${j}`, col: `floor${j}.abs_accel_mps2`, digits: 2 });
    }
    strip(stories, "story drift", "mm", drifts);
    strip(stories, "absolute floor acceleration", "m/s²", accels);
  }

  function drawGround(g) {
    if (!g.t_s || !g.t_s.length) return;
    const el = $("chart-ground");
    const m = 1.1 * Math.max(1e-6, ...g.accel_mps2.map(Math.abs));
    new uPlot({ width: Math.max(600, el.clientWidth || 900), height: 190,
      scales: { x: { time: false }, y: { range: () => [-m, m] } },
      axes: [{ label: "t [s]" }, { label: "m/s²", size: 64, values: ticks }], legend: { show: false },
      series: [{}, { label: "z''", stroke: "#444", width: 1, points: { show: false } }] },
    [g.t_s, g.accel_mps2], el);
    state.ground = true;
  }

  // ---- snapshot: nodes, phase, flags, summary --------------------------------------------
  function renderNodes(snap) {
    const rows = snap.nodes.map((v) => {
      const alive = v.alive === null ? '<span class="muted">?</span>' :
        v.alive ? '<span class="ok">alive</span>' : '<span class="bad">gone</span>';
      const hash = v.hash_match === null ? '<span class="muted">—</span>' :
        v.hash_match ? `<span class="ok">✓ match</span>` :
          `<span class="bad">✗ ${esc(v.config_hash)}</span>`;
      const vers = (v.protocol_version ? `protocol ${v.protocol_version}` : "") +
        (v.info && v.info.versions ? ", " + Object.entries(v.info.versions).slice(0, 3)
          .map(([k, x]) => `${esc(k)} ${esc(x)}`).join(", ") : "");
      // the master and the recorder publish no Status: the run's phase, the recorder's file
      let state = v.state, reason = v.reason;
      if (!state && v.name === "master" && v.alive) state = snap.phase;
      if (!state && v.name === "recorder" && v.alive) { state = "ready"; reason = (snap.recording || {}).path ? "file known" : ""; }
      const st = state ? esc(state) + (reason ? ` <span class="muted">(${esc(reason)})</span>` : "") :
        '<span class="muted">—</span>';
      const link = v.insecure === null ? "" : v.insecure ? '<span class="warn">insecure</span>' : '<span class="ok">TLS</span>';
      return `<tr data-node="${esc(v.name)}" data-ready="${v.alive && v.hash_match !== false ? 1 : 0}">` +
        `<td><b>${esc(v.name)}</b></td><td>${alive}</td><td class="state">${st}</td>` +
        `<td>${esc(v.host)}</td><td>${v.pid || ""}</td><td class="muted">${vers}</td>` +
        `<td class="mono">${hash}</td><td>${link}</td></tr>`;
    });
    if (snap.preflight.source === "playback")
      rows.push('<tr><td colspan="8" class="muted">a played-back recording: the nodes\' liveliness ' +
        "and hellos are not recorded (the test's own summary is shown at its end)</td></tr>");
    $("nodes").querySelector("tbody").innerHTML = rows.join("");
  }
  function renderPreflight(snap) {
    const p = snap.preflight || {};
    const lat = p.latency;
    let html = '<span class="muted">no pre-flight given (rths latency --json &gt; F; rths console --preflight F)</span>';
    if (lat && lat.per_responder) {
      html = `<div>budget ${fmt(lat.budget_ms, 2)} ms at ${lat.rate_hz} Hz: ` +
        (lat.ok ? '<span class="ok">OK</span>' : `<span class="bad">FAILS</span> ${esc(lat.reason || "")}`) + "</div>" +
        Object.entries(lat.per_responder).map(([n, r]) => `<div class="mono">${esc(n)}: RTT p50 ${fmt(r.rtt_p50_ms, 3)} ` +
          `p99 ${fmt(r.rtt_p99_ms, 3)} ms, misses ${r.misses ?? "—"}</div>`).join("");
    }
    $("latency-preflight").querySelector(".body").innerHTML = html;
    const d = p.disk, rec = snap.recording || {};
    const recNode = snap.nodes.find((v) => v.name === "recorder") || {};
    const rf = recNode.info && recNode.info.free_bytes;
    $("disk").querySelector(".body").innerHTML =
      (rec.path ? `<div>file <span class="mono">${esc(rec.path)}</span></div>` : "") +
      (rf !== undefined ? `<div>free disk at the recorder (${esc(recNode.host)}): <b>${(rf / 1e9).toFixed(1)} GB</b></div>` : "") +
      (d ? `<div>free disk here: <b>${(d.free_bytes / 1e9).toFixed(1)} GB</b> of ${(d.total_bytes / 1e9).toFixed(0)} GB at <span class="mono">${esc(d.path)}</span> (run.out_dir)</div>` :
        (rf === undefined ? '<div class="muted">free disk: not known here</div>' : ""));
  }
  function renderSummary(snap) {
    const s = snap.summary || {};
    if (!s.status) return;
    $("after").hidden = false;
    const rows = [["status", `<b class="${s.status === "completed" ? "ok" : "bad"}">${esc(s.status)}</b>`],
      ["reason", esc(s.reason || "—")],
      ["verdict", s.verdict ? `<b class="verdict verdict-${({ valid: "pass", questionable: "warn", invalid: "fail" })[s.verdict] || "none"}">${esc(s.verdict)}</b>` : '<span class="muted">—</span>'],
      ["steps", s.steps], ["simulated time", fmt(s.t_s, 2) + " s"],
      ["peak story drift", (s.peak_drift_m || []).map((v) => fmt(v * 1e3, 2)).join(", ") + " mm"],
      ["peak floor acceleration", (s.peak_abs_accel_mps2 || []).map((v) => fmt(v, 2)).join(", ") + " m/s²"]];
    for (const [n, v] of Object.entries(s.peak_amd_stroke_m || {})) rows.push([`peak AMD stroke ${esc(n)}`, fmt(v * 1e3, 1) + " mm"]);
    for (const [n, l] of Object.entries(s.latency || {}))
      rows.push([`RTT ${esc(n)}`, `p50 ${fmt(l.p50_ms, 3)} ms, p99 ${fmt(l.p99_ms, 3)} ms, max ${fmt(l.max_ms, 2)} ms, misses ${l.misses}`]);
    const m = s.master;
    if (m && m.tracking) for (const [n, t] of Object.entries(m.tracking))
      rows.push([`tracking ${esc(n)}`, `J1 ${fmt(t.j1_mm ?? t.J1_mm ?? t.j1, 3)} mm`]);
    $("summary").innerHTML = '<table class="summary">' + rows.map(([k, v]) => `<tr><th>${k}</th><td>${v}</td></tr>`).join("") + "</table>";
    const rec = snap.recording || {};
    $("recording-link").innerHTML = rec.path ? `Recording: <a id="recording-href" href="/recording">${esc(rec.path)}</a>` +
      (rec.error ? ` <span class="muted">(${esc(rec.error)})</span>` : "") : "";
    if (rec.figures && rec.figures.length && !state.figuresShown) {
      $("figures").innerHTML = rec.figures.map((f) => `<a href="/figures/${encodeURIComponent(f)}"><img alt="${esc(f)}" src="/figures/${encodeURIComponent(f)}"></a>`).join("");
      state.figuresShown = true;
    }
  }
  // the live quality panel: per site the master's monitors (Quality), coloured by state
  function renderQuality(snap) {
    const q = snap.quality || { sites: {} };
    const v = $("verdict");
    v.textContent = q.verdict ? `verdict so far: ${q.verdict}` : "no monitors yet";
    v.className = "verdict verdict-" + (q.state || "none");
    const rows = Object.entries(q.sites).map(([n, s]) =>
      `<tr data-site="${esc(n)}" data-state="${esc(s.state)}" class="q-${esc(s.state)}">` +
      `<td><b>${esc(n)}</b></td><td class="q-state" style="background:${esc(s.colour)}">${esc(s.state)}</td>` +
      `<td>${esc(s.crossed_list.join(", ") || "—")}</td>` +
      `<td class="mono">${s.tracking_indicator.toExponential(2)} (${s.tracking_indicator_rate.toExponential(1)}/s)</td>` +
      `<td class="mono">${fmt(s.energy_error_j, 3)} J (${fmt(100 * s.energy_error_ratio, 1)} %)</td>` +
      `<td class="mono">${fmt(s.delay_s * 1e3, 1)} ms</td><td class="mono">${fmt(100 * s.j2, 1)} %</td>` +
      `<td>${s.saturations}</td><td class="mono">${fmt(100 * s.misses_frac, 2)} %</td>` +
      `<td class="mono">${fmt(100 * s.held_frac, 2)} %</td><td class="mono">${fmt(s.stall_max_ns / 1e6, 1)} ms</td></tr>`);
    $("quality-sites").querySelector("tbody").innerHTML = rows.join("");
  }
  function renderSnapshot(snap) {
    state.snapshot = snap;
    const lay = snap.layout;
    $("run-id").textContent = lay.run_id;
    $("source").textContent = snap.preflight.source || "";
    const ph = $("phase");
    ph.textContent = snap.phase;
    ph.className = "phase phase-" + snap.phase;
    $("t-s").textContent = fmt(snap.t_s, 2);
    $("time-left").textContent = snap.time_left_s === null ? "—" : fmt(snap.time_left_s, 1) + " s";
    $("rate").textContent = `(charts at ${fmt(snap.chart_hz, 0)} Hz: every ${snap.every}th step of ${fmt(1 / lay.dt_s, 0)} Hz)`;
    renderNodes(snap);
    renderPreflight(snap);
    renderQuality(snap);
    const flags = Object.entries(snap.limit_flags || {});
    $("flags").hidden = !flags.length;
    $("flags").textContent = flags.map(([n, f]) => `LIMIT ${n}: ${f.join(", ")}`).join("   ·   ");
    const op = snap.operator_enabled, ended = snap.phase === "completed" || snap.phase === "aborted";
    $("btn-arm").disabled = !op || snap.phase !== "waiting";
    $("btn-start").disabled = !op || snap.phase !== "armed";
    $("btn-stop").disabled = !op || ended;
    renderSummary(snap);
  }
  function renderEvents(evs) {
    const ol = $("events");
    for (const e of evs) {
      const li = document.createElement("li");
      li.className = e.kind;
      li.textContent = `t=${fmt(e.t_s, 3)} s  ${e.text}`;
      ol.appendChild(li);
    }
    if (evs.length) ol.scrollTop = ol.scrollHeight;
  }

  async function poll() {
    try {
      const snap = await getJSON("/api/snapshot");
      if (!state.built) { buildCharts(snap.layout); state.built = true; }
      if (!state.ground) drawGround(await getJSON("/api/ground"));
      renderSnapshot(snap);
      const r = await getJSON(`/api/rows?since=${state.rowCursor}`);
      if (!state.columns) { state.columns = r.columns; for (const c of r.columns) state.cols[c] = []; }
      for (const row of r.rows) for (let i = 0; i < row.length; i++) state.cols[state.columns[i]].push(row[i]);
      state.rowCursor = r.cursor;
      state.rowsReceived += r.rows.length;
      if (r.rows.length) updateCharts();
      const e = await getJSON(`/api/events?since=${state.evCursor}`);
      state.evCursor = e.cursor;
      renderEvents(e.events);
      $("message").hidden = true;
    } catch (err) {
      $("message").hidden = false;
      $("message").textContent = "console server unreachable: " + err.message;
    }
    setTimeout(poll, POLL_MS);
  }

  // ---- operator actions ------------------------------------------------------------------
  async function operate(action, reason) {
    const who = $("who").value.trim();
    if (!who) { $("who").focus(); $("message").hidden = false; $("message").textContent = "type your name first (operator)"; return; }
    localStorage.setItem("rths-operator", who);
    const r = await fetch(`/api/operator/${action}`, { method: "POST", credentials: "same-origin",
      headers: { "Content-Type": "application/json", "X-Rths-Console": "1" },
      body: JSON.stringify({ who, reason: reason || "" }) });
    const body = await r.json();
    $("message").hidden = false;
    $("message").textContent = r.ok ? `${action} sent` + (body.acked === false ? " (not every slave acknowledged yet)" : "") :
      `${action} refused: ${body.error}`;
  }
  $("who").value = localStorage.getItem("rths-operator") || "";
  $("btn-arm").onclick = () => operate("arm");
  $("btn-start").onclick = () => operate("start");
  $("btn-stop").onclick = () => { $("stop-confirm").hidden = false; $("btn-stop-confirm").focus(); };
  $("btn-stop-cancel").onclick = () => { $("stop-confirm").hidden = true; };
  $("btn-stop-confirm").onclick = () => { $("stop-confirm").hidden = true; operate("stop", $("stop-reason").value); };
  document.addEventListener("keydown", (e) => { if (e.key === "Escape") $("stop-confirm").hidden = true; });
  poll();
})();
