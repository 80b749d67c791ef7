// The planning page: a form for POST /plan, the result's summary, Table 3 and profile plots.
// Plain JS, no libraries, nothing from another origin. The form starts with the request example
// of the service's own OpenAPI document (the report's PUMA 600 case): one definition of it.
"use strict";

const $ = (sel) => document.querySelector(sel);
const el = (tag, attrs = {}, text) => {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (text !== undefined) e.textContent = text;
  return e;
};
const SVG = "http://www.w3.org/2000/svg";
const svg = (tag, attrs = {}) => {
  const e = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  return e;
};

const state = { robots: {}, example: null, units: "deg", viewerPort: null, request: null, plan: null };

// Limits table rows: request path, label, unit (a = the angle unit), angle-valued?
const LIMIT_ROWS = [
  ["velocity", "velocity", "a/s", true],
  ["acceleration", "acceleration", "a/s²", true],
  ["jerk", "jerk", "a/s³", true],
  ["torque", "torque (optional)", "N m", false],
  ["position.lower", "position lower (optional)", "a", true],
  ["position.upper", "position upper (optional)", "a", true],
];
// Boundary-state rows (the same table): request path, label, unit. Empty: at rest.
const STATE_ROWS = [
  ["start_state.velocity", "start velocity (optional)", "a/s"],
  ["start_state.acceleration", "start acceleration (optional)", "a/s²"],
];
const PROFILES = [
  ["position", "a", 0, "#1f77b4"],
  ["velocity", "a/s", 1, "#2ca02c"],
  ["acceleration", "a/s²", 2, "#ff7f0e"],
  ["jerk", "a/s³", 3, "#9467bd"],
  ["torque", "N m", null, "#8c564b"],
];

// With OCQS_API_KEYS set, every call but /health carries "Authorization: Bearer KEY": the key
// the user typed into #api-key, kept for this tab only (sessionStorage).
const KEY_STORE = "ocqs-api-key";
const authHeaders = () => {
  const key = sessionStorage.getItem(KEY_STORE);
  return key ? { Authorization: `Bearer ${key}` } : {};
};

class NeedsKey extends Error {}

async function getJSON(url) {
  const r = await fetch(url, { headers: authHeaders() });
  if (r.status === 401 || r.status === 403) throw new NeedsKey(`${url}: ${r.status}`);
  if (!r.ok) throw new Error(`${url}: ${r.status}`);
  return r.json();
}

// A link to a route behind the key: fetched with the key, opened from memory.
async function openWithKey(ev) {
  if (!sessionStorage.getItem(KEY_STORE)) return; // no key: the plain link
  ev.preventDefault();
  const a = ev.currentTarget;
  const r = await fetch(a.getAttribute("href"), { headers: authHeaders() });
  const blob = await r.blob();
  window.open(URL.createObjectURL(blob), "_blank", "noopener");
}

const fmt = (x, digits = 6) => (Number.isFinite(x) ? String(Number(x.toPrecision(digits))) : "");
const unitText = (u) => u.replace("a", state.units);

// ---- the form ----------------------------------------------------------------------

function robot() { return state.robots[$("#robot").value]; }

function bounds(units) {
  const r = robot();
  return units === "deg" ? [r.lower_deg, r.upper_deg] : [r.lower_rad, r.upper_rad];
}

function numInput(loc, value, placeholder) {
  const i = el("input", { class: "num", "data-loc": loc, inputmode: "decimal" });
  if (value !== undefined && value !== null) i.value = fmt(value);
  if (placeholder !== undefined) i.placeholder = fmt(placeholder, 4);
  return i;
}

function buildViaTable(rows) {
  const names = robot().joint_names;
  const table = $("#via-table");
  table.replaceChildren();
  const head = el("tr");
  head.append(el("th", {}, "#"), ...names.map((n) => el("th", {}, n)), el("th"));
  table.append(head);
  rows.forEach((row) => addViaRow(row));
}

function addViaRow(row) {
  const table = $("#via-table");
  const tr = el("tr", { class: "via-row" });
  tr.append(el("th"));
  row.forEach((v) => { const td = el("td"); td.append(numInput("", v)); tr.append(td); });
  const td = el("td");
  const rm = el("button", { type: "button", class: "remove-row", title: "remove this via-point" }, "×");
  rm.addEventListener("click", () => { tr.remove(); renumberVia(); });
  td.append(rm);
  tr.append(td);
  table.append(tr);
  renumberVia();
}

