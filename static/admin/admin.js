// The admin dashboard (issue 12): the live view pushed over /ws/admin (camera, map, run, crowd,
// the paper's Figure 4 as it happens, recruiting), the controls (POST /api/admin/<action>), and
// the runs with their report (trajectory, Figure 3 bars, Figure 4) and CSV downloads. Every
// request carries the admin token as a bearer header; a 401 sends the page back to the login
// page, a 429 is shown and retried. Charts are drawn by hand on canvas; data reaches the page
// only through textContent. One file because the page is served without a build step; its
// sections follow the page: token and API, live state, socket, panels, canvases, runs.
// window.__adminApply(msg) feeds a message as if it came from the socket (tests, debugging).

const $ = (id) => document.getElementById(id);
const TOKEN_KEY = 'crowddrone.admin.token';
const RETRY_429_MS = 30000;
const TIMELINE_MAX_S = 60;    // the live timeline shows at most the last minute
const TIMELINE_MAX_ROWS = 30; // more members than this: the most active ones
const TRAIL_MAX = 20000;      // points kept of the live trail (≤ 5 a second: over an hour)

const TERMINAL = new Set(['done', 'dropped', 'blocked']);  // phases after which a member is gone
const ACTIONS = ['forward', 'left', 'right', 'backward'];  // top to bottom in a timeline row
const ACTION_COLOUR = { forward: '#2a7', backward: '#c33', left: '#35a', right: '#e80' };
const GLYPH = { forward: '↑', backward: '↓', left: '←', right: '→' };
const AGGREGATOR_COLOURS = ['#35a', '#e80', '#2a7', '#c33', '#86b', '#099', '#a63'];
const DEFAULT_METRICS = [
  { key: 'time_between_rings_s', title: 'Time between rings', unit: 's' },
  { key: 'positional_error_m', title: 'Positional error', unit: 'm' },
  { key: 'stationary_s_per_min', title: 'Stationary', unit: 's/min' },
  { key: 'inaction_s_per_min', title: 'Inaction', unit: 's/min' },
  { key: 'input_rate_per_min', title: 'Input rate', unit: '/min' },
  { key: 'reaction_time_s', title: 'Reaction time', unit: 's' },
];

// ---------------------------------------------------------------------------------------------
// The token and the HTTP API.

const token = (() => {
  const fromUrl = new URLSearchParams(location.search).get('token');
  let t = fromUrl;
  try {
    if (fromUrl) sessionStorage.setItem(TOKEN_KEY, fromUrl);
    else t = sessionStorage.getItem(TOKEN_KEY);
  } catch (e) { /* storage blocked: the token lives in memory for this page only */ }
  history.replaceState(null, '', '/admin');
  return t;
})();
let leaving = false;

// The token is refused (or missing): forget it and show the login page.
function logout() {
  if (leaving) return;
  leaving = true;
  try { sessionStorage.removeItem(TOKEN_KEY); } catch (e) { /* nothing kept */ }
  location.replace('/admin');
}

let bannerIsLimit = false;  // the banner says the rate limit refused us (cleared by the next success)
function banner(text) {
  bannerIsLimit = false;
  const el = $('banner');
  el.textContent = text || '';
  el.hidden = !text;
}

const tooMany = () => `Too many failed attempts from this address: the server refuses for now ` +
  `(retrying in ${RETRY_429_MS / 1000} s).`;

// fetch with the bearer header. Resolves with the Response, or null after a 401 (the page is
// leaving) or a 429 (the banner says so; the caller may retry).
async function request(path, options = {}) {
  const headers = Object.assign({ Authorization: 'Bearer ' + token }, options.headers || {});
  const res = await fetch(path, Object.assign({}, options, { headers }));
  if (res.status === 401) { logout(); return null; }
  if (res.status === 429) {
    banner(tooMany());
    bannerIsLimit = true;
    return null;
  }
  if (bannerIsLimit) banner('');
  return res;
}

// A control: POST /api/admin/<action> with a JSON body. Resolves with the answer's JSON
// ({ok:…}) or a made-up {ok:false,error} when there is none.
async function control(action, body) {
  let res;
  try {
    res = await request('/api/admin/' + action, {
      method: 'POST', headers: { 'Content-Type': 'application/json' },
      body: JSON.stringify(body || {}),
    });
  } catch (e) {
    return { ok: false, error: 'the server did not answer (' + e.message + ')' };
  }
  if (!res) return { ok: false, error: leaving ? 'the token was refused' : tooMany() };
  try {
    const answer = await res.json();
    if (answer && typeof answer === 'object') return answer;
  } catch (e) { /* not JSON */ }
  return { ok: res.ok, error: res.ok ? '' : `HTTP ${res.status}` };
}

