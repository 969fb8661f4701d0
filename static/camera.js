// The drone's camera: the MJPEG stream read with fetch() (not an <img src> of the stream),
// so that each frame's part headers are seen: X-Frame-Time is when the server drew it, and
// with the clock offset the page keeps against the server (from its pings' pongs) the page
// knows how old each picture it shows is. Each frame goes to the <img> as a blob URL. The
// age of the frames shown is summed up for the heartbeat (p50, p95, frames per second) and,
// when large, shown on the page ("video N ms behind").
//
// After a pause (a tab the browser froze, a phone asleep, a line that stalled) the first
// frames read are the ones that waited in the buffers meanwhile: seconds old. Frames go to
// the screen at its next paint, the newest of those read since the last (a backlog read in
// one go shows only its last, a hidden tab none). A frame older than usual (twice the
// median age of the last 30 shown, at least STALE_MIN_MS; STALE_MS before any) that comes
// when nothing was shown for STALE_WAIT_MS is held, not shown, and a newer one takes its
// place; the newest is shown once STALE_WAIT_MS pass without a current one (so a line that
// is simply slow still shows its picture, and is marked behind). The <img> carries the seq
// and age of the frame it shows (data-frame-seq, data-frame-age) and how many frames read
// were not shown (data-frames-skipped: replaced before a paint, or stale).
//
// A stream that breaks (the server drops a viewer that has not read for 30 s, or the line
// fails) is opened again at once, then with a growing pause.

import { FrameAges } from './frame_ages.js';

const SHOW_BEHIND_MS = 400;  // "video N ms behind" from this age on
const STALE_MS = 1000;       // a frame this old, after a gap, waits for a newer one (at first;
                             // then twice the median age of the last frames shown, >= 300 ms)
const STALE_MIN_MS = 300;
const STALE_WAIT_MS = 1000;  // the gap, and how long it waits

export class Camera extends FrameAges {
  constructor(img, onAge) {
    super();
    this.img = img;
    this.onAge = onAge;       // called with the age of each frame shown (ms), or null
    this.on = false;
    this.abort = null;
    this.url = null;          // the blob URL shown now
    this.retry = 0;
    this.shownAt = -Infinity; // performance.now() of the last frame shown
    this.held = null;         // a stale frame waiting for a newer one
    this.heldTimer = null;
    this.skipped = 0;
    this.recent = [];         // the ages of the last 30 frames shown
    this.next = null;         // the newest frame read, for the next paint
    this.painting = false;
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
    this.next = null;
    this.release(false);
    this.img.removeAttribute('src');
    if (this.url) URL.revokeObjectURL(this.url);
    this.url = null;
    this.onAge(null);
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
          this.queue(part);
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

  // The newest frame read goes to the screen at its next paint: frames read in a burst
  // (the buffers' backlog after a pause) are skipped but the last.
  queue(part) {
    if (this.next) this.skip();
    this.next = part;
    if (this.painting) return;
    this.painting = true;
    requestAnimationFrame(() => {
      this.painting = false;
      const next = this.next;
      this.next = null;
      if (next && this.on) this.show(next);
    });
  }

  show(part) {
    const age = this.age(part);
    if (age !== null && age > this.staleMs() && performance.now() - this.shownAt > STALE_WAIT_MS) {
      if (this.held) this.skip();
      this.held = part;
      if (!this.heldTimer) this.heldTimer = setTimeout(() => this.release(true), STALE_WAIT_MS);
      return;
    }
    if (this.held) this.skip();
    this.release(false);
    this.display(part);
  }

  staleMs() {
    if (!this.recent.length) return STALE_MS;
    const sorted = [...this.recent].sort((a, b) => a - b);
    return Math.max(STALE_MIN_MS, 2 * sorted[sorted.length >> 1]);
  }

  age(part) {
    return this.synced && Number.isFinite(part.time)
      ? Math.max(0, this.serverNow() - part.time) : null;
  }

  skip() {
    this.img.dataset.framesSkipped = String(++this.skipped);
  }

  // The held frame: shown (no current one came in time), or let go.
  release(show) {
    clearTimeout(this.heldTimer);
    this.heldTimer = null;
    const held = this.held;
    this.held = null;
    if (show && held && this.on) this.display(held);
  }

  display(part) {
    const url = URL.createObjectURL(new Blob([part.jpeg], { type: 'image/jpeg' }));
    const old = this.url;
    this.url = url;
    this.img.src = url;
    if (old) URL.revokeObjectURL(old);
    this.shownAt = performance.now();
    const age = this.age(part);
    this.img.dataset.frameSeq = String(part.seq);
    if (age !== null) {
      this.img.dataset.frameAge = String(Math.round(age));
      this.recent = [...this.recent.slice(-29), age];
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
// blank line, Content-Length bytes, CRLF): {jpeg, time, seq, end}, or null until all of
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
           seq: Number(header('X-Frame-Seq') ?? NaN), end: start + length + 2 };
}
