// radswarm ground-station dashboard: plain JavaScript and canvas, no libraries, no network
// beyond this server. The server pushes the whole state snapshot over /ws (docs/dashboard.md);
// this script only draws it: the map in local ENU metres, the drone table with alarms, the
// spectra, and the product links.
"use strict";

const COLORS = ["#4fc3f7", "#ffb74d", "#ba68c8", "#81c784", "#f06292", "#fff176", "#4db6ac",
  "#e57373", "#9575cd", "#a1887f"];
const ALARM_WARN = new Set(["rtk_lost", "low_battery", "service_unhealthy"]);

let state = null;
let updates = 0;
let dirty = true;
let stale = false;
const view = { cx: 0, cy: 0, scale: 6, fitted: false };  // scale: px per metre
const spectrumDrawn = new Map();  // sensor key -> t_ns drawn

const $ = (id) => document.getElementById(id);
const colorOf = (uasId) => {
  const ids = state ? state.uas.map((u) => u.id) : [];
  const k = Math.max(0, ids.indexOf(uasId));
  return COLORS[k % COLORS.length];
};
const esc = (text) => String(text).replace(/[&<>"']/g,
  (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]);
const fmtRate = (cps) => (cps === null || cps === undefined ? "–"
  : cps >= 100 ? cps.toFixed(0) : cps >= 1 ? cps.toFixed(1) : cps.toFixed(3));
const fmtDose = (usvh) => (usvh === null || usvh === undefined ? "–"
  : usvh >= 100 ? usvh.toFixed(0) : usvh >= 1 ? usvh.toFixed(2) : usvh.toPrecision(2));
const doseUnits = () => $("units").value === "dose" && state && state.dose_calibration;

// --- connection ----------------------------------------------------------------------------

function connect() {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  const ws = new WebSocket(`${proto}//${location.host}/ws`);
  ws.onopen = () => { $("conn").textContent = "live"; $("conn").className = "conn up"; };
  ws.onmessage = (event) => {
    state = JSON.parse(event.data);
    updates += 1;
    dirty = true;
    stale = true;  // drawn at the next animation frame: a slow tab coalesces updates
  };
  ws.onclose = () => {
    $("conn").textContent = "disconnected: retrying";
    $("conn").className = "conn down";
    setTimeout(connect, 1000);
  };
}

// --- header, table, alarms -----------------------------------------------------------------

function render() {
  $("fleet").textContent = `fleet ${state.fleet}`;
  const security = state.security || { secure: false, note: "security unknown" };
  $("insecure").hidden = security.secure;
  $("insecure").textContent = security.note;
  const m = state.mission;
  $("mission").textContent = m
    ? `mission ${m.mission_id}: ${m.mode}` + (surveyArea() ? `, survey ${fmtArea(surveyArea())}`
      : m.contour_cps > 0 ? `, contour ${m.contour_cps} cps (${m.roi})` : "")
    : "no mission";
  const s = state.swarm.state;
  renderSurvey(s && s.survey);
  $("swarm").textContent = s && s.survey ? `swarm survey: ${s.members.length} members`
    : s ? `swarm ${s.mode}: T_avg ${fmtRate(s.t_avg_cps)} cps, e_s ${s.error_cps.toFixed(0)} cps, `
      + `heading ${(s.heading_rad * 180 / Math.PI).toFixed(0)}°`
      + (s.on_contour ? ", on contour" : "") + `, ${s.members.length} members`
    : "swarm: waiting for the brain";
  const unitsBox = $("units");
  unitsBox.querySelector("option[value=dose]").disabled = !state.dose_calibration;
  unitsBox.querySelector("option[value=dose]").title = state.dose_calibration
    ? "ambient dose equivalent rate H*(10) from the CZT spectra" : "no dose calibration";
  if (!state.dose_calibration) unitsBox.value = "cps";
  $("dose-note").textContent = state.dose_calibration
    ? (doseUnits() ? "H*(10) from CZT spectra (G(E), ICRP 74)" : "")
    : "no dose calibration: rates in counts per second";
  renderAlarms();
  renderTable();
  renderSpectra();
  renderSources();
  renderConsole();
  const server = state.server || {};
  $("status").textContent = `updates ${updates}, revision ${state.revision}, `
    + `${state.heat_map.cells.length} heat cells, contour from ${state.contour.n_measurements} `
    + `windows; clients ${server.clients}, dropped ${server.dropped}`;
  $("status").dataset.updates = String(updates);
}

function renderAlarms() {
  const rows = [];
  for (const u of state.uas) {
    for (const a of u.alarms) {
      const cls = ALARM_WARN.has(a.kind) ? "alarm warn" : "alarm";
      rows.push(`<div class="${cls}" data-uas="${esc(u.id)}" data-kind="${esc(a.kind)}">`
        + `${esc(u.id)}: ${esc(a.text)}</div>`);
    }
  }
  $("alarms").innerHTML = rows.join("");
}

function renderTable() {
  const rows = state.uas.map((u) => {
    const linkCls = u.link === "up" ? "ok" : "bad";
    const age = u.last_message_age_s === null ? "–" : `${u.last_message_age_s.toFixed(1)} s`;
    const fixCls = u.fix === "rtk_fixed" ? "ok" : u.fix === "rtk_float" ? "warn" : "bad";
    const bat = u.battery === null ? "?" : `${(u.battery.fraction * 100).toFixed(0)} %`;
    const batCls = u.battery !== null && u.battery.fraction < 0.2 ? "bad" : "";
    const sensors = u.sensors.concat(u.unplugged_sensors).map((s) => {
      const r = s.rates_cps;
      let text = `${esc(s.id)}${s.plugged ? "" : " UNPLUGGED"}`;
      if (s.plugged && r && doseUnits() && s.dose_rate_usv_h !== null && s.dose_rate_usv_h !== undefined) {
        text += ` · ${fmtDose(s.dose_rate_usv_h)} µSv/h`;
      } else if (s.plugged && r) {
        text += ` · ${fmtRate(r.gross)} cps`;
        if (s.kind === "clyc") text += ` · n ${fmtRate(r.neutron)} cps`;
      }
      const cls = s.plugged ? "sensor" : "sensor unplugged";
      return `<div class="${cls}" data-sensor="${esc(s.id)}" data-plugged="${s.plugged}">${text}</div>`;
    }).join("");
    const alarmed = u.alarms.length ? " alarmed" : "";
    return `<tr class="uas${alarmed}" data-uas="${esc(u.id)}">`
      + `<td><span class="swatch" style="background:${colorOf(u.id)}"></span>${esc(u.id)}</td>`
      + `<td class="${linkCls}">${esc(u.link)}</td><td>${age}</td>`
      + `<td class="${fixCls}">${esc(u.fix)}</td><td class="${batCls}">${bat}</td>`
      + `<td>${esc(u.mode)}${u.armed ? " armed" : ""}</td>`
      + `<td class="sensors">${sensors || "none"}</td>`
      + `<td class="cmd">${droneCommands(u.id)}</td></tr>`;
  });
  $("drones").tBodies[0].innerHTML = rows.join("");
}

// --- spectra -------------------------------------------------------------------------------

function renderSpectra() {
  const box = $("spectra");
  for (const u of state.uas) {
    for (const s of u.sensors.concat(u.unplugged_sensors)) {
      const key = `${u.id}/${s.id}`;
      let card = box.querySelector(`[data-key="${CSS.escape(key)}"]`);
      if (!card) {
        card = document.createElement("div");
        card.className = "spectrum";
        card.dataset.key = key;
        card.innerHTML = `<div class="title"><b>${esc(key)}</b><span class="info"></span></div>`
          + `<canvas></canvas><div class="nuclides"></div>`;
        box.appendChild(card);
      }
      const r = s.rates_cps;
      let info = s.plugged ? "" : "UNPLUGGED";
      if (r && s.plugged) info += `${fmtRate(r.gross)} cps`;
      if (s.kind === "clyc" && r && s.plugged) info += ` · neutron ${fmtRate(r.neutron)} cps`;
      if (s.psd) info += ` · PSD FOM ${s.psd.fom.toFixed(2)} ± ${s.psd.fom_unc.toFixed(2)}`;
      card.querySelector(".info").textContent = info;
      const nuclides = (s.nuclides || []).map((n) => `${n.name} (${(n.confidence * 100).toFixed(0)} %)`);
      card.querySelector(".nuclides").textContent = nuclides.length
        ? `identified: ${nuclides.join(", ")}` : (s.peaks ? "no nuclide identified" : "no peak report yet");
      const stamp = s.spectrum ? `${s.spectrum.t_ns}/${(s.peaks || []).length}` : "none";
      if (spectrumDrawn.get(key) !== stamp) {
        spectrumDrawn.set(key, stamp);
        drawSpectrum(card.querySelector("canvas"), s);
      }
    }
  }
}

function drawSpectrum(canvas, sensor) {
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth, h = canvas.clientHeight;
  canvas.width = w * dpr; canvas.height = h * dpr;
  const g = canvas.getContext("2d");
  g.scale(dpr, dpr);
  g.fillStyle = "#0a0e12"; g.fillRect(0, 0, w, h);
  const sp = sensor.spectrum;
  g.fillStyle = "#8b98a5"; g.font = "11px system-ui";
  if (!sp) { g.fillText("no spectrum yet", 8, 16); return; }
  const cal = sp.energy_cal_keV;
  const energy = (ch) => cal.reduce((sum, c, k) => sum + c * Math.pow(ch, k), 0);
  const edges = [];
  for (let k = 0; k <= sp.counts.length; k += 1) {
    const ch = Math.min(k * sp.bin_channels, sp.channels);
    edges.push(cal.length ? energy(ch) : ch);
  }
  const unit = cal.length ? "keV" : "channel";
  const x0 = edges[0], x1 = edges[edges.length - 1];
  const peak = Math.max(1, ...sp.counts);
  const L = 30, R = 6, T = 6, B = 18;
  const sx = (x) => L + (x - x0) / (x1 - x0) * (w - L - R);
  const sy = (c) => h - B - Math.log10(1 + c) / Math.log10(1 + peak) * (h - T - B);
  g.strokeStyle = "#2c3844"; g.lineWidth = 1;
  for (let d = 1; d <= peak; d *= 10) {  // decades
    g.beginPath(); g.moveTo(L, sy(d)); g.lineTo(w - R, sy(d)); g.stroke();
    g.fillText(d >= 1000 ? `1e${Math.round(Math.log10(d))}` : String(d), 2, sy(d) + 4);
  }
  g.strokeStyle = "#4fc3f7"; g.beginPath();
  sp.counts.forEach((c, i) => {
    const xa = sx(edges[i]), xb = sx(edges[i + 1]), y = sy(c);
    if (i === 0) g.moveTo(xa, y); else g.lineTo(xa, y);
    g.lineTo(xb, y);
  });
  g.stroke();
  g.fillStyle = "#8b98a5";
  g.fillText(`${x0.toFixed(0)}`, L, h - 4);
  g.fillText(`${x1.toFixed(0)} ${unit}`, w - R - 60, h - 4);
  g.fillText(`live ${sp.live_time_s.toFixed(1)} s`, w / 2 - 24, h - 4);
  if (cal.length && sensor.peaks) {
    g.strokeStyle = "#ffb347"; g.fillStyle = "#ffb347";
    let lastLabel = -Infinity;
    for (const p of [...sensor.peaks].sort((a, b) => a.energy_keV - b.energy_keV)) {
      const x = sx(p.energy_keV);
      g.beginPath(); g.moveTo(x, T); g.lineTo(x, h - B); g.stroke();
      if (x - lastLabel >= 28) {  // labels never overlap; every peak keeps its line
        g.fillText(`${p.energy_keV.toFixed(0)}`, x + 2, T + 10);
        lastLabel = x;
      }
    }
  }
}

// --- map -----------------------------------------------------------------------------------

const canvas = $("map");
const ctx = canvas.getContext("2d");
const toScreen = (e, n) => [canvas.clientWidth / 2 + (e - view.cx) * view.scale,
  canvas.clientHeight / 2 - (n - view.cy) * view.scale];
const toWorld = (x, y) => [view.cx + (x - canvas.clientWidth / 2) / view.scale,
  view.cy - (y - canvas.clientHeight / 2) / view.scale];

function heatColor(t) {  // t in [0, 1]: dark blue -> cyan -> yellow -> red
  const stops = [[20, 30, 120], [0, 170, 200], [250, 230, 60], [230, 40, 30]];
  const x = Math.min(0.9999, Math.max(0, t)) * (stops.length - 1);
  const k = Math.floor(x), f = x - k;
  const c = stops[k].map((v, i) => Math.round(v + (stops[k + 1][i] - v) * f));
  return `rgba(${c[0]},${c[1]},${c[2]},0.75)`;
}

const SURVEY_COLOR = "#7cc4ff";
const PALETTE = Array.from({ length: 64 }, (_, k) => heatColor((k + 0.5) / 64));

function fit(withFence = false) {
  if (!state) return;
  const pts = [];
  const fence = state.mission && state.mission.geofence;
  for (const u of state.uas) {
    if (u.position) pts.push([u.position.east_m, u.position.north_m]);
    for (const p of u.trail_m) pts.push(p);
  }
  if ((withFence || !pts.length) && fence) {
    pts.push([fence.min_east_m, fence.min_north_m], [fence.max_east_m, fence.max_north_m]);
  }
  if (!pts.length) return;
  const es = pts.map((p) => p[0]), ns = pts.map((p) => p[1]);
  const [e0, e1, n0, n1] = [Math.min(...es), Math.max(...es), Math.min(...ns), Math.max(...ns)];
  view.cx = (e0 + e1) / 2; view.cy = (n0 + n1) / 2;
  const span = Math.max(e1 - e0, n1 - n0, 20) * 1.4;
  view.scale = Math.min(canvas.clientWidth, canvas.clientHeight) / span;
  view.fitted = true;
  dirty = true;
}

function fleetInView(w, h) {  // every drone inside the middle 80 % of the map
  return state.uas.every((u) => {
    if (!u.position) return true;
    const [x, y] = toScreen(u.position.east_m, u.position.north_m);
    return x > 0.1 * w && x < 0.9 * w && y > 0.1 * h && y < 0.9 * h;
  });
}

function niceStep(metres) {
  const p = Math.pow(10, Math.floor(Math.log10(metres)));
  for (const m of [1, 2, 5, 10]) if (m * p >= metres) return m * p;
  return 10 * p;
}

function drawMap() {
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth, h = canvas.clientHeight;
  if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) {
    canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr);
  }
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.fillStyle = "#0a0e12"; ctx.fillRect(0, 0, w, h);
  if (!state) return;
  if (!view.fitted || ($("follow").checked && !fleetInView(w, h))) fit();
  // grid
  const step = niceStep(80 / view.scale);
  const [wl, wt] = toWorld(0, 0), [wr, wb] = toWorld(w, h);
  ctx.strokeStyle = "#18222c"; ctx.lineWidth = 1; ctx.fillStyle = "#4a5866"; ctx.font = "10px system-ui";
  for (let e = Math.ceil(wl / step) * step; e <= wr; e += step) {
    const [x] = toScreen(e, 0);
    ctx.beginPath(); ctx.moveTo(x, 0); ctx.lineTo(x, h); ctx.stroke();
    ctx.fillText(`${e.toFixed(0)}`, x + 2, h - 4);
  }
  for (let n = Math.ceil(wb / step) * step; n <= wt; n += step) {
    const [, y] = toScreen(0, n);
    ctx.beginPath(); ctx.moveTo(0, y); ctx.lineTo(w, y); ctx.stroke();
    ctx.fillText(`${n.toFixed(0)}`, 2, y - 2);
  }
  // heat map of measured rates (log colour scale)
  const heat = state.heat_map;
  const dose = doseUnits();
  const cells = dose
    ? heat.cells.filter((c) => c[3] !== null && c[3] !== undefined).map((c) => [c[0], c[1], c[3]])
    : heat.cells;
  if (cells.length) {
    const rates = cells.map((c) => c[2]).filter((r) => r > 0);
    const lo = Math.log10(Math.max(1e-3, Math.min(...rates)));
    const hi = Math.log10(Math.max(...rates));
    const size = heat.cell_m * view.scale;
    for (const [e, n, r] of cells) {
      const [x, y] = toScreen(e, n);
      if (x < -size || y < -size || x > w + size || y > h + size) continue;
      const t = hi > lo ? (Math.log10(Math.max(r, 1e-3)) - lo) / (hi - lo) : 0.5;
      ctx.fillStyle = PALETTE[Math.min(PALETTE.length - 1, Math.max(0, Math.floor(t * PALETTE.length)))];
      ctx.fillRect(x - size / 2, y - size / 2, size + 0.5, size + 0.5);
    }
    legendHeat(Math.pow(10, lo), Math.pow(10, hi), heat, dose);
  } else {
    legendHeat(null, null, heat, dose);
  }
  // geofence
  const fence = state.mission && state.mission.geofence;
  if (fence) {
    const [x0, y0] = toScreen(fence.min_east_m, fence.max_north_m);
    const [x1, y1] = toScreen(fence.max_east_m, fence.min_north_m);
    ctx.setLineDash([6, 4]); ctx.strokeStyle = "#ff5c5c"; ctx.lineWidth = 1.5;
    ctx.strokeRect(x0, y0, x1 - x0, y1 - y0); ctx.setLineDash([]);
    ctx.fillStyle = "#ff5c5c"; ctx.fillText("geofence", x0 + 4, y0 + 12);
  }
  const survey = surveyArea();
  if (survey) {
    const [x0, y0] = toScreen(survey.area_min_m[0], survey.area_max_m[1]);
    const [x1, y1] = toScreen(survey.area_max_m[0], survey.area_min_m[1]);
    ctx.setLineDash([3, 3]); ctx.strokeStyle = SURVEY_COLOR; ctx.lineWidth = 1.5;
    ctx.strokeRect(x0, y0, x1 - x0, y1 - y0); ctx.setLineDash([]);
    ctx.fillStyle = SURVEY_COLOR; ctx.fillText("survey area", x0 + 4, y1 - 4);
  }
  // estimated contour
  ctx.strokeStyle = "#ffffff"; ctx.lineWidth = 2;
  for (const line of state.contour.lines_m) {
    ctx.beginPath();
    line.forEach(([e, n], i) => { const [x, y] = toScreen(e, n); if (i) ctx.lineTo(x, y); else ctx.moveTo(x, y); });
    ctx.stroke();
  }
  if (state.contour.lines_m.length && state.contour.level_cps) {
    const [e, n] = state.contour.lines_m[0][0];
    const [x, y] = toScreen(e, n);
    ctx.fillStyle = "#ffffff"; ctx.font = "11px system-ui";
    ctx.fillText(`${state.contour.level_cps} cps (estimated)`, x + 4, y - 4);
  }
  // trails and drones
  for (const u of state.uas) {
    const color = colorOf(u.id);
    ctx.strokeStyle = color; ctx.globalAlpha = 0.6; ctx.lineWidth = 1.2;
    ctx.beginPath();
    u.trail_m.forEach(([e, n], i) => { const [x, y] = toScreen(e, n); if (i) ctx.lineTo(x, y); else ctx.moveTo(x, y); });
    ctx.stroke(); ctx.globalAlpha = 1;
    if (!u.position) continue;
    const [x, y] = toScreen(u.position.east_m, u.position.north_m);
    const yaw = u.position.yaw_rad;  // from north, clockwise
    ctx.fillStyle = color; ctx.strokeStyle = u.alarms.length ? "#ff5c5c" : "#0a0e12";
    ctx.lineWidth = u.alarms.length ? 3 : 1.5;
    ctx.beginPath(); ctx.arc(x, y, 6, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
    ctx.strokeStyle = color; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(x, y); ctx.lineTo(x + 12 * Math.sin(yaw), y - 12 * Math.cos(yaw)); ctx.stroke();
    ctx.fillStyle = u.link === "up" ? "#dde4ea" : "#ff5c5c"; ctx.font = "11px system-ui";
    ctx.fillText(u.link === "up" ? u.id : `${u.id} LINK LOST`, x + 8, y - 8);
  }
  // formation centre and heading
  const cmd = state.swarm.command, st = state.swarm.state;
  if (cmd) {
    const [x, y] = toScreen(cmd.center_m[0], cmd.center_m[1]);
    ctx.strokeStyle = "#ffffff"; ctx.lineWidth = 1.5;
    ctx.beginPath(); ctx.moveTo(x - 7, y); ctx.lineTo(x + 7, y); ctx.moveTo(x, y - 7); ctx.lineTo(x, y + 7); ctx.stroke();
    ctx.beginPath(); ctx.arc(x, y, cmd.radius_m * view.scale, 0, 2 * Math.PI);
    ctx.setLineDash([2, 3]); ctx.stroke(); ctx.setLineDash([]);
    const heading = st ? st.heading_rad : cmd.heading_rad;  // ENU angle from east, CCW
    const hx = x + 30 * Math.cos(heading), hy = y - 30 * Math.sin(heading);
    ctx.strokeStyle = "#5fd38d"; ctx.lineWidth = 2.5;
    ctx.beginPath(); ctx.moveTo(x, y); ctx.lineTo(hx, hy); ctx.stroke();
    const a = Math.atan2(hy - y, hx - x);
    ctx.beginPath(); ctx.moveTo(hx, hy);
    ctx.lineTo(hx - 8 * Math.cos(a - 0.4), hy - 8 * Math.sin(a - 0.4));
    ctx.lineTo(hx - 8 * Math.cos(a + 0.4), hy - 8 * Math.sin(a + 0.4)); ctx.closePath();
    ctx.fillStyle = "#5fd38d"; ctx.fill();
  }
  // source estimate
  if (st && st.source) {
    const [x, y] = toScreen(st.source.east_m, st.source.north_m);
    ctx.strokeStyle = "#ff4dd2"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(x - 6, y - 6); ctx.lineTo(x + 6, y + 6); ctx.moveTo(x + 6, y - 6); ctx.lineTo(x - 6, y + 6); ctx.stroke();
    ctx.beginPath(); ctx.arc(x, y, Math.max(3, st.source.unc_m * view.scale), 0, 2 * Math.PI); ctx.stroke();
    ctx.fillStyle = "#ff4dd2"; ctx.fillText("source estimate", x + 8, y + 14);
  }
  drawSources();
  // scale bar
  const bar = niceStep(100 / view.scale);
  const px = bar * view.scale;
  ctx.strokeStyle = "#dde4ea"; ctx.lineWidth = 2; ctx.fillStyle = "#dde4ea";
  ctx.beginPath(); ctx.moveTo(w - 20 - px, h - 20); ctx.lineTo(w - 20, h - 20);
  ctx.moveTo(w - 20 - px, h - 25); ctx.lineTo(w - 20 - px, h - 15);
  ctx.moveTo(w - 20, h - 25); ctx.lineTo(w - 20, h - 15); ctx.stroke();
  ctx.fillText(`${bar} m`, w - 20 - px / 2 - 10, h - 28);
  ctx.fillText("E →  N ↑ (local ENU about the fleet datum)", 10, 40);
}

