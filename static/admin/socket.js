// The socket /ws/admin: the token as its first message, a reconnect when it closes, and each
// message applied to the live state and shown; window.__adminApply(msg) feeds one in (tests).
import { $, num, setText } from './dom.js';
import { RETRY_429_MS, banner, isLeaving, logout, token } from './api.js';
import { clearRunData, live, names, nowT, page, prune, trackLeader } from './live.js';
import { scheduleDraw } from './charts.js';
import { fillAggregators, renderLobby, renderPlan, renderRecruit, renderRun } from './panels.js';
import { renderCrowd } from './crowd.js';
import { loadRuns, refreshRunsSoon } from './runs.js';

let ws = null;
let socketRetryMs = 0;  // set by a rate-limit error: the next reconnect waits that long

function status(kind, text) {
  const node = $('status');
  node.className = 'status ' + kind;
  setText(node, text);
}

export function connect() {
  if (isLeaving()) return;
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
    if (isLeaving() || ws !== socket) return;
    const wait = socketRetryMs || 1000 + Math.random() * 1000;
    socketRetryMs = 0;
    status('disconnected', `disconnected, retrying in ${(wait / 1000).toFixed(0)} s`);
    setTimeout(connect, wait);
  };
}

// Everything the live state shows, rendered again.
export function render() {
  renderRun();
  renderCrowd();
  renderRecruit();
  renderLobby();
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
  renderPlan(live.lobby ? live.lobby.plan : null, !page.planDirty);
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
