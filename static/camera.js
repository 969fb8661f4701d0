// The drone's camera: the MJPEG stream read with fetch() (not an <img src> of the stream),
// so that each frame's part headers are seen: X-Frame-Time is when the server drew it, and
// with the clock offset the page keeps against the server (from its pings' pongs) the page
// knows how old each picture it shows is. Each frame goes to the <img> as a blob URL. The
// age of the frames shown is summed up for the heartbeat (p50, p95, frames per second) and,
// when large, shown on the page ("video N ms behind").
//
// A stream that breaks (the server drops a viewer that has not read for 30 s, or the line
// fails) is opened again at once, then with a growing pause.

const SHOW_BEHIND_MS = 400;  // "video N ms behind" from this age on

export class Camera {
  constructor(img, onAge) {
    this.img = img;
    this.onAge = onAge;       // called with the age of each frame shown (ms), or null
    this.on = false;
    this.abort = null;
    this.url = null;          // the blob URL shown now
    this.offsetMs = 0;        // server clock - this page's clock
    this.bestRtt = Infinity;
    this.ages = [];           // since the last summary
    this.since = performance.now();
    this.retry = 0;
  }

  // A pong's server time, for the clock offset (the sample with the shortest round trip
  // of the recent ones wins; a slowly growing allowance lets the offset follow drift).
  pong(serverMs, sentAt, receivedAt) {
    const rtt = receivedAt - sentAt;
    this.bestRtt += 5;
    if (!Number.isFinite(serverMs) || rtt > this.bestRtt) return;
    this.bestRtt = rtt;
    this.offsetMs = serverMs - (sentAt + receivedAt) / 2;
  }

  start() {
    if (this.on) return;
    this.on = true;
    this.read();
  }

  stop() {
    this.on = false;
    if (this.abort) this.abort.abort();
    this.abort = null;
    this.img.removeAttribute('src');
    if (this.url) URL.revokeObjectURL(this.url);
    this.url = null;
    this.onAge(null);
  }

  // The frames shown since the last call: {p50_ms, p95_ms, fps, frames}, or null.
  summary() {
    const now = performance.now();
    const ages = this.ages.sort((a, b) => a - b);
    const seconds = (now - this.since) / 1000;
    this.ages = [];
    this.since = now;
    if (!ages.length || seconds <= 0) return null;
    const at = (q) => ages[Math.min(ages.length - 1, Math.floor(q * ages.length))];
    return { p50_ms: Math.round(at(0.5)), p95_ms: Math.round(at(0.95)),
             fps: Math.round(ages.length / seconds * 10) / 10, frames: ages.length };
  }

  async read() {
    const controller = new AbortController();
    this.abort = controller;
    try {
      const res = await fetch('/stream.mjpg?' + Date.now(), { cache: 'no-store', signal: controller.signal });
      if (!res.ok || !res.body) throw new Error('stream: ' + res.status);
      const reader = res.body.getReader();
      let buf = new Uint8Array(0);
      for (;;) {
        const { value, done } = await reader.read();
        if (done) break;
        buf = concat(buf, value);
        for (;;) {
          const part = nextPart(buf);
          if (!part) break;
          buf = buf.subarray(part.end);
          this.show(part);
        }
        this.retry = 0;
      }
    } catch (e) {
      if (!this.on || controller.signal.aborted) return;
    }
    if (!this.on || this.abort !== controller) return;
    // Broken: again at once (a reset viewer's next frame is the current one), then slower.
    setTimeout(() => { if (this.on && this.abort === controller) this.read(); }, this.retry);
    this.retry = Math.min(Math.max(this.retry * 2, 250), 4000);
  }

  show(part) {
    const url = URL.createObjectURL(new Blob([part.jpeg], { type: 'image/jpeg' }));
    const old = this.url;
    this.url = url;
    this.img.src = url;
    if (old) URL.revokeObjectURL(old);
    if (Number.isFinite(part.time)) {
      const age = Math.max(0, Date.now() + this.offsetMs - part.time);
      this.ages.push(age);
      this.onAge(age);
    }
  }
}

export function behindText(ageMs) {
  return ageMs !== null && ageMs >= SHOW_BEHIND_MS
    ? `video ${Math.round(ageMs / 10) * 10} ms behind` : '';
}

function concat(a, b) {
  if (!a.length) return b;
  const out = new Uint8Array(a.length + b.length);
  out.set(a);
  out.set(b, a.length);
  return out;
}

const CRLFCRLF = [13, 10, 13, 10];
function indexOf(buf, seq, from = 0) {
  outer: for (let i = from; i + seq.length <= buf.length; i++) {
    for (let k = 0; k < seq.length; k++) if (buf[i + k] !== seq[k]) continue outer;
    return i;
  }
  return -1;
}

// One part of the multipart stream from the start of `buf` ("--frame" line, headers, a
// blank line, Content-Length bytes, CRLF): {jpeg, time, end}, or null until all of
// it is there.
function nextPart(buf) {
  const head = indexOf(buf, CRLFCRLF);
  if (head < 0) return null;
  const text = new TextDecoder().decode(buf.subarray(0, head));
  const header = (name) => {
    const m = new RegExp('^' + name + ':\\s*(.+)$', 'im').exec(text);
    return m ? m[1].trim() : null;
  };
  const length = Number(header('Content-Length'));
  if (!Number.isFinite(length)) throw new Error('stream: a part without Content-Length');
  const start = head + 4;
  if (buf.length < start + length + 2) return null;
  return { jpeg: buf.slice(start, start + length), time: Number(header('X-Frame-Time')),
           end: start + length + 2 };
}