const SOURCE_COLOR = "#ffd24d";

function drawSources() {  // the ground station's live estimate: × and 95 % ellipse per source
  const est = state.sources;
  if (!est) return;
  ctx.font = "11px system-ui";
  for (const src of est.sources) {
    if (!src.reported) continue;
    const [x, y] = toScreen(src.east_m, src.north_m);
    const el = src.ellipse_95;
    ctx.strokeStyle = SOURCE_COLOR; ctx.lineWidth = 2;
    if (el.major_m !== null && el.minor_m !== null) {
      ctx.setLineDash(src.open ? [5, 4] : []);
      ctx.beginPath();
      // screen y points down: an angle counter-clockwise from east is clockwise on screen
      ctx.ellipse(x, y, Math.max(2, el.major_m * view.scale), Math.max(2, el.minor_m * view.scale),
        -el.angle_deg * Math.PI / 180, 0, 2 * Math.PI);
      ctx.stroke(); ctx.setLineDash([]);
    }
    ctx.beginPath(); ctx.moveTo(x - 7, y - 7); ctx.lineTo(x + 7, y + 7); ctx.moveTo(x + 7, y - 7); ctx.lineTo(x - 7, y + 7); ctx.stroke();
    ctx.fillStyle = SOURCE_COLOR;
    ctx.fillText(`${src.nuclide || "gross"} ${fmtRate(src.strength_cps_at_1m)} cps @1 m`, x + 9, y - 9);
  }
}

