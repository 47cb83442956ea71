// The subject's display: both handles, the round's targets, the countdown, the pause and
// end screens and the knowledge of results, drawn on a canvas from the subject's side.
// Messages: rehabarm.apps.server.display. Each drawn frame is acknowledged (the session
// pauses when the display stops drawing). window.rehabarmDisplay exposes what tests read.

// Okabe-Ito: distinguishable with any colour vision; white on black for contrast.
const PALETTE = {
  background: "#000000", text: "#ffffff", dim: "#9a9a9a",
  left: "#E69F00", right: "#56B4E9", goal: "#F0E442", desired: "#ffffff",
  boundary: "#7a7a7a", field: "#4a4a4a", overlay: "rgba(10, 20, 40, 0.92)",
};
const SIZES = { cursor: 16, cursorRing: 3, goal: 30, start: 24, startLine: 6, path: 6 };
const SIDES = ["left", "right"];

const params = new URLSearchParams(location.search);
const canvas = document.getElementById("display");
const ctx = canvas.getContext("2d");
const state = {
  strings: {}, map: null, scene: null, frame: null, countdown: null, result: null,
  status: { status: "connecting", reason: "" }, refused: null, link: "connecting",
  acked: 0, ws: null,
};
const shown = { screen: null, history: [], latencies: [], frames: 0 };
window.rehabarmDisplay = shown;

function text(key, values = {}) {
  let s = state.strings[key] ?? key;
  for (const [k, v] of Object.entries(values)) s = s.replace(`{${k}}`, v);
  return s;
}

async function loadStrings() {
  const all = await (await fetch("/static/display-strings.json")).json();
  const want = (params.get("lang") || navigator.language || "en").slice(0, 2).toLowerCase();
  state.strings = { ...all.en, ...(all[want] || {}) };
}

function resize() {
  const ratio = window.devicePixelRatio || 1;
  canvas.width = Math.round(innerWidth * ratio);
  canvas.height = Math.round(innerHeight * ratio);
  ctx.setTransform(ratio, 0, 0, ratio, 0, 0);
  send({ type: "size", width_px: innerWidth, height_px: innerHeight });
}

function send(message) {
  if (state.ws && state.ws.readyState === WebSocket.OPEN) state.ws.send(JSON.stringify(message));
}

function connect() {
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  const session = params.get("session");
  const query = session ? `?session=${encodeURIComponent(session)}` : "";
  const ws = new WebSocket(`${scheme}://${location.host}/ws/display${query}`);
  state.ws = ws;
  ws.onopen = () => { state.link = "open"; resize(); };
  ws.onmessage = (event) => receive(JSON.parse(event.data));
  ws.onclose = () => {
    state.ws = null;
    if (state.refused !== null && !state.retry) return; // told why: no retry
    if (state.refused === null) state.link = "lost";
    setTimeout(connect, state.refused !== null ? 2000 : 1000); // a busy station: try again
  };
}

function receive(m) {
  switch (m.type) {
    case "calibration": state.map = m; state.refused = null; break; // accepted
    case "status":
      state.status = m;
      if (m.status !== "running") { state.scene = null; state.countdown = null; state.result = null; }
      break;
    case "scene": state.scene = m; break; // the last result stays until the countdown
    case "countdown":
      state.countdown = { ...m, until_ms: Date.now() + m.seconds * 1000 };
      state.result = null;
      break;
    case "result": state.result = m; break;
    case "frame": state.frame = m; break;
    case "refused":
      state.refused = m.reason; state.retry = Boolean(m.retry); shown.reason = m.reason;
      break;
  }
}

// -- drawing -----------------------------------------------------------------------------
function px(p) {
  const { a, b } = state.map;
  return [a[0][0] * p[0] + a[0][1] * p[1] + b[0], a[1][0] * p[0] + a[1][1] * p[1] + b[1]];
}

function disc(p, r, colour) {
  ctx.beginPath(); ctx.arc(p[0], p[1], r, 0, 2 * Math.PI); ctx.fillStyle = colour; ctx.fill();
}

function ring(p, r, width, colour) {
  ctx.beginPath(); ctx.arc(p[0], p[1], r, 0, 2 * Math.PI);
  ctx.lineWidth = width; ctx.strokeStyle = colour; ctx.stroke();
}

function line(points, width, colour, dash = [], closed = false) {
  if (!points || points.length < 2) return;
  ctx.beginPath();
  points.forEach((p, i) => { const q = px(p); i ? ctx.lineTo(q[0], q[1]) : ctx.moveTo(q[0], q[1]); });
  if (closed) ctx.closePath();
  ctx.setLineDash(dash); ctx.lineWidth = width; ctx.strokeStyle = colour; ctx.stroke();
  ctx.setLineDash([]);
}