function renumberVia() {
  document.querySelectorAll("#via-table tr.via-row").forEach((tr, i) => {
    tr.dataset.loc = `via_points.${i}`;
    tr.querySelector("th").textContent = String(i + 1);
    tr.querySelectorAll("input").forEach((inp, j) => { inp.dataset.loc = `via_points.${i}.${j}`; });
  });
}

function buildLimitsTable(limits) {
  const r = robot();
  const table = $("#limits-table");
  table.replaceChildren();
  const head = el("tr");
  head.append(el("th", { class: "name" }), ...r.joint_names.map((n) => el("th", {}, n)), el("th", { class: "name" }, "unit"));
  table.append(head);
  const [lower, upper] = bounds(state.units);
  for (const [path, label, unit] of LIMIT_ROWS) {
    const tr = el("tr", { "data-loc": `limits.${path}` });
    tr.append(el("th", { class: "name" }, label));
    const given = path.startsWith("position.") ? limits.position?.[path.split(".")[1]] : limits[path];
    const placeholder = path === "torque" ? r.effort : path === "position.lower" ? lower : path === "position.upper" ? upper : null;
    r.joint_names.forEach((_, j) => {
      const td = el("td");
      td.append(numInput(`limits.${path}.${j}`, given?.[j], placeholder?.[j]));
      tr.append(td);
    });
    tr.append(el("td", { class: "name unit", "data-unit": unit }, unitText(unit)));
    table.append(tr);
  }
  for (const [path, label, unit] of STATE_ROWS) {
    const tr = el("tr", { "data-loc": path });
    tr.append(el("th", { class: "name" }, label));
    r.joint_names.forEach((_, j) => {
      const td = el("td");
      td.append(numInput(`${path}.${j}`, undefined, 0));
      tr.append(td);
    });
    tr.append(el("td", { class: "name unit", "data-unit": unit }, unitText(unit)));
    table.append(tr);
  }
}

function stateRow(path) {
  return Array.from(document.querySelectorAll(`#limits-table tr[data-loc="${path}"] input`)).map(num);
}

function fillForm(req) {
  $("#robot").value = req.robot ?? "puma600";
  state.units = req.units ?? "rad";
  $("#units").value = state.units;
  $("#mode").value = req.mode ?? "constrained";
  $("#continuity").value = req.continuity ?? "C1";
  $("#search-enabled").checked = req.search?.enabled ?? true;
  $("#theta-div").value = fmt(req.search?.theta_div ?? (state.units === "deg" ? 10 : Math.PI / 18));
  $("#tol").value = fmt(req.search?.tol ?? 0.01);
  $("#dynamics").checked = req.dynamics ?? true;
  $("#refine").checked = req.refine ?? false;
  $("#sample-rate").value = fmt(req.sample_rate ?? 100);
  buildViaTable(req.via_points);
  buildLimitsTable(req.limits);
  showUnits();
}

function showUnits() {
  document.querySelectorAll(".unit-angle").forEach((s) => { s.textContent = state.units; });
  document.querySelectorAll("#limits-table td.unit").forEach((td) => { td.textContent = unitText(td.dataset.unit); });
}

// A default case for a robot other than the report's: via-points inside its bounds.
function defaultRequest(r) {
  const f = state.units === "deg" ? 180 / Math.PI : 1;
  const n = 3;
  // a joint without bounds (continuous) moves within +-pi; a prismatic one is in m whatever the units
  const linear = (j) => (r.joint_kinds ?? [])[j] === "prismatic";
  const k = (j) => (linear(j) ? 1 : f);
  const via = Array.from({ length: n }, (_, i) => r.lower_rad.map((lo0, j) => {
    const lo = lo0 ?? -Math.PI, hi = r.upper_rad[j] ?? Math.PI;
    return (lo + (hi - lo) * (0.35 + 0.3 * i / (n - 1))) * k(j);
  }));
  const N = r.n_joints;
  // the robot's own limits where it gives them (a request may only tighten them)
  const lim = (name, dflt) => Array.from({ length: N }, (_, j) => Math.min(dflt, (r[name] ?? [])[j] ?? Infinity) * k(j));
  return {
    robot: r.name, units: state.units, via_points: via, mode: $("#mode").value,
    limits: { velocity: lim("velocity", 1), acceleration: lim("acceleration", 2), jerk: lim("jerk", 5) },
    search: { enabled: $("#search-enabled").checked, theta_div: 10 * Math.PI / 180 * f, tol: 0.01 },
    dynamics: $("#dynamics").checked, refine: $("#refine").checked, sample_rate: Number($("#sample-rate").value) || 100,
  };
}

