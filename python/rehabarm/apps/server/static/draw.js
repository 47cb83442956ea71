// Canvas drawing for the dashboard: the table seen from above and simple line charts.
// Device frame in millimetres: x to the subject's right (screen right), y towards the subject
// (screen down), so the subject sits at the bottom edge, as the therapist stands facing them.

export const COLORS = {
  left: "#1f5fa8", right: "#c05a00", boundary: "#6b7885", fill: "#e8edf2", human: "#1f5fa8",
  rep: "#c4151c", target: "#1e7d3a", handle: "#1d232b", grid: "#e3e7eb", ink: "#1d232b",
};
const NEWTON_MM = 4; // arrow length per newton of force on the plane view

/** A mm -> pixel map of the plane that fits `boundaries` (lists of [x, y] mm) into `canvas`. */
export function planeTransform(canvas, boundaries, marginPx = 28) {
  let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
  for (const poly of boundaries) {
    for (const [x, y] of poly) {
      x0 = Math.min(x0, x); x1 = Math.max(x1, x); y0 = Math.min(y0, y); y1 = Math.max(y1, y);
    }
  }
  if (!Number.isFinite(x0)) { x0 = -800; x1 = 800; y0 = -200; y1 = 600; }
  const pad = 60; // mm around the workspaces, room for handles and arrows
  x0 -= pad; x1 += pad; y0 -= pad; y1 += pad;
  const scale = Math.min((canvas.width - 2 * marginPx) / (x1 - x0),
    (canvas.height - 2 * marginPx) / (y1 - y0));
  const ox = (canvas.width - scale * (x1 - x0)) / 2 - scale * x0;
  const oy = (canvas.height - scale * (y1 - y0)) / 2 - scale * y0;
  return { scale, px: (x, y) => [ox + scale * x, oy + scale * y] };
}

function polygon(ctx, tf, points) {
  ctx.beginPath();
  points.forEach(([x, y], i) => {
    const [u, v] = tf.px(x, y);
    if (i === 0) ctx.moveTo(u, v); else ctx.lineTo(u, v);
  });
  ctx.closePath();
}

function dot(ctx, tf, [x, y], radiusPx, color, fill = true) {
  const [u, v] = tf.px(x, y);
  ctx.beginPath();
  ctx.arc(u, v, radiusPx, 0, 2 * Math.PI);
  if (fill) { ctx.fillStyle = color; ctx.fill(); }
  ctx.strokeStyle = color; ctx.lineWidth = 2; ctx.stroke();
}

function arrow(ctx, tf, [x, y], [fx, fy], color) {
  const [u0, v0] = tf.px(x, y);
  const [u1, v1] = tf.px(x + NEWTON_MM * fx, y + NEWTON_MM * fy);
  const len = Math.hypot(u1 - u0, v1 - v0);
  if (!(len > 1)) return;
  const a = Math.atan2(v1 - v0, u1 - u0), head = Math.min(10, 0.4 * len);
  ctx.strokeStyle = color; ctx.fillStyle = color; ctx.lineWidth = 3;
  ctx.beginPath(); ctx.moveTo(u0, v0); ctx.lineTo(u1, v1); ctx.stroke();
  ctx.beginPath(); ctx.moveTo(u1, v1);
  ctx.lineTo(u1 - head * Math.cos(a - 0.4), v1 - head * Math.sin(a - 0.4));
  ctx.lineTo(u1 - head * Math.cos(a + 0.4), v1 - head * Math.sin(a + 0.4));
  ctx.closePath(); ctx.fill();
}

function label(ctx, text, u, v, color = COLORS.ink, align = "center") {
  ctx.fillStyle = color; ctx.font = "15px system-ui, sans-serif"; ctx.textAlign = align;
  ctx.fillText(text, u, v);
}

/** Clears `canvas` and draws the two workspaces (and the paper's targets, when given).
 * `spaces` = {left: {boundary_mm}, right: {boundary_mm}}; returns the transform used. */
export function drawWorkspaces(canvas, spaces, targets = null) {
  const ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  const sides = ["left", "right"].filter((s) => spaces && spaces[s]);
  const tf = planeTransform(canvas, sides.map((s) => spaces[s].boundary_mm));
  // the table's centre lines (the device frame's axes)
  ctx.strokeStyle = COLORS.grid; ctx.lineWidth = 1;
  const [cu, cv] = tf.px(0, 0);
  ctx.beginPath(); ctx.moveTo(cu, 0); ctx.lineTo(cu, canvas.height);
  ctx.moveTo(0, cv); ctx.lineTo(canvas.width, cv); ctx.stroke();
  for (const side of sides) {
    const poly = spaces[side].boundary_mm;
    polygon(ctx, tf, poly);
    ctx.fillStyle = COLORS.fill; ctx.fill();
    ctx.strokeStyle = COLORS.boundary; ctx.lineWidth = 2.5; ctx.stroke();
    const top = poly.reduce((a, p) => (p[1] < a[1] ? p : a), poly[0]);
    const [u, v] = tf.px(...top);
    label(ctx, `${side} handle`, u, v - 8, COLORS[side]);
  }
  if (targets) {
    for (const side of sides) {
      for (const [i, p] of (targets[side] || []).entries()) {
        dot(ctx, tf, p, 6, COLORS.target);
        const [u, v] = tf.px(...p);
        label(ctx, `T${i + 1}`, u + 10, v + 5, COLORS.target, "left");
      }
    }
  }
  label(ctx, "subject ↓", canvas.width / 2, canvas.height - 8, "#5d6875");
  return tf;
}

/** Draws one frame of the live view over a prepared background (`base`, a canvas of the same
 * size holding drawWorkspaces' picture, with its transform `tf`). `trails` holds recent
 * positions per side. */
