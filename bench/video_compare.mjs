// MJPEG against WebRTC on one emulated line, as a worker meets it (docs/SCALING.md): run by
// scripts/video-compare inside scripts/netem's namespace, it starts the server there with
// the given transport (WebRTC through the Janus serve starts, its ICE ports on the line),
// opens the worker page in Chromium (headless), lets the line settle, then for SECONDS:
//   kbit/s        the line's down direction: the bytes the emulator's down rules passed
//                 (iptables' counters), per s: all, and apart the TCP of the page's port
//                 (its WebSocket, and the MJPEG stream) and the UDP of Janus's ICE ports
//   fps           frames the page showed per second
//   age p50/p95   each shown frame's age, as the page computes it for video_lag (camera.js,
//                 webrtc_camera.js: on screen minus drawn, on the server's clock)
//   press->picture  per arrow key pressed: the first frame shown that was drawn after the
//                 vote could take effect (its vote -> ack halved for the way up, plus the
//                 server's vote -> frame p50), minus the press
// and for WebRTC the frames the <video> decoded and dropped and the encoder's counters
// (/api/health). Prints one JSON line: {transport, ...figures}.
//
//   node bench/video_compare.mjs mjpeg|mjpeg-640|webrtc PORT SECONDS
import { execFileSync } from 'node:child_process';
import { join } from 'node:path';

import { launch, startServerFor, stopServer, tempDir } from '../tests/browser/harness.mjs';

const [transport = 'mjpeg', portArg = '18300', secondsArg = '20'] = process.argv.slice(2);
if (!['mjpeg', 'mjpeg-640', 'webrtc'].includes(transport)) {
  console.error('usage: node bench/video_compare.mjs mjpeg|mjpeg-640|webrtc PORT SECONDS');
  process.exit(2);
}
const seconds = Number(secondsArg);
const pct = (xs, q) => {
  const s = [...xs].sort((a, b) => a - b);
  return s.length ? Math.round(s[Math.min(s.length - 1, Math.floor(q * s.length))]) : null;
};

// The bytes the line's down direction has passed: iptables' counters of the rules that
// send packets to the emulator's down queue (scripts/netem: NFQUEUE num 0).
// Per protocol: TCP is the page's port (its HTTP, its WebSocket and the MJPEG stream), UDP
// Janus's ICE ports (the RTP and the data channel).
function downBytes() {
  const out = execFileSync('iptables', ['-L', 'INPUT', '-v', '-x', '-n'], { encoding: 'utf8' });
  const bytes = { tcp: 0, udp: 0 };
  for (const line of out.split('\n')) {
    if (!/NFQUEUE num 0\b/.test(line)) continue;
    const f = line.trim().split(/\s+/);
    bytes[{ 6: 'tcp', 17: 'udp' }[f[3]] ?? f[3]] += Number(f[1]);
  }
  return bytes;
}

const dir = tempDir('crowddrone-video-compare-');
// mjpeg-640: MJPEG with video.adapt off, every frame 640x480 as WebRTC's (the shipped
// MJPEG lowers its level, down to 320x240, on a line that cannot carry it).
const args = ['--db', join(dir, 'run.db'), '--bots', 'optimal:2',
              '--set', `video.transport=${transport === 'webrtc' ? 'webrtc' : 'mjpeg'}`];
if (transport === 'mjpeg-640') args.push('--set', 'video.adapt=false');
if (transport === 'webrtc') {
  args.push('--set', `janus.dir=${join(dir, 'janus')},janus.ice_enforce=crowddrone0`,
            '--set', 'janus.rtp_ports=20000-20999,janus.ws_port=18388',
            '--set', 'janus.video_port=15304,janus.data_port=15306');
}
const { server, url } = await startServerFor(args, { url: /Open (http:\/\/[^ ]+\/)/ },
                                             Number(portArg));
const context = await launch(['--disable-features=WebRtcHideLocalIpsWithMdns',
                              '--autoplay-policy=no-user-gesture-required']);