function words(lines, y0, sizes) {
  ctx.textAlign = "center"; ctx.textBaseline = "middle";
  lines.forEach((s, i) => {
    ctx.font = `${sizes[i] ?? sizes[sizes.length - 1]}px system-ui, sans-serif`;
    ctx.fillStyle = i ? PALETTE.dim : PALETTE.text;
    ctx.fillText(s, innerWidth / 2, y0 + i * 1.6 * (sizes[0]));
  });
}

function screenMessage(title, next) {
  ctx.fillStyle = PALETTE.overlay; ctx.fillRect(0, 0, innerWidth, innerHeight);
  words(next ? [title, next] : [title], innerHeight / 2 - 30, [56, 30]);
}

function drawTask() {
  const scene = state.scene;
  if (scene && state.map) {
    for (const side of SIDES) {
      const s = scene.sides[side];
      line(s.workspace_mm, 2, PALETTE.boundary, [], true);
      line(s.field_mm, 2, PALETTE.field, [10, 8], true);
      line(s.path_mm, SIZES.path, PALETTE[side], [], true);
      if (s.start_mm) ring(px(s.start_mm), SIZES.start, SIZES.startLine, PALETTE[side]);
    }
    for (const side of SIDES) {
      const s = scene.sides[side];
      if (s.goal_mm) disc(px(s.goal_mm), SIZES.goal, PALETTE.goal);
    }
    ctx.textAlign = "left"; ctx.textBaseline = "top";
    ctx.font = "32px system-ui, sans-serif"; ctx.fillStyle = PALETTE.text;
    ctx.fillText(text("round", { round: scene.round + 1, of: scene.of }), 24, 20);
    ctx.font = "24px system-ui, sans-serif"; ctx.fillStyle = PALETTE.dim;
    ctx.fillText(scene.phase, 24, 62);
  }
  const frame = state.frame;
  if (frame && state.map) {
    const drawn = { seq: frame.seq };
    for (const side of SIDES) {
      if (!frame[`${side}_mm`]) continue; // no finite position: no cursor
      const p = px(frame[`${side}_mm`]);
      disc(p, SIZES.cursor + SIZES.cursorRing, PALETTE.text);
      disc(p, SIZES.cursor, PALETTE[side]);
      drawn[`${side}_mm`] = frame[`${side}_mm`];
      drawn[`${side}_px`] = p;
    }
    shown.cursor = drawn;
  }
}

function drawResult(result) {
  const w = Math.min(innerWidth - 80, 900), h = Math.min(innerHeight - 80, 560);
  const x0 = (innerWidth - w) / 2, y0 = (innerHeight - h) / 2;
  ctx.fillStyle = PALETTE.overlay; ctx.fillRect(x0, y0, w, h);
  ctx.textAlign = "left"; ctx.textBaseline = "top"; ctx.fillStyle = PALETTE.text;
  ctx.font = "34px system-ui, sans-serif"; ctx.fillText(text("result"), x0 + 24, y0 + 18);
  let top = y0 + 76;
  if (result.profile) {
    top += 20; // the legend above the chart
    const ch = result.indicators ? h * 0.38 : h - 130;
    drawProfile(result.profile, x0 + 24, top, w - 48, ch);
    top += ch + 24;
  }
  if (result.indicators) drawIndicators(result.indicators, x0 + 24, top, w - 48);
}

function drawProfile(profile, x, y, w, h) {
  const all = SIDES.flatMap((s) => [...profile[s].speed_mm_s, ...(profile[s].desired_mm_s || [])]);
  const top = Math.max(1, ...all.filter(Number.isFinite));
  const tEnd = Math.max(...SIDES.map((s) => profile[s].t_s[profile[s].t_s.length - 1] || 1));
  const curve = (t, v, colour, width, dash = []) => {
    ctx.beginPath();
    t.forEach((ti, i) => {
      const q = [x + (ti / tEnd) * w, y + h - (v[i] / top) * h];
      i ? ctx.lineTo(q[0], q[1]) : ctx.moveTo(q[0], q[1]);
    });
    ctx.setLineDash(dash); ctx.lineWidth = width; ctx.strokeStyle = colour; ctx.stroke();
    ctx.setLineDash([]);
  };
  ctx.strokeStyle = PALETTE.boundary; ctx.lineWidth = 1; ctx.strokeRect(x, y, w, h);
  const desired = profile.left.desired_mm_s;
  if (desired) curve(profile.left.t_s, desired, PALETTE.desired, 4, [14, 10]);
  for (const s of SIDES) curve(profile[s].t_s, profile[s].speed_mm_s, PALETTE[s], 5);
  ctx.font = "22px system-ui, sans-serif"; ctx.fillStyle = PALETTE.dim; ctx.textAlign = "right";
  ctx.fillText(`${text("speed")}: — ${text("you")}   - - ${text("target")}`, x + w - 8, y - 30);
  ctx.textAlign = "left";
}

