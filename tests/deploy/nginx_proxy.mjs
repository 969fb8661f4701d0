// End-to-end behind nginx (docs/DEPLOYING.md): a real server
// with server.trusted_proxies=127.0.0.1, and nginx, run as the calling user
// from a temporary prefix, whose server block includes the shipped
// deploy/crowddrone-locations.conf unchanged. Through the proxy, as a user
// meets it:
//   1. Debian's chromium opens the worker page: its WebSocket connects (the
//      Origin check passes), camera frames arrive and change, an arrow key's
//      vote is acknowledged; the dashboard's socket (/ws/admin) goes live.
//   2. A raw client reads /stream.mjpg for 2 s and counts the parts: frames
//      flow one by one. A viewer that stops reading makes the server skip its
//      frames: the back-pressure passes nginx (proxy_buffering off; a buffering
//      nginx forwards a fast reader's frames just as well, but queues a slow
//      one's without end).
//   3. The server counts clients, not the proxy: with limits.viewers_per_address=2
//      a third viewer from one client address is refused (429), one from
//      another address is not, and a client's own X-Forwarded-For does not
//      make it someone else.
//   4. A WebSocket handshake with the proxy's own origin gets 101, one with a
//      foreign Origin 403.
// First, nginx -t parses the shipped deploy/nginx.conf, with a self-signed
// certificate for the Let's Encrypt paths and loopback ports for 80 and 443.
// NGINX_BIN names nginx (default /usr/sbin/nginx).
import { spawnSync } from 'node:child_process';
import { copyFileSync, mkdirSync, readFileSync, writeFileSync } from 'node:fs';
import http from 'node:http';
import { join } from 'node:path';

import { artifacts, check, finish, launch, snapshot, startServerFor, tempDir }
  from '../browser/harness.mjs';
import { freePort, handshake, nginxTest, own, proxyConfig, request, shippedJanus, shippedLocations,
         shippedSite, shippedTls, sleep, printErrorLog, startNginx, stopAll } from './nginx_harness.mjs';

// A WebSocket handshake's status through the proxy (101 or the refusal).
const status = async (options) => (await handshake(options)).status;

let failures = 0;
const expect = (ok, what) => { if (!ok) failures++; check(ok, what); return ok; };

// The shipped site file in a wrapper for nginx -t, which binds the listening
// sockets: in a temporary copy the certificate paths name a self-signed pair,
// ports 80 and 443 become free loopback ports (a normal user may not bind
// them) and the IPv6 listens are left out (a machine may have no IPv6); the
// locations file lies beside it as snippets/, where the site includes it.
async function checkShippedSite() {
  const dir = tempDir('crowddrone-nginx-site-');
  mkdirSync(join(dir, 'snippets'));
  copyFileSync(shippedLocations, join(dir, 'snippets', 'crowddrone-locations.conf'));
  copyFileSync(shippedTls, join(dir, 'snippets', 'crowddrone-tls.conf'));
  copyFileSync(shippedJanus, join(dir, 'snippets', 'crowddrone-janus.conf'));
  const cert = join(dir, 'cert.pem'), key = join(dir, 'key.pem');
  const made = spawnSync('openssl', ['req', '-x509', '-newkey', 'rsa:2048', '-nodes', '-days', '1',
    '-subj', '/CN=drone1.study.example.org', '-keyout', key, '-out', cert], { encoding: 'utf8' });
  if (made.status !== 0) {
    expect(false, `openssl made a test certificate: ${made.stderr || made.error}`);
    return;
  }
  const httpPort = await freePort(), httpsPort = await freePort();
  const site = readFileSync(shippedSite, 'utf8')
    .replace(/\/etc\/letsencrypt\/live\/[^/\s;]+\/fullchain\.pem/g, cert)
    .replace(/\/etc\/letsencrypt\/live\/[^/\s;]+\/privkey\.pem/g, key)
    .replace(/^\s*listen \[::\]:\d+[^;]*;\n/gm, '')
    .replace(/listen 80;/g, `listen 127.0.0.1:${httpPort};`)
    .replace(/listen 443 ssl;/g, `listen 127.0.0.1:${httpsPort} ssl;`);
  writeFileSync(join(dir, 'crowddrone.conf'), site);
  writeFileSync(join(dir, 'nginx.conf'), `pid ${dir}/nginx.pid;
error_log ${dir}/error.log;
events {}
http {
  # What Debian's /etc/nginx/nginx.conf sets at http level, where the site lands.
  ssl_protocols TLSv1 TLSv1.1 TLSv1.2 TLSv1.3;
  ssl_prefer_server_ciphers on;
  access_log off;
  client_body_temp_path ${dir}/body;
  proxy_temp_path ${dir}/proxy;
  fastcgi_temp_path ${dir}/fastcgi;
  uwsgi_temp_path ${dir}/uwsgi;
  scgi_temp_path ${dir}/scgi;
  include ${dir}/crowddrone.conf;
}
`);
  const t = nginxTest(dir, join(dir, 'nginx.conf'), join(dir, 'error.log'));
  expect(t.ok, 'nginx -t accepts the shipped deploy/nginx.conf (a self-signed certificate, ' +
               `loopback ports)${t.ok ? '' : ': ' + t.said}`);
}