function convertUnits(from, to) {
  if (from === to) return;
  const f = to === "rad" ? Math.PI / 180 : 180 / Math.PI;
  const scale = (inp) => {
    const v = Number(inp.value);
    if (inp.value.trim() !== "" && Number.isFinite(v)) inp.value = fmt(v * f);
    if (inp.placeholder !== "" && Number.isFinite(Number(inp.placeholder))) inp.placeholder = fmt(Number(inp.placeholder) * f, 4);
  };
  document.querySelectorAll("#via-table input").forEach(scale);
  for (const [path, , , angle] of LIMIT_ROWS) {
    if (angle) document.querySelectorAll(`#limits-table tr[data-loc="limits.${path}"] input`).forEach(scale);
  }
  for (const [path] of STATE_ROWS) document.querySelectorAll(`#limits-table tr[data-loc="${path}"] input`).forEach(scale);
  scale($("#theta-div"));
}

function num(inp) {
  const text = inp.value.trim();
  const v = Number(text);
  if (text === "") return null;
  return Number.isFinite(v) ? v : text; // a string the service names in its 422
}

function limitRow(path) {
  return Array.from(document.querySelectorAll(`#limits-table tr[data-loc="limits.${path}"] input`)).map(num);
}

function readForm() {
  const via = Array.from(document.querySelectorAll("#via-table tr.via-row")).map(
    (tr) => Array.from(tr.querySelectorAll("input")).map(num));
  const limits = { velocity: limitRow("velocity"), acceleration: limitRow("acceleration"), jerk: limitRow("jerk") };
  const torque = limitRow("torque");
  if (torque.some((v) => v !== null)) limits.torque = torque;
  const lower = limitRow("position.lower"), upper = limitRow("position.upper");
  if (lower.some((v) => v !== null) || upper.some((v) => v !== null)) {
    // One row given alone: the other row's empty cells are the robot's bounds.
    const [lo, hi] = bounds(state.units);
    limits.position = { lower: lower.map((v, j) => v ?? lo[j]), upper: upper.map((v, j) => v ?? hi[j]) };
  }
  const start = { velocity: stateRow("start_state.velocity"), acceleration: stateRow("start_state.acceleration") };
  const moving = Object.values(start).some((row) => row.some((v) => v !== null && v !== 0));
  return {
    robot: $("#robot").value, units: $("#units").value, via_points: via, intervals: null, limits,
    ...(moving ? { start_state: { velocity: start.velocity.map((v) => v ?? 0), acceleration: start.acceleration.map((v) => v ?? 0) } } : {}),
    mode: $("#mode").value, continuity: $("#continuity").value,
    search: { enabled: $("#search-enabled").checked, theta_div: num($("#theta-div")), tol: num($("#tol")) },
    dynamics: $("#dynamics").checked, refine: $("#refine").checked, sample_rate: num($("#sample-rate")),
  };
}

// ---- errors ------------------------------------------------------------------------

function clearErrors() {
  document.querySelectorAll(".field-error").forEach((e) => e.remove());
  document.querySelectorAll(".invalid").forEach((e) => { e.classList.remove("invalid"); e.removeAttribute("aria-invalid"); });
}

function errorDiv(key, text) {
  const d = el("div", { class: "field-error", "data-for": key }, text);
  return d;
}

// Put each message next to the field its loc names, or on the nearest enclosing part of the form.
function showErrors(detail) {
  if (!Array.isArray(detail)) {
    $("#form-errors").append(errorDiv("", String(detail)));
    return;
  }
  for (const e of detail) {
    let loc = (e.loc ?? []).map(String);
    if (loc[0] === "body") loc = loc.slice(1);
    const m = /via_points\[(\d+)\]\[(\d+)\]/.exec(e.msg ?? "");
    if (loc.length === 1 && loc[0] === "via_points" && m) loc = ["via_points", m[1], m[2]];
    attachError(loc, e.msg ?? "invalid");
  }
}

