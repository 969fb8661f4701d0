// End-to-end: the worker page's study mode in Debian's chromium against a real server.
// A HIT's whole life as MTurk's ExternalQuestion would drive it: the preview (no voting), the
// lobby (waiting time counting, the token kept, a second tab taking over, away and back), the
// admin's call (401 on a wrong token; the alert: title flashing, notification, sound
// unlocked), "I'm ready", two runs of the plan (camera, votes acknowledged), the done panel
// and its Submit button, whose POST lands on a local turkSubmitTo; a repeat worker blocked, a
// page without an assignment refused. Then SIGTERM, and the assignments' exit statuses and
// the pay row in SQLite. Keeps a screenshot of each phase as an artifact.
import { execFileSync } from 'node:child_process';
import { randomBytes } from 'node:crypto';
import { createServer } from 'node:http';
import { join } from 'node:path';

import { artifacts, cameraShows, check, finish, launch, startServer, stopServer, tempDir } from './harness.mjs';

const db = join(tempDir('crowddrone-study-'), 'study.db');
const adminToken = randomBytes(16).toString('hex');

// MTurk's side of the Submit button: records every request, answers 200.
const submissions = [];
let submitted = null;
const submittedOnce = new Promise((resolve) => { submitted = resolve; });
const turk = createServer((req, res) => {
  let body = '';
  req.on('data', (d) => { body += d; });
  req.on('end', () => {
    const record = { method: req.method, path: req.url, type: req.headers['content-type'] || '',
                     fields: Object.fromEntries(new URLSearchParams(body)) };
    submissions.push(record);
    res.writeHead(200, { 'Content-Type': 'text/html' });
    res.end('<!doctype html><title>submitted</title><p>HIT submitted</p>');
    if (req.method === 'POST') submitted(record);
  });
});
await new Promise((resolve) => turk.listen(0, '127.0.0.1', resolve));
const turkSubmitTo = `http://127.0.0.1:${turk.address().port}`;

const { server, url } = await startServer([
  '--study', '--db', db, '--set',
  `study.plan=figure-of-eight:borda:4,figure-of-eight:mob:4,admin.token=${adminToken},study.call_warning_s=0`,
  '--bots', 'optimal:2']);

async function call(token) {
  const headers = token === undefined ? {} : { Authorization: `Bearer ${token}` };
  const res = await fetch(url + 'api/admin/call', { method: 'POST', headers });
  let body = null;
  try { body = await res.json(); } catch (e) { /* 401 may be plain text */ }
  return { status: res.status, body };
}

// What the page sends, receives and notifies, recorded before its own scripts run.
function record() {
  window.__sockets = [];
  window.__sent = [];
  window.__received = [];
  window.__notifications = [];
  const Socket = window.WebSocket;
  window.WebSocket = class extends Socket {
    constructor(...args) {
      super(...args);
      window.__sockets.push(String(args[0]));
      this.addEventListener('message', (ev) => window.__received.push(String(ev.data)));
    }
    send(data) {
      // window.__dropPings silences the heartbeat (as a frozen tab would); __letOnePing passes
      // the next ping anyway.
      if (window.__dropPings && JSON.parse(data).type === 'ping') {
        if (!window.__letOnePing) return undefined;
        window.__letOnePing = false;
      }
      window.__sent.push(String(data));
      return super.send(data);
    }
  };
  if ('Notification' in window) {
    const Shown = window.Notification;
    window.Notification = class extends Shown {
      constructor(title, options) { window.__notifications.push(title); super(title, options); }
    };
  }
}

const sent = (page, type) =>
  page.evaluate((t) => window.__sent.map((s) => JSON.parse(s)).filter((m) => m.type === t).length, type);
const phaseOf = (page) => page.evaluate(() => document.body.dataset.phase);
const waitPhase = (page, phase, timeout = 10000) =>
  page.waitForFunction((p) => document.body.dataset.phase === p, phase, { timeout });
const seconds = (clock) => { const [m, s] = clock.split(':').map(Number); return m * 60 + s; };
const shot = (page, name) => page.screenshot({ path: join(artifacts, `study-${name}.png`) });