const health = async (port) =>
  JSON.parse((await request({ port, path: '/api/health', from: '127.0.0.4' })).body);

// Waits (5 s at most) until the server holds no viewer: nginx closes its
// upstream side when it notices a client gone, the server the viewer's place
// at its next frame.
async function viewersGone(port) {
  let open = 0;
  for (let i = 0; i < 50 && (open = (await health(port)).limits.viewer.open) > 0; i++) await sleep(100);
  expect(open === 0, `the earlier viewers are gone before the next check (${open} open)`);
}

const boundary = Buffer.from('--frame\r\n');

// Opens /stream.mjpg from `from`; resolves, once the status is known (and for a
// 200 once the first part is in), with {status, type, frames(), close()}.
function openStream({ port, from, headers = {} }) {
  return new Promise((done, fail) => {
    const req = http.get({ host: '127.0.0.1', port, path: '/stream.mjpg', localAddress: from, headers,
                           agent: false }, (res) => {
      let frames = 0, tail = Buffer.alloc(0), told = false;
      const answer = { status: res.statusCode, type: res.headers['content-type'] || '',
                       frames: () => frames, pause: () => res.pause(), close: () => req.destroy() };
      if (res.statusCode !== 200) {
        res.resume();
        req.destroy();
        done(answer);
        return;
      }
      res.on('data', (d) => {
        const b = Buffer.concat([tail, d]);
        for (let i = b.indexOf(boundary); i !== -1; i = b.indexOf(boundary, i + boundary.length)) frames++;
        tail = b.subarray(Math.max(0, b.length - boundary.length + 1));
        if (frames > 0 && !told) { told = true; done(answer); }
      });
      res.on('error', () => {});
      setTimeout(() => { if (!told) { told = true; done(answer); } }, 5000);
    });
    req.on('error', (e) => { if (e.code !== 'ECONNRESET') fail(e); });
  });
}

// ---------------------------------------------------------------- the run