function attachError(loc, msg) {
  const key = loc.join(".");
  for (let n = loc.length; n >= 1; n--) {
    const k = loc.slice(0, n).join(".");
    const target = document.querySelector(`[data-loc="${CSS.escape(k)}"]`);
    if (!target) continue;
    target.classList.add("invalid");
    target.setAttribute("aria-invalid", "true");
    if (target.tagName === "INPUT" || target.tagName === "SELECT") {
      target.insertAdjacentElement("afterend", errorDiv(key, msg));
    } else {
      const box = document.querySelector(`[data-errors-for="${CSS.escape(loc[0])}"]`) ?? $("#form-errors");
      box.append(errorDiv(key, `${key}: ${msg}`));
    }
    return;
  }
  const box = document.querySelector(`[data-errors-for="${CSS.escape(loc[0] ?? "")}"]`) ?? $("#form-errors");
  box.append(errorDiv(key, key ? `${key}: ${msg}` : msg));
}

// ---- planning ----------------------------------------------------------------------

async function submitPlan(ev) {
  ev.preventDefault();
  clearErrors();
  const req = readForm();
  const button = $("#plan-button");
  button.disabled = true;
  $("#status").textContent = "planning…";
  try {
    const resp = await fetch("/plan", { method: "POST", headers: { "Content-Type": "application/json", ...authHeaders() },
      body: JSON.stringify(req) });
    const body = await resp.json().catch(() => null);
    if (resp.ok) {
      showResult(req, body);
      $("#status").textContent = `planned: ${body.total_time.toFixed(3)} s`;
    } else if (resp.status === 422) {
      showErrors(body?.detail ?? "invalid request");
      $("#status").textContent = "the request was refused: see the messages at the fields";
    } else {
      showErrors(`${resp.status}: ${body?.detail ?? resp.statusText}`);
      $("#status").textContent = `error ${resp.status}`;
    }
  } catch (err) {
    showErrors(`the service did not answer: ${err}`);
    $("#status").textContent = "no answer";
  } finally {
    button.disabled = false;
  }
}

function showResult(req, plan) {
  state.request = req;
  state.plan = plan;
  const rep = plan.report;
  $("#total-time").textContent = `${plan.total_time.toFixed(3)} s`;
  $("#lower-bound").textContent = `${rep.lower_bound.toFixed(3)} s`;
  $("#gap").textContent = rep.gap.toFixed(3);
  const checks = $("#checks");
  const worst = Object.entries(rep.checks.max_ratio).filter(([, v]) => v && v.length)
    .map(([k, v]) => `${k} ${Math.max(...v).toFixed(3)}`).join(", ");
  checks.textContent = `${rep.checks.ok ? "ok" : "FAILED"} (max |x|/limit: ${worst})`;
  checks.className = rep.checks.ok ? "ok" : "failed";
  $("#compute-ms").textContent = `${rep.compute_ms.toFixed(0)} ms`;
  // a plan that starts moving says so, with the joints and their velocities
  const startLine = $("#start-state");
  const v0 = req.start_state?.velocity ?? [];
  const a0 = req.start_state?.acceleration ?? [];
  const moving = plan.joint_names.map((n, j) => [n, v0[j] ?? 0, a0[j] ?? 0]).filter(([, v, a]) => v !== 0 || a !== 0);
  startLine.hidden = moving.length === 0;
  startLine.textContent = moving.length === 0 ? "" : "▶ starts moving: " + moving.map(([n, v, a]) =>
    `${n} v = ${fmt(v, 4)}${a !== 0 ? `, a = ${fmt(a, 4)}` : ""}`).join("; ");
  const refine = $("#refine-summary");
  refine.hidden = !rep.refine;
  refine.textContent = rep.refine ? refineText(rep.refine) : "";

  const id = plan.id;
  const viewerLink = $("#viewer-link");
  viewerLink.hidden = !(state.viewerPort && id);
  $("#viewer-off").hidden = Boolean(state.viewerPort);
  if (id) {
    viewerLink.href = `/plans/${id}/view`;
    $("#animation-link").href = `/plans/${id}/animation.html`;
    $("#json-link").href = `/plans/${id}`;
  }

  const t3 = $("#table3");
  t3.replaceChildren();
  const cols = ["assumed_time", "initial_time", "search_phases", "searched_paths", "minimized_time", "compensated_time",
    "vanished_intervals", "stop_pairs"];
  const head = el("tr");
  head.append(el("th", { class: "name" }, "joint"), ...cols.map((c) => el("th", {}, c.replace("_", " "))));
  t3.append(head);
  rep.per_joint.forEach((row, j) => {
    const tr = el("tr");
    tr.append(el("td", { class: "name" }, plan.joint_names[j]));
    cols.forEach((c) => tr.append(el("td", {}, Number.isInteger(row[c]) ? String(row[c]) : row[c].toFixed(3))));
    t3.append(tr);
  });

  const sel = $("#plot-joint");
  const keep = sel.value;
  sel.replaceChildren(...plan.joint_names.map((n, j) => el("option", { value: String(j) }, n)));
  if (keep && Number(keep) < plan.joint_names.length) sel.value = keep;
  $("#result").hidden = false;
  drawPlots();
}

