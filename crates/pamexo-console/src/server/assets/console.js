// The therapist's console. Everything here only asks the server and shows what it says: the
// control loop runs in the server, at its period, whatever this page does. The operator's page
// sends a heartbeat from its link thread (link-worker.js), while this thread is alive; a missing
// one, or a closed page, trips the session in the server. A trip is a latched, high-priority
// alarm (a banner, a flashing light and a sound) until someone acknowledges it.
"use strict";

const $ = (id) => document.getElementById(id);
const state = { patients: [], patient: null, status: null, ws: null, role: "watcher", conn: null, session: null, profile: null, plan: null };
const ALIVE_MS = 100; // how often this thread tells the link thread it is alive
const DRAW_MS = 100; // the charts are redrawn at most this often: drawing must not starve the rest
const WINDOW_POINTS = 1000; // 20 s of frames at 50 per second
const VALVE_NAMES = { "1": "charge", "0": "block", "-1": "exhaust" };
const COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd"];

// A form's check: the server answers 200 with {invalid: {...}} (no failed request in the
// page's console) and the error is thrown here as for any failed call.
async function submitForm(method, path, body) {
  const r = await api(method, path + (path.includes("?") ? "&" : "?") + "form=1", body);
  if (r && r.invalid) { const e = new Error(r.invalid.error); e.data = r.invalid; throw e; }
  return r;
}

async function api(method, path, body) {
  const headers = { "X-Pamexo-Operator": encodeURIComponent(operatorName()) };
  if (body !== undefined) headers["Content-Type"] = "application/json";
  const r = await fetch(path, {
    method,
    headers,
    body: body === undefined ? undefined : JSON.stringify(body),
    credentials: "same-origin",
  });
  const text = await r.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch (_) { data = { error: text }; }
  if (!r.ok) { const e = new Error((data && data.error) || `${r.status}`); e.data = data; e.status = r.status; throw e; }
  return data;
}

function text(el, s) { el.textContent = s; return el; }
function make(tag, attrs, parent) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (k === "text") e.textContent = v; else e.setAttribute(k, v);
  }
  if (parent) parent.appendChild(e);
  return e;
}
function fmt(x, d = 2) { return x === null || x === undefined || !Number.isFinite(+x) ? "-" : (+x).toFixed(d); }
function when(t) { return t ? new Date(t * 1000).toLocaleString() : "-"; }

// ---------------------------------------------------------------- pages
function route() {
  const page = (location.hash.replace("#", "") || "patients").split("&")[0];
  for (const s of document.querySelectorAll(".page")) s.classList.toggle("active", s.id === `page-${page}`);
  for (const a of document.querySelectorAll("nav a")) a.classList.toggle("active", a.dataset.page === page);
  if (page === "review") loadReview();
  if (page === "progress") loadProgress();
  if (page === "audit") loadAudit();
  if (page === "session") { loadProtocols(); claim(); }
}
window.addEventListener("hashchange", route);

// ---------------------------------------------------------------- patients
const PASSIVE = {
  name: "", description: "", torque_limit_n_m: "4", max_pressure_bar_abs: "6", max_speed_deg_per_s: "60", safe_state: "exhaust",
  "fe.wrist_stiffness_n_m_per_rad": "3", "fe.wrist_damping_n_m_s_per_rad": "0.06",
  "ru.wrist_stiffness_n_m_per_rad": "3", "ru.wrist_damping_n_m_s_per_rad": "0.06",
  "range_deg.flexion": "60", "range_deg.extension": "52", "range_deg.radial": "15", "range_deg.ulnar": "22",
};
// the passive wrist's fields: blank unless the profile has one
const PASSIVE_WRIST = Object.fromEntries(
  [...document.querySelectorAll('#patient-passive input')].map((el) => [el.name, ""]));
let editing = null;

// a number as a person writes it: 59.99999999999999 (a degree converted to radians and back)
// is 60, and no more than 10 significant digits are shown
function shown(v) { return typeof v === "number" && Number.isFinite(v) ? String(+v.toPrecision(10)) : v; }
function fillForm(form, values) {
  for (const el of form.elements) if (el.name && values[el.name] !== undefined) el.value = shown(values[el.name]);
}
function formValues(form) {
  const v = {};
  for (const el of form.elements) if (el.name) v[el.name] = el.value;
  return v;
}
function clearErrors(form, line) {
  for (const el of form.querySelectorAll(".invalid")) { el.classList.remove("invalid"); el.removeAttribute("aria-invalid"); }
  for (const el of form.querySelectorAll(".field-error")) el.remove();
  text(line, "");
}
function showError(form, line, e) {
  const d = e.data || {};
  text(line, d.error || e.message);
  const input = d.field ? form.elements.namedItem(d.field) : null;
  if (input) {
    input.classList.add("invalid");
    input.setAttribute("aria-invalid", "true");
    const msg = make("span", { class: "field-error", role: "alert", text: `${d.value !== undefined ? d.value + ": " : ""}${d.allowed || d.error}` });
    input.insertAdjacentElement("afterend", msg);
    input.focus();
  }
}

