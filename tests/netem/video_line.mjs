// The video on a shaped line, as a worker meets it: run inside a network namespace whose
// loopback scripts/netem shapes (delay, jitter, loss, a rate with a bounded buffer, per
// direction), it starts the server there, one worker who votes over the WebSocket and one
// viewer who reads the MJPEG stream. A frame's lag is when its last byte arrived minus its
// X-Frame-Time (the same host's clock: no offset to estimate). Checked, per line (its RTT):
//   home  lag p95 <= RTT + 150 ms at >= 20 frames/s; poor  lag p95 <= RTT + 300 ms;
//   then the viewer stops reading for 10 s: under 512 kB of stale frames come first, then a
//   current one (lag <= RTT + 300 ms) within 1.5 s; it reconnects if the connection breaks.
// Prints the figures (the table's columns) and ok:/FAILED: lines, then the count.
//
//   scripts/netem home --port 18080 -- node tests/netem/video_line.mjs home 18080 30
import { spawn } from 'node:child_process';
import { mkdtempSync } from 'node:fs';
import net from 'node:net';
import { tmpdir } from 'node:os';
import { join } from 'node:path';

const [profile = 'home', portArg = '18080', secondsArg = '30'] = process.argv.slice(2);
const port = Number(portArg);
const seconds = Number(secondsArg);
const RTT = { none: 0, good: 20, home: 80, poor: 200 }[profile];
const bin = process.env.CROWDDRONE_BIN;
if (!bin || RTT === undefined) {
  console.error('usage: CROWDDRONE_BIN=... node video_line.mjs none|good|home|poor PORT SECONDS');
  process.exit(2);
}
let passed = 0, failed = 0;
const check = (ok, what) => { if (ok) passed++; else failed++; console.log(`${ok ? 'ok' : 'FAILED'}: ${what}`); };
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const pct = (xs, q) => { const s = [...xs].sort((a, b) => a - b); return s.length ? s[Math.min(s.length - 1, Math.floor(q * s.length))] : NaN; };

const dir = mkdtempSync(join(tmpdir(), 'crowddrone-netem-'));
const server = spawn(bin, ['serve', '--port', String(port), '--db', join(dir, 'run.db'), '--bots', 'optimal:2', ...(process.env.VIDEO_LOG ? ['--set', 'server.log_level=debug'] : [])],
                     { stdio: ['ignore', 'pipe', 'inherit'] });
await new Promise((resolve, reject) => {
  let out = '';
  const timer = setTimeout(() => reject(new Error('server did not start: ' + out)), 15000);
  server.stdout.on('data', (d) => { out += d; if (/Open http/.test(out)) { clearTimeout(timer); resolve(); } });
  server.on('exit', (c) => reject(new Error('server exited ' + c + ': ' + out)));
});
server.stdout.resume();

// The viewer: a raw socket, so that "stops reading" is real (paused: the kernel's buffers
// fill, the server's socket stops moving).
class Viewer {
  constructor() { this.frames = []; this.resets = 0; this.open(); }
  open() {
    this.buf = Buffer.alloc(0);
    this.sock = net.connect(port, '127.0.0.1', () => {
      this.sock.write('GET /stream.mjpg HTTP/1.1\r\nHost: x\r\n\r\n');
    });
    this.headerDone = false;
    this.sock.on('data', (d) => this.data(d));
    this.sock.on('error', () => {});
    this.sock.on('close', () => { if (!this.closing) { this.resets++; setTimeout(() => this.open(), 0); } });
  }
  data(d) {
    this.buf = Buffer.concat([this.buf, d]);
    if (!this.headerDone) {
      const h = this.buf.indexOf('\r\n\r\n');
      if (h < 0) return;
      this.buf = this.buf.subarray(h + 4);
      this.headerDone = true;
    }
    for (;;) {
      const h = this.buf.indexOf('\r\n\r\n');
      if (h < 0) return;
      const head = this.buf.subarray(0, h).toString();
      const length = Number(/Content-Length: (\d+)/i.exec(head)?.[1]);
      const drawn = Number(/X-Frame-Time: ([\d.]+)/i.exec(head)?.[1]);
      const level = Number(/X-Frame-Level: (\d+)/i.exec(head)?.[1]);
      if (this.buf.length < h + 4 + length + 2) return;
      this.buf = this.buf.subarray(h + 4 + length + 2);
      this.frames.push({ at: Date.now(), lag: Date.now() - drawn, bytes: length, level });
    }
  }
  pause() { this.sock.pause(); }
  resume() { this.sock.resume(); }
  close() { this.closing = true; this.sock.destroy(); }
}