// ---------------------------------------------------------------------------------------------
// Small helpers.

function el(tag, props, ...children) {
  const node = document.createElement(tag);
  if (props) {
    for (const [k, v] of Object.entries(props)) {
      if (v === undefined || v === null) continue;
      if (k === 'class') node.className = v;
      else if (k === 'text') node.textContent = v;
      else if (k === 'dataset') Object.assign(node.dataset, v);
      else if (k.startsWith('on')) node.addEventListener(k.slice(2), v);
      else if (k in node && typeof v !== 'string') node[k] = v;
      else node.setAttribute(k, v);
    }
  }
  for (const c of children) if (c !== null && c !== undefined) node.append(c);
  return node;
}

// Sets text only when it changed (the live view rewrites the page four times a second).
function setText(node, text) {
  const s = String(text);
  if (node.textContent !== s) node.textContent = s;
}

const num = (v) => typeof v === 'number' && Number.isFinite(v);
const fmt = (v, digits = 1) => (num(v) ? v.toFixed(digits) : '–');
const usd = (v) => (num(v) ? '$' + v.toFixed(2) : '–');
function clock(seconds) {
  if (!num(seconds)) return '–';
  const s = Math.max(0, Math.floor(seconds));
  const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), r = s % 60;
  const mm = h ? String(m).padStart(2, '0') : String(m);
  return (h ? h + ':' : '') + mm + ':' + String(r).padStart(2, '0');
}
function metricDigits(key) { return key === 'input_rate_per_min' ? 0 : key === 'positional_error_m' ? 2 : 1; }

// ---------------------------------------------------------------------------------------------
// The live state, as the socket's messages build it.

const live = {
  helloSeq: null,      // seq of this connection's hello; null before it
  lastSeq: null,       // seq of the last message applied
  mode: null,          // 'study' or 'demo'
  windowS: TIMELINE_MAX_S,
  aggregators: [],
  scenarios: [],
  run: null,
  runId: null,
  scenario: null,      // geometry
  drone: null,
  walls: [],
  trail: [],           // [t, x, y]
  votes: [],           // [t, member, action]
  decisions: [],       // [t, linear, angular]
  leader: null,
  leaderSpans: [],     // {member, t0, t1}; the last one's t1 is null while it lasts
  crowd: [],
  lobby: null,
  recruit: null,
  health: null,
};
const names = new Map();  // member id -> name, kept after a member leaves (its votes stay drawn)
let metricsList = DEFAULT_METRICS;

function clearRunData() {
  live.trail = [];
  live.votes = [];
  live.decisions = [];
  live.leaderSpans = [];
}

function windowSeconds() { return Math.min(live.windowS || TIMELINE_MAX_S, TIMELINE_MAX_S); }

// The run's clock now: run.t_s, else the latest time seen in the data.
function nowT() {
  if (live.run && num(live.run.t_s)) return live.run.t_s;
  const lastOf = (a) => (a.length ? a[a.length - 1][0] : 0);
  return Math.max(lastOf(live.votes), lastOf(live.decisions), lastOf(live.trail));
}

function prune() {
  const cut = nowT() - windowSeconds() - 1;
  if (live.votes.length && live.votes[0][0] < cut) live.votes = live.votes.filter((v) => v[0] >= cut);
  if (live.decisions.length && live.decisions[0][0] < cut) {
    // Keep the last decision before the window: it is still executing at its start.
    let i = live.decisions.findIndex((d) => d[0] >= cut);
    if (i < 0) i = live.decisions.length;
    live.decisions = live.decisions.slice(Math.max(0, i - 1));
  }
  live.leaderSpans = live.leaderSpans.filter((s) => s.t1 === null || s.t1 >= cut);
  if (live.trail.length > TRAIL_MAX) live.trail = live.trail.slice(live.trail.length - TRAIL_MAX);
}

function trackLeader(leader, t) {
  const spans = live.leaderSpans;
  const open = spans.length ? spans[spans.length - 1] : null;
  if (open && open.t1 === null) {
    if (open.member === leader) return;
    open.t1 = t;
  }
  if (leader !== null && leader !== undefined) spans.push({ member: leader, t0: t, t1: null });
}

let runsRefreshTimer = null;
function refreshRunsSoon() {
  clearTimeout(runsRefreshTimer);
  runsRefreshTimer = setTimeout(loadRuns, 1500);
}