export function drawLive(canvas, base, tf, frame, trails) {
  const ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  if (base) ctx.drawImage(base, 0, 0);
  if (!frame || !tf) return;
  for (const side of ["left", "right"]) {
    const s = frame.sides[side];
    const trail = trails[side] || [];
    if (trail.length > 1) {
      ctx.strokeStyle = COLORS[side]; ctx.globalAlpha = 0.35; ctx.lineWidth = 2;
      polyline(ctx, trail.map(([x, y]) => tf.px(x, y)));
      ctx.globalAlpha = 1;
    }
    if (s.target_mm) {
      dot(ctx, tf, s.target_mm, 12, COLORS.target, false);
      dot(ctx, tf, s.target_mm, 3, COLORS.target);
    }
    const p = [s.x_mm, s.y_mm];
    arrow(ctx, tf, p, s.f_human_n, COLORS.human);
    arrow(ctx, tf, p, s.f_rep_n, COLORS.rep);
    dot(ctx, tf, p, 8, s.inside ? COLORS.handle : COLORS.rep);
  }
}

function polyline(ctx, pixels) {
  ctx.beginPath();
  pixels.forEach(([u, v], i) => (i === 0 ? ctx.moveTo(u, v) : ctx.lineTo(u, v)));
  ctx.stroke();
}

function niceStep(span, count) {
  const raw = span / Math.max(count, 1), mag = 10 ** Math.floor(Math.log10(raw));
  return [1, 2, 2.5, 5, 10].map((m) => m * mag).find((s) => s >= raw) || raw;
}

/** A line chart. `series` = [{x: [...], y: [...], color, dash?, points?, label}], nulls are
 * gaps; `opts` = {xLabel, yLabel, yMin?, integerX?}. Returns the number of points drawn. */
export function lineChart(canvas, series, opts = {}) {
  const ctx = canvas.getContext("2d");
  const W = canvas.width, H = canvas.height, L = 62, R = 12, T = 36, B = 40;
  ctx.clearRect(0, 0, W, H);
  const xs = [], ys = [];
  for (const s of series) {
    s.x.forEach((x, i) => {
      if (x !== null && s.y[i] !== null && Number.isFinite(s.y[i])) { xs.push(x); ys.push(s.y[i]); }
    });
  }
  ctx.strokeStyle = "#9aa5b1"; ctx.lineWidth = 1;
  ctx.strokeRect(L, T, W - L - R, H - T - B);
  label(ctx, opts.yLabel || "", 4, 13, "#5d6875", "left");
  label(ctx, opts.xLabel || "", (L + W - R) / 2, H - 4, "#5d6875");
  if (xs.length === 0) {
    label(ctx, "no data yet", (L + W - R) / 2, (T + H - B) / 2, "#5d6875");
    return 0;
  }
  let x0 = Math.min(...xs), x1 = Math.max(...xs);
  let y0 = opts.yMin ?? Math.min(...ys), y1 = Math.max(...ys);
  if (x1 === x0) { x0 -= 1; x1 += 1; }
  if (y1 === y0) { const d = y0 === 0 ? 1 : Math.abs(y0) * 0.2; y0 -= d; y1 += d; }
  y1 += 0.05 * (y1 - y0);
  const u = (x) => L + ((x - x0) / (x1 - x0)) * (W - L - R);
  const v = (y) => H - B - ((y - y0) / (y1 - y0)) * (H - T - B);
  ctx.font = "13px system-ui, sans-serif"; ctx.fillStyle = "#5d6875";
  const ys_ = niceStep(y1 - y0, 5);
  ctx.textAlign = "right";
  for (let y = Math.ceil(y0 / ys_) * ys_; y <= y1; y += ys_) {
    ctx.strokeStyle = COLORS.grid; ctx.beginPath(); ctx.moveTo(L, v(y)); ctx.lineTo(W - R, v(y)); ctx.stroke();
    ctx.fillText(+y.toPrecision(4) + "", L - 6, v(y) + 4);
  }
  const xs_ = opts.integerX ? Math.max(1, Math.round(niceStep(x1 - x0, 8))) : niceStep(x1 - x0, 8);
  ctx.textAlign = "center";
  for (let x = Math.ceil(x0 / xs_) * xs_; x <= x1; x += xs_) ctx.fillText(+x.toPrecision(4) + "", u(x), H - B + 16);
  let drawn = 0, legendX = L + 8;
  for (const s of series) {
    ctx.strokeStyle = s.color; ctx.fillStyle = s.color; ctx.lineWidth = 2;
    ctx.setLineDash(s.dash ? [6, 4] : []);
    ctx.beginPath();
    let pen = false;
    s.x.forEach((x, i) => {
      const y = s.y[i];
      if (x === null || y === null || !Number.isFinite(y)) { pen = false; return; }
      if (pen) ctx.lineTo(u(x), v(y)); else ctx.moveTo(u(x), v(y));
      pen = true; drawn += 1;
    });
    ctx.stroke();
    ctx.setLineDash([]);
    if (s.points) {
      s.x.forEach((x, i) => {
        const y = s.y[i];
        if (x === null || y === null || !Number.isFinite(y)) return;
        ctx.beginPath(); ctx.arc(u(x), v(y), 3, 0, 2 * Math.PI); ctx.fill();
      });
    }
    if (s.label) {
      ctx.textAlign = "left"; ctx.font = "13px system-ui, sans-serif";
      if (s.dash) { for (let i = 0; i < 14; i += 6) ctx.fillRect(legendX + i, T - 12, 4, 3); }
      else ctx.fillRect(legendX, T - 12, 14, 3);
      ctx.fillText(s.label, legendX + 18, T - 7);
      legendX += 24 + ctx.measureText(s.label).width + 14;
    }
  }
  return drawn;
}