async function loadPatients(select) {
  state.patients = await api("GET", "/api/patients");
  const tb = $("patients-table").querySelector("tbody");
  tb.textContent = "";
  const sel = $("patient-select");
  const keep = select ?? state.patient;
  sel.textContent = "";
  if (!state.patients.length) make("option", { value: "", text: "(no patient yet)" }, sel);
  for (const p of state.patients) {
    const pr = p.profile || {};
    const tr = make("tr", {}, tb);
    make("td", { text: p.name }, tr);
    make("td", { text: pr.description || "" }, tr);
    make("td", { text: fmt(pr.torque_limit_n_m) }, tr);
    make("td", { text: `${fmt(pr["range_deg.flexion"], 0)} / ${fmt(pr["range_deg.extension"], 0)}` }, tr);
    const cell = make("td", {}, tr);
    const b = make("button", { type: "button", text: "edit" }, cell);
    b.addEventListener("click", () => editPatient(p));
    // archiving asks once more on the page: the second click archives
    const arc = make("button", { type: "button", text: "archive", class: "archive" }, cell);
    arc.addEventListener("click", async () => {
      if (arc.dataset.armed !== "1") { arc.dataset.armed = "1"; text(arc, `archive ${p.name}? click again`); return; }
      await api("POST", `/api/patients/${p.id}/archive`);
      if (state.patient === p.id) state.patient = null;
      await loadPatients();
      editPatient(null);
    });
    make("option", { value: p.id, text: p.name }, sel);
  }
  if (keep && state.patients.some((p) => p.id === keep)) sel.value = keep;
  state.patient = sel.value ? +sel.value : null;
}

function editPatient(p) {
  editing = p ? p.id : null;
  const form = $("patient-form");
  clearErrors(form, $("patient-error"));
  fillForm(form, p ? { ...PASSIVE, ...PASSIVE_WRIST, ...p.profile, name: p.name } : { ...PASSIVE, ...PASSIVE_WRIST });
  $("patient-passive").open = !!(p && p.profile && p.profile["passive.flexion.slope_n_m_per_rad"] !== undefined);
  text($("patient-form-title"), p ? `Edit ${p.name}` : "New patient");
  text($("patient-save"), p ? "Save changes" : "Create patient");
}

$("patient-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const form = ev.target, line = $("patient-error");
  clearErrors(form, line);
  line.className = "error";
  try {
    const r = editing ? await submitForm("PUT", `/api/patients/${editing}`, formValues(ev.target)) : await submitForm("POST", "/api/patients", formValues(ev.target));
    await loadPatients(r.id);
    editPatient(state.patients.find((p) => p.id === r.id));
    text(line, "saved");
    line.className = "ok";
  } catch (e) { showError(form, line, e); }
});
$("patient-new").addEventListener("click", () => editPatient(null));
$("patient-select").addEventListener("change", (e) => { state.patient = e.target.value ? +e.target.value : null; route(); });

// ---------------------------------------------------------------- plan
function planTable(plans, parent) {
  const t = make("table", { class: "list plans" }, parent);
  const h = make("tr", {}, make("thead", {}, t));
  for (const c of ["rank", "settings", "peak angle (deg)", "peak torque (N·m)", "peak pressure (bar abs)", "peak speed (deg/s)", "time to target (s)"]) make("th", { text: c }, h);
  const tb = make("tbody", {}, t);
  plans.forEach((p, i) => {
    const r = make("tr", {}, tb);
    make("td", { text: String(i + 1) }, r);
    make("td", { text: p.settings }, r);
    for (const [v, d] of [[p.peak_angle_deg, 2], [p.peak_torque_n_m, 3], [p.peak_pressure_bar_abs, 2], [p.peak_speed_deg_per_s, 1], [p.time_to_target_s, 3]]) make("td", { class: "num", text: fmt(v, d) }, r);
  });
}

