// An audience of WebRTC viewers on one machine, run by hand (docs/SCALING.md): inside a
// network namespace with a veth link (scripts/netem none --link 10.79.0.1/24: Janus gathers
// no ICE candidate on loopback), it starts the server with video.transport "webrtc", and one
// headless Chromium page opens VIEWERS watches of the camera's mountpoint through Janus's
// JavaScript library (one Janus session, one handle and one RTCPeerConnection each; the
// tracks go to no <video>, so the page decodes only what WebRTC itself decodes). Once all
// play, for SECONDS: the CPU of the server, of Janus and of Chromium (/proc/PID/stat, % of
// one core), the viewers receiving frames and the bytes they received (getStats), the
// encoder's frames (/api/health). Prints one JSON line.
//
// RECEIVER=gst: the viewers are bench/webrtc_receivers.py's instead (GStreamer's
// webrtcbin, the video's RTP into a fakesink: the whole WebRTC path, no decoding; on two
// cores Chromium could not carry 300 decoding viewers), at nice 19, and the receiver's
// CPU is theirs.
//
//   scripts/netem none --port 18400 --link 10.79.0.1/24 -- node bench/webrtc_audience.mjs 300 20
//   RECEIVER=gst scripts/netem none --port 18400 --link 10.79.0.1/24 -- \
//     node bench/webrtc_audience.mjs 300 20
//
// SET=KEY=VALUE,... sets more of the server's configuration (e.g. janus.event_loops=0).
import { execFileSync, spawn } from 'node:child_process';
import { readFileSync } from 'node:fs';
import { join } from 'node:path';

import { launch, startServerFor, stopServer, tempDir } from '../tests/browser/harness.mjs';

const viewers = Number(process.argv[2] || 300);
const seconds = Number(process.argv[3] || 20);
const port = 18400;
const hz = 100;  // USER_HZ

const ticks = (pid) => {
  const f = readFileSync(`/proc/${pid}/stat`, 'utf8');
  const fields = f.slice(f.lastIndexOf(')') + 2).split(' ');
  return Number(fields[11]) + Number(fields[12]);  // utime + stime
};
const pids = (pattern) => {
  try {
    return execFileSync('pgrep', ['-f', pattern], { encoding: 'utf8' }).trim().split('\n').map(Number);
  } catch {
    return [];
  }
};
const sum = (list) => list.reduce((n, pid) => { try { return n + ticks(pid); } catch { return n; } }, 0);

const dir = tempDir('crowddrone-webrtc-audience-');
const { server, url } = await startServerFor(
  ['--db', join(dir, 'run.db'), '--bots', 'optimal:2', '--set', 'video.transport=webrtc',
   '--set', `janus.dir=${join(dir, 'janus')},janus.ice_enforce=crowddrone0`,
   '--set', 'janus.ws_port=18488,janus.video_port=15404,janus.data_port=15406',
   ...(process.env.SET ? ['--set', process.env.SET] : [])],
  { url: /Open (http:\/\/[^ ]+\/)/ }, port);
let result = { viewers };
// The namespace's UDP counters (/proc/net/snmp): datagrams a socket's full buffer dropped on
// the way in (a receiver that did not read in time) or that could not be sent.
const udp = () => {
  const rows = readFileSync('/proc/net/snmp', 'utf8').split('\n').filter((l) => l.startsWith('Udp:'));
  const names = rows[0].split(/\s+/), values = rows[1].split(/\s+/).map(Number);
  return Object.fromEntries(names.map((n, i) => [n, values[i]]));
};
// Everything sent inside the namespace goes through its loopback: Janus's packets to the
// viewers are nearly all of it (the server's one stream to Janus is 0.6 Mbit/s).
const loBytes = () => Number(readFileSync('/sys/class/net/lo/statistics/tx_bytes', 'utf8'));
const cpuOf = (receiverPids) => ({ at: Date.now(), server: sum([server.pid]),
                                   janus: sum(pids('janus -F')), receiver: sum(receiverPids),
                                   udp: udp(), lo: loBytes() });