function renderSources() {  // the table beside the map: what the products will list
  const est = state.sources;
  const body = $("sources").querySelector("tbody");
  if (!est) { body.innerHTML = `<tr><td colspan="5" class="note">no estimate yet</td></tr>`; return; }
  const rows = est.sources.filter((s) => s.reported).map((s) => {
    const el = s.ellipse_95;
    const axes = el.major_m === null ? "open" : `${el.major_m.toFixed(2)} × ${el.minor_m.toFixed(2)} m`;
    return `<tr class="source" data-nuclide="${esc(s.nuclide || "")}" data-channel="${esc(s.channel)}">`
      + `<td>${esc(s.nuclide || "gross")}</td><td>${s.east_m.toFixed(1)}, ${s.north_m.toFixed(1)}</td>`
      + `<td>${fmtRate(s.strength_cps_at_1m)}</td>`
      + `<td>${s.activity_MBq === null ? "–" : s.activity_MBq.toPrecision(3)}</td><td>${axes}</td></tr>`;
  });
  body.innerHTML = rows.join("")
    || `<tr><td colspan="5" class="note">no source found yet (${est.n_measurements} measurements)</td></tr>`;
  $("sources").dataset.seq = String(est.seq);
}

function fmtArea(a) {
  return `E ${a.area_min_m[0]}…${a.area_max_m[0]} m, N ${a.area_min_m[1]}…${a.area_max_m[1]} m, `
    + `lanes ${a.line_spacing_m} m apart`;
}

