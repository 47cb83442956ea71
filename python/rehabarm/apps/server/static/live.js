// The live stream and its view: the WebSocket (every message passes checkMessage, from
// messages.js, before it is used), the handlers that update the model, and the drawing of the
// live view once per display frame.
import { COLORS, drawLive, drawWorkspaces, lineChart } from "./draw.js";
import { $, SIDES, api, banner, describeFault, fmt, mm, model, unbanner } from "./common.js";
import { scheduleResultReload, showResult } from "./results.js";
import { addEvent, refreshCurrent, renderHeader } from "./session.js";

const TRAIL = 45; // frames of each handle's recent path on the live view (1.5 s at 30 Hz)

// -- the live stream ----------------------------------------------------------------------
let socket = null;
let retryMs = 500;
export function connect() {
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

export function frameLoop() {
  if (model.live.frame && performance.now() - model.live.lastFrameMs > 1500 && model.current?.running) {
    $("link-status").textContent = "no live data";
  }
  if (model.dirty.header) { renderHeader(); model.dirty.header = false; }
  const onSession = !$("view-session").hidden;
  if (onSession && model.dirty.live) { renderLive(); model.dirty.live = false; }
  if (onSession && model.dirty.profile) { renderProfile(); model.dirty.profile = false; }
  requestAnimationFrame(frameLoop);
}
