// The therapist's dashboard (issue 8): subjects, a live session, results. Plain JavaScript,
// no build step. The wire schema is messages.js (generated from rehabarm/server/messages.py):
// every WebSocket message passes checkMessage before it is used. Messages only update the
// model below; drawing happens in requestAnimationFrame, at most once per display frame.
import { COLORS, drawLive, drawWorkspaces, lineChart } from "./draw.js";

const $ = (id) => document.getElementById(id);
const SIDES = ["left", "right"];
const JOINTS = [
  ["shoulder_flexion_deg", "shoulder flexion", [-60, 180]],
  ["shoulder_abduction_deg", "shoulder abduction", [0, 180]],
  ["shoulder_rotation_deg", "shoulder rotation (int. +)", [-90, 70]],
  ["elbow_flexion_deg", "elbow flexion", [0, 150]],
  ["forearm_pronation_deg", "forearm pronation", [-80, 80]],
  ["wrist_flexion_deg", "wrist flexion", [-70, 80]],
  ["wrist_deviation_deg", "wrist deviation (radial +)", [-30, 20]],
];
const TRAIL = 45; // frames of each handle's recent path on the live view (1.5 s at 30 Hz)

const model = {
  subjects: [],
  protocols: [],
  selectedSubject: null,
  faultCause: null, // the cause of the latest fault event, for the banner
  afterFault: false, // a fault was latched in this session: idle then means "held after a reset"
  current: null, // GET /api/sessions/current
  live: { frame: null, frames: 0, trails: { left: [], right: [] }, profile: {}, workspace: null,
    base: null, tf: null, lastFrameMs: 0 },
  dirty: { header: true, live: false, profile: false },
  resultId: null,
  badMessages: 0,
};

// -- the server ---------------------------------------------------------------------------
class ApiError extends Error {
  constructor(status, message) { super(message); this.status = status; }
}

/** The server's message of an error answer: FastAPI's `detail`, a string or a list. */
function detailOf(data, fallback) {
  const d = data && data.detail;
  if (typeof d === "string") return d;
  if (Array.isArray(d)) {
    return d.map((e) => `${(e.loc || []).filter((p) => p !== "body").join(".")}: ${e.msg}`).join("\n");
  }
  return fallback;
}