const cpuBetween = (t0, t1) => {
  const span = (t1.at - t0.at) / 1000;
  const pct = (a, b) => Math.round((b - a) / hz / span * 1000) / 10;
  return { server_cpu_pct: pct(t0.server, t1.server), janus_cpu_pct: pct(t0.janus, t1.janus),
           receiver_cpu_pct: pct(t0.receiver, t1.receiver), span,
           loopback_mbit_s: Math.round((t1.lo - t0.lo) * 8 / span / 1e5) / 10,
           udp_out_datagrams: t1.udp.OutDatagrams - t0.udp.OutDatagrams,
           udp_in_datagrams: t1.udp.InDatagrams - t0.udp.InDatagrams,
           udp_receive_buffer_drops: t1.udp.RcvbufErrors - t0.udp.RcvbufErrors,
           udp_send_buffer_drops: t1.udp.SndbufErrors - t0.udp.SndbufErrors };
};
const encoder = (h0, h1, span) => ({
  encoded_fps: Math.round((h1.video.webrtc.frames - h0.video.webrtc.frames) / span * 10) / 10,
  encoder_kbit_s: Math.round((h1.video.webrtc.bytes - h0.video.webrtc.bytes) * 8 / span / 1000),
  last_encode_ms: h1.video.webrtc.last_encode_ms,
});
const health = async () => (await fetch(new URL('/api/health', url))).json();
if (process.env.RECEIVER === 'gst') {
  try {
    const script = new URL('./webrtc_receivers.py', import.meta.url).pathname;
    // At the lowest priority: they stand for the viewers' own machines, and take what Janus
    // and the server leave (what they lose for it is in lost_share).
    const receiver = spawn('nice', ['-n', '19', '/usr/bin/python3', script, `ws://${new URL(url).hostname}:18488/`, '1',
                                                String(viewers), String(seconds)],
                           { stdio: ['ignore', 'pipe', 'inherit'] });
    const lines = [];
    let wake = () => {};
    let rest = '';
    receiver.stdout.on('data', (d) => {
      rest += d;
      for (let i; (i = rest.indexOf('\n')) >= 0; rest = rest.slice(i + 1)) lines.push(JSON.parse(rest.slice(0, i)));
      wake();
    });
    const next = () => new Promise((done) => {
      const look = () => (lines.length ? done(lines.shift()) : (wake = look));
      look();
    });
    const ready = await next();
    // Sampled over the receiver's own held span: it waits 3 s, then SECONDS.
    await new Promise((r) => setTimeout(r, 3000));
    const t0 = cpuOf([receiver.pid]);
    const h0 = await health();
    const got = await next();
    const t1 = cpuOf([receiver.pid]);
    const h1 = await health();
    const cpu = cpuBetween(t0, t1);
    result = { viewers, receiver: 'gst', ready: ready.ready, ...got, ...cpu, ...encoder(h0, h1, cpu.span) };
    delete result.span;
    await new Promise((done) => receiver.on('exit', done));
  } finally {
    result.server_exit = await stopServer(server);
  }
  console.log(JSON.stringify(result));
  process.exit(0);
}
const context = await launch(['--disable-features=WebRtcHideLocalIpsWithMdns']);
try {
  const page = await context.newPage();
  await page.goto(new URL('/api/video', url).href);
  await page.addScriptTag({ url: '/js/adapter.js' });
  await page.addScriptTag({ url: '/js/janus.js' });
  const started = Date.now();
  const playing = await page.evaluate(async ({ n, ws }) => {
    const Janus = window.Janus;
    await new Promise((done) => Janus.init({ debug: false, callback: done }));
    const janus = await new Promise((done, fail) => {
      const j = new Janus({ server: ws, iceServers: [], success: () => done(j), error: fail });
    });
    window.handles = [];
    const watch = () => new Promise((done) => {
      let handle = null;
      const timer = setTimeout(() => done(false), 30000);
      janus.attach({
        plugin: 'janus.plugin.streaming',
        success: (h) => { handle = h; h.send({ message: { request: 'watch', id: 1 } }); },
        error: () => done(false),
        onmessage: (msg, jsep) => {
          if (!jsep) return;
          handle.createAnswer({ jsep, tracks: [{ type: 'data' }],
                                success: (answer) => handle.send({ message: { request: 'start' }, jsep: answer }),
                                error: () => done(false) });
        },
        onremotetrack: (track, mid, on) => {
          if (!on || track.kind !== 'video' || window.handles.includes(handle)) return;
          window.handles.push(handle);
          clearTimeout(timer);
          done(true);
        },
      });
    });
    let ok = 0;
    for (let i = 0; i < n; i += 10) {
      const batch = await Promise.all(Array.from({ length: Math.min(10, n - i) }, watch));
      ok += batch.filter(Boolean).length;
    }
    return ok;
  }, { n: viewers, ws: `ws://${new URL(url).hostname}:18488/` });
  const setup_s = (Date.now() - started) / 1000;
  const received = () => page.evaluate(async () => {
    let bytes = 0, frames = 0, receiving = 0;
    for (const h of window.handles) {
      const stats = await h.webrtcStuff.pc.getStats();
      stats.forEach((s) => {
        if (s.type !== 'inbound-rtp' || s.kind !== 'video') return;
        bytes += s.bytesReceived || 0;
        frames += s.framesDecoded || 0;
      });
      receiving += 1;
    }
    return { bytes, frames, receiving };
  });
  await page.waitForTimeout(3000);
  const chromePids = pids('chromium');
  const health0 = await health();
  const r0 = await received();
  const t0 = cpuOf(chromePids);
  await page.waitForTimeout(seconds * 1000);
  const t1 = cpuOf(chromePids);
  const r1 = await received();
  const health1 = await health();
  const cpu = cpuBetween(t0, t1);
  const { span } = cpu;
  result = {
    viewers, playing, setup_s: Math.round(setup_s),
    server_cpu_pct: cpu.server_cpu_pct, janus_cpu_pct: cpu.janus_cpu_pct,
    chromium_cpu_pct: cpu.receiver_cpu_pct,
    received_mbit_s: Math.round((r1.bytes - r0.bytes) * 8 / span / 1e5) / 10,
    decoded_fps_per_viewer: Math.round((r1.frames - r0.frames) / span / Math.max(1, playing) * 10) / 10,
    ...encoder(health0, health1, span), seconds: Math.round(span),
  };
} finally {
  await context.close();
  result.server_exit = await stopServer(server);
}
console.log(JSON.stringify(result));
