// Canvas drawing, by hand: the top-down map (live, and a run's trajectory), the paper's Figure 4
// timeline, the Figure 3 bars; the live view is drawn at the next frame.
import { $, num } from './dom.js';
import { live, names, nowT, page, windowSeconds } from './live.js';

export const TIMELINE_MAX_ROWS = 30; // more members than this: the most active ones
const ACTIONS = ['forward', 'left', 'right', 'backward'];  // top to bottom in a timeline row
const ACTION_COLOUR = { forward: '#2a7', backward: '#c33', left: '#35a', right: '#e80' };
const AGGREGATOR_COLOURS = ['#35a', '#e80', '#2a7', '#c33', '#86b', '#099', '#a63'];

const dpr = () => window.devicePixelRatio || 1;

// Sizes the canvas's backing store to its CSS box (height in CSS px, or from its CSS) and
// returns a context drawing in CSS pixels, or null while the canvas is not laid out.
function prepare(canvas, cssHeight) {
  if (cssHeight !== undefined) canvas.style.height = cssHeight + 'px';
  const w = canvas.clientWidth, h = canvas.clientHeight;
  if (w === 0 || h === 0) return null;
  const r = dpr();
  if (canvas.width !== Math.round(w * r) || canvas.height !== Math.round(h * r)) {
    canvas.width = Math.round(w * r);
    canvas.height = Math.round(h * r);
  }
  const ctx = canvas.getContext('2d');
  ctx.setTransform(r, 0, 0, r, 0, 0);
  ctx.clearRect(0, 0, w, h);
  ctx.font = '12px system-ui, sans-serif';
  ctx.textBaseline = 'middle';
  return { ctx, w, h };
}

function emptyNote(ctx, w, h, text) {
  ctx.fillStyle = '#888';
  ctx.textAlign = 'center';
  ctx.fillText(text, w / 2, h / 2);
  ctx.textAlign = 'left';
}

// The arena's bounds in metres: the interior, widened by anything drawn outside it.
function arenaBounds(geo, extra) {
  let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
  const add = (x, y) => {
    if (!num(x) || !num(y)) return;
    x0 = Math.min(x0, x); x1 = Math.max(x1, x);
    y0 = Math.min(y0, y); y1 = Math.max(y1, y);
  };
  if (geo && geo.interior) { add(geo.interior.x0, geo.interior.y0); add(geo.interior.x1, geo.interior.y1); }
  if (geo && Array.isArray(geo.path)) for (const [x, y] of geo.path) add(x, y);
  if (geo && Array.isArray(geo.rings)) for (const r of geo.rings) add(r.x, r.y);
  for (const [x, y] of extra || []) add(x, y);
  if (!Number.isFinite(x0)) return { x0: -5, y0: -5, x1: 5, y1: 5 };
  if (x1 - x0 < 1) { x0 -= 1; x1 += 1; }
  if (y1 - y0 < 1) { y0 -= 1; y1 += 1; }
  return { x0, y0, x1, y1 };
}

// Sets the map canvas's CSS aspect ratio to the arena's (within limits: a long corridor
// should not make a sliver).
function setAspect(canvas, b) {
  const ratio = Math.max(0.6, Math.min(3, (b.x1 - b.x0) / (b.y1 - b.y0)));
  const want = ratio.toFixed(3);
  if (canvas.dataset.aspect !== want) {
    canvas.dataset.aspect = want;
    canvas.style.aspectRatio = want;
  }
}

