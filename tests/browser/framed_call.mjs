// Workers inside MTurk's frame, as they meet the study: Debian's chromium headful under Xvfb,
// launched directly (cdp.mjs: background tabs really hidden, the default autoplay policy), a
// stand-in for MTurk's page on another origin (http://localhost) that frames the study
// (http://127.0.0.1) in a plain <iframe> with no allow attribute, and each worker in a window
// and a browser profile of their own. Everything read from a page is read over CDP without
// a user activation; every click is real input, and only on what the page asks for.
//
//   W1  in the frame: turns the alert on (the lobby's first step).
//   W2  in the frame: turns it on, then MTurk's page is reloaded: the alert is off again, the
//       page asks again, W2 clicks again.
//   W3  in the frame: turns it on, opens the lobby in its own window (a tab in front), turns
//       it on there too and allows notifications (the grant stands in for the prompt's Allow).
//   W4  a phone (390x844, touch) in the frame: taps the alert on, stays in front.
// W1-W3 put a news tab in front of their HIT for 30 s, then the admin calls. Each comes back
// only on what their page makes perceivable: inside the frame the chime (its alert sounding
// with the audio running: the tab's title is MTurk's and cannot flash there, which is
// checked), in the own window its tab title flashing. Each must answer within the call's
// window (study.call_response_s after the warning's study.call_warning_s) and fly. During the
// flight W1's keys are sent to MTurk's page by a click on its bar: the frame shows "Click here
// to fly", a click on it brings the keys back, and they never scroll MTurk's page. At the end
// W3's window sends the worker back to the frame, which shows the code and submits to
// turkSubmitTo; the log holds one assignment per worker, W3's paid as any other.
import { createServer } from 'node:http';
import { join } from 'node:path';
import { artifacts, check, finish, startServerFor, stopServer, tempDir } from './harness.mjs';
import { clickElement, evaluate, pressKey, screenshot, setDeviceMetrics, startHeadful, tap }
  from './cdp.mjs';
import { execFileSync } from 'node:child_process';

const BACKGROUND_S = Number(process.env.CROWDDRONE_BACKGROUND_S || 30);  // past the 10 s after which Chromium budgets a hidden page's timers
const adminToken = 'framed-admin-token-0123456789abcdef';
const db = join(tempDir('crowddrone-framed-'), 'study.db');
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const shot = (page, name) => screenshot(page, join(artifacts, `framed-${name}.png`));

// The stand-in for MTurk: its HIT page framing the study, its submit endpoint.
const submissions = [];
const turk = createServer((req, res) => {
  const url = new URL(req.url, 'http://localhost');
  if (url.pathname === '/mturk/externalSubmit') {
    let body = '';
    req.on('data', (d) => { body += d; });
    req.on('end', () => {
      submissions.push(Object.fromEntries(new URLSearchParams(body)));
      res.writeHead(200, { 'Content-Type': 'text/html' });
      res.end('<!doctype html><title>submitted</title><p>HIT submitted</p>');
    });
    return;
  }
  const src = url.searchParams.get('src') || '';
  const phone = url.searchParams.get('phone') === '1';
  res.writeHead(200, { 'Content-Type': 'text/html; charset=utf-8' });
  res.end(`<!doctype html><html><head><meta charset="utf-8">
${phone ? '<meta name="viewport" content="width=device-width, initial-scale=1">' : ''}
<title>Amazon Mechanical Turk</title>
<style>body{margin:0;font:14px sans-serif} #bar{height:44px;background:#232f3e;color:#fff;
display:flex;align-items:center;gap:1rem;padding:0 1rem} iframe{display:block;width:100%;
height:800px;border:0} #below{height:1400px;background:#eee}</style></head><body>
<div id="bar"><button id="details" type="button">HIT details</button><span>Time left 1:59:00</span></div>
<iframe id="hit" src="${src.replace(/"/g, '&quot;')}"></iframe><div id="below">MTurk's footer</div>
</body></html>`);
});
await new Promise((resolve) => turk.listen(0, '127.0.0.1', resolve));
const turkOrigin = `http://localhost:${turk.address().port}`;