function renderSurvey(progress) {  // lanes flown of all, from the brain's SwarmState
  $("survey-progress").hidden = !progress;
  if (!progress) return;
  $("survey-bar").max = Math.max(progress.lanes_total, 1);
  $("survey-bar").value = progress.lanes_done;
  $("survey-lanes").textContent = `${progress.lanes_done} / ${progress.lanes_total} lanes`;
  $("survey-progress").dataset.lanesDone = String(progress.lanes_done);
  $("survey-progress").dataset.lanesTotal = String(progress.lanes_total);
}

function fenceText() {
  const f = state.mission && state.mission.geofence;
  return f ? ` E ${f.min_east_m.toFixed(0)}…${f.max_east_m.toFixed(0)} m, `
    + `N ${f.min_north_m.toFixed(0)}…${f.max_north_m.toFixed(0)} m, up ≤ ${f.max_up_m.toFixed(0)} m` : "";
}

function legendHeat(lo, hi, heat, dose) {
  const range = lo === null ? "no measurement yet"
    : dose ? `${fmtDose(lo)} – ${fmtDose(hi)} µSv/h H*(10)` : `${fmtRate(lo)} – ${fmtRate(hi)} cps`;
  $("legend").innerHTML =
    `<div><i style="background:linear-gradient(90deg,${heatColor(0)},${heatColor(0.5)},${heatColor(1)});width:40px;height:8px"></i>`
    + `measured ${esc(heat.kind)} ${esc(heat.roi)}: ${range}</div>`
    + `<div><i style="background:#fff"></i>estimated contour</div>`
    + `<div><i style="background:#5fd38d"></i>formation centre, heading</div>`
    + `<div><i style="background:#ff4dd2"></i>brain's source estimate</div>`
    + `<div><i style="background:${SOURCE_COLOR}"></i>estimated sources, 95 % ellipses</div>`
    + `<div><i style="background:#ff5c5c"></i>geofence${fenceText()}</div>`
    + (surveyArea() ? `<div><i style="background:${SURVEY_COLOR}"></i>survey area, lanes `
        + `${surveyArea().line_spacing_m} m apart</div>` : "");
}