/** fetch() as JSON; a request that changes state carries the CSRF header. */
async function api(method, path, body) {
  const headers = { Accept: "application/json" };
  if (method !== "GET") headers["X-Rehabarm-Request"] = "1";
  const init = { method, headers, credentials: "same-origin" };
  if (body !== undefined) {
    headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  let res;
  try {
    res = await fetch(path, init);
  } catch (err) {
    throw new ApiError(0, `the server cannot be reached (${err.message})`);
  }
  if (res.status === 204) return null;
  const text = await res.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch { data = null; }
  if (!res.ok) {
    if (res.status === 401) banner("auth", "error", "Not signed in: open this page as /?token=… (ask the operator for the token).");
    throw new ApiError(res.status, detailOf(data, `${res.status} ${res.statusText}`));
  }
  return data;
}

// -- banners ------------------------------------------------------------------------------
function banner(key, level, text, action = null) {
  let el = document.querySelector(`#banners [data-key="${key}"]`);
  if (!el) {
    el = document.createElement("div");
    el.dataset.key = key;
    $("banners").append(el);
  }
  el.className = `banner ${level}`;
  el.replaceChildren(Object.assign(document.createElement("span"), { textContent: text }));
  if (action) {
    const b = Object.assign(document.createElement("button"), { type: "button", textContent: action.label });
    b.addEventListener("click", action.run);
    el.append(b);
  }
}
function unbanner(key) {
  document.querySelector(`#banners [data-key="${key}"]`)?.remove();
}
function showError(id, err) {
  const el = $(id);
  el.textContent = err ? (err.message || String(err)) : "";
  el.hidden = !err;
}

// -- views --------------------------------------------------------------------------------
function showView() {
  const name = (location.hash || "#subjects").slice(1);
  for (const sec of document.querySelectorAll("section.view")) sec.hidden = sec.dataset.view !== name;
  for (const a of document.querySelectorAll("nav a")) a.classList.toggle("active", a.dataset.view === name);
  if (name === "subjects") loadSubjects();
  if (name === "session") { fillSessionForm(); model.dirty.live = model.dirty.profile = true; }
  if (name === "results") loadSessions();
}

// -- header: safety state, session status, e-stop ----------------------------------------
function safetyState() {
  return model.live.frame?.state ?? model.current?.state ?? "idle";
}

function renderHeader() {
  const state = safetyState();
  const badge = $("state-badge");
  badge.textContent = state;
  badge.dataset.state = state;
  badge.className = `badge state-${state}`;
  const c = model.current;
  let text = "no session";
  if (c && c.session_id !== null && c.session_id !== undefined) {
    text = `session ${c.session_id}: ${c.running ? "running" : c.status || "ended"}`;
    if (c.running && c.round !== null && c.of) text += ` · round ${c.round + 1} of ${c.of}`;
  }
  $("session-status").textContent = text;
  const running = Boolean(c && c.running);
  if (state === "fault") {
    const cause = model.faultCause ? ` (${model.faultCause})` : "";
    model.afterFault = true;
    unbanner("reset");
    banner("fault", "error", `Fault latched${cause}: the robot holds the handles. Remove the cause, then press Reset; then Resume.`,
      { label: "Reset", run: () => command("reset") });
  } else {
    unbanner("fault");
    model.faultCause = null;
    if (running && model.afterFault && (state === "idle" || state === "ready")) {
      banner("reset", "info", "Reset: the robot holds the handles. Press Resume when the subject is ready: the hands must be off the handles or nearly so.",
        { label: "Resume", run: () => command("resume") });
    } else {
      unbanner("reset");
      if (state === "running" || !running) model.afterFault = false;
    }
  }
  const held = running && (state === "paused" || (model.afterFault && (state === "idle" || state === "ready")));
  $("cmd-pause").disabled = !(running && state === "running");
  $("cmd-resume").disabled = !held;
  $("cmd-reset").disabled = !(running && state === "fault");
  $("cmd-stop").disabled = !running;
  $("session-start").disabled = running;
}

async function estop() {
  // First the request, nothing before it: the supervisor must hear it at once.
  const sent = api("POST", "/api/estop");
  model.faultCause = "E-STOP pressed";
  try {
    const r = await sent;
    model.current = { ...(model.current || {}), state: r.state };
    if (model.live.frame) model.live.frame = { ...model.live.frame, state: r.state };
    unbanner("estop");
  } catch (err) {
    if (err.status === 409) {
      banner("estop", "warn", `E-STOP: ${err.message} (no session runs: the robot has no output).`);
    } else {
      banner("estop", "error", `E-STOP NOT CONFIRMED: ${err.message}. Use the robot's own emergency stop.`);
    }
  }
  model.dirty.header = true;
}

async function refreshCurrent() {
  try {
    model.current = await api("GET", "/api/sessions/current");
  } catch (err) {
    model.current = null;
  }
  model.dirty.header = true;
}

// -- subjects -----------------------------------------------------------------------------
function buildRomFields() {
  const grid = document.createElement("div");
  grid.className = "rom-grid";
  grid.append(...["joint", "left min", "left max", "right min", "right max"].map((t) =>
    Object.assign(document.createElement("strong"), { textContent: t })));
  for (const [key, name, norm] of JOINTS) {
    grid.append(Object.assign(document.createElement("span"), { textContent: name }));
    for (const side of SIDES) {
      for (const [i, end] of ["min", "max"].entries()) {
        const input = Object.assign(document.createElement("input"), {
          type: "number", step: "1", name: `rom.${side}.${key}.${end}`, placeholder: String(norm[i]),
        });
        input.setAttribute("aria-label", `${side} ${name} ${end} [deg]`);
        grid.append(input);
      }
    }
  }
  $("rom-fields").replaceChildren(grid);
}

async function loadSubjects() {
  try {
    model.subjects = await api("GET", "/api/subjects");
  } catch (err) {
    showError("subject-error", err);
    return;
  }
  const body = $("subject-list").tBodies[0];
  body.replaceChildren(...model.subjects.map((s) => {
    const tr = document.createElement("tr");
    tr.dataset.id = s.id;
    tr.classList.toggle("selected", s.id === model.selectedSubject);
    for (const v of [s.pseudonym, `${s.height_mm} mm`, s.affected_side, s.fm_ue]) {
      tr.append(Object.assign(document.createElement("td"), { textContent: v }));
    }
    tr.addEventListener("click", () => selectSubject(s.id));
    return tr;
  }));
}

function numberOrText(value) {
  if (value.trim() === "") return undefined;
  const n = Number(value);
  return Number.isFinite(n) ? n : value; // the server names a bad value; nothing is guessed
}

function subjectFromForm(form) {
  const f = new FormData(form);
  const out = {
    pseudonym: f.get("pseudonym"),
    height_mm: numberOrText(f.get("height_mm")),
    affected_side: f.get("affected_side"),
    fm_ue: numberOrText(f.get("fm_ue")),
  };
  for (const k of Object.keys(out)) if (out[k] === undefined) delete out[k];
  const rom = {};
  for (const side of SIDES) {
    for (const [key, name] of JOINTS) {
      const lo = f.get(`rom.${side}.${key}.min`).trim(), hi = f.get(`rom.${side}.${key}.max`).trim();
      if (lo === "" && hi === "") continue;
      if (lo === "" || hi === "") throw new Error(`${side} ${name}: give both min and max (degrees), or neither`);
      (rom[side] ||= {})[key] = [numberOrText(lo), numberOrText(hi)];
    }
  }
  if (Object.keys(rom).length) out.rom = rom;
  return out;
}

function fillSubjectForm(s) {
  const form = $("subject-form");
  form.reset();
  form.elements.id.value = s ? s.id : "";
  $("subject-form-title").textContent = s ? `Edit ${s.pseudonym}` : "New subject";
  if (s) {
    form.elements.pseudonym.value = s.pseudonym;
    form.elements.height_mm.value = s.height_mm;
    form.elements.affected_side.value = s.affected_side;
    form.elements.fm_ue.value = s.fm_ue;
    for (const [side, joints] of Object.entries(s.rom || {})) {
      for (const [key, [lo, hi]] of Object.entries(joints || {})) {
        const min = form.elements[`rom.${side}.${key}.min`], max = form.elements[`rom.${side}.${key}.max`];
        if (min) min.value = lo;
        if (max) max.value = hi;
      }
    }
  }
  for (const input of form.querySelectorAll("input")) input.removeAttribute("aria-invalid");
  showError("subject-error", null);
}

async function saveSubject(event) {
  event.preventDefault();
  const form = $("subject-form");
  $("subject-saved").hidden = true;
  for (const input of form.querySelectorAll("input")) input.removeAttribute("aria-invalid");
  let body;
  try {
    body = subjectFromForm(form);
  } catch (err) {
    showError("subject-error", err);
    return;
  }
  const id = form.elements.id.value;
  try {
    const saved = id ? await api("PUT", `/api/subjects/${id}`, body) : await api("POST", "/api/subjects", body);
    showError("subject-error", null);
    $("subject-saved").textContent = `Saved ${saved.pseudonym} (subject ${saved.id}).`;
    $("subject-saved").hidden = false;
    await loadSubjects();
    await selectSubject(saved.id);
  } catch (err) {
    showError("subject-error", err);
    for (const input of form.querySelectorAll("input[name]")) {
      const field = input.name.startsWith("rom.") ? input.name.split(".")[2] : input.name;
      if (err.message.includes(field)) input.setAttribute("aria-invalid", "true");
    }
  }
}

async function selectSubject(id) {
  model.selectedSubject = id;
  const s = model.subjects.find((x) => x.id === id);
  fillSubjectForm(s);
  for (const tr of $("subject-list").tBodies[0].rows) tr.classList.toggle("selected", Number(tr.dataset.id) === id);
  const canvas = $("ws-canvas");
  canvas.dataset.drawn = "0";
  $("ws-caption").textContent = `${s ? s.pseudonym : ""}: computing the workspaces…`;
  try {
    const ws = await api("GET", `/api/subjects/${id}/workspace`);
    if (model.selectedSubject !== id) return;
    drawWorkspaces(canvas, ws, ws.targets_mm);
    const area = SIDES.map((side) => `${side} ${(ws[side].area_mm2 / 1e4).toFixed(0)} cm²`).join(", ");
    $("ws-caption").textContent = `${s ? s.pseudonym : ""}: ${area}`;
    canvas.dataset.drawn = "1";
    canvas.dataset.subject = String(id);
    canvas.dataset.points = String(SIDES.reduce((n, side) => n + ws[side].boundary_mm.length, 0));
  } catch (err) {
    $("ws-caption").textContent = `workspace not available: ${err.message}`;
  }
}

// -- session: start and commands ----------------------------------------------------------
async function fillSessionForm() {
  const form = $("session-form");
  try {
    [model.subjects, model.protocols] = await Promise.all([api("GET", "/api/subjects"), api("GET", "/api/protocols")]);
  } catch (err) {
    showError("session-error", err);
    return;
  }
  const keep = (select, options) => {
    const old = select.value;
    select.replaceChildren(...options.map(([value, text]) => Object.assign(document.createElement("option"), { value, textContent: text })));
    if (options.some(([v]) => String(v) === old)) select.value = old;
  };
  keep(form.elements.subject_id, model.subjects.map((s) => [s.id, `${s.pseudonym} (${s.height_mm} mm)`]));
  if (model.selectedSubject !== null) form.elements.subject_id.value = model.selectedSubject;
  keep(form.elements.protocol, model.protocols.map((p) => [p.name, p.name]));
  describeProtocol();
}

function describeProtocol() {
  const p = model.protocols.find((x) => x.name === $("session-form").elements.protocol.value);
  $("protocol-info").textContent = p
    ? `${p.description} — ${p.phases.map((ph) => `${ph.name}: ${ph.rounds} × ${ph.task}${ph.learner !== "none" ? ` (learning ${ph.learner})` : ""}`).join("; ")}`
    : "";
}

async function startSession(event) {
  event.preventDefault();
  const f = $("session-form").elements;
  const device = f.device_kind.value === "sim" ? "sim" : f.udp.value.trim();
  const body = { subject_id: Number(f.subject_id.value), protocol: f.protocol.value, device };
  try {
    const r = await api("POST", "/api/sessions", body);
    showError("session-error", null);
    unbanner("session");
    unbanner("device");
    $("events").replaceChildren();
    model.live.profile = {};
    model.live.trails = { left: [], right: [] };
    model.current = { running: true, session_id: r.session_id, round: null, of: null, state: "idle" };
    model.afterFault = false;
    model.dirty.header = model.dirty.profile = true;
  } catch (err) {
    showError("session-error", err);
  }
}

async function command(name) {
  try {
    const r = await api("POST", `/api/sessions/current/${name}`);
    showError("cmd-error", null);
    if (name === "reset" || name === "resume") {
      model.current = { ...(model.current || {}), state: r.state };
      if (model.live.frame) model.live.frame = { ...model.live.frame, state: r.state };
      model.dirty.header = true;
    }
    addEvent({ kind: "operator", cause: name, time_s: null, round: null, values: { answer: r.state } });
  } catch (err) {
    showError("cmd-error", err);
  }
  refreshCurrent();
}

// -- the live stream ----------------------------------------------------------------------
let socket = null;
let retryMs = 500;

function connect() {
  const url = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws/live`;
  socket = new WebSocket(url);
  $("link-status").dataset.link = "connecting";
  $("link-status").textContent = "connecting…";
  socket.addEventListener("open", () => {
    retryMs = 500;
    unbanner("link");
    $("link-status").dataset.link = "live";
    $("link-status").textContent = "live";
    refreshCurrent();
  });
  socket.addEventListener("message", (ev) => receive(ev.data));
  socket.addEventListener("close", () => {
    $("link-status").dataset.link = "lost";
    $("link-status").textContent = "connection lost";
    banner("link", "error", `Connection to the server lost: reconnecting in ${(retryMs / 1000).toFixed(1)} s. `
      + "The robot's supervisor keeps running; use the robot's own e-stop if needed.");
    setTimeout(connect, retryMs);
    retryMs = Math.min(retryMs * 2, 5000);
  });
}

function receive(text) {
  let msg;
  try {
    msg = checkMessage(JSON.parse(text)); // globalThis.checkMessage, from messages.js
  } catch (err) {
    model.badMessages += 1;
    console.error("refused a message from the server", err, text);
    banner("schema", "warn", `Refused ${model.badMessages} message(s) that do not match the schema: ${err.message}`);
    return;
  }
  const handle = HANDLERS[msg.type];
  if (handle) handle(msg);
}

const HANDLERS = {
  hello() {},
  frame(msg) {
    const live = model.live;
    live.frame = msg;
    live.frames += 1;
    live.lastFrameMs = performance.now();
    for (const side of SIDES) {
      const trail = live.trails[side];
      trail.push([msg.sides[side].x_mm, msg.sides[side].y_mm]);
      if (trail.length > TRAIL) trail.shift();
    }
    const c = model.current || {};
    model.current = { ...c, running: true, session_id: msg.session_id, round: msg.round, of: msg.of,
      phase: msg.phase, state: msg.state, status: "running" };
    model.dirty.live = model.dirty.header = true;
  },
  profile(msg) {
    model.live.profile[msg.side] = msg;
    model.dirty.profile = true;
  },
  round(msg) {
    const m = msg.sides;
    const pk = SIDES.map((s) => `${s} ${fmt(mm(m[s].measured?.peak_speed_m_s), 0)} mm/s`).join(", ");
    addEvent({ kind: "round", cause: msg.status, time_s: msg.started_s + msg.duration_s,
      round: msg.index, values: { peak: pk } });
    if (model.resultId !== null && model.resultId === model.current?.session_id) scheduleResultReload();
  },
  event(msg) {
    addEvent(msg);
    if (msg.kind === "fault") {
      model.faultCause = describeFault(msg);
      if (msg.cause === "DeviceLinkLost") banner("device", "error", `Device lost: ${model.faultCause}. Check the robot's cable and power.`);
      model.dirty.header = true;
    }
  },
  session(msg) {
    model.current = { ...(model.current || {}), session_id: msg.session_id, status: msg.status, running: msg.status === "running" };
    if (msg.status === "aborted") banner("session", "error", `Session ${msg.session_id} aborted: ${msg.reason}`);
    else if (msg.status === "finished") {
      banner("session", "info", `Session ${msg.session_id} finished.`, { label: "See results", run: () => { location.hash = "#results"; showResult(msg.session_id); } });
    } else unbanner("session");
    if (msg.status !== "running") model.live.frame = null; // a device-lost banner stays: the cause
    model.dirty.header = model.dirty.live = true;
    refreshCurrent();
  },
  workspace(msg) {
    model.live.workspace = msg;
    model.live.base = null;
    model.dirty.live = true;
  },
};