const { server, url } = await startServerFor([
  '--study', '--db', db, '--set',
  `study.plan=figure-of-eight:borda:20,admin.token=${adminToken},study.min_votes_per_min=5`,
], { url: /Open (http:\/\/[^ ]+\/)/ });
const studyOrigin = new URL(url).origin;
const hitUrl = (worker, phone = false) => {
  const q = new URLSearchParams({ workerId: worker, assignmentId: 'A-' + worker, hitId: 'H1',
                                  turkSubmitTo: turkOrigin });
  return `${turkOrigin}/?${new URLSearchParams({ src: `${url}?${q}`, ...(phone ? { phone: '1' } : {}) })}`;
};
const call = async () => {
  const res = await fetch(url + 'api/admin/call',
                          { method: 'POST', headers: { Authorization: `Bearer ${adminToken}` } });
  return res.json();
};

const inFrame = (w, fn, ...args) => evaluate(w.frame, fn, ...args);
const phaseOf = (w) => inFrame(w, () => document.body.dataset.phase);
async function until(what, fn, timeout = 10000, every = 200) {
  const end = Date.now() + timeout;
  for (;;) {
    const v = await fn().catch(() => undefined);
    if (v) return v;
    if (Date.now() > end) throw new Error('timed out: ' + what);
    await sleep(every);
  }
}
const visible = (session, selector) => evaluate(session, (s) => {
  const el = document.querySelector(s);
  if (!el) return false;
  const r = el.getBoundingClientRect();
  return r.width > 0 && r.height > 0 && getComputedStyle(el).visibility !== 'hidden';
}, selector);