function surveyArea() {  // the console's plan when there is one (staged or paused it is the
  // plan, not the revision in hold, that says survey), else the mission's
  const c = state && state.console && state.console.control;
  if (!c) return (state && state.mission && state.mission.survey) || null;
  return c.plan.mode === "survey" ? c.plan : null;
}

// --- interaction ---------------------------------------------------------------------------

let drag = null;
canvas.addEventListener("mousedown", (ev) => {
  drag = [ev.clientX, ev.clientY, view.cx, view.cy];
  $("follow").checked = false;
});
window.addEventListener("mouseup", () => { drag = null; });
canvas.addEventListener("mousemove", (ev) => {
  const rect = canvas.getBoundingClientRect();
  const [e, n] = toWorld(ev.clientX - rect.left, ev.clientY - rect.top);
  $("cursor").textContent = `E ${e.toFixed(1)} m, N ${n.toFixed(1)} m`;
  if (!drag) return;
  view.cx = drag[2] - (ev.clientX - drag[0]) / view.scale;
  view.cy = drag[3] + (ev.clientY - drag[1]) / view.scale;
  dirty = true;
});
canvas.addEventListener("wheel", (ev) => {
  ev.preventDefault();
  $("follow").checked = false;
  const rect = canvas.getBoundingClientRect();
  const [e, n] = toWorld(ev.clientX - rect.left, ev.clientY - rect.top);
  view.scale = Math.min(400, Math.max(0.05, view.scale * Math.exp(-ev.deltaY * 0.0015)));
  const [e2, n2] = toWorld(ev.clientX - rect.left, ev.clientY - rect.top);
  view.cx += e - e2; view.cy += n - n2;
  dirty = true;
}, { passive: false });
$("fit").addEventListener("click", () => fit(false));
$("units").addEventListener("change", () => { if (state) { render(); dirty = true; } });
$("fit-fence").addEventListener("click", () => { $("follow").checked = false; fit(true); });
window.addEventListener("resize", () => { dirty = true; spectrumDrawn.clear(); });