// Applies a live message's fields (or hello's "live", with full = true: the lists are whole).
function applyLive(m, full) {
  if (!m) return;
  const has = (k) => Object.prototype.hasOwnProperty.call(m, k);
  if (has('scenario') && m.scenario) live.scenario = m.scenario;
  if (has('run')) {
    const run = m.run;
    const id = run ? run.id : null;
    if (id !== live.runId) {
      clearRunData();
      if (live.runId !== null || id !== null) refreshRunsSoon();
      live.runId = id;
    } else if (live.run && live.run.active && run && !run.active) {
      refreshRunsSoon();  // the run has just ended
    }
    live.run = run;
  }
  if (has('drone')) live.drone = m.drone;
  if (has('walls')) live.walls = m.walls || [];
  const take = (key, list) => {
    if (!Array.isArray(m[key])) return list;
    return full ? m[key].slice() : list.concat(m[key]);
  };
  live.trail = take('trail', live.trail);
  live.votes = take('votes', live.votes);
  live.decisions = take('decisions', live.decisions);
  if (has('crowd')) {
    live.crowd = m.crowd || [];
    for (const c of live.crowd) names.set(c.member, c.name || 'member ' + c.member);
  }
  if (full && Array.isArray(m.leaders)) {  // hello: who led when, over the window
    live.leaderSpans = [];
    for (const [t, who] of m.leaders) trackLeader(who, t);
  }
  if (has('leader')) {
    live.leader = m.leader;
    if (live.run) trackLeader(m.leader, nowT());
  }
  if (has('lobby')) live.lobby = m.lobby;
  if (has('recruit')) live.recruit = m.recruit;
  if (has('health')) live.health = m.health;
  prune();
  render();
  scheduleDraw();
}

function onHello(msg) {
  live.helloSeq = msg.seq;
  live.lastSeq = msg.seq;
  live.mode = msg.mode || null;
  if (num(msg.window_s) && msg.window_s > 0) live.windowS = msg.window_s;
  live.aggregators = Array.isArray(msg.aggregators) ? msg.aggregators : [];
  live.scenarios = Array.isArray(msg.scenarios) ? msg.scenarios : [];
  live.runId = msg.live && msg.live.run ? msg.live.run.id : null;
  live.run = null;
  clearRunData();
  status('connected', 'live');
  banner('');
  applyLive(msg.live, true);
  fillAggregators();
  renderPlan(live.lobby ? live.lobby.plan : null, !planDirty);
  loadRuns();
}

// One message from the socket (or from a test through window.__adminApply).
function apply(msg) {
  if (!msg || typeof msg !== 'object') return;
  if (msg.type === 'hello') onHello(msg);
  else if (msg.type === 'live') {
    if (live.helloSeq === null || !num(msg.seq) || msg.seq <= live.lastSeq) return;
    live.lastSeq = msg.seq;
    applyLive(msg, false);
  } else if (msg.type === 'error') {
    if (msg.code === 'unauthorized') logout();
    else {
      banner(msg.message || msg.code || 'error');
      if (/rate|too_many/.test(String(msg.code))) socketRetryMs = RETRY_429_MS;
    }
  }
}
window.__adminApply = apply;
window.__adminState = live;

// ---------------------------------------------------------------------------------------------
// The socket.

let ws = null;
let socketRetryMs = 0;  // set by a rate-limit error: the next reconnect waits that long

function status(kind, text) {
  const node = $('status');
  node.className = 'status ' + kind;
  setText(node, text);
}

function connect() {
  if (leaving) return;
  const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
  live.helloSeq = null;
  status('connecting', 'connecting…');
  const socket = new WebSocket(`${proto}//${location.host}/ws/admin`);
  ws = socket;
  socket.onopen = () => socket.send(JSON.stringify({ type: 'auth', token }));
  socket.onmessage = (ev) => {
    let msg;
    try { msg = JSON.parse(ev.data); } catch (e) { return; }
    apply(msg);
  };
  socket.onclose = () => {
    if (leaving || ws !== socket) return;
    const wait = socketRetryMs || 1000 + Math.random() * 1000;
    socketRetryMs = 0;
    status('disconnected', `disconnected, retrying in ${(wait / 1000).toFixed(0)} s`);
    setTimeout(connect, wait);
  };
}

// ---------------------------------------------------------------------------------------------
// The run panel, the header, recruiting, the lobby line.

function progressText(p) {
  if (!p) return '–';
  const parts = [];
  if (num(p.rings) && p.rings > 0) {
    parts.push(`rings ${p.rings_passed ?? 0}/${p.rings}`);
    if (p.next_ring !== null && p.next_ring !== undefined) {
      parts.push(`next ring ${p.next_ring}` + (num(p.distance_m) ? `, ${p.distance_m.toFixed(1)} m away` : ''));
    }
  } else if (num(p.distance_m)) {
    parts.push(`goal ${p.distance_m.toFixed(1)} m away`);
  }
  if (num(p.walls) && (p.walls > 0 || !(p.rings > 0))) parts.push(`walls ${p.walls}`);
  if (num(p.collisions)) parts.push(`collisions ${p.collisions}`);
  if (p.finished) parts.push('finished');
  return parts.join(' · ') || '–';
}

