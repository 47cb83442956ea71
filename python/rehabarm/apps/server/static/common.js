// What every part of the dashboard shares: the page's model, the server's API, the banners
// and the number formats. Messages only update the model; drawing reads it once per display frame.

export const $ = (id) => document.getElementById(id);
export const SIDES = ["left", "right"];

export const model = {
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
export async function api(method, path, body) {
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
export function banner(key, level, text, action = null) {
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

export function unbanner(key) {
  document.querySelector(`#banners [data-key="${key}"]`)?.remove();
}

export function showError(id, err) {
  const el = $(id);
  el.textContent = err ? (err.message || String(err)) : "";
  el.hidden = !err;
}

// -- formats ------------------------------------------------------------------------------
export const fmt = (v, digits) => (v === null || v === undefined || !Number.isFinite(v) ? "–" : v.toFixed(digits));
export const mm = (m) => (m === null || m === undefined ? null : m * 1e3);

export function describeFault(ev) {
  const values = Object.entries(ev.values || {}).map(([k, v]) => `${k} ${typeof v === "number" ? fmt(v, 3) : v}`).join(", ");
  return values ? `${ev.cause}: ${values}` : ev.cause;
}
