// The runs: their table (refreshed when a run begins or ends), a run's report (its map, the
// Figure 3 bars, its Figure 4) and its tables as CSV downloads.
import { $, clock, el, fmt, metricDigits, num, setText } from './dom.js';
import { RETRY_429_MS, isLeaving, request, tooMany } from './api.js';
import { page } from './live.js';
import { TIMELINE_MAX_ROWS, drawArena, drawBars, drawTimeline } from './charts.js';
import { buildMetricRows, renderRun } from './panels.js';

let runsData = null;
let report = null;  // the open run's /api/admin/run answer

let runsRefreshTimer = null;
export function refreshRunsSoon() {
  clearTimeout(runsRefreshTimer);
  runsRefreshTimer = setTimeout(loadRuns, 1500);
}


export async function loadRuns() {
  let res;
  try {
    res = await request('/api/admin/runs');
  } catch (e) {
    setText($('runs-message'), 'The runs could not be loaded: ' + e.message);
    return;
  }
  if (!res) { if (!isLeaving()) setTimeout(loadRuns, RETRY_429_MS); return; }
  if (!res.ok) { setText($('runs-message'), `The runs could not be loaded (HTTP ${res.status}).`); return; }
  try {
    runsData = await res.json();
  } catch (e) {
    setText($('runs-message'), 'The runs answer is not JSON.');
    return;
  }
  if (Array.isArray(runsData.metrics) && runsData.metrics.length) {
    const changed = JSON.stringify(runsData.metrics) !== JSON.stringify(page.metrics);
    page.metrics = runsData.metrics;
    if (changed) { buildMetricRows(); renderRun(); }
  }
  setText($('runs-message'), '');
  renderRuns();
  if (report) drawReport();
}

function renderRuns() {
  const table = $('runs');
  const head = el('tr', {}, ...['Run', 'Scenario', 'Aggregator', 'Mode', 'Outcome', 'Duration',
    'Votes', 'Voters', 'Decisions'].map((t) => el('th', { text: t })),
  ...page.metrics.map((m) => el('th', { class: 'num', text: m.unit ? `${m.title} (${m.unit})` : m.title })));
  table.tHead.replaceChildren(head);
  const runs = (runsData && runsData.runs) || [];
  const open = report ? report.run.id : null;
  const rows = runs.slice().reverse().map((r) => {
    const tr = el('tr', { tabindex: '0', class: r.id === open ? 'selected' : '',
      dataset: { run: String(r.id), outcome: r.outcome || '' } },
      el('td', { class: 'num', text: String(r.id) }), el('td', { text: r.scenario || '' }),
      el('td', { text: r.aggregator || '' }), el('td', { text: r.mode || '' }),
      el('td', { class: 'outcome', text: r.outcome || 'flying…' }),
      el('td', { class: 'num', text: clock(r.duration_s) }),
      el('td', { class: 'num votes', text: r.votes ?? '–' }),
      el('td', { class: 'num', text: r.voters ?? '–' }),
      el('td', { class: 'num', text: r.decisions ?? '–' }),
      ...page.metrics.map((m) => el('td', { class: 'num',
        text: fmt(r.metrics ? r.metrics[m.key] : null, metricDigits(m.key)) })));
    tr.addEventListener('click', () => openReport(r.id));
    tr.addEventListener('keydown', (ev) => { if (ev.key === 'Enter') openReport(r.id); });
    return tr;
  });
  if (!rows.length) rows.push(el('tr', {}, el('td', { colspan: String(9 + page.metrics.length),
    class: 'small', text: 'No runs in the database yet.' })));
  table.tBodies[0].replaceChildren(...rows);
}

async function openReport(id) {
  setText($('report-message'), '');
  let res;
  try {
    res = await request('/api/admin/run?id=' + encodeURIComponent(id));
  } catch (e) {
    setText($('runs-message'), `Run ${id} could not be loaded: ${e.message}`);
    return;
  }
  if (!res) return;
  if (!res.ok) {
    let why = `HTTP ${res.status}`;
    try { why = (await res.json()).error || why; } catch (e) { /* no JSON */ }
    setText($('runs-message'), `Run ${id} could not be loaded: ${why}`);
    return;
  }
  report = await res.json();
  for (const tr of $('runs').querySelectorAll('tr[data-run]')) {
    tr.classList.toggle('selected', tr.dataset.run === String(id));
  }
  const r = report.run;
  $('report').hidden = false;
  $('report').dataset.run = String(r.id);
  setText($('report-title'), `Run ${r.id}: ${r.scenario} · ${r.aggregator}`);
  setText($('report-facts'), [`outcome ${r.outcome || 'still flying'}`, `mode ${r.mode || '–'}`,
    `duration ${clock(r.duration_s)}`, `votes ${r.votes ?? '–'}`, `voters ${r.voters ?? '–'}`,
    `decisions ${r.decisions ?? '–'}`,
    `members ${(report.members || []).map((m) => m.name).join(', ') || '–'}`].join(' · '));
  drawReport();
  $('report').scrollIntoView({ block: 'start', behavior: 'smooth' });
}