function buildMetricRows() {
  const body = $('metrics').tBodies[0];
  body.replaceChildren();
  for (const m of metricsList) {
    body.append(el('tr', { dataset: { metric: m.key } },
      el('th', { scope: 'row', text: m.title }),
      el('td', { class: 'num value', text: '–' }),
      el('td', { class: 'unit', text: m.unit || '' })));
  }
}

function renderRun() {
  const run = live.run;
  setText($('mode'), live.mode || '');
  $('mode').hidden = !live.mode;
  setText($('run-summary'), run
    ? `Run ${run.id} · ${run.scenario} · ${run.aggregator}` + (run.active ? '' : ' · not flying')
    : 'no run');
  setText($('run-id'), run ? '#' + run.id : '–');
  $('run-held').hidden = !(run && run.held);
  setText($('run-scenario'), run ? run.scenario : '–');
  setText($('run-aggregator'), run ? run.aggregator : '–');
  // The switch's select follows the run, until the researcher picks one.
  if (!aggregatorChosen && run && live.aggregators.includes(run.aggregator)) $('aggregator').value = run.aggregator;
  setText($('run-time'), run ? `${clock(run.t_s)} / ${clock(run.duration_s)}` +
    (run.active ? '' : ' (ended)') : '–');
  setText($('run-index'), run && num(run.index) && num(run.of) ? `run ${run.index + 1} of ${run.of}` : '–');
  setText($('run-progress'), run ? progressText(run.progress) : '–');
  const share = run && num(run.t_s) && num(run.duration_s) && run.duration_s > 0
    ? Math.min(1, run.t_s / run.duration_s) : 0;
  $('run-bar').style.width = (share * 100).toFixed(1) + '%';
  const metrics = (run && run.metrics) || {};
  for (const row of $('metrics').querySelectorAll('tr[data-metric]')) {
    const key = row.dataset.metric;
    setText(row.querySelector('.value'), fmt(metrics[key], metricDigits(key)));
  }
  const h = live.health;
  setText($('health'), h ? [
    `workers ${h.workers ?? '–'}`, `viewers ${h.viewers ?? '–'}`,
    `votes accepted ${h.votes_accepted ?? '–'}`,
    `vote→decision p99 ${num(h.latency_p99_us) ? h.latency_p99_us + ' µs' : '–'}`].join(' · ') : '');
  const hold = $('hold');
  setText(hold, run && run.held ? 'Release' : 'Hold');
  hold.setAttribute('aria-pressed', run && run.held ? 'true' : 'false');
  const caption = live.scenario ? live.scenario.name || live.scenario.kind || '' : '';
  setText($('map-caption'), caption);
}

function meter(bar, share) {
  bar.style.width = (Math.max(0, Math.min(1, share || 0)) * 100).toFixed(1) + '%';
}

function renderRecruit() {
  const r = live.recruit;
  $('recruit').hidden = !r;
  if (!r) return;
  const waiting = live.lobby && live.lobby.phases ? live.lobby.phases.lobby || 0 : 0;
  const target = live.lobby ? live.lobby.target : null;
  setText($('recruit-lobby'), `${waiting} of ${target ?? '–'} waiting`);
  meter($('recruit-lobby-bar'), num(target) && target > 0 ? waiting / target : 0);
  setText($('recruit-money'), `${usd(r.committed_usd)} of ${usd(r.budget_usd)}`);
  meter($('recruit-money-bar'), num(r.budget_usd) && r.budget_usd > 0 ? r.committed_usd / r.budget_usd : 0);
  setText($('recruit-hits'), r.hits_open ?? '–');
  setText($('recruit-posted'), r.assignments_posted ?? '–');
  setText($('recruit-error'), r.last_error ? 'Last error: ' + r.last_error : '');
}

function renderLobby() {
  const l = live.lobby;
  const study = live.mode !== 'demo';
  for (const id of ['call', 'next']) $(id).disabled = !study;
  if (!l) {
    setText($('lobby-summary'), live.mode === 'demo' ? 'Demo: everyone who connects flies.' : '');
  } else {
    const phases = Object.entries(l.phases || {}).filter(([, n]) => n > 0)
      .map(([p, n]) => `${p} ${n}`);
    setText($('lobby-summary'), [`flight: ${l.flight || '–'}`, ...phases,
      num(l.target) && l.target > 0 ? `target ${l.target}` : null].filter(Boolean).join(' · '));
  }
  renderPlan(l ? l.plan : null);
}