let result = { transport };
try {
  // The votes the page sends and the acks it gets, timed, from its WebSocket.
  await context.addInitScript(() => {
    window.votes = [];
    const send = WebSocket.prototype.send;
    WebSocket.prototype.send = function (data) {
      if (typeof data === 'string' && data.includes('"vote"')) window.votes.push({ at: Date.now() });
      if (!this.timedAcks) {
        this.timedAcks = true;
        this.addEventListener('message', (e) => {
          if (typeof e.data !== 'string' || !e.data.includes('"vote_ack"')) return;
          const v = window.votes.find((x) => x.ack === undefined);
          if (v) v.ack = Date.now() - v.at;
        });
      }
      return send.call(this, data);
    };
  });
  const page = await context.newPage();
  await page.goto(url + '?workerId=COMPARE');
  const id = transport === 'webrtc' ? 'camera-rtc' : 'camera';
  await page.waitForFunction((el) => document.getElementById(el).dataset.frameAge !== undefined,
                             id, { timeout: 30000 });
  await page.waitForTimeout(5000);  // the line's queue and the sender's rate settle
  // Every frame shown from now: when, and its age.
  await page.evaluate((el) => {
    const e = document.getElementById(el);
    window.shown = [];
    new MutationObserver(() => window.shown.push({ at: Date.now(), age: Number(e.dataset.frameAge) }))
      .observe(e, { attributes: true, attributeFilter: ['data-frame-seq'] });
    window.votes.length = 0;
  }, id);
  // WebRTC: every frame on screen counts (requestVideoFrameCallback, data-frames-shown),
  // also one whose frame message was lost; its age needs the message.
  const statsOf = () => page.evaluate(async () => {
    const v = document.getElementById('camera-rtc');
    const q = v.getVideoPlaybackQuality ? v.getVideoPlaybackQuality() : {};
    return { decoded: q.totalVideoFrames || 0, dropped: q.droppedVideoFrames || 0,
             shown: Number(v.dataset.framesShown || 0) };
  });
  const before = { bytes: downBytes(), at: Date.now(), quality: await statsOf() };
  const keys = ['ArrowUp', 'ArrowLeft', 'ArrowRight'];
  for (let i = 0; Date.now() - before.at < seconds * 1000; i++) {
    await page.keyboard.press(keys[i % keys.length]);
    await page.waitForTimeout(1500);
  }
  const after = { bytes: downBytes(), at: Date.now(), quality: await statsOf() };
  const shown = await page.evaluate(() => window.shown.splice(0));
  const votes = await page.evaluate(() => window.votes.filter((v) => v.ack !== undefined));
  const health = await (await fetch(new URL('/api/health', url))).json();
  const span = (after.at - before.at) / 1000;
  const ages = shown.map((f) => f.age);
  const voteToFrame = health.video?.vote_to_frame_ms?.p50 ?? 0;
  const drawn = shown.map((f) => ({ at: f.at, drawn: f.at - f.age }));
  const pressToPicture = [];
  for (const v of votes) {
    const effect = v.at + v.ack / 2 + voteToFrame;
    const f = drawn.find((x) => x.drawn >= effect);
    if (f) pressToPicture.push(f.at - v.at);
  }
  result = {
    transport,
    kbit_s: Math.round((after.bytes.tcp + after.bytes.udp - before.bytes.tcp - before.bytes.udp) *
                       8 / span / 1000),
    tcp_kbit_s: Math.round((after.bytes.tcp - before.bytes.tcp) * 8 / span / 1000),
    udp_kbit_s: Math.round((after.bytes.udp - before.bytes.udp) * 8 / span / 1000),
    fps: Math.round((transport === 'webrtc' ? after.quality.shown - before.quality.shown
      : shown.length) / span * 10) / 10,
    age_p50_ms: pct(ages, 0.5), age_p95_ms: pct(ages, 0.95),
    press_to_picture_p50_ms: pct(pressToPicture, 0.5),
    press_to_picture_p95_ms: pct(pressToPicture, 0.95), presses: pressToPicture.length,
    vote_ack_p50_ms: pct(votes.map((v) => v.ack), 0.5),
    server_vote_to_frame_p50_ms: voteToFrame,
    frames_shown: shown.length, seconds: Math.round(span * 10) / 10,
  };
  if (transport === 'webrtc') {
    result.decoded = after.quality.decoded - before.quality.decoded;
    result.dropped = after.quality.dropped - before.quality.dropped;
    result.encoder = health.video.webrtc;
  } else {
    result.levels = health.video.viewers_by_level ?? null;
  }
} finally {
  await context.close();
  result.server_exit = await stopServer(server);
}
console.log(JSON.stringify(result));