// The worker: votes now and then, times each ack.
const ws = new WebSocket(`ws://127.0.0.1:${port}/ws?workerId=netem-worker`);
const acks = [];
let sentAt = 0;
ws.onmessage = (ev) => {
  const m = JSON.parse(ev.data);
  if (m.type === 'vote_ack' && sentAt) { acks.push(Date.now() - sentAt); sentAt = 0; }
};
await new Promise((resolve) => { ws.onopen = resolve; });
const voter = setInterval(() => {
  if (sentAt) return;
  sentAt = Date.now();
  ws.send(JSON.stringify({ type: 'vote', action: ['forward', 'left', 'right'][acks.length % 3] }));
}, 300);

const viewer = new Viewer();
await sleep(4000);  // the level settles (it starts at the best)
const from = viewer.frames.length;
await sleep(seconds * 1000);
const run = viewer.frames.slice(from);
const lags = run.map((f) => f.lag);
const fps = run.length / seconds;
const levels = [...new Set(run.map((f) => f.level))].join(',');
const kbps = run.reduce((n, f) => n + f.bytes, 0) * 8 / seconds / 1000;
console.log(`line ${profile} (RTT ${RTT} ms): ${run.length} frames in ${seconds} s = ${fps.toFixed(1)} fps, ` +
            `${kbps.toFixed(0)} kbit/s, levels ${levels}, video lag p50 ${pct(lags, 0.5)} / p95 ${pct(lags, 0.95)} ms, ` +
            `vote -> ack p50 ${pct(acks, 0.5)} / p95 ${pct(acks, 0.95)} ms (${acks.length}), resets ${viewer.resets}`);
if (profile === 'home' || profile === 'good' || profile === 'none') {
  check(pct(lags, 0.95) <= RTT + 150, `${profile}: video lag p95 ${pct(lags, 0.95)} ms <= RTT + 150 ms`);
  check(fps >= 20, `${profile}: ${fps.toFixed(1)} frames/s >= 20`);
} else {
  check(pct(lags, 0.95) <= RTT + 300, `${profile}: video lag p95 ${pct(lags, 0.95)} ms <= RTT + 300 ms`);
  check(fps >= 3, `${profile}: ${fps.toFixed(1)} frames/s, a picture that moves (>= 3)`);
}

// A viewer that stops reading for 10 s: what was in flight or already read ahead when it
// stopped is old, and the server holds the frames while the viewer's window shows it unread
// (forgetting its widest window after 2 s, so a couple of frames a second still go), so it
// finds a bounded pile of stale frames (7-12 MB of them before, at these rates): under
// 512 kB, then a current frame within 1.5 s. (Not yet the "current next".)
viewer.pause();
await sleep(10000);
const before = viewer.frames.length;
const resumedAt = Date.now();
viewer.resume();
const limit = RTT + 300;
while (!viewer.frames.slice(before).some((f) => f.lag <= limit) && Date.now() - resumedAt < 15000)
  await sleep(20);
const after = viewer.frames.slice(before);
const current = after.findIndex((f) => f.lag <= limit);
const stale = current < 0 ? after.length : current;
const staleBytes = after.slice(0, stale).reduce((n, f) => n + f.bytes, 0);
console.log(`resumed: ${stale} stale frames (${staleBytes} bytes) first, then a current one ` +
            `${current < 0 ? '-' : after[current].at - resumedAt} ms after resuming (lag ${current < 0 ? '-' : after[current].lag} ms), resets ${viewer.resets}`);
check(current >= 0 && after[current].at - resumedAt <= 1500 && staleBytes <= 512 * 1024,
      `after 10 s without reading: a bounded pile is stale (${stale} frames, ` +
      `${staleBytes} bytes <= 512 kB), then a current frame within 1.5 s`);

clearInterval(voter);
viewer.close();
ws.close();
server.kill('SIGTERM');
const status = await new Promise((resolve) => server.on('exit', resolve));
check(status === 0, `the server stops cleanly (${status})`);
console.log(`${passed} passed, ${failed} failed`);
process.exit(failed === 0 ? 0 : 1);