$("plan-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const form = ev.target, line = $("plan-error"), out = $("plan-result");
  clearErrors(form, line);
  out.textContent = "";
  $("protocol-form").hidden = true;
  $("plan-frame").hidden = true;
  if (!state.patient) { text(line, "choose or create a patient first"); return; }
  text($("plan-busy"), "planning (every candidate is simulated) ...");
  try {
    const r = await submitForm("POST", `/api/patients/${state.patient}/plans`, formValues(ev.target));
    state.plan = r;
    if (r.feasible) {
      make("p", { text: `${r.plans.length} plan(s), best first. Each was simulated on this patient's plant and stays inside the patient's limits.` }, out);
      const v = formValues(ev.target);
      make("p", { class: "note", id: "plan-signs", text: `Angles are signed as in every trace: flexion and radial deviation negative, extension and ulnar deviation positive. So ${v.angle_deg} deg of ${v.direction} is a peak angle near ${["flexion", "radial"].includes(v.direction) ? "−" : "+"}${v.angle_deg} deg; a plan reaches the target within the tolerance asked (${v.tolerance_deg || "the default"} deg), not exactly.` }, out);
      planTable(r.plans, out);
      const sel = $("protocol-plan");
      sel.textContent = "";
      r.plans.forEach((p, i) => make("option", { value: String(i + 1), text: i === 0 ? `1: ${p.settings} (the request, planned again at start against the limits as they are then)` : `${i + 1}: ${p.settings} (these settings, checked at start by the dry run)` }, sel));
      $("protocol-form").hidden = false;
      text($("protocol-done"), "");
    } else {
      const box = make("div", { class: "reach", id: "plan-infeasible" }, out);
      make("p", { text: `Infeasible: ${r.reason}` }, box);
      if (r.closest) make("p", { text: `Reachable: the closest plan reaches ${fmt(Math.abs(r.closest.peak_angle_deg))} deg of ${r.closest.direction} (${r.closest.settings}); ${formValues(ev.target).angle_deg} deg was asked.` }, box);
    }
    const f = $("plan-frame");
    f.src = `/api/plans/${r.id}/page`;
    f.hidden = false;
  } catch (e) { showError(form, line, e); }
  text($("plan-busy"), "");
});

$("protocol-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const form = ev.target, line = $("protocol-error");
  clearErrors(form, line);
  try {
    const r = await submitForm("POST", `/api/plans/${state.plan.id}/protocols`, formValues(ev.target));
    text($("protocol-done"), `protocol ${r.id} made: start it on the Session page`);
    state.lastProtocol = r.id;
  } catch (e) { showError(form, line, e); }
});

// ---------------------------------------------------------------- live socket
function connect() {
  const link = new Worker("/assets/link-worker.js");
  state.link = link;
  link.onmessage = (e) => {
    const m = e.data;
    if (m.ev === "message") onMessage(JSON.parse(m.data));
    else if (m.ev === "open") onOpen();
    else if (m.ev === "close") onClose();
    else if (m.ev === "stats") state.beatGaps = m.gaps;
  };
  link.postMessage({ op: "connect", url: `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws` });
  setInterval(() => link.postMessage({ op: "alive", aliveMs: state.aliveMs }), ALIVE_MS);
}
function onOpen() {
  state.linkOpen = true;
  text($("link"), "connected");
  $("link").className = "badge good";
  state.linkLost = false;
  notice("link", null);
  showState();
  if (location.hash.startsWith("#session")) claim();
}
function onClose() {
  state.linkOpen = false;
  text($("link"), "disconnected: reconnecting");
  $("link").className = "badge bad";
  // what the server does now is not known here: the page says so, not "running" or "armed"
  state.linkLost = true;
  notice("link", "the link to the server is lost: reconnecting (the session's state is unknown)");
  if (state.session && document.body.dataset.ended !== String(state.session)) {
    text($("st-supervisor"), "unknown: no connection to the server");
    $("st-supervisor").className = "tripped";
    text($("st-valves"), "unknown: no connection to the server");
  }
  showState();
  state.role = "watcher";
}
function operatorName() { return ($("operator-name") && $("operator-name").value.trim()) || ""; }
function sendWs(msg) { if (state.link && state.linkOpen) state.link.postMessage({ op: "send", msg: { ...msg, by: operatorName() } }); }
function claim() { sendWs({ type: "claim" }); }

function onMessage(m) {
  switch (m.type) {
    case "hello": state.conn = m.connection; text($("plant"), `plant: ${m.plant}`); onHello(m); break;
    case "acknowledged": onAcknowledged(m); break;
    case "watchers": onWatchers(m); break;
    case "role": state.role = m.role; showRole(m); break;
    case "role_changed": sendWs({ type: "role" }); break;
    case "started": startLive(m); break;
    case "frame": onFrame(m); break;
    case "event": onEvent(m.event); break;
    case "ended": onEnded(m); break;
    case "stopping": document.body.dataset.stopDeliveredMs = String(m.server_time * 1000 - (state.stopAt ? state.stopAt.wall : NaN)); break;
    case "error": onError(m.message); break;
  }
}
function showRole(m) {
  const r = $("role");
  text(r, m.role === "operator" ? "operator: this page commands" : (m.held ? "watching: another page commands" : "watching"));
  r.className = m.role === "operator" ? "badge good" : "badge";
  $("start").disabled = m.role !== "operator";
  $("claim").hidden = m.role === "operator";
}