// Draws a scenario top-down: x to the right, y up, yaw counter-clockwise from +x.
// o: {walls, trail: [[t,x,y]...], drone, nextRing, timeColour (trail light to dark), marks}.
// Returns the number of trail points drawn.
export function drawArena(canvas, geo, o) {
  const extra = [];
  for (const w of o.walls || []) extra.push([w.x0, w.y0], [w.x1, w.y1]);
  const b = arenaBounds(geo, extra);
  setAspect(canvas, b);
  const p = prepare(canvas);
  if (!p) return 0;
  const { ctx, w, h } = p;
  const margin = 14;
  const s = Math.min((w - 2 * margin) / (b.x1 - b.x0), (h - 2 * margin) / (b.y1 - b.y0));
  const ox = (w - s * (b.x1 - b.x0)) / 2, oy = (h - s * (b.y1 - b.y0)) / 2;
  const X = (x) => ox + (x - b.x0) * s;
  const Y = (y) => oy + (b.y1 - y) * s;
  ctx.fillStyle = '#fbfbfd';
  ctx.fillRect(0, 0, w, h);
  if (!geo) { emptyNote(ctx, w, h, 'no scenario yet'); return 0; }
  const rect = (r) => [X(Math.min(r.x0, r.x1)), Y(Math.max(r.y0, r.y1)), Math.abs(r.x1 - r.x0) * s,
                       Math.abs(r.y1 - r.y0) * s];
  if (geo.interior) {
    ctx.fillStyle = '#fff';
    ctx.fillRect(...rect(geo.interior));
    ctx.strokeStyle = '#556';
    ctx.lineWidth = 2;
    ctx.strokeRect(...rect(geo.interior));
    // A metre grid, faint, so distances can be read off.
    ctx.strokeStyle = '#eef';
    ctx.lineWidth = 1;
    ctx.beginPath();
    const i = geo.interior;
    for (let x = Math.ceil(Math.min(i.x0, i.x1)); x <= Math.max(i.x0, i.x1); x++) {
      ctx.moveTo(X(x), Y(i.y0)); ctx.lineTo(X(x), Y(i.y1));
    }
    for (let y = Math.ceil(Math.min(i.y0, i.y1)); y <= Math.max(i.y0, i.y1); y++) {
      ctx.moveTo(X(i.x0), Y(y)); ctx.lineTo(X(i.x1), Y(y));
    }
    ctx.stroke();
  }
  for (const t of geo.triggers || []) {
    if (!geo.interior || !num(t.x0) || !num(t.x1)) continue;
    ctx.fillStyle = 'rgba(170, 51, 204, 0.07)';
    ctx.fillRect(X(Math.min(t.x0, t.x1)), Y(Math.max(geo.interior.y0, geo.interior.y1)),
                 Math.abs(t.x1 - t.x0) * s, Math.abs(geo.interior.y1 - geo.interior.y0) * s);
  }
  if (Array.isArray(geo.path) && geo.path.length > 1) {
    ctx.strokeStyle = '#bbc';
    ctx.lineWidth = 1.5;
    ctx.setLineDash([5, 4]);
    ctx.beginPath();
    geo.path.forEach(([x, y], k) => (k ? ctx.lineTo(X(x), Y(y)) : ctx.moveTo(X(x), Y(y))));
    if (geo.path_closed) ctx.closePath();
    ctx.stroke();
    ctx.setLineDash([]);
  }
  if (geo.goal_region) {
    ctx.fillStyle = 'rgba(230, 180, 0, 0.25)';
    ctx.fillRect(...rect(geo.goal_region));
    ctx.strokeStyle = '#c90';
    ctx.strokeRect(...rect(geo.goal_region));
  }
  if (geo.goal && num(geo.goal.x)) {
    ctx.fillStyle = '#eb0';
    ctx.strokeStyle = '#960';
    ctx.beginPath();
    ctx.arc(X(geo.goal.x), Y(geo.goal.y), 7, 0, 2 * Math.PI);
    ctx.fill();
    ctx.stroke();
  }
  if (geo.start && num(geo.start.x)) {
    ctx.strokeStyle = '#888';
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    ctx.arc(X(geo.start.x), Y(geo.start.y), 5, 0, 2 * Math.PI);
    ctx.stroke();
  }
  // A ring stands upright: seen from above it is a bar across its direction of passage.
  const radius = num(geo.ring_radius_m) ? geo.ring_radius_m : 0.75;
  for (const r of geo.rings || []) {
    const next = o.nextRing !== null && o.nextRing !== undefined && r.id === o.nextRing;
    const yaw = r.yaw || 0;
    const px = -Math.sin(yaw) * radius, py = Math.cos(yaw) * radius;
    ctx.strokeStyle = next ? '#1b5' : '#9c9';
    ctx.lineWidth = next ? 5 : 3;
    ctx.beginPath();
    ctx.moveTo(X(r.x - px), Y(r.y - py));
    ctx.lineTo(X(r.x + px), Y(r.y + py));
    ctx.stroke();
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    ctx.moveTo(X(r.x), Y(r.y));
    ctx.lineTo(X(r.x + Math.cos(yaw) * radius * 0.6), Y(r.y + Math.sin(yaw) * radius * 0.6));
    ctx.stroke();
    ctx.fillStyle = next ? '#1b5' : '#797';
    ctx.fillText(String(r.id), X(r.x + px) + 4, Y(r.y + py) - 6);
  }
  ctx.strokeStyle = '#a3c';
  ctx.lineWidth = 4;
  ctx.lineCap = 'round';
  for (const wall of o.walls || []) {
    ctx.beginPath();
    ctx.moveTo(X(wall.x0), Y(wall.y0));
    ctx.lineTo(X(wall.x1), Y(wall.y1));
    ctx.stroke();
  }
  ctx.lineCap = 'butt';
  const trail = o.trail || [];
  if (trail.length > 1) {
    ctx.lineWidth = 2;
    if (o.timeColour) {
      const tFirst = trail[0][0], span = Math.max(1e-6, trail[trail.length - 1][0] - tFirst);
      for (let k = 1; k < trail.length; k++) {
        const f = (trail[k][0] - tFirst) / span;
        ctx.strokeStyle = `hsl(220, 60%, ${Math.round(80 - 55 * f)}%)`;
        ctx.beginPath();
        ctx.moveTo(X(trail[k - 1][1]), Y(trail[k - 1][2]));
        ctx.lineTo(X(trail[k][1]), Y(trail[k][2]));
        ctx.stroke();
      }
    } else {
      ctx.strokeStyle = 'rgba(51, 85, 170, 0.75)';
      ctx.beginPath();
      trail.forEach((pt, k) => (k ? ctx.lineTo(X(pt[1]), Y(pt[2])) : ctx.moveTo(X(pt[1]), Y(pt[2]))));
      ctx.stroke();
    }
  }
  for (const m of o.marks || []) {
    ctx.fillStyle = m.colour;
    ctx.beginPath();
    ctx.arc(X(m.x), Y(m.y), 3.5, 0, 2 * Math.PI);
    ctx.fill();
  }
  const d = o.drone;
  if (d && num(d.x) && num(d.y)) {
    const yaw = d.yaw || 0;
    const cx = X(d.x), cy = Y(d.y);
    const c = Math.cos(yaw), sn = -Math.sin(yaw);  // canvas y points down
    const pt = (f, l) => [cx + c * f - sn * l, cy + sn * f + c * l];
    ctx.fillStyle = '#f80';
    ctx.strokeStyle = '#222';
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    ctx.moveTo(...pt(12, 0));
    ctx.lineTo(...pt(-7, 7));
    ctx.lineTo(...pt(-3, 0));
    ctx.lineTo(...pt(-7, -7));
    ctx.closePath();
    ctx.fill();
    ctx.stroke();
  }
  return trail.length > 1 ? trail.length : 0;
}