function drawReport() {
  if (!report || $('report').hidden) return;
  const r = report.run;
  const trajectory = Array.isArray(report.trajectory) ? report.trajectory : [];
  const events = Array.isArray(report.events) ? report.events : [];
  // Walls and positions the events carry (a spawned wall, a ring passed at x/y), if any.
  const walls = [], marks = [];
  for (const e of events) {
    const d = e.data || {};
    if ([d.x0, d.y0, d.x1, d.y1].every(num)) walls.push(d);
    else if (num(d.x) && num(d.y)) marks.push({ x: d.x, y: d.y, colour: /ring/.test(e.kind) ? '#1b5' : '#c33' });
  }
  const last = trajectory.length ? trajectory[trajectory.length - 1] : null;
  // The counts drawn are kept on the canvases, for tests.
  $('report-map').dataset.points = String(drawArena($('report-map'), report.scenario, {
    walls, marks, trail: trajectory, timeColour: true,
    drone: last ? { x: last[1], y: last[2], yaw: last[3] } : null,
  }));
  const bars = drawBars($('report-bars'), runsData ? runsData.summary : [], r);
  $('report-bars').dataset.bars = String(bars.bars);
  $('report-bars').dataset.marked = String(bars.marked);
  // Figure 4 for the lab's window, else the first 30 s.
  const votes = Array.isArray(report.votes) ? report.votes : [];
  const decisions = Array.isArray(report.decisions) ? report.decisions : [];
  const f4 = report.figure4 || {};
  const t0 = num(f4.t0) ? f4.t0 : 0;
  const t1 = num(f4.t1) && f4.t1 > t0 ? f4.t1 : t0 + 30;
  const voted = new Set(votes.filter((v) => v[0] >= t0 && v[0] <= t1).map((v) => v[1]));
  const memberList = (report.members || []).filter((m) => voted.has(m.id) || (report.members.length <= 12));
  for (const m of voted) if (!memberList.some((x) => x.id === m)) memberList.push({ id: m, name: 'member ' + m });
  memberList.sort((a, b) => a.id - b.id);
  const canvas = $('report-timeline');
  const drawn = drawTimeline(canvas, {
    t0, t1,
    rows: memberList.slice(0, TIMELINE_MAX_ROWS)
      .map((m) => ({ member: m.id, label: m.name || 'member ' + m.id })),
    votes, decisions, leaderSpans: reportLeaderSpans(report), markT: f4.mark_t, lastHoldS: 1,
  });
  canvas.dataset.votes = String(drawn);
  setText($('report-timeline-caption'), `Figure 4: votes and the executed decision, ${t0.toFixed(0)}–` +
    `${t1.toFixed(0)} s` + (num(f4.mark_t) ? ` (dashed: ${f4.mark_t.toFixed(1)} s)` : '') + '.');
}

// The leader's spans of a stored run: report.leaders lists [t, member or null] where the
// leader changed (from the weights table, every 2 s).
function reportLeaderSpans(report) {
  const changes = Array.isArray(report.leaders) ? report.leaders : [];
  const end = report.run && num(report.run.duration_s) ? report.run.duration_s : Infinity;
  const spans = [];
  changes.forEach(([t, who], i) => {
    if (who === null || who === undefined) return;
    spans.push({ member: who, t0: t, t1: i + 1 < changes.length ? changes[i + 1][0] : end });
  });
  return spans;
}

// A CSV: fetched with the bearer header (a link cannot carry it) and saved from a blob.
async function download(table, button) {
  if (!report) return;
  const id = report.run.id;
  button.disabled = true;
  setText($('report-message'), `Downloading ${table}…`);
  try {
    const res = await request('/api/admin/export?run=' + encodeURIComponent(id) +
                              '&table=' + encodeURIComponent(table));
    if (!res) { setText($('report-message'), isLeaving() ? '' : tooMany()); return; }
    if (!res.ok) {
      let why = `HTTP ${res.status}`;
      try { why = (await res.json()).error || why; } catch (e) { /* no JSON */ }
      setText($('report-message'), `${table}: ${why}`);
      return;
    }
    const blob = await res.blob();
    const disposition = res.headers.get('Content-Disposition') || '';
    const named = /filename="?([^";]+)"?/.exec(disposition);
    const a = el('a', { href: URL.createObjectURL(blob),
      download: named ? named[1] : `run-${id}-${table}.csv`, hidden: true });
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(a.href), 60000);
    setText($('report-message'), `${table}: saved (${blob.size} bytes)`);
  } catch (e) {
    setText($('report-message'), `${table}: ${e.message}`);
  } finally {
    button.disabled = false;
  }
}

let reportTimer = null;
export function drawReportSoon() {
  clearTimeout(reportTimer);
  reportTimer = setTimeout(drawReport, 100);
}

// The refresh button and the report's downloads.
export function wireRuns() {
  $('runs-refresh').addEventListener('click', loadRuns);
  for (const b of document.querySelectorAll('#report button[data-table]')) {
    b.addEventListener('click', () => download(b.dataset.table, b));
  }
}