function describeFault(ev) {
  const values = Object.entries(ev.values || {}).map(([k, v]) => `${k} ${typeof v === "number" ? fmt(v, 3) : v}`).join(", ");
  return values ? `${ev.cause}: ${values}` : ev.cause;
}

function addEvent(ev) {
  const li = document.createElement("li");
  li.className = ev.kind;
  const when = ev.time_s !== null && ev.time_s !== undefined ? `${fmt(ev.time_s, 1)} s` : new Date().toLocaleTimeString();
  const round = ev.round !== null && ev.round !== undefined ? `, round ${ev.round + 1}` : "";
  const values = Object.entries(ev.values || {}).map(([k, v]) => `${k}: ${typeof v === "number" ? fmt(v, 3) : v}`).join(", ");
  li.textContent = `${when}${round} · ${ev.kind} · ${ev.cause}${values ? ` (${values})` : ""}`;
  const list = $("events");
  list.prepend(li);
  while (list.children.length > 200) list.lastChild.remove();
}

const fmt = (v, digits) => (v === null || v === undefined || !Number.isFinite(v) ? "–" : v.toFixed(digits));
const mm = (m) => (m === null || m === undefined ? null : m * 1e3);

// -- drawing, once per display frame -----------------------------------------------------
function liveBase(canvas) {
  const live = model.live;
  const base = document.createElement("canvas");
  base.width = canvas.width;
  base.height = canvas.height;
  live.tf = drawWorkspaces(base, live.workspace); // without one yet: the table's axes only
  live.base = base;
  live.baseHasWorkspace = Boolean(live.workspace);
}