// The paper's Figure 4: one row per member with a mark per vote (its lane and colour by
// action), one row of the executed decision (forward/backward above, left/right below), the
// leader's spans shaded. Returns the number of votes drawn.
// f: {t0, t1, rows: [{member, label}], votes, decisions, leaderSpans, markT, now (the last
// decision holds until then), lastHoldS (or at most this long)}
export function drawTimeline(canvas, f) {
  const rowH = 18, top = 6, axisH = 20;
  const height = top + (f.rows.length + 1) * rowH + 6 + axisH;
  const p = prepare(canvas, height);
  if (!p) return 0;
  const { ctx, w } = p;
  ctx.font = 'bold 12px system-ui, sans-serif';
  let labelW = ctx.measureText('decision').width + 12;
  ctx.font = '12px system-ui, sans-serif';
  for (const r of f.rows) labelW = Math.max(labelW, ctx.measureText(r.label).width + 12);
  labelW = Math.min(labelW, Math.max(80, w * 0.25));
  const plotW = Math.max(10, w - labelW - 18);  // room for the last tick's label
  const span = Math.max(1e-6, f.t1 - f.t0);
  const X = (t) => labelW + ((t - f.t0) / span) * plotW;
  const rowIndex = new Map(f.rows.map((r, k) => [r.member, k]));
  const rowY = (k) => top + k * rowH;
  const decisionY = rowY(f.rows.length) + 6;

  // Rows: stripes, the leader's spans, labels.
  f.rows.forEach((r, k) => {
    ctx.fillStyle = k % 2 ? '#f6f7fa' : '#fff';
    ctx.fillRect(labelW, rowY(k), plotW, rowH);
  });
  ctx.fillStyle = 'rgba(255, 200, 40, 0.35)';
  for (const sp of f.leaderSpans || []) {
    const k = rowIndex.get(sp.member);
    if (k === undefined) continue;
    const a = Math.max(f.t0, sp.t0), b = Math.min(f.t1, sp.t1 === null ? f.now ?? f.t1 : sp.t1);
    if (b > a) ctx.fillRect(X(a), rowY(k), X(b) - X(a), rowH);
  }
  ctx.textAlign = 'right';
  ctx.fillStyle = '#333';
  f.rows.forEach((r, k) => {
    let label = r.label;
    while (label.length > 3 && ctx.measureText(label).width > labelW - 10) label = label.slice(0, -2) + '…';
    ctx.fillText(label, labelW - 6, rowY(k) + rowH / 2);
  });
  ctx.font = 'bold 12px system-ui, sans-serif';
  ctx.fillText('decision', labelW - 6, decisionY + rowH / 2);
  ctx.font = '12px system-ui, sans-serif';
  ctx.textAlign = 'left';

  // Votes.
  const lane = (rowH - 2) / ACTIONS.length;
  let drawn = 0;
  const perRow = {};  // label -> votes drawn on its row (for the tests: canvas.dataset.rows)
  for (const [t, member, action] of f.votes) {
    const k = rowIndex.get(member);
    const a = ACTIONS.indexOf(action);
    if (k === undefined || a < 0 || t < f.t0 || t > f.t1) continue;
    ctx.fillStyle = ACTION_COLOUR[action];
    ctx.fillRect(X(t) - 1, rowY(k) + 1 + a * lane, 3, lane - 0.5);
    drawn++;
    perRow[f.rows[k].label] = (perRow[f.rows[k].label] || 0) + 1;
  }
  canvas.dataset.rows = JSON.stringify(perRow);

  // Decisions: each holds until the next.
  ctx.fillStyle = '#eef0f4';
  ctx.fillRect(labelW, decisionY, plotW, rowH);
  const ds = f.decisions;
  for (let k = 0; k < ds.length; k++) {
    const [t, linear, angular] = ds[k];
    const end = k + 1 < ds.length ? ds[k + 1][0] : Math.min(f.t1, f.now ?? f.t1, t + (f.lastHoldS ?? Infinity));
    const a = Math.max(f.t0, t), b = Math.min(f.t1, end);
    if (b <= a) continue;
    const x = X(a), wd = Math.max(1, X(b) - X(a));
    if (linear) {
      ctx.fillStyle = ACTION_COLOUR[linear > 0 ? 'forward' : 'backward'];
      ctx.fillRect(x, decisionY + 1, wd, rowH / 2 - 1);
    }
    if (angular) {
      ctx.fillStyle = ACTION_COLOUR[angular > 0 ? 'left' : 'right'];
      ctx.fillRect(x, decisionY + rowH / 2, wd, rowH / 2 - 1);
    }
  }

  // The time axis, in run seconds.
  const axisY = decisionY + rowH + 4;
  ctx.strokeStyle = '#999';
  ctx.lineWidth = 1;
  ctx.beginPath();
  ctx.moveTo(labelW, axisY);
  ctx.lineTo(labelW + plotW, axisY);
  ctx.stroke();
  const step = [1, 2, 5, 10, 15, 30, 60, 120, 300].find((st) => (st / span) * plotW >= 60) || 600;
  ctx.fillStyle = '#666';
  ctx.textAlign = 'center';
  for (let t = Math.ceil(f.t0 / step) * step; t <= f.t1 + 1e-9; t += step) {
    ctx.beginPath();
    ctx.moveTo(X(t), axisY);
    ctx.lineTo(X(t), axisY + 4);
    ctx.stroke();
    ctx.fillText(`${Math.round(t)} s`, X(t), axisY + 12);
  }
  ctx.textAlign = 'left';
  if (num(f.now) && f.now < f.t1 - 0.5) {  // early in a live run: where "now" is
    ctx.strokeStyle = '#bbb';
    ctx.beginPath();
    ctx.moveTo(X(f.now), top);
    ctx.lineTo(X(f.now), axisY);
    ctx.stroke();
  }
  if (num(f.markT) && f.markT >= f.t0 && f.markT <= f.t1) {
    ctx.strokeStyle = '#c33';
    ctx.setLineDash([4, 3]);
    ctx.beginPath();
    ctx.moveTo(X(f.markT), top);
    ctx.lineTo(X(f.markT), axisY);
    ctx.stroke();
    ctx.setLineDash([]);
  }
  if (!f.rows.length) emptyNote(ctx, w, top + rowH / 2 + 4, 'no votes in this window');
  return drawn;
}

