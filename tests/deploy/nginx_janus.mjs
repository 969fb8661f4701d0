// WebRTC video behind nginx (docs/DEPLOYING.md, docs/VIDEO.md): a real server with
// video.transport "webrtc" and janus.url "/janus-ws/", the Janus it starts, and nginx in
// front of both, whose server block includes the shipped deploy/crowddrone-locations.conf
// and deploy/crowddrone-janus.conf unchanged. Run in a network namespace of its own with a
// veth link (Janus gathers no ICE candidate on loopback):
//
//   scripts/netem none --port P --link 10.78.0.1/24 -- node tests/deploy/nginx_janus.mjs
//
// Checked, as a worker meets it: Debian's chromium opens the worker page through nginx; the
// page opens Janus's WebSocket at /janus-ws/ on nginx's own host and port (the janus-protocol
// subprotocol passed both ways), plays the camera through Janus (640 wide, frames decoded,
// the picture changing), and no MJPEG viewer is open; nginx's access log shows the upgrade
// (101) of /janus-ws/; a raw handshake without the subprotocol is refused by Janus.
import { readFileSync, writeFileSync } from 'node:fs';
import { join } from 'node:path';

import { artifacts, check, finish, launch, snapshot, startServerFor, tempDir }
  from '../browser/harness.mjs';
import { freePort, handshake, own, printErrorLog, proxyConfig, request, startNginx, stopAll }
  from './nginx_harness.mjs';

let failures = 0;
const expect = (ok, what) => { if (!ok) failures++; check(ok, what); return ok; };

// A WebSocket handshake to Janus through the proxy: the status and the subprotocol chosen.
async function janusHandshake(port, protocol) {
  const r = await handshake({ port, path: '/janus-ws/', from: '127.0.0.1',
                              extra: protocol ? { 'Sec-WebSocket-Protocol': protocol } : {} });
  return { status: r.status, protocol: r.headers['sec-websocket-protocol'] ?? null };
}

const dir = tempDir('crowddrone-nginx-janus-');
let server = null, nginx = null, context = null;
try {
  const janusPort = await freePort();
  const started = await startServerFor(
    ['--db', join(dir, 'janus.db'), '--bots', 'optimal:3',
     '--set', 'server.trusted_proxies=127.0.0.1,video.transport=webrtc,janus.url=/janus-ws/',
     '--set', `janus.ws_port=${janusPort},janus.ice_enforce=crowddrone0`,
     '--set', `janus.dir=${join(dir, 'janus')},janus.video_port=15104,janus.data_port=15106`],
    { port: /Open http:\/\/127\.0\.0\.1:(\d+)\// });
  server = own(started.server);
  const port = await freePort();
  const conf = join(dir, 'nginx.conf');
  writeFileSync(conf, proxyConfig(dir, port, Number(started.port), janusPort));
  nginx = await startNginx(dir, conf, port);
  const base = `http://127.0.0.1:${port}`;

  const video = JSON.parse((await request({ port, path: '/api/video' })).body);
  expect(video.transport === 'webrtc' && video.janus_url === '/janus-ws/',
         `/api/video through nginx names the proxied Janus (${JSON.stringify(video)})`);

  context = await launch(['--disable-features=WebRtcHideLocalIpsWithMdns',
                          '--autoplay-policy=no-user-gesture-required']);
  const page = await context.newPage();
  const sockets = [];
  page.on('websocket', (ws) => sockets.push(ws.url()));
  await page.goto(base + '/?workerId=NGINX_RTC');
  const playing = await page.waitForFunction(() => {
    const v = document.getElementById('camera-rtc');
    return !v.hidden && v.videoWidth === 640 && Number(v.dataset.framesShown || 0) > 30;
  }, null, { timeout: 30000 }).then(() => true, () => false);
  expect(playing, 'the worker page plays the camera through Janus, signalled through nginx');
  expect(sockets.includes(`ws://127.0.0.1:${port}/janus-ws/`) &&
         !sockets.some((u) => u.includes(`:${janusPort}`)),
         `the page opened Janus at /janus-ws/ on nginx's port, never Janus's own (${sockets.join(', ')})`);
  const first = await snapshot(page, 'camera-rtc');
  await page.waitForTimeout(1000);
  expect(await snapshot(page, 'camera-rtc') !== first, 'the picture changes as the drone flies');
  const health = JSON.parse((await request({ port, path: '/api/health' })).body);
  expect(health.viewers === 0 && health.video.webrtc.frames > 30,
         `no MJPEG viewer; the encoder sends (${health.viewers} viewers, ` +
         `${health.video.webrtc.frames} frames encoded)`);
  if (!playing) await page.screenshot({ path: join(artifacts, 'nginx-janus-page.png') });

  const ok = await janusHandshake(port, 'janus-protocol');
  expect(ok.status === 101 && ok.protocol === 'janus-protocol',
         `a handshake with janus-protocol: ${ok.status}, subprotocol ${ok.protocol} passed back`);
  const bare = await janusHandshake(port, null);
  expect(bare.status !== 101, `without the subprotocol Janus refuses it (${bare.status})`);
  // nginx logs a WebSocket when it closes: the page's, once the browser is gone.
  await context.close();
  context = null;
  let log = '';
  for (let i = 0; i < 50 && !/"GET \/janus-ws\/ HTTP\/1\.1" 101 \d+ "[^"]*" "[^"]*HeadlessChrome/.test(log); i++) {
    await new Promise((done) => setTimeout(done, 100));
    log = readFileSync(join(dir, 'access.log'), 'utf8');
  }
  expect(/"GET \/janus-ws\/ HTTP\/1\.1" 101 \d+ "[^"]*" "[^"]*HeadlessChrome/.test(log),
         'nginx\'s access log shows the browser\'s WebSocket upgrade of /janus-ws/ (101)');
} catch (e) {
  expect(false, 'the run: ' + e.message);
} finally {
  const code = await stopAll({ context, nginx, server });
  if (code !== null) expect(code === 0, `the server (and its Janus) stop cleanly on SIGTERM (${code})`);
}
if (failures > 0) printErrorLog(dir);
finish();
