// The worker page's video on a shaped line, in Chromium (headless), as a worker and the
// operator meet it: run by scripts/netem inside a network namespace of its own, it starts
// the server there on PORT (the port the line shapes), opens the worker page, which reads
// the stream with camera.js, and the admin dashboard.
//
//   home  the typical home line (RTT 80 ms, 0.5% loss, 10/2 Mbit/s): the page's frames are
//         current (their age, as camera.js computes it, p95 <= RTT + 150 ms) and not marked
//         behind; the dashboard's crowd table shows the worker's video lag as the page
//         reported it; the page's main thread is then busy for 10 s (a phone that is slow
//         or asleep; Page.setWebLifecycleState's freeze does not stop a headless page's
//         scripts) while the stream goes on: on waking, the frames that waited in the
//         buffers are skipped, and the first frame shown is current (age <= RTT + 300 ms).
//   slow  a line with 500 ms each way (scripts/netem home --down-delay-ms 500
//         --up-delay-ms 500): the page says "video N ms behind" with N about the line's
//         delay, and the dashboard shows the lag.
//
//   scripts/netem home --port 18082 -- node tests/netem/video_page.mjs home 18082
import { check, finish, launch, startServerFor, stopServer, tempDir } from '../browser/harness.mjs';
import { join } from 'node:path';

const [mode = 'home', portArg = '18082'] = process.argv.slice(2);
if (!['home', 'slow'].includes(mode)) {
  console.error('usage: node video_page.mjs home|slow PORT');
  process.exit(2);
}
const RTT = mode === 'home' ? 80 : 1000;
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const pct = (xs, q) => { const s = [...xs].sort((a, b) => a - b); return s.length ? s[Math.min(s.length - 1, Math.floor(q * s.length))] : NaN; };

const db = join(tempDir('crowddrone-netem-page-'), 'run.db');
const { server, url, admin } = await startServerFor(['--db', db, '--bots', 'optimal:2'],
  { url: /Open (http:\/\/[^ ]+\/)/, admin: /Admin: (http:\/\/\S+\/admin\?token=\S+)/ }, Number(portArg));
const context = await launch();
try {
  const page = await context.newPage();
  await page.goto(url + '?workerId=NETEM_WORKER');
  // Every frame the page shows: when, its seq and its age (camera.js's data-frame-*).
  await page.waitForFunction(() => document.getElementById('camera').dataset.frameAge !== undefined,
                             null, { timeout: 20000 });
  await page.evaluate(() => {
    const img = document.getElementById('camera');
    window.shown = [];
    new MutationObserver(() => window.shown.push({ at: Date.now(), seq: Number(img.dataset.frameSeq),
                                                   age: Number(img.dataset.frameAge) }))
      .observe(img, { attributes: true, attributeFilter: ['src'] });
  });
  const watch = mode === 'home' ? 12 : 6;  // s: the level settles (home), a heartbeat's summary or two
  await page.waitForTimeout(watch * 1000);
  const shown = await page.evaluate(() => window.shown.splice(0));
  const ages = shown.map((s) => s.age);
  const fps = shown.length / watch;
  console.log(`${mode}: ${shown.length} frames shown in ${watch} s (${fps.toFixed(1)} fps), ` +
              `age p50 ${pct(ages, 0.5)} / p95 ${pct(ages, 0.95)} ms`);
  const behind = await page.textContent('#video-behind');
  if (mode === 'home') {
    check(pct(ages, 0.95) <= RTT + 150 && fps >= 20,
          `home: the frames shown are current (age p95 ${pct(ages, 0.95)} ms <= RTT + 150 ms, ${fps.toFixed(1)} fps >= 20)`);
    check(behind === '', `home: the picture is not marked behind ("${behind}")`);
  } else {
    const n = Number(/^video (\d+) ms behind$/.exec(behind)?.[1]);
    check(n >= 450 && n <= 1500, `slow: the page says how far behind its picture is ("${behind}")`);
  }

  // The operator's crowd table: the worker's video lag, as its page reported it.
  const dash = await context.newPage();
  await dash.goto(admin);
  let cell = '';
  const dashFrom = Date.now();
  while (Date.now() - dashFrom < 45000 && !/ms$/.test(cell)) {
    await dash.waitForTimeout(500);
    cell = await dash.evaluate(() => {
      const row = Array.from(document.querySelectorAll('#crowd tbody tr[data-member]'))
        .find((r) => r.querySelector('strong')?.textContent === 'NETEM_WORKER');
      return row ? row.querySelector('.col-video_lag_ms').textContent : '';
    });
  }
  console.log(`dashboard: the lag shown after ${Date.now() - dashFrom} ms`);
  const [p50, p95] = (/^(\d+) \/ (\d+) ms$/.exec(cell) ?? []).slice(1).map(Number);
  check(mode === 'home' ? p50 <= RTT + 150 && p95 >= p50 : p50 >= 450 && p50 <= 1500,
        `${mode}: the dashboard's crowd table shows the worker's video lag ("${cell}")`);
  await dash.close();
  await page.bringToFront();  // a tab in the background paints nothing (camera.js paints on frames)

  if (mode === 'home') {
    // The page stops for 10 s (its main thread busy, as on a phone that is slow or asleep);
    // the stream goes on into the browser's buffers.
    const skippedBefore = Number(await page.evaluate(() => document.getElementById('camera').dataset.framesSkipped ?? 0));
    const frozeAt = Date.now();
    await page.evaluate(() => { const end = Date.now() + 10000; while (Date.now() < end); });
    const wokeAt = Date.now();
    await page.waitForTimeout(3000);
    const all = await page.evaluate(() => window.shown.splice(0));
    const during = all.filter((s) => s.at > frozeAt + 200 && s.at < wokeAt);
    const after = all.filter((s) => s.at >= wokeAt);
    const skipped = Number(await page.evaluate(() => document.getElementById('camera').dataset.framesSkipped ?? 0)) - skippedBefore;
    const first = after[0];
    console.log(`woken: ${skipped} stale frames skipped; first frame shown ${first ? first.at - wokeAt : '-'} ms ` +
                `after waking, age ${first?.age ?? '-'} ms; ${after.length} shown in 3 s`);
    check(during.length === 0, `busy: the page showed nothing while busy (${during.length} frames)`);
    check(skipped >= 50, `woken: the frames that waited while the page was busy are skipped (${skipped} >= 50)`);
    check(first && first.age <= RTT + 300 && first.at - wokeAt <= 1500,
          `woken: the first frame shown is current (age ${first?.age} ms <= RTT + 300 ms, ` +
          `${first ? first.at - wokeAt : '-'} ms after waking)`);
    check(after.length >= 30, `woken: the picture moves on (${after.length} frames in 3 s)`);
  }
} catch (e) {
  check(false, 'the page works: ' + e.message);
} finally {
  await context.close();
}
check(await stopServer(server) === 0, 'the server stops cleanly');
finish();