// ---------------------------------------------------------------------------------------------
// The crowd table: one row per member, kept across messages (so a button under the pointer is
// not replaced while it is clicked), sortable by any column.

const crowdRows = new Map();  // rowKey -> {tr, cells, kick, ban}
// A study lists one row per assignment (a returning worker has two, as one member).
const rowKey = (c) => (c.assignment ? 'a:' + c.assignment : 'm:' + c.member);
let sortKey = null, sortDir = 1;

const SORT_VALUE = {
  name: (c) => (c.name || '').toLowerCase(),
  phase: (c) => c.phase || '',
  votes_per_min: (c) => c.votes_per_min,
  last_vote: (c) => (c.last_vote ? c.last_vote.t : null),
  weight: (c) => c.weight,
  leader: (c) => (isLeader(c) ? 1 : 0),
  pay_usd: (c) => c.pay_usd,
  alert: (c) => (c.alert === 'on' ? 1 : c.alert === 'off' ? 0 : null),
  video_lag_ms: (c) => (c.video_lag_ms ? c.video_lag_ms.p95 : null),
  latency_ms: (c) => c.latency_ms,
  connected_s: (c) => c.connected_s,
};

function isLeader(c) { return !!c.leader || (live.leader !== null && c.member === live.leader); }

function compareBy(key) {
  const value = SORT_VALUE[key];
  return (a, b) => {
    const x = value(a), y = value(b);
    const xm = x === null || x === undefined, ym = y === null || y === undefined;
    if (xm || ym) return xm === ym ? a.member - b.member : xm ? 1 : -1;  // missing last
    if (x < y) return -sortDir;
    if (x > y) return sortDir;
    return a.member - b.member;
  };
}

function askReason(what) {
  const reason = window.prompt(`Reason to ${what}:`);
  if (reason === null) return null;
  if (!reason.trim()) {
    showControlAnswer({ ok: false, error: 'a reason is needed' }, what);
    return null;
  }
  return reason.trim();
}

function crowdRow(first) {
  const key = rowKey(first), member = first.member, assignment = first.assignment || '';
  let row = crowdRows.get(key);
  if (row) return row;
  const cells = {};
  const tr = el('tr', { dataset: { member: String(member) } });
  for (const k of ['name', 'phase', 'votes_per_min', 'last_vote', 'weight', 'leader', 'pay_usd',
                   'alert', 'video_lag_ms', 'latency_ms', 'connected_s', 'actions']) {
    cells[k] = el('td', { class: 'col-' + k });
    tr.append(cells[k]);
  }
  for (const k of ['votes_per_min', 'weight', 'pay_usd', 'video_lag_ms', 'latency_ms', 'connected_s']) {
    cells[k].classList.add('num');
  }
  cells.worker = el('strong');
  cells.sub = el('span', { class: 'small' });
  cells.name.append(cells.worker, ' ', cells.sub);
  cells.voteGlyph = el('span');
  cells.voteWord = el('span', { class: 'word' });
  cells.voteAgo = el('span');
  cells.last_vote.append(cells.voteGlyph, cells.voteWord, cells.voteAgo);
  cells.phaseBadge = el('span', { class: 'phase' });
  cells.phase.append(cells.phaseBadge);
  const kick = el('button', { type: 'button', class: 'kick', text: 'Kick' });
  const ban = el('button', { type: 'button', class: 'ban', text: 'Ban' });
  kick.addEventListener('click', async () => {
    const c = live.crowd.find((x) => rowKey(x) === key);
    const who = c ? c.name : 'member ' + member;
    const reason = askReason(`kick ${who}`);
    if (reason === null) return;
    kick.disabled = true;
    const target = assignment ? { assignment } : { member };
    showControlAnswer(await control('kick', { ...target, reason }), `kick ${who}`);
    kick.disabled = false;
  });
  ban.addEventListener('click', async () => {
    const c = live.crowd.find((x) => rowKey(x) === key);
    if (!c || !c.name) return;
    const reason = askReason(`ban ${c.name}`);
    if (reason === null) return;
    ban.disabled = true;
    showControlAnswer(await control('ban', { worker: c.name, reason }), `ban ${c.name}`);
    ban.disabled = false;
  });
  cells.actions.append(kick, ' ', ban);
  row = { tr, cells, kick, ban };
  crowdRows.set(key, row);
  return row;
}