const context = await launch(['--autoplay-policy=user-gesture-required']);
let shownCode = null, shownEarned = null;
try {
  await context.grantPermissions(['notifications'], { origin: new URL(url).origin });
  await context.addInitScript(record);

  // Preview: MTurk shows the HIT before it is accepted.
  const preview = await context.newPage();
  await preview.goto(url + '?assignmentId=ASSIGNMENT_ID_NOT_AVAILABLE&hitId=H1');
  try {
    await waitPhase(preview, 'preview');
    check(true, 'preview: the preview panel is shown');
  } catch (e) {
    check(false, `preview: the preview panel is shown (data-phase ${await phaseOf(preview)})`);
  }
  check(await preview.isVisible('#panel-preview') && await preview.isVisible('.instructions') &&
        !(await preview.isVisible('.pad')) && !(await preview.isVisible('#panel-lobby')),
        'preview: instructions and the key diagram, no pad, no lobby');
  check(await cameraShows(preview),
        'preview: the live camera is shown (natural width 640)');
  await preview.keyboard.press('ArrowUp');
  await preview.waitForTimeout(500);
  check(await sent(preview, 'vote') === 0 && await preview.textContent('#my-vote') === 'none yet',
        'preview: ArrowUp sends no vote');
  check(await preview.evaluate(() => Object.keys(localStorage).length) === 0,
        'preview: no token is stored');
  await shot(preview, 'preview');
  await preview.close();

  // Accepted: the lobby.
  const query = `?workerId=W1&assignmentId=A1&hitId=H1&turkSubmitTo=${encodeURIComponent(turkSubmitTo)}`;
  const first = await context.newPage();
  await first.goto(url + query);
  await waitPhase(first, 'lobby');
  check(await first.isVisible('#panel-lobby') && !(await first.isVisible('#camera')),
        'lobby: the lobby panel is shown, without the camera');
  const token = await first.evaluate(() => localStorage.getItem('crowddrone.token.A1'));
  check(typeof token === 'string' && token.length > 0, 'lobby: the welcome token is stored');
  check(first.workers().some((w) => w.url().endsWith('/heartbeat.js')),
        'lobby: the heartbeat runs in a Worker');

  // A second tab of the same assignment takes over, presenting the stored token; the first
  // shows why and does not reconnect.
  const page = await context.newPage();
  await page.goto(url + query);
  await waitPhase(page, 'lobby');
  check((await page.evaluate(() => window.__sockets[0])).includes('token=' + encodeURIComponent(token)),
        'second tab: /ws is opened with the stored token');
  try {
    await waitPhase(first, 'closed', 5000);
    const why = await first.textContent('#closed-message');
    check(why.length > 0 && await first.isVisible('#takeover-button'),
          `first tab: told it was taken over ("${why}")`);
  } catch (e) {
    check(false, `first tab: told it was taken over (data-phase ${await phaseOf(first)})`);
  }
  await first.waitForTimeout(2500);
  check(await first.evaluate(() => window.__sockets.length) === 1, 'first tab: does not reconnect');
  await shot(first, 'taken-over');
  await first.close();

  // The lobby's first step: the call alert, one click; until then the waiting room waits.
  check(await page.isVisible('#alert-button') && !(await page.isVisible('#lobby-waiting')) &&
        await page.evaluate(() => document.body.dataset.alert) === 'off',
        'lobby: first the step "Turn on the call alert", the waiting room behind it');
  await page.click('#alert-button');  // the gesture that lets the call's chime play
  await page.waitForFunction(() => document.body.dataset.alert === 'on', null, { timeout: 3000 })
    .catch(() => {});
  check(await page.evaluate(() => document.body.dataset.alert) === 'on' &&
        await page.isVisible('#lobby-waiting') && !(await page.isVisible('#alert-button')),
        `lobby: after the click the alert is on and the waiting room shows (alert ${
          await page.evaluate(() => document.body.dataset.alert)})`);
  await page.waitForFunction(() => window.__sent.some((s) => JSON.parse(s).alert === 'on'),
                             null, { timeout: 4000 }).catch(() => {});
  check(await page.evaluate(() => window.__sent.some((s) => JSON.parse(s).alert === 'on')),
        'lobby: the heartbeat says the alert is on');
  check(await page.evaluate(() => document.body.dataset.framed) === 'false' &&
        !(await page.isVisible('#popout-button')),
        'lobby: a top-level page knows it is not framed and offers no window of its own');
  const waited0 = seconds(await page.textContent('#lobby-waiting'));
  await page.waitForTimeout(2500);
  const waited1 = seconds(await page.textContent('#lobby-waiting'));
  check(waited1 >= waited0 + 2, `lobby: the waiting time advances (${waited0} s -> ${waited1} s)`);
  check(/^\$\d+\.\d\d$/.test(await page.textContent('#lobby-pay')),
        `lobby: waiting pay shown (${await page.textContent('#lobby-pay')})`);
  check(Number(await page.textContent('#lobby-crowd')) >= 1,
        `lobby: the crowd waiting is shown (${await page.textContent('#lobby-crowd')})`);
  check(/Keep this tab open/.test(await page.textContent('#lobby-lead')) &&
        /title flashes, and a notification appears/.test(await page.textContent('#lobby-lead')),
        `lobby: says what alerts a top-level page ("${await page.textContent('#lobby-lead')}")`);
  check(await sent(page, 'ping') >= 1, `lobby: heartbeats sent (${await sent(page, 'ping')})`);
  await shot(page, 'lobby');

  // Away: no heartbeat for study.heartbeat_timeout_s (10 s); a key press brings it back.
  await page.evaluate(() => { window.__dropPings = true; });
  try {
    await waitPhase(page, 'away', 16000);
    check(await page.isVisible('#panel-away') && /press any key/i.test(await page.textContent('#panel-away')),
          'away: without heartbeats the away panel asks for a key');
    await shot(page, 'away');
    await page.evaluate(() => { window.__letOnePing = true; });
    await page.keyboard.press('Shift');
    await waitPhase(page, 'lobby', 1500);
    check(true, 'away: a key press sends a ping and the worker is back in the lobby');
  } catch (e) {
    check(false, `away: the away panel and back (data-phase ${await phaseOf(page)})`);
  }
  await page.evaluate(() => { window.__dropPings = false; });

  // The admin calls the flight.
  const title = await page.title();
  check((await call()).status === 401, 'admin call without a token: 401');
  check((await call(adminToken + 'x')).status === 401, 'admin call with a wrong token: 401');
  const called = await call(adminToken);
  check(called.status === 200 && called.body && called.body.ok === true,
        `admin call with the token: 200 ${JSON.stringify(called.body)}`);
  await waitPhase(page, 'called');
  check(await page.isVisible('#ready-button'), 'called: the ready button is visible');
  const left = Number(await page.textContent('#call-seconds'));
  check(left > 0 && left <= 60, `called: the seconds left are shown (${left})`);
  await page.waitForFunction((t) => document.title !== t, title, { timeout: 3000 }).catch(() => {});
  const flashed = await page.title();
  check(flashed !== title, `called: the title flashes ("${flashed}")`);
  const permission = await page.evaluate(() => Notification.permission);
  check(permission === 'granted' && await page.evaluate(() => window.__notifications.length) === 1,
        `called: a notification is shown (permission ${permission})`);
  check(await page.evaluate(() => document.body.dataset.sound) === 'running',
        `called: the chime plays (audio ${await page.evaluate(() => document.body.dataset.sound)})`);
  await shot(page, 'called');
  await page.click('#ready-button');
  check(await sent(page, 'ready') === 1, 'called: the ready button sends {"type":"ready"}');

  // Flying: the plan's first run.
  await waitPhase(page, 'flying', 15000);
  check(await page.isVisible('#camera') && await page.isVisible('.pad'), 'flying: camera and pad shown');
  check(await page.title() === title, 'flying: the title stops flashing');
  check(await cameraShows(page, 5000),
        'flying: camera frames arrive (natural width 640)');
  check(/\d of 2/.test(await page.textContent('#run-label')),
        `flying: the run index is shown ("${await page.textContent('#run-label')}")`);
  await page.keyboard.press('ArrowUp');
  try {
    await page.waitForFunction(() => document.getElementById('my-vote').textContent.includes('✓'),
                               null, { timeout: 3000 });
    check((await page.textContent('#my-vote')).startsWith('forward'), 'flying: the vote is acknowledged');
  } catch (e) {
    check(false, `flying: the vote is acknowledged ("${await page.textContent('#my-vote')}")`);
  }
  await page.waitForTimeout(300);
  await shot(page, 'flying');

  // Keep voting, as a worker who takes part (study.min_votes_per_min), until both runs end.
  const flyingUntil = Date.now() + 30000;
  let runsSeen = new Set();
  while (await phaseOf(page) === 'flying' && Date.now() < flyingUntil) {
    runsSeen.add(await page.textContent('#run-index'));
    await page.keyboard.press('ArrowUp');
    await page.waitForTimeout(500);
  }
  check(runsSeen.has('1') && runsSeen.has('2'), `flying: both runs shown (${[...runsSeen]})`);

  // Done after both runs: what they earned, the code, the Submit button.
  await waitPhase(page, 'done', 10000);
  shownCode = (await page.textContent('#code')).trim();
  shownEarned = await page.textContent('#earned');
  const earned = shownEarned;
  check(/^[A-Za-z0-9_-]{4,}$/.test(shownCode), `done: the completion code is shown (${shownCode})`);
  check(/^\$\d+\.\d\d$/.test(earned), `done: the amount earned is shown (${earned})`);
  const form = await page.evaluate(() => {
    const f = document.getElementById('submit-form');
    return { action: f.action, method: f.method,
             fields: Object.fromEntries(new FormData(f)) };
  });
  check(form.action === turkSubmitTo + '/mturk/externalSubmit' && form.method === 'post',
        `done: the form posts to turkSubmitTo/mturk/externalSubmit (${form.method} ${form.action})`);
  check(form.fields.assignmentId === 'A1' && form.fields.code === shownCode,
        `done: the form's fields (${JSON.stringify(form.fields)})`);
  await shot(page, 'done');
  await page.click('#submit-button');
  const got = await Promise.race([submittedOnce, page.waitForTimeout(10000).then(() => null)]);
  check(got !== null && got.method === 'POST' && got.path === '/mturk/externalSubmit',
        `submit: turkSubmitTo received ${got ? got.method + ' ' + got.path : 'nothing'}`);
  check(got !== null && got.type.startsWith('application/x-www-form-urlencoded') &&
        got.fields.assignmentId === 'A1' && got.fields.code === shownCode,
        `submit: the fields are assignmentId=A1 and the code shown (${got ? JSON.stringify(got.fields) : '-'})`);

  // The same worker on another assignment: blocked, told why, no Submit button.
  const repeat = await context.newPage();
  await repeat.goto(url + `?workerId=W1&assignmentId=A2&hitId=H1&turkSubmitTo=${encodeURIComponent(turkSubmitTo)}`);
  await waitPhase(repeat, 'blocked');
  const why = await repeat.textContent('#blocked-message');
  check(why.length > 0 && await repeat.isVisible('#panel-blocked') && !(await repeat.isVisible('#submit-form')),
        `repeat worker: blocked without a Submit button ("${why}")`);
  await shot(repeat, 'blocked');
  // No assignment on the URL: refused, and the page does not retry.
  const anonymous = await context.newPage();
  await anonymous.goto(url + '?workerId=W3');
  await waitPhase(anonymous, 'closed');
  await anonymous.waitForTimeout(1500);
  check(await anonymous.evaluate(() => window.__sockets.length) === 1,
        `no assignment: refused ("${await anonymous.textContent('#closed-message')}"), no reconnect`);
} catch (e) {
  check(false, 'the study page works: ' + e.message);
} finally {
  await context.close();
  turk.close();
}