// The rows of the live timeline: members flying, members who voted in the window, the leader;
// at most TIMELINE_MAX_ROWS (the most active), in member order.
function liveRows(t0) {
  const count = new Map();
  for (const v of live.votes) if (v[0] >= t0) count.set(v[1], (count.get(v[1]) || 0) + 1);
  const members = new Set(count.keys());
  for (const c of live.crowd) if (c.phase === 'flying' || c.phase === 'away') members.add(c.member);
  if (live.leader !== null && live.leader !== undefined) members.add(live.leader);
  let list = Array.from(members);
  if (list.length > TIMELINE_MAX_ROWS) {
    list.sort((a, b) => (count.get(b) || 0) - (count.get(a) || 0) || (b === live.leader) - (a === live.leader));
    list = list.slice(0, TIMELINE_MAX_ROWS);
  }
  list.sort((a, b) => a - b);
  return list.map((m) => ({ member: m, label: names.get(m) || 'member ' + m }));
}

function drawLive() {
  const geo = live.scenario;
  drawArena($('map'), geo, {
    walls: live.walls, trail: live.trail, drone: live.drone,
    nextRing: live.run && live.run.progress ? live.run.progress.next_ring : null,
  });
  const canvas = $('timeline');
  // The window ends now; early in a run it starts at 0 and fills from the left.
  const t0 = Math.max(0, nowT() - windowSeconds()), t1 = t0 + windowSeconds();
  const rows = liveRows(t0);
  const drawn = drawTimeline(canvas, {
    t0, t1, rows, votes: live.votes, decisions: live.decisions, leaderSpans: live.leaderSpans,
    now: nowT(),
  });
  canvas.dataset.votes = String(drawn);
  canvas.dataset.members = String(rows.length);
}

