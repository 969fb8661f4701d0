// The worker page with video.transport "webrtc": Chromium (headless) plays the camera through
// the Janus that serve starts, on a network namespace of the test's own (scripts/netem none
// --link: Janus gathers no candidate on loopback, so page and Janus meet on a dummy link).
// Checked: the <video> shows the stream (640 wide), frames keep being decoded, the picture
// changes as the drone flies, the frames' ages come from the data channel's frame messages,
// /api/health counts one encode per frame; the dashboard's camera plays the same mountpoint
// with no MJPEG stream open; a relay's Janus (crowddrone relay) gets the same encode and a
// page plays the camera through it; then, with no Janus on its port, the page falls back to
// MJPEG (the <img> shows frames).
//
//   scripts/netem none --port P --link 10.77.0.1/24 -- node tests/browser/webrtc_page.mjs P
import { spawn } from 'node:child_process';
import { join } from 'node:path';

import { artifacts, bin, cameraShows, check, finish, launch, startServerFor, stopServer, tempDir }
  from './harness.mjs';

const port = Number(process.argv[2] || 18090);
const dir = tempDir('crowddrone-webrtc-');
const chromeArgs = ['--disable-features=WebRtcHideLocalIpsWithMdns',
                    '--autoplay-policy=no-user-gesture-required'];

async function health(url) {
  return (await fetch(new URL('/api/health', url))).json();
}

// The video element's state, in the page.
const videoState = (page) => page.evaluate(() => {
  const v = document.getElementById('camera-rtc');
  const q = v.getVideoPlaybackQuality ? v.getVideoPlaybackQuality() : {};
  return { hidden: v.hidden, width: v.videoWidth, decoded: q.totalVideoFrames || 0,
           shown: Number(v.dataset.framesShown || 0), age: v.dataset.frameAge ?? null,
           messages: Number(v.dataset.frameMessages || 0), rtp: v.dataset.rtpTimestamps ?? null,
           candidates: v.dataset.offsetCandidates ?? null,
           img: !document.getElementById('camera').hidden };
});

// A small grey picture of the video (a checksum of its pixels), to see it change.
const picture = (page) => page.evaluate(() => {
  const v = document.getElementById('camera-rtc');
  const c = document.createElement('canvas');
  c.width = 64;
  c.height = 48;
  const g = c.getContext('2d');
  g.drawImage(v, 0, 0, 64, 48);
  const d = g.getImageData(0, 0, 64, 48).data;
  let sum = 0;
  for (let i = 0; i < d.length; i += 4) sum += d[i] * 3 + d[i + 1] * 5 + d[i + 2] * 7 + (i % 97);
  return sum;
});

{
  const { server, url, admin } = await startServerFor(
    ['--db', join(dir, 'webrtc.db'), '--bots', 'optimal:3', '--set', 'video.transport=webrtc',
     '--set', 'janus.ice_enforce=crowddrone0', '--set', `janus.dir=${join(dir, 'janus')}`,
     '--set', 'janus.ws_port=18188', '--set', 'janus.video_port=15004',
     '--set', 'janus.data_port=15006'],
    { url: /Open (http:\/\/[^ ]+\/)/, admin: /Admin: (http:\/\/\S+\/admin\?token=\S+)/ }, port);
  const context = await launch(chromeArgs);
  try {
    const page = await context.newPage();
    const logs = [];
    page.on('console', (m) => logs.push(m.text()));
    await page.goto(url + '?workerId=RTC_WORKER');
    const playing = await page.waitForFunction(() => {
      const v = document.getElementById('camera-rtc');
      return !v.hidden && v.videoWidth === 640;
    }, null, { timeout: 30000 }).then(() => true, () => false);
    check(playing, 'webrtc: the <video> plays the stream through Janus (640 wide)');
    const first = await videoState(page);
    const before = await picture(page);
    await page.waitForTimeout(3000);
    const later = await videoState(page);
    const after = await picture(page);
    check(later.decoded > first.decoded + 30,
          `webrtc: frames keep coming (${first.decoded} -> ${later.decoded} decoded in 3 s)`);
    check(before !== after, 'webrtc: the picture changes as the drone flies');
    check(later.age !== null && Number(later.age) < 2000,
          `webrtc: each frame's age from its frame message (${later.age} ms; ` +
          `${later.messages} frame messages, rtpTimestamp ${later.rtp}, ` +
          `${later.candidates} offsets left)`);
    check(later.img === false, 'webrtc: the MJPEG <img> stays hidden');
    const h = await health(url);
    check(h.video.transport === 'webrtc' && h.video.webrtc.frames > 60 &&
          h.video.webrtc.send_errors === 0,
          `webrtc: /api/health counts the encodes (${JSON.stringify(h.video.webrtc)})`);
    if (!playing || later.age === null) {
      await page.screenshot({ path: join(artifacts, 'webrtc-page.png') });
      console.log(logs.join('\n'));
    }

    // The dashboard's camera through the same mountpoint, its MJPEG stream closed.
    const dash = await context.newPage();
    await dash.goto(admin);
    const dashPlaying = await dash.waitForFunction(() => {
      const v = document.getElementById('camera-rtc');
      return !v.hidden && v.videoWidth === 640 && Number(v.dataset.framesShown || 0) > 10;
    }, null, { timeout: 30000 }).then(() => true, () => false);
    const dashState = await videoState(dash);
    check(dashPlaying && !dashState.img,
          `dashboard: its camera plays through Janus, the <img> hidden (${JSON.stringify(dashState)})`);
    const d1 = await picture(dash);
    await dash.waitForTimeout(1000);
    check(await picture(dash) !== d1, 'dashboard: its picture changes as the drone flies');
    check((await health(url)).viewers === 0,
          'dashboard and worker page: no MJPEG viewer while WebRTC plays');
    if (!dashPlaying) await dash.screenshot({ path: join(artifacts, 'webrtc-dashboard.png') });
  } finally {
    await context.close();
    check(await stopServer(server) === 0, 'webrtc: the server (and its Janus) stop cleanly');
  }
}