// What the refinement did (report.refine, present with "refine": true).
function refineText(r) {
  if (r.kept !== "refined") return `refinement kept the OCQS plan: ${r.reason}`;
  return `refined: ${r.ocqs_time.toFixed(3)} s → ${r.refined_time.toFixed(3)} s (${r.gain.toFixed(3)} s saved, `
    + `${r.compute_ms.toFixed(0)} ms, ${r.iterations} iterations)`;
}

// ---- plots -------------------------------------------------------------------------

function evalPieces(pieces, ts, d) {
  const out = new Float64Array(ts.length);
  let p = 0;
  for (let i = 0; i < ts.length; i++) {
    const t = ts[i];
    while (p < pieces.length - 1 && t > pieces[p].t1) p++;
    const c = pieces[p].coeffs, dt = t - pieces[p].t0;
    let v = 0;
    for (let k = c.length - 1; k >= d; k--) {
      let f = 1;
      for (let m = 0; m < d; m++) f *= k - m;
      v = v * dt + c[k] * f;
    }
    out[i] = v;
  }
  return out;
}

function niceTicks(lo, hi, count) {
  const span = hi - lo;
  if (!(span > 0)) return [lo];
  const raw = span / count, mag = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 2.5, 5, 10].map((s) => s * mag).find((s) => s >= raw);
  const ticks = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + 1e-9 * span; v += step) ticks.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  return ticks;
}

function plot(name, unit, ts, ys, band, viaTimes, color) {
  const W = 420, H = 180, L = 48, R = 8, T = 8, B = 22;
  const T1 = ts[ts.length - 1] || 1;
  let lo = Math.min(...ys), hi = Math.max(...ys);
  if (band) { lo = Math.min(lo, band[0]); hi = Math.max(hi, band[1]); }
  if (!(hi > lo)) { lo -= 1; hi += 1; }
  const pad = 0.05 * (hi - lo);
  lo -= pad; hi += pad;
  const X = (t) => L + (W - L - R) * t / T1;
  const Y = (v) => T + (H - T - B) * (hi - v) / (hi - lo);
  const s = svg("svg", { viewBox: `0 0 ${W} ${H}`, class: "plot", role: "img", "aria-label": `${name} against time` });
  for (const v of niceTicks(lo, hi, 4)) {
    s.append(svg("line", { class: "gridline", x1: L, x2: W - R, y1: Y(v), y2: Y(v) }));
    const tx = svg("text", { class: "tick", x: L - 4, y: Y(v) + 3, "text-anchor": "end" });
    tx.textContent = fmt(v, 4);
    s.append(tx);
  }
  for (const t of niceTicks(0, T1, 6)) {
    const tx = svg("text", { class: "tick", x: X(t), y: H - 6, "text-anchor": "middle" });
    tx.textContent = fmt(t, 4);
    s.append(tx);
  }
  for (const t of viaTimes) s.append(svg("line", { class: "via", x1: X(t), x2: X(t), y1: T, y2: H - B }));
  s.append(svg("line", { class: "axis", x1: L, x2: L, y1: T, y2: H - B }));
  s.append(svg("line", { class: "axis", x1: L, x2: W - R, y1: H - B, y2: H - B }));
  if (band) {
    for (const v of band) {
      if (Number.isFinite(v)) s.append(svg("line", { class: "limit", x1: L, x2: W - R, y1: Y(v), y2: Y(v) }));
    }
  }
  const pts = Array.from(ts, (t, i) => `${X(t).toFixed(1)},${Y(ys[i]).toFixed(1)}`).join(" ");
  s.append(svg("polyline", { class: "value", points: pts, stroke: color }));
  const fig = el("figure", { "data-profile": name });
  fig.append(el("figcaption", {}, `${name} (${unit})`), s);
  return fig;
}