function renderCrowd() {
  const crowd = live.crowd || [];
  const t = live.run && num(live.run.t_s) ? live.run.t_s : null;
  const seen = new Set();
  for (const c of crowd) {
    seen.add(rowKey(c));
    const { tr, cells, ban, kick } = crowdRow(c);
    setText(cells.worker, c.name || `member ${c.member}`);
    setText(cells.sub, [c.kind === 'bot' ? 'bot' : '', c.assignment || ''].filter(Boolean).join(' · '));
    setText(cells.phaseBadge, c.phase || '–');
    cells.phaseBadge.className = 'phase phase-' + (c.phase || 'none');
    tr.dataset.phase = c.phase || '';
    setText(cells.votes_per_min, fmt(c.votes_per_min, 1));
    const lv = c.last_vote;
    setText(cells.voteGlyph, lv ? GLYPH[lv.action] || '' : '–');
    setText(cells.voteWord, lv ? ' ' + lv.action : '');
    setText(cells.voteAgo, lv && t !== null && num(lv.t) ? ` ${Math.max(0, t - lv.t).toFixed(1)} s ago` : '');
    setText(cells.weight, fmt(c.weight, 2));
    const leader = isLeader(c);
    setText(cells.leader, leader ? '★' : '');
    cells.leader.title = leader ? 'the leader' : '';
    tr.classList.toggle('leader', leader);
    setText(cells.pay_usd, usd(c.pay_usd));
    // Whether the worker's page can sound the call (its audio running), and calls missed.
    setText(cells.alert, (c.alert === 'on' ? '🔔 on' : c.alert === 'off' ? '🔕 off' : '–') +
      (c.missed_calls > 0 ? ` · missed ${c.missed_calls}` : ''));
    cells.alert.className = 'col-alert alert-' + (c.alert || 'none');
    cells.alert.title = c.alert === 'off' ? 'the page cannot sound the call: its worker has not turned the alert on'
      : c.alert === 'on' ? 'the page can sound the call' : '';
    // The video's age as the worker's page saw it (its last 10 s): median / 95th percentile.
    const lag = c.video_lag_ms;
    setText(cells.video_lag_ms, lag ? `${lag.p50} / ${lag.p95} ms` : '–');
    cells.video_lag_ms.title = lag ? `${lag.fps} frames/s shown` : '';
    cells.video_lag_ms.classList.toggle('late', !!lag && lag.p95 >= 1000);
    setText(cells.latency_ms, num(c.latency_ms) ? c.latency_ms.toFixed(1) + ' ms' : '–');
    setText(cells.connected_s, clock(c.connected_s));
    ban.hidden = !(live.mode === 'study' && c.kind !== 'bot' && c.name);
    // Nothing left to kick, or a simulated member (the server refuses those).
    kick.disabled = TERMINAL.has(c.phase) || c.kind === 'bot';
  }
  for (const [key, row] of crowdRows) {
    if (!seen.has(key)) { row.tr.remove(); crowdRows.delete(key); }
  }
  const order = sortKey ? crowd.slice().sort(compareBy(sortKey)) : crowd;
  const body = $('crowd').tBodies[0];
  const wanted = order.map((c) => crowdRows.get(rowKey(c)).tr);
  const current = Array.from(body.children);
  if (wanted.length !== current.length || wanted.some((tr, i) => tr !== current[i])) {
    body.replaceChildren(...wanted);  // only when the order changed
  }
  const flying = crowd.filter((c) => c.phase === 'flying').length;
  setText($('crowd-count'), crowd.length ? `${crowd.length} members, ${flying} flying` : 'nobody yet');
}

function sortBy(key) {
  if (sortKey === key) sortDir = -sortDir;
  else { sortKey = key; sortDir = key === 'name' || key === 'phase' ? 1 : -1; }
  for (const th of $('crowd').querySelectorAll('th[data-sort]')) {
    th.setAttribute('aria-sort', th.dataset.sort !== sortKey ? 'none'
      : sortDir > 0 ? 'ascending' : 'descending');
  }
  renderCrowd();
}

// ---------------------------------------------------------------------------------------------
// Controls and the plan editor.

let messageTimer = null;
function showControlAnswer(answer, what) {
  const node = $('control-message');
  clearTimeout(messageTimer);
  if (answer && answer.ok) {
    const extra = Object.entries(answer).filter(([k]) => k !== 'ok')
      .map(([k, v]) => `${k} ${typeof v === 'object' ? JSON.stringify(v) : v}`).join(', ');
    node.className = 'message ok';
    node.textContent = `${what}: done` + (extra ? ` (${extra})` : '');
    messageTimer = setTimeout(() => { node.textContent = ''; }, 8000);
  } else {
    node.className = 'message error';
    node.textContent = `${what}: ${(answer && answer.error) || 'failed'}`;
  }
}