/** The running session's workspaces, when the page joined after its `workspace` message. */
async function fetchLiveWorkspace(sessionId) {
  model.live.workspaceAsked = sessionId;
  try {
    const s = await api("GET", `/api/sessions/${sessionId}`);
    const subject = (await api("GET", "/api/subjects")).find((x) => x.pseudonym === s.subject);
    if (!subject || model.live.workspace) return;
    const ws = await api("GET", `/api/subjects/${subject.id}/workspace`);
    if (model.live.workspace) return;
    model.live.workspace = { type: "workspace", subject_id: subject.id, left: ws.left, right: ws.right };
    model.live.base = null;
    model.dirty.live = true;
  } catch (err) {
    console.error("the live view has no workspace", err);
  }
}

function renderLive() {
  const f = model.live.frame;
  const canvas = $("live-canvas");
  if (!model.live.base) liveBase(canvas);
  if (f && f.session_id !== null && !model.live.workspace && model.live.workspaceAsked !== f.session_id) {
    fetchLiveWorkspace(f.session_id);
  }
  drawLive(canvas, model.live.base, model.live.tf, f, model.live.trails);
  canvas.dataset.frames = String(model.live.frames);
  $("live-round").textContent = f && f.round !== null ? `${f.round + 1} of ${f.of}` : "–";
  $("live-phase").textContent = f?.phase ?? "–";
  $("live-time").textContent = f ? `${fmt(f.t_s, 1)} s` : "–";
  for (const side of SIDES) {
    const s = f?.sides[side];
    $(`${side}-pos`).textContent = s ? `${fmt(s.x_mm, 1)}, ${fmt(s.y_mm, 1)}` : "–";
    $(`${side}-speed`).textContent = s ? fmt(s.speed_mm_s, 0) : "–";
    $(`${side}-k`).textContent = s ? fmt(s.k, 3) : "–";
    $(`${side}-eta`).textContent = s ? fmt(s.eta_per_m2, 0) : "–";
    $(`${side}-inside`).textContent = s ? (s.inside ? "yes" : "OUTSIDE") : "–";
  }
}

