// The video on a shaped line, as a worker meets it: run inside a network namespace whose
// loopback scripts/netem shapes (delay, jitter, loss, a rate with a bounded buffer, per
// direction), it starts the server there, one worker who votes over the WebSocket, one
// viewer who reads the MJPEG stream over the shaped line and a reference viewer whose
// connection the line leaves alone (scripts/netem --unshaped-port, its local port).
//
// The figures are the table's columns, by its method, so that a server from before
// the frame headers is measured the same way:
//   video lag    when a frame's last byte reached the shaped viewer minus when the same frame
//                reached the reference (matched by X-Frame-Seq, or by the JPEG's SHA-1 where
//                the server sends no seq); with X-Frame-Time also the lag against the time
//                the server drew it (the same host's clock: no offset to estimate)
//   key press -> changed picture   per vote: half its vote -> ack (the way up) plus the
//                server's vote -> frame p50 (/api/health) is when the first frame showing it
//                was drawn; the first frame drawn then or later (by the reference's clock)
//                that reaches the shaped viewer, minus the press
//   unsent in the server's socket   `ss -ti` of the shaped viewer's connection every
//                100 ms (notsent), in kB, frames (of the run's mean size) and seconds of video
//   vote -> ack  the worker's
// Checked, per line (its RTT): home (and good, none) lag p95 <= RTT + 150 ms at >= 20
// frames/s; poor lag p95 <= RTT + 300 ms and no step up to larger frames (its 2% loss would
// make them late); then the viewer stops reading for 10 s: under
// 512 kB of stale frames come first, then a current one (lag <= RTT + 300 ms) within 1.5 s.
// (What a page shows after a pause is browser/netem-page's: camera.js skips stale frames.)
// Prints the figures and ok:/FAILED: lines, then the count. CHECK=0 prints the figures only
// (for a server from before this work, which has none of what is checked); VIDEO=0 runs the
// worker alone and prints its acks (the votes' time without video on the line).
//
//   scripts/netem home --port 18080 --unshaped-port 18099 -- \
//     node --experimental-websocket tests/netem/video_line.mjs home 18080 30 18099
import { execFile, spawn } from 'node:child_process';
import { createHash } from 'node:crypto';
import { mkdtempSync, rmSync } from 'node:fs';
import net from 'node:net';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { promisify } from 'node:util';

const [profile = 'home', portArg = '18080', secondsArg = '30', unshapedArg = ''] = process.argv.slice(2);
const port = Number(portArg);
const seconds = Number(secondsArg);
const unshapedPort = unshapedArg ? Number(unshapedArg) : null;
const RTT = { none: 0, good: 20, home: 80, poor: 200 }[profile];
const bin = process.env.CROWDDRONE_BIN;
const checking = process.env.CHECK !== '0';
if (!bin || RTT === undefined) {
  console.error('usage: CROWDDRONE_BIN=... node video_line.mjs none|good|home|poor PORT SECONDS [UNSHAPED_PORT]');
  process.exit(2);
}
let passed = 0, failed = 0;
const check = (ok, what) => {
  if (!checking) return;
  if (ok) passed++; else failed++;
  console.log(`${ok ? 'ok' : 'FAILED'}: ${what}`);
};
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const pct = (xs, q) => { const s = [...xs].sort((a, b) => a - b); return s.length ? s[Math.min(s.length - 1, Math.floor(q * s.length))] : NaN; };
const ms = (x) => Number.isFinite(x) ? Math.round(x) : '-';

const dir = mkdtempSync(join(tmpdir(), 'crowddrone-netem-'));
// The run's log is removed at exit unless a check failed (then it is kept, and named).
process.on('exit', (code) => {
  if (code === 0) rmSync(dir, { recursive: true, force: true });
  else console.log(`kept for inspection: ${dir}`);
});
const server = spawn(bin, ['serve', '--port', String(port), '--db', join(dir, 'run.db'), '--bots', 'optimal:2', ...(process.env.VIDEO_LOG ? ['--set', 'server.log_level=debug'] : [])],
                     { stdio: ['ignore', 'pipe', 'inherit'] });
await new Promise((resolve, reject) => {
  let out = '';
  const timer = setTimeout(() => reject(new Error('server did not start: ' + out)), 15000);
  server.stdout.on('data', (d) => { out += d; if (/Open http/.test(out)) { clearTimeout(timer); resolve(); } });
  server.on('exit', (c) => reject(new Error('server exited ' + c + ': ' + out)));
});
server.stdout.resume();

