// The panels the live view fills in: the run (with its metrics and the header's health line),
// recruiting, the lobby line; the controls with their answers, and the plan editor.
import { $, clock, el, fmt, metricDigits, num, setText, usd } from './dom.js';
import { control } from './api.js';
import { live, page } from './live.js';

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

export function buildMetricRows() {
  const body = $('metrics').tBodies[0];
  body.replaceChildren();
  for (const m of page.metrics) {
    body.append(el('tr', { dataset: { metric: m.key } },
      el('th', { scope: 'row', text: m.title }),
      el('td', { class: 'num value', text: '–' }),
      el('td', { class: 'unit', text: m.unit || '' })));
  }
}

export function renderRun() {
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

export function renderRecruit() {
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

export function renderLobby() {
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
// Controls and the plan editor.

let messageTimer = null;
export function showControlAnswer(answer, what) {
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
export function fillAggregators() {
  const select = $('aggregator');
  const keep = aggregatorChosen ? select.value : null;
  select.replaceChildren(...live.aggregators.map((a) => el('option', { value: a, text: a })));
  const current = live.run ? live.run.aggregator : null;
  const pick = keep && live.aggregators.includes(keep) ? keep : current;
  if (pick && live.aggregators.includes(pick)) select.value = pick;
}

// The plan: runs already flown (or flying) are shown; the ones not yet flown may be edited.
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
  remove.addEventListener('click', () => { tr.remove(); page.planDirty = true; });
  tr.append(el('td', {}, choose(live.scenarios, entry.scenario, 'scenario')),
    el('td', {}, choose(live.aggregators, entry.aggregator, 'aggregator')),
    el('td', {}, duration), el('td', {}, remove));
  return tr;
}

export function renderPlan(plan, force = false) {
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
  if ((page.planDirty || json === planShown) && !force) return;
  planShown = json;
  page.planDirty = false;
  body.replaceChildren(...plan.map((p) => planRow(p, (p.state || 'next') === 'next')));
}

function planFromEditor() {
  return Array.from($('plan-rows').querySelectorAll('tr.editable')).map((tr) => ({
    scenario: tr.querySelector('select.scenario').value,
    aggregator: tr.querySelector('select.aggregator').value,
    duration_s: Number(tr.querySelector('input.duration').value),
  }));
}

// The controls' buttons and the plan editor's.
export function wireControls() {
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
  $('plan-rows').addEventListener('input', () => { page.planDirty = true; });
  $('plan-add').addEventListener('click', () => {
    $('plan-rows').append(planRow({ scenario: live.scenarios[0], aggregator: live.aggregators[0],
      duration_s: 90, state: 'next' }, true));
    page.planDirty = true;
  });
  $('plan-revert').addEventListener('click', () => {
    page.planDirty = false;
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
    if (answer.ok) { page.planDirty = false; planShown = null; renderPlan(live.lobby ? live.lobby.plan : null, true); }
  });
}
