// End-to-end: the admin dashboard (docs/DASHBOARD.md) in Debian's chromium against a
// real study server, driven as a researcher would: log in with the printed URL (the token
// leaves the address bar), see three workers fill the lobby, call the flight, watch them fly
// (the crowd table, sorted; their votes on the live Figure 4 timeline; the metrics), switch the
// aggregator, kick a troll (their page is told, the table shows it), end the flight, open the
// finished run's report (map and Figure 3 bars drawn) and download its votes as CSV with the
// stored row count. Also: the socket reconnects after a close, a wrong token gets 401 and the
// login page, the API refuses a request without a token. Keeps screenshots as artifacts.
import { execFileSync } from 'node:child_process';
import { readFileSync } from 'node:fs';
import { join } from 'node:path';

import { artifacts, cameraShows, check, finish, launch, startServerFor, stopServer, tempDir } from './harness.mjs';

const db = join(tempDir('crowddrone-admin-'), 'admin.db');
const { server, url, admin } = await startServerFor([
  '--study', '--db', db, '--plan', 'figure-of-eight:borda:600,figure-of-eight:mob:600',
  '--set', 'study.call_response_s=20,study.call_warning_s=0'],
{ url: /Open (http:\/\/[^ ]+\/)/, admin: /Admin: (http:\/\/\S+\/admin\?token=\S+)/ });
const adminToken = new URL(admin).searchParams.get('token');
const origin = new URL(url).origin;

// The admin page's sockets, recorded before its scripts run (to close one and see it reconnect).
function recordSockets() {
  window.__sockets = [];
  const Socket = window.WebSocket;
  window.WebSocket = class extends Socket {
    constructor(...args) {
      super(...args);
      window.__sockets.push(this);
    }
  };
}

const workerPhase = (page) => page.evaluate(() => document.body.dataset.phase);
const waitWorkerPhase = (page, phases, timeout = 15000) =>
  page.waitForFunction((ps) => ps.includes(document.body.dataset.phase), phases, { timeout });
// The crowd table as {name: phase}.
const crowd = (page) => page.evaluate(() => Object.fromEntries(
  Array.from(document.querySelectorAll('#crowd tbody tr[data-member]')).map((tr) =>
    [tr.querySelector('strong').textContent, tr.querySelector('.phase').textContent])));
const waitCrowd = (page, names, phase, timeout) => page.waitForFunction(([ns, p]) => {
  const rows = Array.from(document.querySelectorAll('#crowd tbody tr[data-member]'));
  const phaseOf = (n) => {
    const tr = rows.find((r) => r.querySelector('strong').textContent === n);
    return tr ? tr.querySelector('.phase').textContent : null;
  };
  return ns.every((n) => [].concat(p).includes(phaseOf(n)));
}, [names, phase], { timeout });
// What happened, for a failed check's message.
const said = async (page) => `crowd ${JSON.stringify(await crowd(page))}, ` +
  `message "${await page.textContent('#control-message')}", status "${await page.textContent('#status')}"`;
const shot = (page, name) => page.screenshot({ path: join(artifacts, name) });
// The number of distinct colours in a canvas (sampled): a drawn chart has many, a blank one 1.
const colours = (page, id) => page.evaluate((i) => {
  const c = document.getElementById(i);
  if (!c || !c.width || !c.height) return 0;
  const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
  const seen = new Set();
  for (let k = 0; k < d.length; k += 4 * 7) seen.add(`${d[k]},${d[k + 1]},${d[k + 2]},${d[k + 3]}`);
  return seen.size;
}, id);
// An API call from the admin page with the token it keeps.
const api = (page, path) => page.evaluate(async (p) => {
  const res = await fetch(p, {
    headers: { Authorization: 'Bearer ' + sessionStorage.getItem('crowddrone.admin.token') } });
  return { status: res.status, body: await res.json().catch(() => null) };
}, path);

// Every worker page presses arrow keys every 300 ms for `ms` (the page votes on keydown).
const KEYS = ['ArrowUp', 'ArrowUp', 'ArrowLeft', 'ArrowRight', 'ArrowDown'];
async function fly(pages, ms) {
  const until = Date.now() + ms;
  await Promise.all(pages.map(async (p, i) => {
    for (let k = i; Date.now() < until; k++) {
      if (p.isClosed()) return;
      await p.keyboard.press(KEYS[k % KEYS.length]);
      await p.waitForTimeout(300);
    }
  }));
}

