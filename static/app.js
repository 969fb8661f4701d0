// The worker page: sends votes over /ws, shows the crowd's state, reconnects.
'use strict';
(function () {
  const $ = (id) => document.getElementById(id);
  const names = { forward: 'forward ↑', backward: 'backward ↓', left: 'turn left ←', right: 'turn right →' };
  const keys = { ArrowUp: 'forward', ArrowDown: 'backward', ArrowLeft: 'left', ArrowRight: 'right' };
  let ws = null;
  let retry = 500;

  function status(kind, text) {
    const el = $('status');
    el.className = 'status ' + kind;
    el.textContent = text;
  }

  function describe(executing) {
    if (!executing) return 'nothing (waiting for votes)';
    const parts = [];
    if (executing.linear > 0) parts.push('forward');
    if (executing.linear < 0) parts.push('backward');
    if (executing.angular > 0) parts.push('turning left');
    if (executing.angular < 0) parts.push('turning right');
    return parts.length ? parts.join(' + ') : 'hovering';
  }

  function show(state) {
    $('crowd').textContent = state.crowd;
    $('executed').textContent = describe(state.executing);
    const p = state.progress;
    $('progress').textContent = p.next_ring !== undefined
      ? `Rings passed: ${p.rings_passed} · next ring ${p.next_ring}, ${p.distance_m.toFixed(1)} m away`
      : (p.finished ? 'Goal reached!' : `Distance to goal: ${p.distance_m.toFixed(1)} m · walls: ${p.walls}`);
    if (state.you) {
      $('you-detail').textContent = `pilot #${state.you.id} · weight ${state.you.weight.toFixed(2)}` +
        (state.you.leader ? ' · you are the leader' : '');
    }
  }

  function connect() {
    const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
    ws = new WebSocket(`${proto}//${location.host}/ws${location.search}`);
    status('connecting', 'connecting…');
    ws.onopen = () => { retry = 500; status('connected', 'connected'); };
    ws.onmessage = (ev) => {
      let msg;
      try { msg = JSON.parse(ev.data); } catch (e) { return; }
      if (msg.type === 'state') show(msg);
      else if (msg.type === 'vote_ack') $('my-vote').textContent = names[msg.action] + ' ✓';
      else if (msg.type === 'error' && msg.code === 'rate_limited') $('my-vote').textContent = 'slow down: too many votes';
    };
    ws.onclose = () => {
      status('disconnected', `disconnected, retrying in ${(retry / 1000).toFixed(1)} s`);
      setTimeout(connect, retry);
      retry = Math.min(retry * 2, 8000);
    };
  }

  function vote(action) {
    $('my-vote').textContent = names[action];  // immediate feedback, confirmed by the ack
    if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify({ type: 'vote', action }));
    const btn = $('btn-' + action);
    btn.classList.add('pressed');
    setTimeout(() => btn.classList.remove('pressed'), 150);
  }

  document.addEventListener('keydown', (ev) => {
    const action = keys[ev.key];
    if (!action) return;
    ev.preventDefault();
    vote(action);
  });
  for (const btn of document.querySelectorAll('.pad button')) {
    btn.addEventListener('click', () => vote(btn.dataset.action));
  }
  // The camera reconnects too: a broken stream is reloaded.
  $('camera').addEventListener('error', () => {
    setTimeout(() => { $('camera').src = '/stream.mjpg?' + Date.now(); }, 1000);
  });
  connect();
})();