function frame() {
  if (stale) { stale = false; render(); }
  if (dirty) { dirty = false; drawMap(); }
  requestAnimationFrame(frame);
}

// --- products ------------------------------------------------------------------------------

async function refreshProducts() {
  try {
    const response = await fetch("/products/");
    if (!response.ok) throw new Error(`HTTP ${response.status}`);
    const items = await response.json();
    $("products").querySelector("ul").innerHTML = items.length
      ? items.map((p) => `<li><a href="${esc(p.url)}" download>${esc(p.name)}</a> `
        + `<span class="note">${(p.bytes / 1024).toFixed(0)} kB</span></li>`).join("")
      : "<li class=\"note\">none yet (written when the mission ends)</li>";
  } catch (error) {
    $("products").querySelector("ul").innerHTML =
      `<li class="note">product list unavailable: ${esc(error.message)}</li>`;
  }
}

// --- console: login and mission control (docs/dashboard.md, "Access" and the API) -----------

let session = { operator: null, role: null, csrf_token: null, login_required: false,
  login_allowed: true, mission_control: false };
let live = false;

const canCommand = () => session.role === "operator" && session.mission_control;
const control = () => (state && state.console && state.console.control) || null;

function droneCommands(uasId) {
  const c = control();
  if (!canCommand() || !c || !(c.state === "running" || c.state === "paused")) return "";
  if (c.recalled[uasId]) return `<span class="note">${c.recalled[uasId] === "rtl" ? "returning" : "landing"}</span>`;
  return `<button type="button" data-recall="return" data-uas="${esc(uasId)}">return</button> `
    + `<button type="button" data-recall="land" data-uas="${esc(uasId)}">land</button>`;
}