function drawPlots() {
  const plan = state.plan, req = state.request;
  if (!plan) return;
  const j = Number($("#plot-joint").value || 0);
  const n = 400, T1 = plan.total_time;
  const ts = Float64Array.from({ length: n }, (_, i) => T1 * i / (n - 1));
  const units = plan.units;
  const r = state.robots[req.robot];
  const lim = req.limits;
  const lower = lim.position?.lower?.[j] ?? (units === "deg" ? r.lower_deg[j] : r.lower_rad[j]);
  const upper = lim.position?.upper?.[j] ?? (units === "deg" ? r.upper_deg[j] : r.upper_rad[j]);
  const box = $("#plots");
  box.replaceChildren();
  for (const [name, u, d, color] of PROFILES) {
    let ys, band;
    if (d === null) {
      const smp = plan.samples;
      if (!smp || !smp.torque) continue;
      ys = Float64Array.from(ts, (t) => interp(t, smp.t, smp.torque, j));
      const tl = lim.torque?.[j] ?? r.effort[j];
      band = [-tl, tl];
    } else {
      ys = evalPieces(plan.pieces[j], ts, d);
      band = name === "position" ? [lower, upper] : [-lim[name][j], lim[name][j]];
    }
    box.append(plot(name, u.replace("a", units), ts, ys, band, plan.via_times[j], color));
  }
}

function interp(t, xs, rows, j) {
  let lo = 0, hi = xs.length - 1;
  if (t <= xs[0]) return rows[0][j];
  if (t >= xs[hi]) return rows[hi][j];
  while (hi - lo > 1) { const mid = (lo + hi) >> 1; if (xs[mid] <= t) lo = mid; else hi = mid; }
  const w = (t - xs[lo]) / (xs[hi] - xs[lo]);
  return rows[lo][j] * (1 - w) + rows[hi][j] * w;
}

// ---- start -------------------------------------------------------------------------

async function init() {
  const [robots, openapi, health] = await Promise.all([getJSON("/robots"), getJSON("/openapi.json"), getJSON("/health")]);
  if (started) return; // a key typed again after the page started: its calls carry it now
  started = true;
  for (const r of robots) state.robots[r.name] = r;
  $("#robot").replaceChildren(...robots.map((r) => el("option", { value: r.name }, r.name)));
  state.example = openapi.paths["/plan"].post.requestBody.content["application/json"].examples.puma600_report.value;
  fillForm(state.example);
  state.viewerPort = health.viewer_port;
  $("#health").textContent = `ocqs ${health.version} · ` + (health.viewer_port
    ? `3D viewer on port ${health.viewer_port}` : "3D viewer off") + ` · ${health.plans_stored} plans kept`;

  $("#plan-form").addEventListener("submit", submitPlan);
  $("#add-row").addEventListener("click", () => {
    const rows = document.querySelectorAll("#via-table tr.via-row");
    const last = rows.length ? Array.from(rows[rows.length - 1].querySelectorAll("input")).map(num) : bounds(state.units)[0];
    addViaRow(last);
  });
  $("#units").addEventListener("change", () => {
    convertUnits(state.units, $("#units").value);
    state.units = $("#units").value;
    showUnits();
  });
  $("#robot").addEventListener("change", () => {
    clearErrors();
    const r = robot();
    if (r.name === state.example.robot && state.units === state.example.units) fillForm(state.example);
    else fillForm(defaultRequest(r));
  });
  $("#plot-joint").addEventListener("change", drawPlots);
  document.body.dataset.ready = "true";
}

function askForKey(wrong) {
  const label = $("#key-label");
  label.hidden = false;
  $("#health").textContent = wrong ? "this API key is not accepted: type another"
    : "this service needs an API key (OCQS_API_KEYS): type yours";
}

$("#api-key").addEventListener("change", () => {
  const key = $("#api-key").value.trim();
  if (key) sessionStorage.setItem(KEY_STORE, key);
  else sessionStorage.removeItem(KEY_STORE);
  start();
});
for (const id of ["#animation-link", "#json-link"]) $(id).addEventListener("click", openWithKey);

let started = false;
function start() {
  init().catch((err) => {
    if (err instanceof NeedsKey) askForKey(Boolean(sessionStorage.getItem(KEY_STORE)));
    else $("#health").textContent = `the service did not answer: ${err}`;
  });
}
start();