function renderProfile() {
  const series = [];
  let round = null;
  for (const side of SIDES) {
    const p = model.live.profile[side];
    if (!p) continue;
    round = p.round;
    series.push({ x: p.t_s, y: p.speed_mm_s, color: COLORS[side], label: `${side} measured` });
    if (p.desired_mm_s) series.push({ x: p.t_s, y: p.desired_mm_s, color: COLORS[side], dash: true, label: `${side} desired` });
  }
  lineChart($("profile-canvas"), series, { xLabel: "time in round [s]", yLabel: "speed [mm/s]", yMin: 0 });
  $("profile-caption").textContent = round !== null ? `(round ${round + 1})` : "";
}

function frameLoop() {
  if (model.live.frame && performance.now() - model.live.lastFrameMs > 1500 && model.current?.running) {
    $("link-status").textContent = "no live data";
  }
  if (model.dirty.header) { renderHeader(); model.dirty.header = false; }
  const onSession = !$("view-session").hidden;
  if (onSession && model.dirty.live) { renderLive(); model.dirty.live = false; }
  if (onSession && model.dirty.profile) { renderProfile(); model.dirty.profile = false; }
  requestAnimationFrame(frameLoop);
}

// -- results ------------------------------------------------------------------------------
async function loadSessions() {
  let sessions;
  try {
    sessions = await api("GET", "/api/sessions");
  } catch (err) {
    showError("result-error", err);
    return;
  }
  const body = $("session-list").tBodies[0];
  body.replaceChildren(...sessions.map((s) => {
    const tr = document.createElement("tr");
    tr.dataset.id = s.id;
    tr.classList.toggle("selected", s.id === model.resultId);
    for (const v of [s.id, s.subject, s.protocol, s.status, s.rounds, new Date(s.started_at).toLocaleString()]) {
      tr.append(Object.assign(document.createElement("td"), { textContent: v }));
    }
    tr.title = s.reason || "";
    tr.addEventListener("click", () => showResult(s.id));
    return tr;
  }));
}