const code = await stopServer(server);
check(code === 0, 'the server stops cleanly on SIGTERM');
const sql = (q) => {
  try {
    return execFileSync('sqlite3', [db, q], { stdio: ['ignore', 'pipe', 'pipe'] }).toString().trim();
  } catch (e) {
    return 'error: ' + String(e.stderr).trim();
  }
};
const status = sql("SELECT exit_status || '|' || code FROM assignments WHERE assignment = 'A1'");
check(status === `completed|${shownCode}`, `the assignment A1 is completed with the code shown (${status})`);
const pay = sql("SELECT waiting_s, flying_s, votes, participated, total_usd FROM pay " +
                "WHERE assignment = 'A1'");
check(pay.split('\n').length === 1 && pay.includes('|'), `the pay view has a row for A1 (${pay})`);
const [waitingS, flyingS, votes, participated, totalUsd] = pay.split('|').map(Number);
check(waitingS > 4 && flyingS > 4 && votes >= 10 && participated === 1,
      'the pay row counts the lobby, the flight and the votes; A1 participated');
check(shownEarned === '$' + totalUsd.toFixed(2),
      `the page showed what the pay view owes (${shownEarned}, total_usd ${totalUsd})`);
check(sql("SELECT COUNT(*) FROM assignments WHERE assignment = 'ASSIGNMENT_ID_NOT_AVAILABLE'") === '0',
      'the preview made no assignment');
check(sql("SELECT exit_status FROM assignments WHERE assignment = 'A2'") === 'blocked',
      'the repeat assignment A2 is stored as blocked');
finish();
