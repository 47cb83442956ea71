// The header (safety state, session status, e-stop) and the session view's controls: the
// start form, the operator's commands and the list of events.
import { $, api, banner, fmt, model, showError, unbanner } from "./common.js";

function safetyState() {
  return model.live.frame?.state ?? model.current?.state ?? "idle";
}

export function renderHeader() {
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

export async function estop() {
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

export async function refreshCurrent() {
  try {
    model.current = await api("GET", "/api/sessions/current");
  } catch (err) {
    model.current = null;
  }
  model.dirty.header = true;
}

// -- session: start and commands ----------------------------------------------------------
export async function fillSessionForm() {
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

export function describeProtocol() {
  const p = model.protocols.find((x) => x.name === $("session-form").elements.protocol.value);
  $("protocol-info").textContent = p
    ? `${p.description} — ${p.phases.map((ph) => `${ph.name}: ${ph.rounds} × ${ph.task}${ph.learner !== "none" ? ` (learning ${ph.learner})` : ""}`).join("; ")}`
    : "";
}

export async function startSession(event) {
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

export async function command(name) {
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

// -- events -------------------------------------------------------------------------------
export function addEvent(ev) {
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
