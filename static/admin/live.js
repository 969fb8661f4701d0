// The live state as the socket's messages build it (`live`, also window.__adminState), the
// members' names, and the page's own state that several modules share (`page`).
import { num } from './dom.js';

const TIMELINE_MAX_S = 60;    // the live timeline shows at most the last minute
const TRAIL_MAX = 20000;      // points kept of the live trail (≤ 5 a second: over an hour)

const DEFAULT_METRICS = [
  { key: 'time_between_rings_s', title: 'Time between rings', unit: 's' },
  { key: 'positional_error_m', title: 'Positional error', unit: 'm' },
  { key: 'stationary_s_per_min', title: 'Stationary', unit: 's/min' },
  { key: 'inaction_s_per_min', title: 'Inaction', unit: 's/min' },
  { key: 'input_rate_per_min', title: 'Input rate', unit: '/min' },
  { key: 'reaction_time_s', title: 'Reaction time', unit: 's' },
];

export const live = {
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
export const names = new Map();  // member id -> name, kept after a member leaves (its votes stay drawn)

// The page's own state that more than one module reads or writes.
export const page = {
  metrics: DEFAULT_METRICS,  // the metrics shown, in order (/api/admin/runs names them)
  planDirty: false,          // the plan editor holds edits not saved yet: the live view leaves it alone
};

export function clearRunData() {
  live.trail = [];
  live.votes = [];
  live.decisions = [];
  live.leaderSpans = [];
}

export function windowSeconds() { return Math.min(live.windowS || TIMELINE_MAX_S, TIMELINE_MAX_S); }

// The run's clock now: run.t_s, else the latest time seen in the data.
export function nowT() {
  if (live.run && num(live.run.t_s)) return live.run.t_s;
  const lastOf = (a) => (a.length ? a[a.length - 1][0] : 0);
  return Math.max(lastOf(live.votes), lastOf(live.decisions), lastOf(live.trail));
}

export function prune() {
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

export function trackLeader(leader, t) {
  const spans = live.leaderSpans;
  const open = spans.length ? spans[spans.length - 1] : null;
  if (open && open.t1 === null) {
    if (open.member === leader) return;
    open.t1 = t;
  }
  if (leader !== null && leader !== undefined) spans.push({ member: leader, t0: t, t1: null });
}
