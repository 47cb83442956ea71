// The subjects view: the list, the form (with the goniometry's joint ranges) and the
// subject's workspaces drawn from above.
import { drawWorkspaces } from "./draw.js";
import { $, SIDES, api, model, showError } from "./common.js";

const JOINTS = [
  ["shoulder_flexion_deg", "shoulder flexion", [-60, 180]],
  ["shoulder_abduction_deg", "shoulder abduction", [0, 180]],
  ["shoulder_rotation_deg", "shoulder rotation (int. +)", [-90, 70]],
  ["elbow_flexion_deg", "elbow flexion", [0, 150]],
  ["forearm_pronation_deg", "forearm pronation", [-80, 80]],
  ["wrist_flexion_deg", "wrist flexion", [-70, 80]],
  ["wrist_deviation_deg", "wrist deviation (radial +)", [-30, 20]],
];

export function buildRomFields() {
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

export async function loadSubjects() {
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

export function fillSubjectForm(s) {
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

export async function saveSubject(event) {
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
