// The therapist's dashboard: subjects, a live session, results. Plain JavaScript, no build
// step. The wire schema is messages.js (generated from rehabarm/apps/server/messages.py): every
// WebSocket message passes checkMessage before it is used. Messages only update the model
// (common.js); drawing happens in requestAnimationFrame, at most once per display frame.
import { $, model } from "./common.js";
import { connect, frameLoop } from "./live.js";
import { loadSessions } from "./results.js";
import { command, describeProtocol, estop, fillSessionForm, refreshCurrent, startSession } from "./session.js";
import { buildRomFields, fillSubjectForm, loadSubjects, saveSubject } from "./subjects.js";

// -- views --------------------------------------------------------------------------------
function showView() {
  const name = (location.hash || "#subjects").slice(1);
  for (const sec of document.querySelectorAll("section.view")) sec.hidden = sec.dataset.view !== name;
  for (const a of document.querySelectorAll("nav a")) a.classList.toggle("active", a.dataset.view === name);
  if (name === "subjects") loadSubjects();
  if (name === "session") { fillSessionForm(); model.dirty.live = model.dirty.profile = true; }
  if (name === "results") loadSessions();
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