const dir = tempDir('crowddrone-nginx-');
let server = null, nginx = null, context = null;
try {
  await checkShippedSite();

  const db = join(dir, 'nginx.db');
  const started = await startServerFor(
    ['--db', db, '--bots', 'optimal:2',
     '--set', 'server.trusted_proxies=127.0.0.1,limits.viewers_per_address=2'],
    { port: /Open http:\/\/127\.0\.0\.1:(\d+)\//, admin: /Admin: http:\/\/\S+\/admin\?token=(\S+)/ });
  server = own(started.server);
  const serverPort = Number(started.port);
  const adminToken = started.admin;

  const port = await freePort();
  const conf = join(dir, 'nginx.conf');
  writeFileSync(conf, proxyConfig(dir, port, serverPort));
  nginx = await startNginx(dir, conf, port);
  const base = `http://127.0.0.1:${port}`;
  check(true, `nginx proxies ${base} to the server on port ${serverPort} (the shipped locations)`);

  // 1. The worker page and the dashboard in chromium, through the proxy.
  context = await launch();
  try {
    const page = await context.newPage();
    await page.goto(base + '/?workerId=NGINX_WORKER');
    await page.waitForFunction(() => document.getElementById('status').textContent === 'connected',
                               null, { timeout: 15000 });
    check(true, 'the worker page connects to /ws through nginx (Upgrade passed, Origin accepted)');
    await page.waitForFunction(() => document.getElementById('camera').naturalWidth === 640,
                               null, { timeout: 15000 });
    check(true, 'camera frames arrive through nginx (natural width 640)');
    const first = await snapshot(page, 'camera');
    let changed = false;
    for (let i = 0; i < 50 && !changed; i++) {
      await page.waitForTimeout(100);
      changed = (await snapshot(page, 'camera')) !== first;
    }
    expect(changed, 'the camera image changes over time (the stream keeps flowing)');
    await page.keyboard.press('ArrowUp');
    await page.waitForFunction(() => document.getElementById('my-vote').textContent.includes('✓'),
                               null, { timeout: 5000 });
    expect((await page.textContent('#my-vote')).startsWith('forward'),
           'the arrow key\'s vote is acknowledged on the page');
    await page.screenshot({ path: join(artifacts, 'nginx-worker-page.png') });
    await page.close();

    const dash = await context.newPage();
    await dash.goto(`${base}/admin?token=${adminToken}`);
    await dash.waitForFunction(() => document.getElementById('status').textContent === 'live',
                               null, { timeout: 15000 });
    check(true, 'the dashboard\'s /ws/admin is live through nginx');
    await dash.close();
  } catch (e) {
    expect(false, 'the pages work through nginx: ' + e.message.split('\n')[0]);
  } finally {
    await context.close();
    context = null;
  }

  // 2. The MJPEG stream, frame by frame.
  const viewer = await openStream({ port, from: '127.0.0.5' });
  expect(viewer.status === 200 && viewer.type.startsWith('multipart/x-mixed-replace'),
         `/stream.mjpg through nginx: ${viewer.status} ${viewer.type}`);
  const before = viewer.frames();
  await sleep(2000);
  const inTwo = viewer.frames() - before;
  viewer.close();
  expect(inTwo >= 10, `${inTwo} frames in 2 s through nginx (at least 10; 30 fps sends ~60)`);

  // 2b. A viewer that stops reading (a slow link): with buffering off the
  // back-pressure reaches the server, which keeps only the latest frames for it
  // and skips the rest, so the viewer sees the present when it reads again. A
  // buffering nginx would go on reading the stream into memory and a temporary
  // file, and the viewer would get ever older frames. Waits until the kernel's
  // buffers on the way are full (~7 s here; 30 s at most).
  await viewersGone(port);
  const skippedBefore = (await health(port)).video.skipped;
  const stalled = await openStream({ port, from: '127.0.0.6' });
  stalled.pause();
  const stallStart = Date.now();
  let skipped = 0;
  while (skipped < 10 && Date.now() - stallStart < 30000) {
    await sleep(250);
    skipped = (await health(port)).video.skipped - skippedBefore;
  }
  stalled.close();
  expect(skipped >= 10, `a viewer that stops reading: the server skips its frames (${skipped} after ` +
                        `${((Date.now() - stallStart) / 1000).toFixed(1)} s), nginx does not queue them`);

  // 3. Client addresses: the server counts 127.0.0.2 and 127.0.0.3, not the proxy.
  await viewersGone(port);
  const refusedBefore = (await health(port)).limits.viewer.refused;
  const a = await openStream({ port, from: '127.0.0.2' });
  const b = await openStream({ port, from: '127.0.0.2' });
  const c = await openStream({ port, from: '127.0.0.2' });
  const spoofed = await openStream({ port, from: '127.0.0.2', headers: { 'X-Forwarded-For': '203.0.113.9' } });
  const other = await openStream({ port, from: '127.0.0.3' });
  expect(a.status === 200 && b.status === 200 && c.status === 429,
         `one client address: two viewers, the third refused (${a.status}, ${b.status}, ${c.status})`);
  expect(spoofed.status === 429,
         `a client's own X-Forwarded-For does not make it another client (${spoofed.status})`);
  expect(other.status === 200,
         `another client address behind the same proxy still gets a viewer (${other.status})`);
  const limits = (await health(port)).limits.viewer;
  const refused = limits.refused - refusedBefore;
  expect(refused === 2 && limits.open === 3,
         `/api/health counts three viewers open and the two refusals (${limits.open}, ${refused})`);
  for (const s of [a, b, c, spoofed, other]) s.close();

  // 4. The Origin check through the proxy.
  const same = await status({ port, path: '/ws', origin: base });
  expect(same === 101, `a WebSocket from the proxy's own origin is accepted (${same})`);
  const foreign = await status({ port, path: '/ws', origin: 'http://evil.example' });
  expect(foreign === 403, `a WebSocket opened by a foreign page is refused (${foreign})`);
  const foreignAdmin = await status({ port, path: '/ws/admin', origin: 'https://evil.example' });
  expect(foreignAdmin === 403, `the dashboard's socket from a foreign page is refused (${foreignAdmin})`);
  // The scheme: nginx says what the page used (X-Forwarded-Proto, here http), whatever
  // the client claims; the server believes the header from its trusted proxy only.
  const https = { 'X-Forwarded-Proto': 'https' };
  const claimed = await status({ port, path: '/ws', origin: `https://127.0.0.1:${port}`, extra: https });
  expect(claimed === 403, `a client's own X-Forwarded-Proto does not pass through nginx (${claimed})`);
  const trusted = await status({ port: serverPort, path: '/ws', from: '127.0.0.1', extra: https,
                                    origin: `https://127.0.0.1:${serverPort}` });
  expect(trusted === 101, `from the trusted proxy, X-Forwarded-Proto https makes the https page's ` +
                          `origin the expected one (${trusted})`);
  const untrusted = await status({ port: serverPort, path: '/ws', from: '127.0.0.2', extra: https,
                                      origin: `https://127.0.0.1:${serverPort}` });
  expect(untrusted === 403, `from anyone else, X-Forwarded-Proto is ignored (${untrusted})`);
} catch (e) {
  expect(false, 'the run: ' + e.message);
} finally {
  const code = await stopAll({ context, nginx, server });
  if (code !== null) expect(code === 0, `the server stops cleanly on SIGTERM (${code})`);
}
if (failures > 0) printErrorLog(dir);
finish();