const { browser, stop } = await startHeadful();
const workers = [];
try {
  // Each worker: a profile and a window of their own, MTurk's page framing the study.
  for (const [i, name] of ['W1', 'W2', 'W3'].entries()) {
    const browserContextId = await browser.newContext();
    const page = await browser.newWindow(hitUrl(name), { browserContextId, left: 20 * i, top: 20 * i });
    const frame = await page.frame(studyOrigin);
    workers.push({ name, browserContextId, page, frame, tab: page });
  }
  const [w1, w2, w3] = workers;
  for (const w of workers) await until(`${w.name} in the lobby`, async () => (await phaseOf(w)) === 'lobby');
  check((await Promise.all(workers.map((w) => inFrame(w, () => document.body.dataset.framed)))).every((f) => f === 'true'),
        'the study page knows it is inside a frame (window.top !== window)');

  // The lobby's first step, as the worker meets it: the alert step, the waiting room behind it.
  const step = await Promise.all(workers.map(async (w) => [
    await visible(w.frame, '#alert-button'), await visible(w.frame, '#lobby-waiting'),
    await inFrame(w, () => document.body.dataset.alert)]));
  check(step.every(([button, room, alert]) => button && !room && alert === 'off'),
        `lobby: each frame first asks to turn the call alert on (${JSON.stringify(step)})`);
  await shot(w1.page, 'alert-step');
  const lead = await inFrame(w1, () => document.getElementById('lobby-lead').textContent);
  check(!/You may use other tabs meanwhile/.test(lead) && !/Notifications are blocked/.test(
    await inFrame(w1, () => document.getElementById('panel-lobby').textContent)),
        'lobby: a framed page does not claim what a frame cannot do');
  for (const w of workers) {
    await browser.activate(w.page);
    await clickElement(w.page, w.frame, '#alert-button');
  }
  for (const w of workers)
    await until(`${w.name}'s alert on`, async () => (await inFrame(w, () => document.body.dataset.alert)) === 'on', 3000);
  check(true, 'lobby: one click on "Turn on the call alert" starts the audio in each frame');
  // Arrow keys in the frame's lobby (no vote to cast) must not scroll MTurk's page either.
  const scroll0 = await evaluate(w1.page, () => scrollY);
  for (let k = 0; k < 3; k++) await pressKey(w1.page, 'ArrowDown');
  await sleep(300);
  const scroll1 = await evaluate(w1.page, () => scrollY);
  check(scroll1 === scroll0, `lobby: arrow keys in the frame do not scroll MTurk's page (${scroll0} -> ${scroll1})`);
  check(/inside Mechanical Turk's page/.test(await inFrame(w1, () => document.getElementById('lobby-lead').textContent)) &&
        await visible(w1.frame, '#popout-button'),
        'lobby: the framed page says the chime is its only alert there, and offers its own window');
  await shot(w1.page, 'lobby');

  // W2: MTurk's page is reloaded; the audio is gone with it, and the page asks again.
  await w2.page.goto(hitUrl('W2'));
  w2.frame = await w2.page.frame(studyOrigin);
  await until('W2 back in the lobby', async () => (await phaseOf(w2)) === 'lobby');
  const afterReload = [await inFrame(w2, () => document.body.dataset.alert), await visible(w2.frame, '#alert-button')];
  check(afterReload[0] === 'off' && afterReload[1],
        `reload: the alert is off again and the step is shown again (${afterReload})`);
  await browser.activate(w2.page);
  await clickElement(w2.page, w2.frame, '#alert-button');
  await until("W2's alert on again", async () => (await inFrame(w2, () => document.body.dataset.alert)) === 'on', 3000);

  // The server knows: the crowd table's alert column.
  const overview = async () => (await (await fetch(url + 'api/admin/overview',
    { headers: { Authorization: `Bearer ${adminToken}` } })).json()).live.crowd;
  await until('the alert on the crowd table', async () =>
    (await overview()).filter((c) => c.alert === 'on').length === 3, 6000);
  check(true, "the crowd table shows each worker's alert as on (the heartbeat's alert)");

  // W1 tries the window of its own and closes it at once: the lobby comes back to the frame,
  // the member and its waiting kept.
  await browser.activate(w1.page);
  const waitedBefore = await inFrame(w1, () => document.getElementById('lobby-waiting').textContent);
  const tryComing = browser.waitForPopup({ openerId: w1.page.targetId });
  await clickElement(w1.page, w1.frame, '#popout-button');
  const tried = await tryComing;
  await until("W1's window in the lobby", async () => (await evaluate(tried, () => document.body.dataset.phase)) === 'lobby');
  await until('W1 frame waits', async () => (await phaseOf(w1)) === 'elsewhere', 5000);
  await browser.closeTarget(tried);
  await until('W1 back in the frame', async () => (await phaseOf(w1)) === 'lobby', 5000);
  const secs = (c) => { const [m, x] = c.split(':').map(Number); return m * 60 + x; };
  const waitedAfter = await inFrame(w1, () => document.getElementById('lobby-waiting').textContent);
  check(secs(waitedAfter) >= secs(waitedBefore) && (await overview()).length === 3,
        `own window closed early: the lobby is back in the frame, its waiting kept (${waitedBefore} -> ${waitedAfter})`);

  // W3: the lobby in its own window, a tab in front of MTurk's.
  await browser.activate(w3.page);
  const popupComing = browser.waitForPopup({ openerId: w3.page.targetId });
  await clickElement(w3.page, w3.frame, '#popout-button');
  const own = await popupComing;
  await until('the own window loaded', async () => (await evaluate(own, () => document.readyState)) === 'complete');
  await until('the own window in the lobby', async () => (await evaluate(own, () => document.body.dataset.phase)) === 'lobby');
  await until('the frame waits for the window', async () => (await phaseOf(w3)) === 'elsewhere', 5000);
  check(true, 'own window: the lobby moved to a top-level window; the frame says where the worker is');
  check(!(await evaluate(own, () => location.href)).includes('handoff='),
        'own window: the hand-off code is taken out of its address');
  await browser.grantNotifications(studyOrigin, { browserContextId: w3.browserContextId });
  await clickElement(own, null, '#alert-button');
  await until("the own window's alert on", async () => (await evaluate(own, () => document.body.dataset.alert)) === 'on', 3000);
  if (await visible(own, '#notify-button')) await clickElement(own, null, '#notify-button');
  await until('notifications on', async () => (await evaluate(own, () => Notification.permission)) === 'granted', 3000);
  check(/title flashes, and a notification appears/.test(await evaluate(own, () => document.getElementById('lobby-lead').textContent)),
        'own window: says its title flashes and a notification appears');
  await shot(own, 'own-window');
  w3.tab = own;

  // W4: a phone, in the frame, in front all along.
  const phoneContext = await browser.newContext();
  const phonePage = await browser.newWindow('about:blank', { browserContextId: phoneContext, left: 600, top: 0 });
  await setDeviceMetrics(phonePage, { width: 390, height: 844, mobile: true, deviceScaleFactor: 3, touch: true });
  await phonePage.goto(hitUrl('W4', true));
  const phone = { name: 'W4', page: phonePage, frame: await phonePage.frame(studyOrigin), tab: phonePage };
  await until('W4 in the lobby', async () => (await phaseOf(phone)) === 'lobby');
  check(await inFrame(phone, () => matchMedia('(pointer: coarse)').matches &&
        getComputedStyle(document.querySelector('#panel-preview .for-touch') || document.body).display !== 'none' &&
        [...document.querySelectorAll('.for-keys')].every((e) => e.offsetParent === null)),
        'phone: touch words, no arrow-key words');
  const r = await inFrame(phone, () => JSON.parse(JSON.stringify(document.getElementById('alert-button').getBoundingClientRect())));
  const box = await evaluate(phonePage, () => JSON.parse(JSON.stringify(document.getElementById('hit').getBoundingClientRect())));
  await tap(phonePage, box.left + r.left + r.width / 2, box.top + r.top + r.height / 2);
  await until("the phone's alert on", async () => (await inFrame(phone, () => document.body.dataset.alert)) === 'on', 3000);
  check(true, 'phone: a tap turns the call alert on');
  await shot(phonePage, 'phone-lobby');

  // Into the background: a news tab in front of each HIT (W3: of its own window).
  const news = [];
  for (const w of workers) news.push(await browser.newTab('about:blank', w.tab));
  const hidden = await Promise.all(workers.map((w) => evaluate(w.tab === w.page ? w.frame : w.tab,
                                                               () => document.visibilityState)));
  check(hidden.every((v) => v === 'hidden'), `background: each study page is hidden (${hidden})`);
  const mturkTitle = await browser.titleOf(w1.page);
  await sleep(BACKGROUND_S * 1000);
  const lobbyAfter = await Promise.all([w1, w2].map(phaseOf));
  check(lobbyAfter.every((p) => p === 'lobby') &&
        (await evaluate(own, () => document.body.dataset.phase)) === 'lobby',
        `background: after ${BACKGROUND_S} s everyone is still in the lobby (${lobbyAfter})`);

  // The call. Each worker perceives it (or not) and comes back; nothing else tells them.
  const called = await call();
  check(called.ok === true, `admin call: ${JSON.stringify(called)}`);
  const calledAt = Date.now();
  const perceived = async (w) => {
    if (w === w3) {  // the own window: its tab's title
      const t = await browser.titleOf(own);
      return /^(🔔|⏳)/.test(t) ? `title "${t}"` : null;
    }
    const s = await inFrame(w, () => [document.body.dataset.alerting, document.body.dataset.sound,
                                       document.body.dataset.alert]);
    return s[0] && s[1] === 'running' && s[2] === 'on' ? `the chime (${s[0]})` : null;
  };
  const answered = {};
  const phoneAnswer = (async () => {
    await until('W4 called', async () => (await phaseOf(phone)) === 'called', 40000, 250);
    const b = await inFrame(phone, () => JSON.parse(JSON.stringify(document.getElementById('ready-button').getBoundingClientRect())));
    await tap(phonePage, box.left + b.left + b.width / 2, box.top + b.top + b.height / 2);
  })();
  await Promise.all(workers.map(async (w, i) => {
    const how = await until(`${w.name} perceives the call`, () => perceived(w), 40000, 1000);
    answered[w.name] = { how, after_s: (Date.now() - calledAt) / 1000 };
    await browser.activate(w.tab);
    if (w === w3) await shot(own, 'call-own-window');
    else if (i === 0) await shot(w.page, 'warning');
    // Back in front: the page says what to do; the worker presses "I'm ready" when it shows.
    const session = w.tab === w.page ? w.frame : own;
    await until(`${w.name} called`, async () => (await evaluate(session, () => document.body.dataset.phase)) === 'called', 40000, 250);
    if (i === 0) await shot(w.page, 'call');
    await clickElement(w.tab, w.tab === w.page ? w.frame : null, '#ready-button');
    answered[w.name].ready_s = (Date.now() - calledAt) / 1000;
  }));
  await phoneAnswer;
  check(mturkTitle === await browser.titleOf(w1.page) && mturkTitle === 'Amazon Mechanical Turk',
        `inside the frame the tab's title stays MTurk's ("${await browser.titleOf(w1.page)}")`);
  console.log('answers:', JSON.stringify(answered));
  check(['W1', 'W2', 'W3'].every((n) => answered[n] && /chime|title/.test(answered[n].how)),
        'each worker perceived the call from the background');
  const flying = async () => Promise.all([phaseOf(w1), phaseOf(w2), evaluate(own, () => document.body.dataset.phase), phaseOf(phone)]);
  await until('everyone flying', async () => (await flying()).every((p) => p === 'flying'), 40000, 250);
  check(true, `all four answered the call within its window and fly (${JSON.stringify(answered)})`);

  // The phone: camera and pad in view together, within the frame's 800 px.
  const layout = await inFrame(phone, () => {
    const rect = (id) => document.querySelector(id).getBoundingClientRect();
    const cam = rect('#camera'), pad = rect('.pad');
    return { camBottom: cam.bottom, padTop: pad.top, padBottom: pad.bottom, width: innerWidth, height: innerHeight };
  });
  check(layout.camBottom > 0 && layout.padBottom <= 800 && layout.padTop >= layout.camBottom - 1 &&
        layout.padBottom <= layout.height && !(await visible(phone.frame, '#focus-banner')),
        `phone: camera and pad in view together, no keys banner (${JSON.stringify(layout)})`);
  await shot(phonePage, 'phone-flying');

  // Keys: a click on MTurk's bar takes them; the frame says where to click; they come back.
  await browser.activate(w1.page);
  await clickElement(w1.page, null, '#details');  // "HIT details" on MTurk's bar
  console.log('focus after the click on the bar:', JSON.stringify({
    top: await evaluate(w1.page, () => [document.hasFocus(), document.activeElement && document.activeElement.id, scrollY]),
    frame: await inFrame(w1, () => [document.hasFocus(), document.getElementById('focus-banner').hidden, document.body.dataset.phase]) }));
  await until('the "Click here to fly" banner', () => visible(w1.frame, '#focus-banner'), 3000);
  check(true, 'keys: after a click on MTurk\'s bar the frame shows "Click here to fly"');
  await shot(w1.page, 'focus-banner');
  await clickElement(w1.page, w1.frame, '#focus-banner');
  const scrollBefore = await evaluate(w1.page, () => scrollY);
  for (let k = 0; k < 4; k++) { await pressKey(w1.page, 'ArrowDown'); await sleep(250); }
  const voted = await inFrame(w1, () => document.getElementById('my-vote').textContent);
  const scrollAfter = await evaluate(w1.page, () => scrollY);
  check(/backward/.test(voted) && scrollAfter === scrollBefore && !(await visible(w1.frame, '#focus-banner')),
        `keys: after a click on the banner the arrows vote ("${voted}") and MTurk's page does not scroll (${scrollBefore} -> ${scrollAfter})`);

  // Everyone flies to the end, voting now and then (the pay's participation).
  const pilots = [w1, w2, w3, phone];
  // One vote from worker w: a click on the pad where it flies (a tap on the phone).
  const voteOnce = async (w) => {
    if (w === phone) {
      const b = await inFrame(phone, () => JSON.parse(JSON.stringify(document.getElementById('btn-forward').getBoundingClientRect())));
      await tap(phonePage, box.left + b.left + b.width / 2, box.top + b.top + b.height / 2, { allowHidden: true });
      return;
    }
    await browser.activate(w.tab);
    await clickElement(w.tab, w.tab === own ? null : w.frame, '#btn-forward');
  };
  const end = Date.now() + 40000;
  while (Date.now() < end) {
    const phases = await flying();
    if (phases.every((p) => p !== 'flying')) break;
    for (const [i, w] of pilots.entries()) {
      if (phases[i] !== 'flying') continue;
      try {
        await voteOnce(w);
      } catch (e) {  // the run ended between the look and the click: the pad is gone
        if ((await flying())[i] === 'flying') throw e;
      }
    }
    await sleep(300);
  }
  check((await flying()).every((p) => p === 'done'), `the flight ends: everyone done (${await flying()})`);

  // W3: the own window sends the worker back; the frame shows the code and submits.
  const ownDone = [await visible(own, '#done-elsewhere'), await visible(own, '#submit-button')];
  check(ownDone[0] && !ownDone[1], `own window: done, it points back to MTurk's tab, no Submit there (${ownDone})`);
  await browser.closeTarget(own);
  await browser.activate(w3.page);
  await until('the frame takes the HIT back', async () => (await phaseOf(w3)) === 'done', 10000);
  const code = (await inFrame(w3, () => document.getElementById('code').textContent)).trim();
  check(/^[0-9a-f]{16}$/.test(code), `frame: shows the completion code (${code})`);
  await shot(w3.page, 'frame-done');
  await clickElement(w3.page, w3.frame, '#submit-button');
  await until('the submission', async () => submissions.length === 1, 5000);
  check(submissions[0].assignmentId === 'A-W3' && submissions[0].code === code,
        `frame: Submit posts to turkSubmitTo/mturk/externalSubmit (${JSON.stringify(submissions[0])})`);
  for (const t of news) await browser.closeTarget(t).catch(() => {});
} catch (e) {
  check(false, 'the framed workers: ' + (e && e.stack || e));
} finally {
  await stop();
  const status = await stopServer(server);
  check(status === 0, `the server stops cleanly (${status})`);
  turk.close();
}

// The log, reopened: one assignment per worker, W3's in its own window counted as any other.
try {
  const rows = JSON.parse(execFileSync('sqlite3', ['-json', db,
    'SELECT assignment, exit_status, participated, total_usd AS owed FROM pay ORDER BY assignment'],
  { stdio: ['ignore', 'pipe', 'pipe'] }).toString() || '[]');
  console.log('pay:', JSON.stringify(rows));
  check(rows.length === 4 && rows.every((r) => r.exit_status === 'completed'),
        'log: four assignments, each completed');
  const w3pay = rows.find((r) => r.assignment === 'A-W3');
  check(w3pay && w3pay.participated === 1 && w3pay.owed > 0.5,
        `log: W3, who flew in its own window, took part and is owed the base and its waiting (${JSON.stringify(w3pay)})`);
} catch (e) {
  check(false, 'log: ' + e.message);
}
finish();