let reloadTimer = null;
function scheduleResultReload() {
  if (reloadTimer === null) reloadTimer = setTimeout(() => { reloadTimer = null; showResult(model.resultId); }, 1000);
}

const ROUND_COLUMNS = [
  ["#", (r) => r.index + 1], ["phase", (r) => r.phase], ["task", (r) => r.task],
  ["level", (r) => (r.level === null ? "–" : r.level + 1)], ["status", (r) => r.status],
];
const SIDE_COLUMNS = [
  ["k", (s) => fmt(s.k, 3)], ["eta", (s) => fmt(s.eta_per_m2, 0)],
  ["peak mm/s", (s) => pair(mm(s.measured?.peak_speed_m_s), mm(s.desired?.peak_speed_m_s), 0)],
  ["smooth.", (s) => pair(s.measured?.smoothness, s.desired?.smoothness, 2)],
  ["dur. s", (s) => pair(s.measured?.duration_s, s.desired?.duration_s, 2)],
  ["F̄ N", (s) => fmt(s.mean_force_human_n, 1)],
];
const pair = (measured, desired, digits) => (desired === null || desired === undefined
  ? fmt(measured, digits) : `${fmt(measured, digits)} / ${fmt(desired, digits)}`);

async function showResult(id) {
  model.resultId = id;
  for (const tr of $("session-list").tBodies[0].rows) tr.classList.toggle("selected", Number(tr.dataset.id) === id);
  let s;
  try {
    s = await api("GET", `/api/sessions/${id}`);
  } catch (err) {
    showError("result-error", err);
    return;
  }
  showError("result-error", null);
  $("result-title").textContent = `Session ${s.id}: ${s.subject}, ${s.protocol} (${s.status}${s.reason ? `: ${s.reason}` : ""})`;
  $("report-link").href = `/api/sessions/${id}/report`;
  $("export-parquet").href = `/api/sessions/${id}/export?format=parquet`;
  $("export-csv").href = `/api/sessions/${id}/export?format=csv`;
  $("result-links").hidden = false;
  const table = $("round-table");
  const head = document.createElement("tr");
  for (const [name] of ROUND_COLUMNS) head.append(Object.assign(document.createElement("th"), { textContent: name }));
  for (const side of SIDES) {
    for (const [name] of SIDE_COLUMNS) head.append(Object.assign(document.createElement("th"), { textContent: `${side} ${name}` }));
  }
  table.tHead.replaceChildren(head);
  table.tBodies[0].replaceChildren(...s.rounds.map((r) => {
    const tr = document.createElement("tr");
    tr.className = r.status;
    const cells = [...ROUND_COLUMNS.map(([, f]) => f(r)), ...SIDES.flatMap((side) => SIDE_COLUMNS.map(([, f]) => f(r.sides[side])))];
    for (const v of cells) tr.append(Object.assign(document.createElement("td"), { textContent: v }));
    return tr;
  }));
  $("result-events").replaceChildren(...s.events.map((ev) => Object.assign(document.createElement("li"),
    { className: ev.kind, textContent: `${fmt(ev.time_s, 1)} s${ev.round !== null ? `, round ${ev.round + 1}` : ""} · ${ev.kind} · ${describeFault(ev)}` })));
  $("result-charts").hidden = false;
  const x = s.rounds.map((r) => r.index + 1);
  const bySide = (f) => SIDES.map((side) => s.rounds.map((r) => f(r.sides[side])));
  const [pl, pr] = bySide((d) => mm(d.measured?.peak_speed_m_s) ?? null);
  const [dl, dr] = bySide((d) => mm(d.desired?.peak_speed_m_s) ?? null);
  lineChart($("chart-speed"), [
    { x, y: pl, color: COLORS.left, points: true, label: "left measured" },
    { x, y: dl, color: COLORS.left, dash: true, label: "left desired" },
    { x, y: pr, color: COLORS.right, points: true, label: "right measured" },
    { x, y: dr, color: COLORS.right, dash: true, label: "right desired" },
  ], { xLabel: "round", yLabel: "peak speed [mm/s]", yMin: 0, integerX: true });
  const [el, er] = bySide((d) => d.eta_per_m2);
  lineChart($("chart-eta"), [{ x, y: el, color: COLORS.left, points: true, label: "left" },
    { x, y: er, color: COLORS.right, points: true, label: "right" }], { xLabel: "round", yLabel: "eta [1/m²]", integerX: true });
  const [kl, kr] = bySide((d) => d.k);
  lineChart($("chart-k"), [{ x, y: kl, color: COLORS.left, points: true, label: "left" },
    { x, y: kr, color: COLORS.right, points: true, label: "right" }], { xLabel: "round", yLabel: "k [(m/s)/N]", integerX: true });
  $("result-charts").dataset.rounds = String(s.rounds.length);
}

// -- start --------------------------------------------------------------------------------
function init() {
  buildRomFields();
  $("estop").addEventListener("click", estop);
  $("subject-form").addEventListener("submit", saveSubject);
  $("subject-new").addEventListener("click", () => { model.selectedSubject = null; fillSubjectForm(null); loadSubjects(); });
  $("session-form").addEventListener("submit", startSession);
  $("session-form").elements.protocol.addEventListener("change", describeProtocol);
  $("session-form").elements.device_kind.addEventListener("change", (e) => { $("udp-label").hidden = e.target.value === "sim"; });
  for (const name of ["pause", "resume", "reset", "stop"]) $(`cmd-${name}`).addEventListener("click", () => command(name));
  window.addEventListener("hashchange", showView);
  showView();
  refreshCurrent();
  connect();
  requestAnimationFrame(frameLoop);
}

init();
