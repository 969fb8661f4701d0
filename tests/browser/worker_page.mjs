// End-to-end: the worker page in Debian's chromium against a real server.
// Opens the page, waits for camera frames (the image's natural width is 640),
// presses ArrowUp, sees the page's feedback, reloads it (the workerId's token
// takes the name back) and opens it in a second tab (refused: the name is in
// use), stops the server with SIGTERM and finds the vote in the SQLite log.
// Keeps a screenshot as an artifact.
import { execFileSync } from 'node:child_process';
import { join } from 'node:path';

import { artifacts, cameraShows, check, finish, launch, startServer, stopServer, tempDir } from './harness.mjs';

const db = join(tempDir('crowddrone-e2e-'), 'e2e.db');
const { server, url } = await startServer(['--db', db, '--bots', 'optimal:2']);

const context = await launch();
try {
  const page = await context.newPage();
  await page.goto(url + '?workerId=E2E_WORKER');
  check(await cameraShows(page),
        'camera frames arrive (natural width 640)');
  await page.waitForFunction(() => document.getElementById('status').textContent === 'connected',
                             null, { timeout: 10000 });
  check(true, 'the page connects to /ws');
  await page.waitForFunction(() => document.getElementById('crowd').textContent === '3',
                             null, { timeout: 5000 });
  check(true, 'the crowd size counts the worker and the two bots');
  // The worker's own part comes in its own message ("you"), apart from the shared state.
  await page.waitForFunction(() => /^pilot #\d+ · weight \d+\.\d\d/.test(
    document.getElementById('you-detail').textContent), null, { timeout: 5000 });
  check(true, `the page shows who the worker is (${await page.textContent('#you-detail')})`);
  await page.keyboard.press('ArrowUp');
  await page.waitForFunction(() => document.getElementById('my-vote').textContent.includes('✓'),
                             null, { timeout: 5000 });
  check((await page.textContent('#my-vote')).startsWith('forward'), 'the vote is acknowledged on the page');
  await page.click('#btn-left');
  await page.waitForFunction(() => document.getElementById('my-vote').textContent.startsWith('turn left'),
                             null, { timeout: 5000 });
  check(true, 'the on-screen button votes too');
  await page.waitForTimeout(600);
  await page.screenshot({ path: join(artifacts, 'worker-page.png') });
  check(/Rings passed|Distance to goal/.test(await page.textContent('#progress')), 'scenario progress is shown');
  // The workerId's token: kept by this tab (sessionStorage), presented when the page comes back,
  // and missing from another tab, which the server refuses while this one has the name.
  const pilot = (await page.textContent('#you-detail')).match(/^pilot #(\d+)/)[1];
  check(await page.evaluate(() => /^\d+\.[0-9a-f]{64}$/.test(
    sessionStorage.getItem('crowddrone.demo-token.E2E_WORKER') || '')),
        'the page keeps the token its workerId was given (sessionStorage)');
  await page.reload();
  await page.waitForFunction((id) => document.getElementById('you-detail').textContent
    .startsWith(`pilot #${id} `), pilot, { timeout: 10000 });
  check(await page.textContent('#status') === 'connected',
        `reloaded, the page is pilot #${pilot} again (its token took the workerId back)`);
  const other = await context.newPage();
  await other.goto(url + '?workerId=E2E_WORKER');
  await other.waitForFunction(() => document.body.dataset.phase === 'closed', null, { timeout: 10000 });
  check(/in use/.test(await other.textContent('#closed-message')),
        `another tab without the token is refused (${await other.textContent('#closed-message')})`);
  await other.close();
  await page.bringToFront();  // a tab behind another paints no frames (camera.js), so sees no age
  await page.waitForTimeout(500);
  check(await page.textContent('#status') === 'connected' &&
        (await page.textContent('#you-detail')).startsWith(`pilot #${pilot} `),
        'the tab that has the workerId keeps it');
  // The video's age as the page sees it: sent with the heartbeat, gathered per 10 s, shown
  // in /api/health (and the dashboard's crowd table); small on loopback, so not shown.
  let lag = null;
  for (let i = 0; i < 50 && !(lag && lag.reporting >= 1); i++) {  // 10-s windows: up to 25 s
    await page.waitForTimeout(500);
    lag = (await (await fetch(url + 'api/health')).json()).video.lag_ms;
  }
  check(lag && lag.reporting === 1 && lag.p50 >= 0 && lag.p50 < 400 && lag.p95 >= lag.p50,
        `the page reports the video's age: /api/health video.lag_ms ${JSON.stringify(lag)}`);
  check(await page.textContent('#video-behind') === '', 'a current picture is not marked behind');
} catch (e) {
  check(false, 'the page works: ' + e.message);
} finally {
  await context.close();
}

const code = await stopServer(server);
check(code === 0, 'the server stops cleanly on SIGTERM');
const rows = execFileSync('sqlite3', [db,
  "SELECT v.action FROM votes v JOIN workers w ON w.run = v.run AND w.worker = v.worker " +
  "WHERE w.name = 'E2E_WORKER' AND v.accepted = 1 ORDER BY v.t"]).toString().trim().split('\n');
check(rows[0] === 'forward' && rows.includes('left'), `the votes are in the database (${rows.join(',')})`);
const lagRows = execFileSync('sqlite3', [db,
  "SELECT COUNT(*), MIN(fps) > 5, MAX(lag_p50_ms) < 400 FROM video_lag WHERE worker = 'E2E_WORKER'"])
  .toString().trim();
check(/^[1-9]\d*\|1\|1$/.test(lagRows), `the video's lag is logged per 10 s in video_lag (${lagRows})`);
finish();