// A relay (crowddrone relay, another machine's Janus; here the link's address): the server
// sends its one encode to its own Janus and to the relay's mountpoint, and a page told to
// use the relay (janus.url) plays the camera through it.
{
  const relayDir = join(dir, 'relay');
  const relay = spawn(bin, ['relay', '--listen', '10.77.0.1', '--dir', relayDir,
                            '--set', 'janus.ws_port=18190,janus.video_port=15024',
                            '--set', 'janus.data_port=15026,janus.ice_enforce=crowddrone0'],
                      { stdio: ['ignore', 'pipe', 'inherit'] });
  const relayReady = await new Promise((resolve) => {
    let out = '';
    const timer = setTimeout(() => resolve(false), 15000);
    relay.stdout.on('data', (d) => {
      out += d;
      if (out.includes('Relaying mountpoint 1')) { clearTimeout(timer); resolve(true); }
    });
    relay.on('exit', () => { clearTimeout(timer); resolve(false); });
  });
  check(relayReady, 'relay: crowddrone relay starts its Janus on the link\'s address');
  const { server, url } = await startServerFor(
    ['--db', join(dir, 'relayed.db'), '--bots', 'optimal:3', '--set', 'video.transport=webrtc',
     '--set', 'janus.ice_enforce=crowddrone0', '--set', `janus.dir=${join(dir, 'janus-a')}`,
     '--set', 'janus.ws_port=18191,janus.video_port=15024,janus.data_port=15026',
     '--set', 'janus.relays=10.77.0.1,janus.url=ws://10.77.0.1:18190/'],
    { url: /Open (http:\/\/[^ ]+\/)/ }, port);
  const context = await launch(chromeArgs);
  try {
    const page = await context.newPage();
    const sockets = [];
    page.on('websocket', (ws) => sockets.push(ws.url()));
    await page.goto(url + '?workerId=RELAYED_WORKER');
    const playing = await page.waitForFunction(() => {
      const v = document.getElementById('camera-rtc');
      return !v.hidden && v.videoWidth === 640 && v.dataset.frameAge !== undefined;
    }, null, { timeout: 30000 }).then(() => true, () => false);
    const state = await videoState(page);
    check(playing && sockets.includes('ws://10.77.0.1:18190/'),
          `relay: the page plays the camera through the relay's Janus, frame ages and all ` +
          `(${JSON.stringify(state)}; sockets ${sockets.join(', ')})`);
    const before = await picture(page);
    await page.waitForTimeout(1000);
    check(await picture(page) !== before, 'relay: the relayed picture changes as the drone flies');
    const h = await health(url);
    check(h.video.webrtc.send_errors === 0,
          `relay: the one encode goes to both Janus without a send error (${JSON.stringify(h.video.webrtc)})`);
    if (!playing) await page.screenshot({ path: join(artifacts, 'webrtc-relay.png') });
  } finally {
    await context.close();
    await stopServer(server);
    const code = relay.exitCode ?? await stopServer(relay);
    check(code === 0, `relay: it stops cleanly on SIGTERM, its Janus with it (${code})`);
  }
}

// No Janus on its port (janus.start off): the page falls back to MJPEG.
{
  const { server, url, admin } = await startServerFor(
    ['--db', join(dir, 'fallback.db'), '--bots', 'optimal:3', '--set', 'video.transport=webrtc',
     '--set', 'janus.start=false', '--set', 'janus.ws_port=18189',
     '--set', 'janus.video_port=15014', '--set', 'janus.data_port=15016'],
    { url: /Open (http:\/\/[^ ]+\/)/, admin: /Admin: (http:\/\/\S+\/admin\?token=\S+)/ }, port);
  const context = await launch(chromeArgs);
  try {
    const page = await context.newPage();
    await page.goto(url + '?workerId=FALLBACK_WORKER');
    check(await cameraShows(page, 30000),
          'fallback: with no Janus the page shows the MJPEG camera (natural width 640)');
    check(await page.evaluate(() => document.getElementById('camera-rtc').hidden),
          'fallback: the <video> is hidden');
    const dash = await context.newPage();
    const gaveUp = new Promise((resolve) => dash.on('console', (m) => {
      if (m.text().includes('back to MJPEG')) resolve(true);
    }));
    await dash.goto(admin);
    const fellBack = await Promise.race([gaveUp, dash.waitForTimeout(30000).then(() => false)]);
    check(fellBack && await cameraShows(dash, 30000) &&
          await dash.evaluate(() => document.getElementById('camera-rtc').hidden),
          'fallback: the dashboard tried WebRTC, then shows the MJPEG camera');
  } finally {
    await context.close();
    await stopServer(server);
  }
}
finish();