const context = await launch();
const kickedAssignment = 'A3';
try {
  // Three workers accept the HIT and wait in the lobby.
  const workers = [];
  for (const n of [1, 2, 3]) {
    const page = await context.newPage();
    await page.goto(url + `?workerId=W${n}&assignmentId=A${n}&hitId=H1&turkSubmitTo=` +
                    encodeURIComponent('http://127.0.0.1:1/'));
    workers.push(page);
  }
  for (const [i, page] of workers.entries()) {
    await waitWorkerPhase(page, ['lobby']).catch(() => {});
    check(await workerPhase(page) === 'lobby', `worker W${i + 1}: in the lobby (${await workerPhase(page)})`);
  }

  // The researcher opens the printed URL: the dashboard, and the token leaves the address bar.
  const page = await context.newPage();
  await page.addInitScript(recordSockets);
  await page.setViewportSize({ width: 1280, height: 800 });
  const dialogs = [];
  page.on('dialog', (d) => {
    dialogs.push(d.type());
    d.accept(d.type() === 'prompt' ? 'trolling (test)' : undefined);
  });
  const opened = await page.goto(admin);
  check(opened.status() === 200, `admin: the printed URL opens the dashboard (HTTP ${opened.status()})`);
  check(!page.url().includes('token') && new URL(page.url()).pathname === '/admin',
        `admin: the token left the address bar (${page.url()})`);
  check(await page.evaluate(() => sessionStorage.getItem('crowddrone.admin.token')) === adminToken,
        'admin: the token is kept in sessionStorage');
  await page.waitForFunction(() => document.getElementById('status').textContent === 'live',
                             null, { timeout: 10000 }).catch(() => {});
  check(await page.textContent('#status') === 'live',
        `admin: /ws/admin is live (${await page.textContent('#status')})`);
  check(await cameraShows(page, 10000),
        'admin: the camera streams (natural width 640)');

  // The lobby fills; the researcher calls the flight.
  try {
    await waitCrowd(page, ['W1', 'W2', 'W3'], 'lobby', 10000);
    check(true, 'crowd: W1, W2, W3 are in the table, in the lobby');
  } catch (e) {
    check(false, `crowd: W1, W2, W3 in the lobby (${await said(page)})`);
  }
  await page.click('#call');
  for (const [i, w] of workers.entries()) {
    try {
      await waitWorkerPhase(w, ['called'], 10000);
      await w.click('#ready-button');
      check(true, `worker W${i + 1}: called, pressed "I'm ready"`);
    } catch (e) {
      check(false, `worker W${i + 1}: called (${await workerPhase(w)}; ${await said(page)})`);
    }
  }
  try {
    await waitCrowd(page, ['W1', 'W2', 'W3'], 'flying', 30000);
    check(true, 'crowd: the three are flying');
  } catch (e) {
    check(false, `crowd: the three are flying (${await said(page)})`);
  }
  for (const w of workers) await waitWorkerPhase(w, ['flying'], 10000).catch(() => {});
  const runBefore = (await page.textContent('#run-id')).trim();
  check(/^#\d+$/.test(runBefore) && (await page.textContent('#run-aggregator')).trim() === 'borda',
        `run: #run shows the run (${runBefore}) and its aggregator borda ` +
        `(${await page.textContent('#run-aggregator')})`);

  // They fly; their votes reach the timeline, the metrics fill in.
  await fly(workers, 6000);
  await page.waitForFunction(() => {
    const t = document.getElementById('timeline').dataset;
    return Number(t.votes) > 0 && Number(t.members) >= 3;
  }, null, { timeout: 5000 }).catch(() => {});
  await page.waitForFunction(() => {
    const rows = JSON.parse(document.getElementById('timeline').dataset.rows || '{}');
    return ['W1', 'W2', 'W3'].every((w) => rows[w] > 0);
  }, null, { timeout: 5000 }).catch(() => {});
  const drawn = await page.evaluate(() => ({ ...document.getElementById('timeline').dataset }));
  const perRow = JSON.parse(drawn.rows || '{}');
  check(Number(drawn.votes) > 0 && Number(drawn.members) >= 3,
        `timeline: the votes are drawn, a row per member (${drawn.votes} votes on ${drawn.members} rows)`);
  check(['W1', 'W2', 'W3'].every((w) => perRow[w] > 0),
        `timeline: each member's row has their votes (${drawn.rows})`);
  const metricShown = () => page.evaluate(() => Array.from(
    document.querySelectorAll('#metrics tr[data-metric] .value')).some((td) => /\d/.test(td.textContent)));
  if (!(await metricShown())) await fly(workers, 4000);
  check(await metricShown(), 'run: a metric of the run so far shows a number');
  const progress = await page.textContent('#run-progress');
  check(/ring/.test(progress), `run: the progress is shown ("${progress}")`);

  // The crowd table sorts by votes per minute (most first).
  await page.click('th[data-sort="votes_per_min"]');
  const rates = await page.evaluate(() => Array.from(
    document.querySelectorAll('#crowd tbody tr[data-member] td.col-votes_per_min'))
    .map((td) => Number(td.textContent)));
  check(rates.length >= 3 && rates.every((v, i) => i === 0 || v <= rates[i - 1]),
        `crowd: sorted by votes/min, most first (${rates})`);
  check(await page.getAttribute('th[data-sort="votes_per_min"]', 'aria-sort') === 'descending',
        'crowd: the sorted header says so (aria-sort)');
  await shot(page, 'admin-live.png');
  await page.setViewportSize({ width: 820, height: 1180 });
  await page.evaluate(() => window.scrollTo(0, 0));
  await page.waitForTimeout(500);
  const stacked = await page.evaluate(() => {
    const box = (s) => document.querySelector(s).getBoundingClientRect();
    return box('#crowd').width <= 820 && box('#run').top > box('#camera').bottom &&
      document.documentElement.scrollWidth <= 820;
  });
  check(stacked, 'tablet: at 820 px the panels stack, nothing wider than the screen');
  await shot(page, 'admin-tablet.png');
  await page.setViewportSize({ width: 1280, height: 800 });

  // The socket reconnects after a close.
  const sockets = await page.evaluate(() => {
    const s = window.__sockets.filter((w) => w.url.endsWith('/ws/admin'));
    s[s.length - 1].close();
    return s.length;
  });
  try {
    await page.waitForFunction((n) => window.__sockets.filter((w) => w.url.endsWith('/ws/admin')).length > n &&
      document.getElementById('status').textContent === 'live', sockets, { timeout: 6000 });
    check(true, 'admin: after the socket closed, the page reconnected and is live again');
  } catch (e) {
    check(false, `admin: reconnects after a close (status "${await page.textContent('#status')}")`);
  }

  // Switch the aggregator: a new run with the same crowd.
  await page.selectOption('#aggregator', 'mob');
  await page.click('#switch');
  try {
    await page.waitForFunction((before) =>
      document.getElementById('run-aggregator').textContent.trim() === 'mob' &&
      document.getElementById('run-id').textContent.trim() !== before, runBefore, { timeout: 10000 });
    check(true, `switch: #run shows mob, run ${runBefore} -> ${(await page.textContent('#run-id')).trim()}`);
  } catch (e) {
    check(false, `switch: #run shows mob and a new run (${await page.textContent('#run-aggregator')}, ` +
                 `${await page.textContent('#run-id')}; ${await said(page)})`);
  }
  check((await page.textContent('#run')).includes('mob'), 'switch: #run names the aggregator mob');
  await fly(workers.slice(0, 2), 2000);

  // Kick W3, with a reason: W3's page is told, the table shows W3's new phase.
  const w3 = page.locator('#crowd tbody tr[data-member]', { has: page.locator('strong', { hasText: /^W3$/ }) });
  await w3.locator('button.kick').click();
  check(dialogs.includes('prompt'), 'kick: asks for a reason');
  try {
    await waitWorkerPhase(workers[2], ['dropped', 'done', 'closed'], 10000);
    check(true, `kick: W3's page shows it was removed (data-phase ${await workerPhase(workers[2])}, ` +
                `"${(await workers[2].textContent('#done-message')).trim()}")`);
  } catch (e) {
    check(false, `kick: W3's page shows it was removed (data-phase ${await workerPhase(workers[2])}; ` +
                 `${await said(page)})`);
  }
  try {
    await waitCrowd(page, ['W3'], ['dropped', 'done'], 5000);
    check(true, `kick: the crowd table shows W3 ${(await crowd(page)).W3}`);
  } catch (e) {
    check(false, `kick: the crowd table shows W3's new phase (${await said(page)})`);
  }
  check(await workerPhase(workers[0]) === 'flying', `kick: W1 still flies (${await workerPhase(workers[0])})`);

  // End the flight.
  await page.click('#end');
  try {
    await waitWorkerPhase(workers[0], ['done'], 15000);
    check(true, 'end: the workers are done');
  } catch (e) {
    check(false, `end: the workers are done (W1 ${await workerPhase(workers[0])}; ${await said(page)})`);
  }
  await page.screenshot({ path: join(artifacts, 'admin-ended.png'), fullPage: true });

  // The runs: the first finished one's report, and its votes as CSV. Both runs are finished
  // once the server has closed the second (refreshed until then, 10 s at most).
  const finishedRuns = () => page.evaluate(() => Array.from(document.querySelectorAll('#runs tr[data-run]'))
    .filter((tr) => tr.dataset.outcome).map((tr) => Number(tr.dataset.run)).sort((a, b) => a - b));
  let finished = [];
  for (const until = Date.now() + 10000; Date.now() < until; await page.waitForTimeout(1000)) {
    await page.click('#runs-refresh');
    await page.waitForTimeout(300);
    finished = await finishedRuns();
    if (finished.length >= 2) break;
  }
  check(finished.length >= 2, `runs: the finished runs are listed (${finished})`);
  const id = finished[0];
  const listed = await api(page, '/api/admin/runs');
  const row = listed.body && listed.body.runs ? listed.body.runs.find((r) => r.id === id) : null;
  check(listed.status === 200 && row && row.votes > 0,
        `runs: run ${id} has votes (${row ? row.votes : JSON.stringify(listed)})`);
  const tableVotes = await page.textContent(`#runs tr[data-run="${id}"] td.votes`);
  check(row && Number(tableVotes) === row.votes, `runs: the table shows its votes (${tableVotes})`);
  await page.click(`#runs tr[data-run="${id}"]`);
  try {
    await page.waitForFunction((n) => {
      const r = document.getElementById('report');
      return !r.hidden && r.dataset.run === String(n);
    }, id, { timeout: 10000 });
    check(true, `report: run ${id} opens`);
  } catch (e) {
    check(false, `report: run ${id} opens ("${await page.textContent('#runs-message')}")`);
  }
  await page.waitForTimeout(500);
  const drawnOn = (sel) => page.evaluate((q) => ({ ...document.querySelector(q).dataset }), sel);
  const map = await drawnOn('#report-map'), bars = await drawnOn('#report-bars');
  check(Number(map.points) > 1 && await colours(page, 'report-map') >= 5,
        `report: the trajectory map is drawn (${map.points} points)`);
  // As many bars as the summary has means for this scenario, this run marked where it has a value.
  const means = (listed.body.summary || []).filter((m) => row && m.scenario === row.scenario &&
    typeof m.mean === 'number').length;
  const values = row ? Object.values(row.metrics || {}).filter((v) => typeof v === 'number').length : 0;
  check(Number(bars.bars) === means && Number(bars.marked) === values && await colours(page, 'report-bars') >= 5,
        `report: the Figure 3 bars are drawn (${bars.bars} of ${means} bars, this run marked on ` +
        `${bars.marked} of ${values} metrics)`);
  check(await colours(page, 'report-timeline') >= 4, 'report: the Figure 4 timeline is drawn');
  await page.locator('#report').screenshot({ path: join(artifacts, 'admin-report.png') });

  const [download] = await Promise.all([
    page.waitForEvent('download', { timeout: 15000 }),
    page.click('#report button[data-table="votes"]'),
  ]);
  const csv = readFileSync(await download.path(), 'utf8');
  const lines = csv.split(/\r?\n/).filter((l) => l.length > 0);
  check(download.suggestedFilename() === `run-${id}-votes.csv`,
        `csv: saved as ${download.suggestedFilename()}`);
  check(lines.length > 0 && /action/.test(lines[0]) && !/^\d/.test(lines[0]),
        `csv: the first line names the columns (${lines[0]})`);
  // Every vote of the run, accepted or not, as the file has them.
  const stored = Number(execFileSync('sqlite3', [db, `SELECT COUNT(*) FROM votes WHERE run = ${id}`])
    .toString().trim());
  check(stored > 0 && lines.length - 1 === stored,
        `csv: ${lines.length - 1} rows, the run's stored votes (${stored})`);

  // A wrong token: 401 and the login page; the API without a token: 401.
  const wrong = await context.newPage();
  const refused = await wrong.goto(origin + '/admin?token=nope');
  check(refused.status() === 401 && await wrong.isVisible('#token'),
        `login: a wrong token gets 401 and the login page (HTTP ${refused.status()})`);
  check(!wrong.url().includes('nope'), 'login: the refused token left the address bar');
  await wrong.screenshot({ path: join(artifacts, 'admin-login.png') });
  await wrong.close();
  const bare = await fetch(origin + '/api/admin/runs');
  check(bare.status === 401, `api: GET /api/admin/runs without a token is ${bare.status}`);
  const forged = await fetch(origin + '/api/admin/runs', { headers: { Authorization: 'Bearer nope' } });
  check(forged.status === 401, `api: GET /api/admin/runs with a wrong token is ${forged.status}`);
} catch (e) {
  check(false, 'the admin page works: ' + e.message);
} finally {
  await context.close();
}

const code = await stopServer(server);
check(code === 0, 'the server stops cleanly on SIGTERM');
let exit = '';
try {
  exit = execFileSync('sqlite3',
                      [db, `SELECT exit_status FROM assignments WHERE assignment = '${kickedAssignment}'`],
                      { stdio: ['ignore', 'pipe', 'pipe'] }).toString().trim();
} catch (e) {
  exit = 'error: ' + String(e.stderr).trim();
}
check(exit === 'kicked', `the kicked assignment A3 is stored as kicked (${exit})`);
finish();