async function press(button, action, body, what) {
  button.disabled = true;
  try {
    showControlAnswer(await control(action, body), what || action);
  } finally {
    button.disabled = false;
    renderLobby();  // restores the study-only buttons' state
  }
}

let aggregatorChosen = false;  // the researcher picked one: the live view leaves the select alone
function fillAggregators() {
  const select = $('aggregator');
  const keep = aggregatorChosen ? select.value : null;
  select.replaceChildren(...live.aggregators.map((a) => el('option', { value: a, text: a })));
  const current = live.run ? live.run.aggregator : null;
  const pick = keep && live.aggregators.includes(keep) ? keep : current;
  if (pick && live.aggregators.includes(pick)) select.value = pick;
}

// The plan: runs already flown (or flying) are shown; the ones not yet flown may be edited.
let planDirty = false;
let planShown = null;  // JSON of the plan last shown

function planRow(entry, editable) {
  const state = entry.state || 'next';
  const tr = el('tr', { class: editable ? 'editable' : 'fixed', dataset: { state } });
  tr.append(el('td', {}, el('span', { class: 'phase phase-' + state, text: state })));
  if (!editable) {
    tr.append(el('td', { text: entry.scenario || '' }), el('td', { text: entry.aggregator || '' }),
      el('td', { class: 'num', text: fmt(entry.duration_s, 0) }), el('td'));
    return tr;
  }
  const choose = (options, value, cls) => {
    const list = options.includes(value) || !value ? options : [value, ...options];
    const s = el('select', { class: cls, 'aria-label': cls },
      ...list.map((o) => el('option', { value: o, text: o })));
    if (value) s.value = value;
    return s;
  };
  const duration = el('input', { type: 'number', class: 'duration', min: '1', step: 'any',
    'aria-label': 'duration in seconds' });
  duration.value = String(num(entry.duration_s) ? Math.round(entry.duration_s * 10) / 10 : 90);
  const remove = el('button', { type: 'button', class: 'small-button', text: '×',
    'aria-label': 'remove this run' });
  remove.addEventListener('click', () => { tr.remove(); planDirty = true; });
  tr.append(el('td', {}, choose(live.scenarios, entry.scenario, 'scenario')),
    el('td', {}, choose(live.aggregators, entry.aggregator, 'aggregator')),
    el('td', {}, duration), el('td', {}, remove));
  return tr;
}

function renderPlan(plan, force = false) {
  const body = $('plan-rows');
  const enabled = Array.isArray(plan);
  for (const id of ['plan-add', 'plan-revert', 'plan-save']) $(id).disabled = !enabled;
  if (!enabled) {
    if (planShown !== 'none') {
      body.replaceChildren(el('tr', {}, el('td', { colspan: '5', class: 'small',
        text: live.mode === 'demo' ? 'The demo has no plan.' : 'No plan yet.' })));
      planShown = 'none';
    }
    return;
  }
  const json = JSON.stringify(plan);
  if ((planDirty || json === planShown) && !force) return;
  planShown = json;
  planDirty = false;
  body.replaceChildren(...plan.map((p) => planRow(p, (p.state || 'next') === 'next')));
}

function planFromEditor() {
  return Array.from($('plan-rows').querySelectorAll('tr.editable')).map((tr) => ({
    scenario: tr.querySelector('select.scenario').value,
    aggregator: tr.querySelector('select.aggregator').value,
    duration_s: Number(tr.querySelector('input.duration').value),
  }));
}