async function loadSession() {
  try {
    const response = await fetch("/api/session", { cache: "no-store" });
    session = await response.json();
  } catch (error) {
    $("login-msg").textContent = `session unavailable: ${error.message}`;
  }
  renderConsole();
  if (!session.login_required || session.operator) startLive();
}

function startLive() {
  if (live) return;
  live = true;
  connect();
  refreshProducts();
  setInterval(refreshProducts, 5000);
}

function renderConsole() {
  const loggedIn = Boolean(session.operator);
  $("login-form").hidden = loggedIn;
  $("login-button").disabled = !session.login_allowed;
  if (!session.login_allowed) {
    $("login-msg").textContent = "logins are refused: this console is served without HTTPS "
      + "on a network address";
  }
  $("who").hidden = !loggedIn;
  $("who-text").textContent = loggedIn ? `${session.operator} (${session.role})`
    + (session.role === "viewer" ? ": watching only" : "") : "";
  const c = control();
  $("control").hidden = !(session.mission_control && c);
  if (c) {
    $("control-state").textContent = c.state;
    $("control-state").dataset.state = c.state;
    $("control-revision").textContent = `revision ${c.revision.seq}: ${c.revision.mode}`
      + (c.revision.issued_by ? ` by ${c.revision.issued_by}` : "");
    const allowed = { start: ["staged", "aborted"], pause: ["running"], resume: ["paused"],
      abort: ["running", "paused"] };
    for (const button of $("control").querySelectorAll("button[data-action]")) {
      button.disabled = !canCommand() || !allowed[button.dataset.action].includes(c.state);
    }
    $("plan-save").disabled = !canCommand();
    $("btn-override").disabled = !canCommand();
  }
  const board = (state && state.console && state.console.preflight) || [];
  $("preflight").querySelector("ul").innerHTML = board.length
    ? board.map((v) => `<li data-uas="${esc(v.uas_id)}" data-verdict="${esc(v.verdict)}" title="`
      + `${esc((v.checks || []).map((c) => `${c.name} ${c.verdict}: ${c.reason}`).join("\n"))}">`
      + `${esc(v.uas_id)}: <b class="${v.verdict === "go" ? "ok" : v.verdict === "warn" ? "warn" : "bad"}">`
      + `${esc(v.verdict)}</b> ${esc(v.reasons.join("; "))}</li>`).join("")
    : "<li>no drone up</li>";
  const events = (state && state.console && state.console.events) || [];
  $("events").innerHTML = events.slice().reverse().map((e) => `<li>${esc(e.operator)}: ${esc(e.action)}`
    + (e.uas_id ? ` ${esc(e.uas_id)}` : "") + ` → ${esc(e.mode)}`
    + (e.override_reason ? ` (override: ${esc(e.override_reason)})` : "") + "</li>").join("");
}