// A viewer: a raw socket, so that "stops reading" is real (paused: the kernel's buffers
// fill, the server's socket stops moving). Each frame: when its last byte came, its key
// (seq, or the JPEG's hash), its size, level and X-Frame-Time.
class Viewer {
  constructor(localPort) { this.localPort = localPort; this.frames = []; this.resets = 0; this.open(); }
  open() {
    this.buf = Buffer.alloc(0);
    const options = { port, host: '127.0.0.1', ...(this.localPort ? { localPort: this.localPort } : {}) };
    this.sock = net.connect(options, () => {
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
      if (this.buf.length < h + 4 + length + 2) return;
      const seq = /X-Frame-Seq: (\d+)/i.exec(head)?.[1];
      const jpeg = this.buf.subarray(h + 4, h + 4 + length);
      this.frames.push({
        at: Date.now(), bytes: length,
        key: seq ?? createHash('sha1').update(jpeg).digest('hex'),
        drawn: Number(/X-Frame-Time: ([\d.]+)/i.exec(head)?.[1]),
        level: Number(/X-Frame-Level: (\d+)/i.exec(head)?.[1] ?? 0),
      });
      this.buf = this.buf.subarray(h + 4 + length + 2);
    }
  }
  pause() { this.sock.pause(); }
  resume() { this.sock.resume(); }
  close() { this.closing = true; this.sock.destroy(); }
}

// The worker: votes now and then, times each ack.
const ws = new WebSocket(`ws://127.0.0.1:${port}/ws?workerId=netem-worker`);
const votes = [];  // {at, ack}
let pending = null;
ws.onmessage = (ev) => {
  const m = JSON.parse(ev.data);
  if (m.type === 'vote_ack' && pending) { pending.ack = Date.now() - pending.at; votes.push(pending); pending = null; }
};
await new Promise((resolve) => { ws.onopen = resolve; });
const voter = setInterval(() => {
  if (pending) return;
  pending = { at: Date.now() };
  ws.send(JSON.stringify({ type: 'vote', action: ['forward', 'left', 'right'][votes.length % 3] }));
}, 300);

// VIDEO=0: the worker alone, no viewer (what its acks take without video on its line).
if (process.env.VIDEO === '0') {
  await sleep((4 + seconds) * 1000);
  const acks = votes.filter((v) => v.at > Date.now() - seconds * 1000).map((v) => v.ack);
  console.log(`line ${profile} (RTT ${RTT} ms), no video: vote -> ack p50 ${ms(pct(acks, 0.5))} / ` +
              `p95 ${ms(pct(acks, 0.95))} ms (${acks.length})`);
  clearInterval(voter);
  ws.close();
  server.kill('SIGTERM');
  process.exit((await new Promise((resolve) => server.on('exit', resolve))) === 0 ? 0 : 1);
}
const reference = unshapedPort ? new Viewer(unshapedPort) : null;
const viewer = new Viewer();

// What the server's socket to the shaped viewer holds unsent, every 100 ms.
const unsent = [];
const run = promisify(execFile);
let sampling = true;
const sampler = (async () => {
  while (sampling) {
    const mine = viewer.sock.localPort;
    try {
      const { stdout } = await run('ss', ['-tinH', 'state', 'established', `( sport = :${port} )`]);
      const lines = stdout.split('\n');
      for (let i = 0; i < lines.length; i++) {
        if (!new RegExp(`:${port}\\s+\\S+:${mine}\\s*$`).test(lines[i])) continue;
        unsent.push(Number(/notsent:(\d+)/.exec(lines[i + 1] ?? '')?.[1] ?? 0));
      }
    } catch { sampling = false; console.log('(no ss here: the unsent bytes are not measured)'); }
    await sleep(100);
  }
})();

await sleep(4000);  // the level settles (it starts at the best)
const from = viewer.frames.length;
const fromAt = Date.now();
const unsentFrom = unsent.length;
await sleep(seconds * 1000);
const got = viewer.frames.slice(from);
const inWindow = votes.filter((v) => v.at >= fromAt && v.at + v.ack <= Date.now());
const unsentWindow = unsent.slice(unsentFrom);
const health = await (await fetch(`http://127.0.0.1:${port}/api/health`)).json();
await sleep(500);  // the reference's last frames

// The lag: against the reference, frame by frame.
const refAt = new Map((reference?.frames ?? []).map((f) => [f.key, f.at]));
for (const f of got) f.ref = refAt.get(f.key);
const matched = got.filter((f) => f.ref !== undefined);
const lags = matched.map((f) => f.at - f.ref);
const headerLags = got.filter((f) => Number.isFinite(f.drawn)).map((f) => f.at - f.drawn);
const fps = got.length / seconds;
const levels = [...new Set(got.map((f) => f.level))].join(',');
const frameBytes = got.reduce((n, f) => n + f.bytes, 0) / Math.max(1, got.length);
const kbps = got.reduce((n, f) => n + f.bytes, 0) * 8 / seconds / 1000;
const acks = inWindow.map((v) => v.ack);

// Key press -> changed picture.
const voteToFrame = health?.video?.vote_to_frame_ms?.p50 ?? 0;
const byRef = [...matched].sort((a, b) => a.ref - b.ref);
const pressToPicture = [];
for (const v of inWindow) {
  const drawnBy = v.at + v.ack / 2 + voteToFrame;
  const shown = byRef.find((f) => f.ref >= drawnBy);
  if (shown) pressToPicture.push(shown.at - v.at);
}

const lagMethod = reference ? `against the reference (${matched.length} of ${got.length} frames matched)` : 'no reference';
console.log(`line ${profile} (RTT ${RTT} ms): ${got.length} frames in ${seconds} s = ${fps.toFixed(1)} fps, ` +
            `${kbps.toFixed(0)} kbit/s, levels ${levels || 0}`);
console.log(`  video lag p50 ${ms(pct(lags, 0.5))} / p95 ${ms(pct(lags, 0.95))} ms ${lagMethod}; ` +
            `against X-Frame-Time p50 ${ms(pct(headerLags, 0.5))} / p95 ${ms(pct(headerLags, 0.95))} ms`);
console.log(`  key press -> changed picture p50 ${ms(pct(pressToPicture, 0.5))} / p95 ${ms(pct(pressToPicture, 0.95))} ms ` +
            `(${pressToPicture.length} presses; server vote -> frame p50 ${voteToFrame} ms)`);
console.log(`  unsent in the server's socket p50 ${(pct(unsentWindow, 0.5) / 1000).toFixed(1)} / max ` +
            `${(Math.max(0, ...unsentWindow) / 1000).toFixed(1)} kB = ${(Math.max(0, ...unsentWindow) / frameBytes).toFixed(1)} frames ` +
            `(${(Math.max(0, ...unsentWindow) / frameBytes / Math.max(fps, 1)).toFixed(2)} s) in ${unsentWindow.length} samples`);
console.log(`  vote -> ack p50 ${ms(pct(acks, 0.5))} / p95 ${ms(pct(acks, 0.95))} ms (${acks.length}), resets ${viewer.resets}`);
const lag95 = pct(reference ? lags : headerLags, 0.95);
check(!reference || matched.length >= 0.9 * got.length,
      `${matched.length} of ${got.length} frames matched to the reference's`);
if (profile === 'home' || profile === 'good' || profile === 'none') {
  check(lag95 <= RTT + 150, `${profile}: video lag p95 ${ms(lag95)} ms <= RTT + 150 ms`);
  check(fps >= 20, `${profile}: ${fps.toFixed(1)} frames/s >= 20`);
} else {
  check(lag95 <= RTT + 300, `${profile}: video lag p95 ${ms(lag95)} ms <= RTT + 300 ms`);
  check(fps >= 3, `${profile}: ${fps.toFixed(1)} frames/s, a picture that moves (>= 3)`);
  // A line that loses 2% of its packets: a step up to frames that would lose a segment
  // (and come a round trip late) in one of ten or more is not taken (it cost the tail).
  const ups = got.filter((f, i) => i > 0 && f.level < got[i - 1].level).length;
  check(ups === 0, `${profile}: no step up to larger frames in the window (${ups}; levels ${levels})`);
}
check(Math.max(0, ...unsentWindow) <= 2 * frameBytes + 16384,
      `no more than about a frame unsent in the server's socket (max ${Math.max(0, ...unsentWindow)} bytes)`);

// A viewer that stops reading for 10 s: what was in flight or already read ahead when it
// stopped is old, and the server holds the frames while the viewer's got shows it unread
// (forgetting its widest got after 2 s, so a couple of frames a second still go), so it
// finds a bounded pile of stale frames (7-12 MB of them before, at these rates): under
// 512 kB, then a current frame within 1.5 s. The page drops the stale ones by their age.
viewer.pause();
await sleep(10000);
const before = viewer.frames.length;
const resumedAt = Date.now();
viewer.resume();
const limit = RTT + 300;
const lagOf = (f) => (refAt.get(f.key) !== undefined ? f.at - refAt.get(f.key) : f.at - f.drawn);
const isCurrent = (f) => {
  if (reference) for (const r of reference.frames.slice(-400)) refAt.set(r.key, r.at);
  return lagOf(f) <= limit;
};
while (!viewer.frames.slice(before).some(isCurrent) && Date.now() - resumedAt < 15000) await sleep(20);
const after = viewer.frames.slice(before);
const current = after.findIndex(isCurrent);
const stale = current < 0 ? after.length : current;
const staleBytes = after.slice(0, stale).reduce((n, f) => n + f.bytes, 0);
console.log(`resumed: ${stale} stale frames (${staleBytes} bytes) first, then a current one ` +
            `${current < 0 ? '-' : after[current].at - resumedAt} ms after resuming (lag ${current < 0 ? '-' : ms(lagOf(after[current]))} ms), resets ${viewer.resets}`);
check(current >= 0 && after[current].at - resumedAt <= 1500 && staleBytes <= 512 * 1024,
      `after 10 s without reading: a bounded pile is stale (${stale} frames, ` +
      `${staleBytes} bytes <= 512 kB), then a current frame within 1.5 s`);

sampling = false;
await sampler;
clearInterval(voter);
viewer.close();
reference?.close();
ws.close();
server.kill('SIGTERM');
const status = await new Promise((resolve) => server.on('exit', resolve));
check(status === 0, `the server stops cleanly (${status})`);
if (checking) console.log(`${passed} passed, ${failed} failed`);
process.exit(failed === 0 ? 0 : 1);