// ---------------------------------------------------------------------------------------------
// Canvas drawing.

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
function drawArena(canvas, geo, o) {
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
function drawTimeline(canvas, f) {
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
function scheduleDraw() {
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
function drawBars(canvas, summary, run) {
  const counts = { bars: 0, marked: 0 };
  const width = canvas.clientWidth;
  if (!width) return counts;
  const cols = width >= 720 ? 3 : width >= 420 ? 2 : 1;
  const panelH = 170;
  const rows = Math.ceil(metricsList.length / cols);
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
  metricsList.forEach((m, k) => {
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

// ---------------------------------------------------------------------------------------------
// Runs and the run report.

let runsData = null;
let report = null;  // the open run's /api/admin/run answer

async function loadRuns() {
  let res;
  try {
    res = await request('/api/admin/runs');
  } catch (e) {
    setText($('runs-message'), 'The runs could not be loaded: ' + e.message);
    return;
  }
  if (!res) { if (!leaving) setTimeout(loadRuns, RETRY_429_MS); return; }
  if (!res.ok) { setText($('runs-message'), `The runs could not be loaded (HTTP ${res.status}).`); return; }
  try {
    runsData = await res.json();
  } catch (e) {
    setText($('runs-message'), 'The runs answer is not JSON.');
    return;
  }
  if (Array.isArray(runsData.metrics) && runsData.metrics.length) {
    const changed = JSON.stringify(runsData.metrics) !== JSON.stringify(metricsList);
    metricsList = runsData.metrics;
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
  ...metricsList.map((m) => el('th', { class: 'num', text: m.unit ? `${m.title} (${m.unit})` : m.title })));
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
      ...metricsList.map((m) => el('td', { class: 'num',
        text: fmt(r.metrics ? r.metrics[m.key] : null, metricDigits(m.key)) })));
    tr.addEventListener('click', () => openReport(r.id));
    tr.addEventListener('keydown', (ev) => { if (ev.key === 'Enter') openReport(r.id); });
    return tr;
  });
  if (!rows.length) rows.push(el('tr', {}, el('td', { colspan: String(9 + metricsList.length),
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
    if (!res) { setText($('report-message'), leaving ? '' : tooMany()); return; }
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

// ---------------------------------------------------------------------------------------------
// Everything together.

function render() {
  renderRun();
  renderCrowd();
  renderRecruit();
  renderLobby();
}

function wire() {
  for (const th of $('crowd').querySelectorAll('th[data-sort]')) {
    th.tabIndex = 0;
    th.setAttribute('aria-sort', 'none');
    th.addEventListener('click', () => sortBy(th.dataset.sort));
    th.addEventListener('keydown', (ev) => { if (ev.key === 'Enter') sortBy(th.dataset.sort); });
  }
  $('call').addEventListener('click', () => press($('call'), 'call', {}));
  $('start').addEventListener('click', () => press($('start'), 'start', {}));
  $('next').addEventListener('click', () => press($('next'), 'next', {}, 'next run'));
  $('end').addEventListener('click', () => press($('end'), 'end', { release_lobby: false }));
  $('hold').addEventListener('click', () => {
    const on = !(live.run && live.run.held);
    press($('hold'), 'hold', { on }, on ? 'hold' : 'release');
  });
  $('aggregator').addEventListener('change', () => { aggregatorChosen = true; });
  $('switch').addEventListener('click', () => {
    const name = $('aggregator').value;
    if (!name) return;
    press($('switch'), 'aggregator', { name }, `switch to ${name}`).then(() => { aggregatorChosen = false; });
  });
  $('plan-rows').addEventListener('input', () => { planDirty = true; });
  $('plan-add').addEventListener('click', () => {
    $('plan-rows').append(planRow({ scenario: live.scenarios[0], aggregator: live.aggregators[0],
      duration_s: 90, state: 'next' }, true));
    planDirty = true;
  });
  $('plan-revert').addEventListener('click', () => {
    planDirty = false;
    renderPlan(live.lobby ? live.lobby.plan : null, true);
  });
  $('plan-save').addEventListener('click', async () => {
    const runs = planFromEditor();
    const bad = runs.find((r) => !r.scenario || !r.aggregator || !(r.duration_s > 0));
    if (bad) {
      showControlAnswer({ ok: false,
        error: 'every run needs a scenario, an aggregator and a duration > 0' }, 'plan');
      return;
    }
    const button = $('plan-save');
    button.disabled = true;
    const answer = await control('plan', { runs });
    button.disabled = false;
    showControlAnswer(answer, 'plan');
    if (answer.ok) { planDirty = false; planShown = null; renderPlan(live.lobby ? live.lobby.plan : null, true); }
  });
  $('runs-refresh').addEventListener('click', loadRuns);
  for (const b of document.querySelectorAll('#report button[data-table]')) {
    b.addEventListener('click', () => download(b.dataset.table, b));
  }
  // The camera's stream reconnects when it breaks (the server restarted, the network blinked).
  const camera = $('camera');
  camera.addEventListener('error', () => {
    setTimeout(() => { camera.src = '/stream.mjpg?' + Date.now(); }, 2000);
  });
  // Canvases follow their boxes' widths (a rotated tablet, a resized window).
  const observer = new ResizeObserver(() => { scheduleDraw(); drawReportSoon(); });
  for (const id of ['map', 'timeline', 'report-map', 'report-bars']) observer.observe($(id).parentElement);
}

let reportTimer = null;
function drawReportSoon() {
  clearTimeout(reportTimer);
  reportTimer = setTimeout(drawReport, 100);
}

if (!token) {
  logout();
} else {
  buildMetricRows();
  wire();
  render();
  scheduleDraw();
  loadRuns();
  connect();
}