function drawIndicators(indicators, x, y, w) {
  const col = w / 2;
  SIDES.forEach((side, j) => {
    const cx = x + j * col;
    ctx.font = "24px system-ui, sans-serif"; ctx.fillStyle = PALETTE[side];
    ctx.fillText(text(side), cx, y);
    indicators[side].forEach((ind, i) => {
      const yy = y + 36 + i * 44, bw = col - 200;
      ctx.fillStyle = PALETTE.text; ctx.font = "20px system-ui, sans-serif";
      ctx.fillText(text(ind.name), cx, yy);
      ctx.strokeStyle = PALETTE.boundary; ctx.lineWidth = 2; ctx.strokeRect(cx + 170, yy, bw, 22);
      if (ind.closeness !== null) {
        ctx.fillStyle = PALETTE[side]; ctx.fillRect(cx + 170, yy, (bw * ind.closeness) / 100, 22);
      }
    });
  });
}

function screenNow() {
  if (state.refused !== null) return "refused";
  if (state.link !== "open") return state.link === "lost" ? "reconnecting" : "connecting";
  const status = state.status.status;
  if (status === "finished" || status === "aborted") return status;
  if (status !== "running") return "waiting";
  const machine = state.frame ? state.frame.state : null;
  if (machine === "paused") return "paused";
  if (machine === "fault") return "stopped";
  if (state.countdown && Date.now() < state.countdown.until_ms) return "countdown";
  if (state.result) return "result";
  return "task";
}

function draw() {
  ctx.fillStyle = PALETTE.background; ctx.fillRect(0, 0, innerWidth, innerHeight);
  const screen = screenNow();
  if (screen !== shown.screen) {
    shown.screen = screen;
    shown.history.push({ screen, at_ms: Date.now() });
  }
  if (["task", "countdown", "result", "paused", "stopped"].includes(screen)) drawTask();
  switch (screen) {
    case "refused": screenMessage(text("refused"), state.refused); break;
    case "connecting": screenMessage(text("connecting")); break;
    case "reconnecting": screenMessage(text("reconnecting")); break;
    case "waiting": screenMessage(text("waiting")); break;
    case "finished": screenMessage(text("finished"), text("finished_next")); break;
    case "aborted": screenMessage(text("aborted"), text("aborted_next")); break;
    case "paused": screenMessage(text("paused"), text("paused_next")); break;
    case "stopped": screenMessage(text("stopped"), text("stopped_next")); break;
    case "countdown": {
      const left = Math.ceil((state.countdown.until_ms - Date.now()) / 1000);
      ctx.fillStyle = "rgba(0, 0, 0, 0.6)"; ctx.fillRect(0, 0, innerWidth, innerHeight);
      words([String(left), text("get_ready")], innerHeight / 2 - 60, [160, 40]);
      break;
    }
    case "result": drawResult(state.result); break;
  }
}

function tick() {
  draw();
  const frame = state.frame;
  const drawn = (performance.timeOrigin + performance.now()) / 1000;
  if (frame && frame.seq !== state.acked) {
    state.acked = frame.seq;
    state.ackedAt = drawn;
    shown.frames += 1;
    shown.latencies.push(drawn - frame.tick_unix_s);
    if (shown.latencies.length > 40000) shown.latencies.splice(0, 20000); // the latest kept
    send({ type: "ack", seq: frame.seq, drawn_unix_s: drawn });
  } else if (drawn - (state.ackedAt || 0) > 0.1) { // drawing, with no new frame to show
    state.ackedAt = drawn;
    send({ type: "ack", seq: 0, drawn_unix_s: drawn });
  }
  requestAnimationFrame(tick);
}

// Full screen on the subject's monitor: a double-click or the F key (a browser allows it only
// on a user's gesture), again to leave.
function toggleFullscreen() {
  if (document.fullscreenElement) document.exitFullscreen().catch(() => {});
  else document.documentElement.requestFullscreen().catch(() => {});
}
addEventListener("dblclick", toggleFullscreen);
addEventListener("keydown", (event) => { if (event.key === "f" || event.key === "F") toggleFullscreen(); });
addEventListener("resize", resize);
loadStrings().finally(() => { connect(); requestAnimationFrame(tick); });