async function command(path, body) {
  $("control-msg").textContent = "…";
  let response, answer;
  try {
    response = await fetch(path, { method: "POST", cache: "no-store",
      headers: { "Content-Type": "application/json", "X-CSRF-Token": session.csrf_token || "" },
      body: JSON.stringify(body || {}) });
    answer = await response.json();
  } catch (error) {
    $("control-msg").textContent = `failed: ${error.message}`;
    return null;
  }
  if (response.status === 428) {  // preflight not go: the operator may override with a reason
    $("override").hidden = false;
    $("override-why").textContent = answer.error;
  }
  if (response.status === 401) {  // the session expired: log in again
    session = { ...session, operator: null, role: null, csrf_token: null };
    renderConsole();
  }
  markInvalid(response.ok ? null : answer.field);
  $("control-msg").textContent = response.ok ? `done: ${answer.event ? answer.event.action : "ok"}` : `refused: ${answer.error}`;
  $("control-msg").dataset.status = String(response.status);
  if (response.ok) {
    $("override").hidden = true;
    if (state && state.console) state.console.control = answer.control;  // before the next push
    renderConsole();
  }
  return response.ok ? answer : null;
}

$("login-form").addEventListener("submit", async (event) => {
  event.preventDefault();
  $("login-msg").textContent = "…";
  const response = await fetch("/api/login", { method: "POST", cache: "no-store",
    headers: { "Content-Type": "application/json" },
    body: JSON.stringify({ name: $("login-name").value, password: $("login-password").value }) });
  const answer = await response.json();
  $("login-password").value = "";
  $("login-msg").dataset.status = String(response.status);
  if (!response.ok) { $("login-msg").textContent = `login refused: ${answer.error}`; return; }
  $("login-msg").textContent = "";
  session = { ...session, ...answer };
  renderConsole();
  startLive();
});

$("logout").addEventListener("click", async () => {
  await command("/api/logout", {});
  session = { ...session, operator: null, role: null, csrf_token: null };
  renderConsole();
});

$("control").addEventListener("click", (event) => {
  const button = event.target.closest("button[data-action]");
  if (!button) return;
  const body = button.dataset.abort ? { action: button.dataset.abort } : {};
  command(`/api/mission/${button.dataset.action}`, body);
});

$("btn-override").addEventListener("click", () => {
  command("/api/mission/start", { override_reason: $("override-reason").value });
});

$("drones").addEventListener("click", (event) => {
  const button = event.target.closest("button[data-recall]");
  if (button) command(`/api/uas/${encodeURIComponent(button.dataset.uas)}/${button.dataset.recall}`, {});
});

const FENCE = ["min_east_m", "max_east_m", "min_north_m", "max_north_m", "max_up_m"];
const isSurvey = () => $("plan-form").elements.mode.value === "survey";

function showSurveyFields() {  // the area and spacing only mean something for a survey
  $("survey-fields").hidden = !isSurvey();
}

function markInvalid(field) {  // the input(s) a refusal names, until the next answer
  for (const input of $("plan-form").elements) {
    const bad = Boolean(field) && input.name === field;
    input.classList.toggle("invalid", bad);
    if (bad) input.setAttribute("aria-invalid", "true"); else input.removeAttribute("aria-invalid");
  }
}

$("plan-editor").addEventListener("toggle", () => {
  const c = control();
  if (!$("plan-editor").open || !c) return;
  const form = $("plan-form");
  for (const input of form.elements) {
    if (!input.name) continue;
    let value = FENCE.includes(input.name) ? c.plan.geofence[input.name] : c.plan[input.name];
    if (input.dataset.index !== undefined && Array.isArray(value)) value = value[Number(input.dataset.index)];
    if (value !== undefined) input.value = value;
  }
  showSurveyFields();
});

$("plan-form").elements.mode.addEventListener("change", showSurveyFields);

$("plan-form").addEventListener("submit", (event) => {
  event.preventDefault();
  const body = { geofence: {} };
  const survey = isSurvey();
  for (const input of $("plan-form").elements) {
    if (!input.name || input.value === "") continue;
    if ($("survey-fields").contains(input) && !survey) continue;  // kept in the plan as they are
    const value = input.type === "number" ? Number(input.value) : input.value;
    if (input.dataset.index !== undefined) {  // [east, north]: an empty half is the server's to name
      (body[input.name] = body[input.name] || [])[Number(input.dataset.index)] = value;
    } else if (FENCE.includes(input.name)) body.geofence[input.name] = value;
    else body[input.name] = value;
  }
  command("/api/mission", body);
});

requestAnimationFrame(frame);
loadSession();