// ---------------------------------------------------------------- session
// A refusal because the patient's limits changed since the protocol was made offers to plan
// its request again, against the limits as they are now, in one click
function onError(message) {
  text($("session-error"), message);
  // a refused or cancelled start: the page no longer says "starting"
  if ($("st-session").textContent.startsWith("starting")) { text($("st-session"), "none: the start did not go ahead"); showState(); }
  $("replan").hidden = !/limits changed since this protocol was made/.test(message);
}
$("replan").addEventListener("click", async () => {
  const id = +$("protocol-select").value;
  const list = await api("GET", `/api/patients/${state.patient}/protocols`);
  const p = list.find((x) => x.id === id);
  $("replan").hidden = true;
  text($("session-error"), "");
  if (!p || !p.request) { text($("session-error"), "this protocol has no request to plan again: make a new plan on the Plan page"); return; }
  location.hash = "#plan";
  const form = $("plan-form");
  fillForm(form, Object.fromEntries(Object.entries(p.request).map(([k, v]) => [k, typeof v === "number" ? v : String(v)])));
  form.requestSubmit();
});

async function loadProtocols() {
  const sel = $("protocol-select");
  sel.textContent = "";
  if (!state.patient) { make("option", { value: "", text: "(choose a patient)" }, sel); return; }
  const list = await api("GET", `/api/patients/${state.patient}/protocols`);
  if (!list.length) make("option", { value: "", text: "(no protocol: plan one first)" }, sel);
  for (const p of list) {
    const ex = /name = "([^"]*)"/.exec(p.protocol);
    make("option", { value: p.id, text: `#${p.id} ${ex ? ex[1] : ""} (${when(p.created)})` }, sel);
  }
  if (state.lastProtocol && list.some((p) => p.id === state.lastProtocol)) sel.value = state.lastProtocol;
}
// Start asks first, naming the patient and the protocol; the question is part of the page
// (a browser's own dialog would stop this thread, and with it the heartbeat)
$("start").addEventListener("click", () => {
  text($("session-error"), "");
  const id = +$("protocol-select").value;
  if (!id) { text($("session-error"), "choose a protocol"); return; }
  const patient = state.patients.find((p) => p.id === state.patient);
  const protocol = $("protocol-select").selectedOptions[0].textContent;
  text($("start-question"), `Start protocol ${protocol} for ${patient ? patient.name : "this patient"}? The wrist will move.`);
  $("start-confirm").hidden = false;
  $("start").blur();
  $("start-yes").focus();
});
$("start-no").addEventListener("click", () => { $("start-confirm").hidden = true; $("start-no").blur(); });
$("start-yes").addEventListener("click", () => {
  $("start-confirm").hidden = true;
  const id = +$("protocol-select").value;
  text($("st-session"), "starting: checking the protocol (its preflight simulates it) ...");
  showState();
  // the button must not keep the focus: Space is the emergency stop
  $("start-yes").blur();
  sendWs({ type: "start", protocol: id });
});
$("claim").addEventListener("click", claim);
$("protocol-archive").addEventListener("click", async () => {
  const b = $("protocol-archive"), id = +$("protocol-select").value;
  b.blur();
  if (!id) return;
  if (b.dataset.armed !== String(id)) { b.dataset.armed = String(id); text(b, `Archive protocol #${id}? Click again`); return; }
  await api("POST", `/api/protocols/${id}/archive`);
  b.dataset.armed = "";
  text(b, "Archive this protocol");
  await loadProtocols();
});

function emergencyStop() {
  // when the stop was pressed, by the page's clock and the wall clock (for the console's bench)
  state.stopAt = { page: performance.now(), wall: Date.now() };
  for (const id of ["estop", "estop-all"]) {
    $(id).classList.add("pressed");
    setTimeout(() => $(id).classList.remove("pressed"), 300);
  }
  sendWs({ type: "stop" });
}
$("estop").addEventListener("click", emergencyStop);
$("estop-all").addEventListener("click", emergencyStop);
// Esc and Space stop the session from every page. Space does so on a focused button or link
// too (a button keeps the focus after a click, and Space would press it again); only a field
// that takes text or a choice keeps its Space
document.addEventListener("keydown", (e) => {
  const typing = ["INPUT", "SELECT", "TEXTAREA"].includes(document.activeElement.tagName);
  if (e.key === "Escape" || (e.key === " " && !typing)) {
    e.preventDefault();
    emergencyStop();
  }
});

// After a (re)connection the server says which session runs. One that the page showed as
// running and that no longer runs ended while the page could not hear it (the server may have
// died): the page does not go on showing it as running or armed.
function onHello(m) {
  // the link thread's heartbeat stops when this thread has been silent for this long: short
  // enough that the server's bound trips a frozen page, long enough for a slow frame
  state.aliveMs = Math.max(200, (m.heartbeat_ms || 500) - 150);
  if (m.alarm) raiseAlarm(m.alarm);
  const shown = state.session;
  if (shown && m.running !== shown && document.body.dataset.ended !== String(shown)) {
    text($("st-session"), `#${shown}: not running on the server any more (its status is in Review)`);
    text($("st-supervisor"), "-");
    $("st-supervisor").className = "";
    text($("st-valves"), "-");
    document.body.dataset.ended = String(shown);
    showState();
  }
}