// Draws at the next frame, or within 200 ms where frames do not come (a background tab).
let drawPending = false;
export function scheduleDraw() {
  if (drawPending) return;
  drawPending = true;
  const run = () => {
    if (!drawPending) return;
    drawPending = false;
    drawLive();
  };
  requestAnimationFrame(run);
  setTimeout(run, 200);
}

// Figure 3: per metric, the mean ± 95% CI of each aggregator over the runs of this scenario,
// this run's value marked ◆ on its aggregator. Returns {bars, marked}: the bars drawn and the
// metrics where this run's value is marked.
export function drawBars(canvas, summary, run) {
  const counts = { bars: 0, marked: 0 };
  const width = canvas.clientWidth;
  if (!width) return counts;
  const cols = width >= 720 ? 3 : width >= 420 ? 2 : 1;
  const panelH = 170;
  const rows = Math.ceil(page.metrics.length / cols);
  const p = prepare(canvas, rows * panelH);
  if (!p) return counts;
  const { ctx, w } = p;
  const panelW = w / cols;
  const rowsOf = (summary || []).filter((s) => s.scenario === run.scenario);
  const aggs = [];
  for (const a of live.aggregators) if (rowsOf.some((s) => s.aggregator === a)) aggs.push(a);
  for (const s of rowsOf) if (!aggs.includes(s.aggregator)) aggs.push(s.aggregator);
  if (!aggs.includes(run.aggregator)) aggs.push(run.aggregator);
  const colour = (a) => AGGREGATOR_COLOURS[Math.max(0, live.aggregators.indexOf(a) >= 0
    ? live.aggregators.indexOf(a) : aggs.indexOf(a)) % AGGREGATOR_COLOURS.length];
  page.metrics.forEach((m, k) => {
    const px = (k % cols) * panelW, py = Math.floor(k / cols) * panelH;
    const left = px + 44, right = px + panelW - 10, topY = py + 26, bottom = py + panelH - 34;
    ctx.fillStyle = '#222';
    ctx.font = 'bold 12px system-ui, sans-serif';
    ctx.fillText(`${m.title}${m.unit ? ' (' + m.unit + ')' : ''}`, px + 8, py + 12);
    ctx.font = '12px system-ui, sans-serif';
    const entries = aggs.map((a) => rowsOf.find((s) => s.aggregator === a && s.metric === m.key) || null);
    const mine = run.metrics ? run.metrics[m.key] : null;
    let max = 0;
    for (const e of entries) {
      if (e && num(e.mean)) max = Math.max(max, e.mean + (num(e.ci95_half) ? e.ci95_half : 0));
    }
    if (num(mine)) max = Math.max(max, mine);
    if (max <= 0) max = 1;
    max *= 1.1;
    const Y = (v) => bottom - (v / max) * (bottom - topY);
    // Axis with three ticks.
    ctx.strokeStyle = '#bbb';
    ctx.fillStyle = '#666';
    ctx.textAlign = 'right';
    for (const f of [0, 0.5, 1]) {
      const v = max * f / 1.1;
      ctx.beginPath();
      ctx.moveTo(left - 3, Y(v));
      ctx.lineTo(right, Y(v));
      ctx.stroke();
      ctx.fillText(v >= 100 ? v.toFixed(0) : v >= 10 ? v.toFixed(1) : v.toFixed(2), left - 5, Y(v));
    }
    ctx.textAlign = 'center';
    const slot = (right - left) / Math.max(1, aggs.length);
    aggs.forEach((a, i) => {
      const cx = left + slot * (i + 0.5), bw = Math.min(36, slot * 0.6);
      const e = entries[i];
      if (e && num(e.mean)) {
        ctx.fillStyle = colour(a);
        ctx.globalAlpha = a === run.aggregator ? 0.9 : 0.55;
        ctx.fillRect(cx - bw / 2, Y(e.mean), bw, bottom - Y(e.mean));
        ctx.globalAlpha = 1;
        counts.bars++;
        if (num(e.ci95_half) && e.ci95_half > 0) {
          ctx.strokeStyle = '#222';
          ctx.lineWidth = 1.5;
          ctx.beginPath();
          const lo = Y(Math.max(0, e.mean - e.ci95_half)), hi = Y(e.mean + e.ci95_half);
          ctx.moveTo(cx, lo); ctx.lineTo(cx, hi);
          ctx.moveTo(cx - 5, lo); ctx.lineTo(cx + 5, lo);
          ctx.moveTo(cx - 5, hi); ctx.lineTo(cx + 5, hi);
          ctx.stroke();
          ctx.lineWidth = 1;
        }
      }
      if (a === run.aggregator && num(mine)) {
        const y = Y(mine);
        ctx.fillStyle = '#000';
        ctx.beginPath();
        ctx.moveTo(cx + bw / 2 + 7, y - 6); ctx.lineTo(cx + bw / 2 + 13, y);
        ctx.lineTo(cx + bw / 2 + 7, y + 6); ctx.lineTo(cx + bw / 2 + 1, y);
        ctx.closePath();
        ctx.fill();
        counts.marked++;
      }
      ctx.fillStyle = a === run.aggregator ? '#000' : '#444';
      ctx.font = (a === run.aggregator ? 'bold ' : '') + '11px system-ui, sans-serif';
      let label = a;
      while (label.length > 3 && ctx.measureText(label).width > slot - 2) label = label.slice(0, -2) + '…';
      ctx.fillText(label, cx, bottom + 10);
      ctx.font = '11px system-ui, sans-serif';
      ctx.fillStyle = '#888';
      ctx.fillText(e && num(e.n) ? `n=${e.n}` : 'n=0', cx, bottom + 23);
      ctx.font = '12px system-ui, sans-serif';
    });
    ctx.textAlign = 'left';
  });
  return counts;
}