// The header's copy of the session's state, shown on every page: the session and the
// supervisor as the session page has them
function showState() {
  if (state.stopAt && $("st-supervisor").className === "tripped" && !state.stopShown) {
    state.stopShown = true;
    document.body.dataset.stopShownMs = String(performance.now() - state.stopAt.page);
  }
  const session = $("st-session").textContent;
  const sup = $("st-supervisor");
  const h = $("hdr-state");
  if (state.linkLost) {
    text(h, "state unknown: no connection to the server");
    h.className = "badge tripped";
    return;
  }
  const tripped = sup.className === "tripped";
  // a tripped session is shown as tripped, not as running beside it
  const shown = tripped ? `${session.split(" ")[0]} ${sup.textContent}` : `${session}${sup.textContent !== "-" ? ` | ${sup.textContent}` : ""}`;
  text(h, session === "none" ? "no session" : shown);
  h.className = tripped ? "badge tripped" : (/ running \(/.test(session) ? "badge running" : "badge");
}

const live = { charts: [], data: null, dirty: false, frames: 0, fpsAt: performance.now(), wrist: null, period: 1 };

// A live chart with its legend above the plot (clear of the data): solid lines are measured,
// dashed ones are the patient's limits.
function chart(title, series, ylabel, parent, yRange) {
  const box = make("div", { class: "chart" }, parent);
  make("h4", { text: title }, box);
  legendFor(box, series);
  const opts = {
    width: chartWidth(parent), height: 160,
    scales: { x: { time: false }, ...(yRange ? { y: { range: yRange } } : {}) },
    series: [{ label: "time (s)" }, ...series],
    axes: [{ label: "time (s)", size: 40 }, { label: ylabel, size: 60 }],
    legend: { show: false },
    cursor: { show: false },
  };
  return new uPlot(opts, [[], ...series.map(() => [])], box);
}
function legendFor(box, series) {
  const legend = make("div", { class: "legend" }, box);
  for (const s of series) {
    if (s.legend === false) continue;
    const item = make("span", { class: "item" }, legend);
    make("span", { class: s.dash ? "swatch dashed" : "swatch" }, item).style.borderTopColor = s.stroke;
    item.append(s.label);
  }
}
function chartWidth(parent) { return Math.max(300, parent.clientWidth - 4); }
window.addEventListener("resize", () => { for (const c of live.charts) c.setSize({ width: chartWidth($("charts")), height: 160 }); });

function startLive(m) {
  state.session = m.session;
  state.stopAt = null;
  state.stopShown = false;
  delete document.body.dataset.trip;
  delete document.body.dataset.stopShownMs;
  delete document.body.dataset.stopDeliveredMs;
  state.profile = m.profile;
  live.period = m.period_ms;
  const p = m.profile;
  text($("st-session"), `#${m.session} running (${fmt(m.duration_s, 1)} s planned)`);
  text($("st-supervisor"), "armed: watching every period");
  $("st-supervisor").className = "armed";
  showState();
  $("events").textContent = "";
  live.limits = { range: [[-p["range_deg.flexion"], p["range_deg.extension"]], [-p["range_deg.radial"], p["range_deg.ulnar"]]], torque: p.torque_limit_n_m, pressure: p.max_pressure_bar_abs };
  const wv = $("wrist-views");
  wv.textContent = "";
  const names = state.status.muscles;
  live.wrist = makeWrist(wv, [
    { name: "fe", range: live.limits.range[0], muscles: [{ name: names[0], side: 1 }, { name: names[1], side: -1 }] },
    { name: "ru", range: live.limits.range[1], muscles: [{ name: names[2], side: 1 }, { name: names[3], side: -1 }] },
  ], p.max_pressure_bar_abs);
  const host = $("charts");
  host.textContent = "";
  const dash = [6, 4];
  live.charts = [
    chart("joint angles (the span of the movement; a permitted limit inside it dashed)", [
      { label: "θ fe (deg)", stroke: COLOURS[0], width: 2 },
      { label: "θ ru (deg)", stroke: COLOURS[1], width: 2 },
      { label: "fe permitted range", stroke: COLOURS[0], dash },
      { label: "", stroke: COLOURS[0], dash, legend: false },
      { label: "ru permitted range", stroke: COLOURS[1], dash },
      { label: "", stroke: COLOURS[1], dash, legend: false },
    ], "deg", host, angleRange),
    chart("muscle torque, with the patient's limit", [
      { label: "τ fe (N·m)", stroke: COLOURS[0], width: 2 },
      { label: "τ ru (N·m)", stroke: COLOURS[1], width: 2 },
      { label: "± limit (N·m)", stroke: "#d62728", dash },
      { label: "", stroke: "#d62728", dash, legend: false },
    ], "N·m", host),
    chart("muscle pressures, with the patient's largest", [
      ...state.status.muscles.map((n, i) => ({ label: `p ${n} (bar abs)`, stroke: COLOURS[i], width: 2 })),
      { label: "supply (bar abs)", stroke: "#555", width: 1 },
      { label: "largest (bar abs)", stroke: "#d62728", dash },
    ], "bar abs", host),
    chart("valve states: +1 charge, 0 block, −1 exhaust (each muscle 3 higher)", state.status.muscles.map((n, i) => ({ label: n, stroke: COLOURS[i], width: 2, paths: uPlot.paths.stepped({ align: 1 }) })), "state", host),
  ];
  live.data = live.charts.map((c) => c.series.map(() => []));
}

// The angle chart spans the movement (at least ±2 deg around it), not the whole permitted
// range: a 5 deg movement must not be a flat line. A limit within the span is drawn dashed.
function angleRange() {
  const d = live.data && live.data[0];
  let lo = Infinity, hi = -Infinity;
  for (const s of d ? [d[1], d[2]] : []) for (const v of s) { if (v < lo) lo = v; if (v > hi) hi = v; }
  if (!Number.isFinite(lo)) return [-5, 5];
  const pad = Math.max(2, 0.15 * (hi - lo));
  return [Math.floor(lo - pad), Math.ceil(hi + pad)];
}
function push(arr, v) { arr.push(v); if (arr.length > WINDOW_POINTS) arr.shift(); }

function onFrame(f) {
  if (!live.data || f.session !== state.session) return;
  // a frame after a reconnection: the supervisor's state is known again
  if (!f.reaction && $("st-supervisor").textContent.startsWith("unknown")) {
    text($("st-supervisor"), "armed: watching every period");
    $("st-supervisor").className = "armed";
    showState();
  }
  const [a, t, pr, v] = live.data, L = live.limits;
  const rows = [
    [a, [f.t, f.angle_deg[0], f.angle_deg[1], L.range[0][0], L.range[0][1], L.range[1][0], L.range[1][1]]],
    [t, [f.t, f.torque_n_m[0], f.torque_n_m[1], L.torque, -L.torque]],
    [pr, [f.t, ...f.pressure_bar_abs, f.supply_bar_abs, L.pressure]],
    [v, [f.t, ...f.valves.map((c, i) => c + 3 * (f.valves.length - 1 - i))]],
  ];
  for (const [d, vals] of rows) vals.forEach((x, i) => push(d[i], x));
  live.dirty = true;
  live.last = f;
  live.frames++;
  if (f.missed_deadlines > (live.missed || 0)) {
    live.missed = f.missed_deadlines;
    notice("deadline", `the control loop missed ${f.missed_deadlines} deadline(s) of ${f.periods} periods`);
  }
}

function draw() {
  const t0 = performance.now();
  if (live.dirty && live.data && t0 - (live.drawnAt || 0) >= DRAW_MS) {
    live.drawnAt = t0;
    live.charts.forEach((c, i) => c.setData(live.data[i]));
    const f = live.last;
    live.wrist([0, 1].map((k) => ({ deg: f.angle_deg[k], muscles: [0, 1].map((j) => ({ p: f.pressure_bar_abs[2 * k + j], valve: f.valves[2 * k + j], contraction: null })) })));
    text($("st-time"), `${fmt(f.t, 2)} s, ${f.exercise < 0 ? "settling after the exercises" : `exercise ${f.exercise + 1}, repetition ${f.repetition}`}`);
    text($("st-deadlines"), `${f.missed_deadlines} missed of ${f.periods} periods (${fmt(live.period, 1)} ms)`);
    text($("st-valves"), state.status.muscles.map((n, i) => `${n} ${VALVE_NAMES[f.valves[i]]}`).join(", ") + (f.shut_off ? "; supply shut off" : ""));
    if (f.reaction) { text($("st-supervisor"), `TRIPPED: ${f.reaction}${live.trip ? ` (${live.trip})` : ""}`); $("st-supervisor").className = "tripped"; showState(); }
    live.dirty = false;
  }
  const now = performance.now();
  if (now - live.fpsAt >= 1000) {
    text($("st-fps"), `${(live.frames * 1000 / (now - live.fpsAt)).toFixed(0)} per second`);
    document.body.dataset.fps = String(live.frames * 1000 / (now - live.fpsAt));
    live.frames = 0;
    live.fpsAt = now;
  }
  requestAnimationFrame(draw);
}
requestAnimationFrame(draw);

function eventLine(e) {
  const t = `${fmt(e.time_s, 3)} s`;
  switch (e.event) {
    case "trip": return `${t}: TRIP ${e.kind}: ${e.cause} (${e.reaction})`;
    case "finding_after_trip": return `${t}: then ${e.kind}: ${e.cause}`;
    case "repetition_start": return `${t}: exercise ${e.exercise + 1}, repetition ${e.repetition}: ${e.settings}`;
    case "interrupted": return `${t}: stop from outside the loop: ${e.signal}`;
    case "breach_start": return `${t}: BREACH of ${e.limit} begins`;
    case "breach_end": return `${t}: breach of ${e.limit} ends`;
    case "session_end": return `${t}: session end${e.completed ? ", completed" : ""}`;
    case "fault_injected": return `${t}: fault injected: ${e.fault}`;
    default: return `${t}: ${e.event} ${e.what || ""}`;
  }
}
function onEvent(e) {
  const li = make("li", { text: eventLine(e) }, $("events"));
  if (e.event === "trip") {
    li.className = "trip";
    live.trip = `${e.kind}: ${e.cause}`;
    document.body.dataset.trip = e.kind;
    text($("st-supervisor"), `TRIPPED: ${e.reaction} (${live.trip})`);
    $("st-supervisor").className = "tripped";
    showState();
    raiseAlarm({ session: state.session, kind: e.kind, cause: e.cause, reaction: e.reaction, time_s: e.time_s });
  }
  const ol = $("events");
  ol.scrollTop = ol.scrollHeight;
}
function onEnded(m) {
  text($("st-session"), `#${m.session} ended: ${m.status}. ${m.verdict}`);
  showState();
  document.body.dataset.ended = String(m.session);
  live.trip = null;
}


// ---------------------------------------------------------------- alarms
// A trip is a high-priority alarm (IEC 60601-1-8): a red banner, a flashing light and a sound,
// latched until someone acknowledges it (the server records who and when, and tells every
// page). Lower-priority conditions are notices, shown without a sound.
const alarm = { current: null, audio: null, timer: null };
function audioContext() {
  if (!alarm.audio) {
    const Ctx = window.AudioContext || window.webkitAudioContext;
    if (Ctx) alarm.audio = new Ctx();
  }
  return alarm.audio;
}
// a browser lets a page sound only after a gesture: the first click or key prepares the sound
for (const ev of ["pointerdown", "keydown"]) document.addEventListener(ev, () => { const a = audioContext(); if (a && a.state === "suspended") a.resume(); }, { capture: true });
// the high-priority burst: five pulses of 150 ms at ALARM_HZ with its octave, every 2.5 s
const ALARM_HZ = 880;
function burst() {
  const a = audioContext();
  if (!a) return;
  const t = a.currentTime;
  for (let i = 0; i < 5; i++) {
    const start = t + i * 0.25 + (i >= 3 ? 0.35 : 0);
    for (const [hz, level] of [[ALARM_HZ, 0.25], [ALARM_HZ / 2, 0.12]]) {
      const o = a.createOscillator(), g = a.createGain();
      o.frequency.value = hz;
      g.gain.setValueAtTime(0, start);
      g.gain.linearRampToValueAtTime(level, start + 0.02);
      g.gain.setValueAtTime(level, start + 0.13);
      g.gain.linearRampToValueAtTime(0, start + 0.15);
      o.connect(g).connect(a.destination);
      o.start(start);
      o.stop(start + 0.16);
    }
  }
  document.body.dataset.alarmSound = `${ALARM_HZ} Hz, ${a.state}`;
}
function raiseAlarm(a) {
  if (alarm.current && alarm.current.session === a.session) return;
  alarm.current = a;
  text($("alarm-text"), `TRIP, session #${a.session}: ${a.kind}: ${a.cause} (safe state: ${a.reaction})`);
  $("alarm").hidden = false;
  document.body.dataset.alarm = "latched";
  clearInterval(alarm.timer);
  burst();
  alarm.timer = setInterval(burst, 2500);
}
function onAcknowledged(m) {
  if (!alarm.current || alarm.current.session !== m.session) return;
  clearInterval(alarm.timer);
  alarm.current = null;
  $("alarm").hidden = true;
  document.body.dataset.alarm = "acknowledged";
  notice("ack", `the trip of session #${m.session} was acknowledged${m.by ? ` by ${m.by}` : ""} at ${new Date(m.server_time * 1000).toLocaleTimeString()}`);
}
$("alarm-ack").addEventListener("click", () => {
  if (alarm.current) sendWs({ type: "ack", session: alarm.current.session });
  $("alarm-ack").blur();
});
// a notice stays for NOTICE_MS (the lost link's, until the link is back)
const NOTICE_MS = 20000;
const notices = new Map();
const noticeTimers = new Map();
function notice(key, message) {
  if (message) notices.set(key, message); else notices.delete(key);
  clearTimeout(noticeTimers.get(key));
  if (message && key !== "link") noticeTimers.set(key, setTimeout(() => notice(key, null), NOTICE_MS));
  const el = $("notices");
  el.textContent = "";
  for (const m of notices.values()) make("li", { text: m }, el);
  el.hidden = notices.size === 0;
}
function onWatchers(m) {
  if (m.pages > (state.pages || 1)) notice("watchers", `a page joined: ${m.pages} pages are watching`);
  state.pages = m.pages;
}

// ---------------------------------------------------------------- review and progress
async function loadReview() {
  const tb = $("sessions-table").querySelector("tbody");
  tb.textContent = "";
  $("review-detail").textContent = "";
  $("review-frame").hidden = true;
  if (!state.patient) return;
  const list = await api("GET", `/api/patients/${state.patient}/sessions`);
  for (const s of list) {
    const tr = make("tr", { "data-session": s.id }, tb);
    make("td", { text: String(s.id) }, tr);
    make("td", { text: when(s.started) }, tr);
    make("td", { text: s.status }, tr);
    make("td", { text: fmt(s.summary && s.summary.duration_s, 2) }, tr);
    make("td", { text: s.verdict || "" }, tr);
    const b = make("button", { type: "button", text: "open" }, make("td", {}, tr));
    b.addEventListener("click", () => openSession(s.id, tr));
  }
}
async function openSession(id, tr) {
  for (const r of document.querySelectorAll("#sessions-table tr")) r.classList.remove("selected");
  tr.classList.add("selected");
  const s = await api("GET", `/api/sessions/${id}`);
  const d = $("review-detail");
  d.textContent = "";
  make("h3", { text: `Session ${id}: ${s.status}` }, d);
  make("p", { text: s.verdict || "" }, d);
  const files = make("p", { text: "files: " }, d);
  for (const f of s.files) { make("a", { href: `/api/sessions/${id}/files/${f}`, download: "", text: f }, files); files.append(" "); }
  const ol = make("ol", { class: "events" }, d);
  for (const e of s.events) { const li = make("li", { text: eventLine(e) }, ol); if (e.event === "trip") li.className = "trip"; }
  const f = $("review-frame");
  if (s.files.includes("report.html")) { f.src = `/api/sessions/${id}/report`; f.hidden = false; } else f.hidden = true;
}

async function loadProgress() {
  const host = $("progress-chart"), tb = $("progress-table").querySelector("tbody");
  host.textContent = "";
  tb.textContent = "";
  text($("progress-total"), "");
  if (!state.patient) return;
  const list = await api("GET", `/api/patients/${state.patient}/progress`);
  let total = 0, trips = 0, stops = 0;
  list.forEach((s, i) => {
    total += s.duration_s || 0;
    if (s.trip) trips++;
    if (s.stopped_by_operator) stops++;
    const tr = make("tr", {}, tb);
    const end = s.trip ? `trip: ${s.trip}` : (s.stopped_by_operator ? "stopped by the operator" : (s.status === "completed" ? "completed" : s.status));
    for (const v of [String(i + 1), when(s.started), fmt(s.flexion_deg, 1), fmt(s.extension_deg, 1), fmt(s.radial_deg, 1), fmt(s.ulnar_deg, 1), fmt(s.duration_s, 1), end]) make("td", { text: v }, tr);
  });
  text($("progress-total"), `${list.length} session(s), ${fmt(total / 60, 1)} min in therapy, ${trips} with a trip, ${stops} stopped by the operator. The chart shows the range that completed sessions reached; a stopped or tripped session did not finish its movements, so it is left out of the chart (its row says what it reached).`);
  if (!list.length) return;
  const x = list.map((_, i) => i + 1);
  const ys = ["flexion_deg", "extension_deg", "radial_deg", "ulnar_deg"].map((k) => list.map((s) => (s.status === "completed" ? s[k] ?? null : null)));
  const series = ["flexion", "extension", "radial", "ulnar"].map((n, i) => ({ label: `${n} reached (deg)`, stroke: COLOURS[i], width: 2, points: { show: true, size: 7 } }));
  legendFor(host, series);
  new uPlot({
    width: Math.max(320, host.clientWidth - 4), height: 260,
    scales: { x: { time: false } },
    series: [{ label: "session" }, ...series],
    axes: [{ label: "session", incrs: [1, 2, 5, 10] }, { label: "deg", size: 50 }],
    legend: { show: false },
  }, [x, ...ys], host);
}

async function loadAudit() {
  const tb = $("audit-table").querySelector("tbody");
  tb.textContent = "";
  for (const e of await api("GET", "/api/audit")) {
    const tr = make("tr", {}, tb);
    for (const v of [String(e.id), when(e.time), e.who || "(no name)", e.action, e.detail]) make("td", { text: v }, tr);
  }
}

// ---------------------------------------------------------------- start
(async function main() {
  try {
    const name = $("operator-name");
    name.value = localStorage.getItem("pamexo-operator") || "";
    name.addEventListener("change", () => localStorage.setItem("pamexo-operator", name.value.trim()));
    state.status = await api("GET", "/api/status");
    await loadPatients();
    editPatient(null);
    connect();
    route();
    document.body.dataset.ready = "1";
  } catch (e) {
    text($("link"), `cannot reach the server: ${e.message}`);
  }
})();
