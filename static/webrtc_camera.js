// The drone's camera through WebRTC (video.transport "webrtc"): Janus's streaming plugin
// plays the server's VP8 stream into a <video>, with janus.js and adapter.js from Debian
// (served by our server under /js/, no CDN). It has the MJPEG camera's interface (start,
// stop, pong, summary) so that the page uses either; when WebRTC fails (no Janus, ICE that
// never connects, no frame within FIRST_FRAME_MS) it calls onFail once and the page goes
// back to MJPEG.
//
// Each frame's age: the server sends, per frame, {seq, rtp, drawn_unix_ms} on the
// mountpoint's data channel. Janus rewrites the RTP timestamps of each viewer by a constant
// (mod 2^32), so a frame shown (requestVideoFrameCallback's rtpTimestamp) is matched to its
// message by that offset: the candidates are the offsets that match the first frame shown
// to a recent message, and a candidate stays while every later frame matches a message with
// it (the draw times are not evenly spaced, so one remains after a few frames).

import { FrameAges } from './frame_ages.js';

const FIRST_FRAME_MS = 8000;   // no picture by then: MJPEG
const KEEP_MS = 5000;          // frame messages kept this long
const SHOW_AFTER_MATCHES = 3;  // an offset is trusted once this many frames agreed on it

// The camera's transport, from /api/video: {janus_url, mountpoint} when it is WebRTC, else
// null. janus.url may be empty (Janus's own port on this page's host) or a path on this
// page's host and port (nginx proxying Janus's WebSocket, deploy/).
export async function webrtcSettings() {
  const r = await fetch('/api/video', { cache: 'no-store' });
  const v = r.ok ? await r.json() : null;
  if (!v || v.transport !== 'webrtc') return null;
  const ws = location.protocol === 'https:' ? 'wss' : 'ws';
  const url = !v.janus_url ? `${ws}://${location.hostname}:${v.janus_port}/`
    : v.janus_url.startsWith('/') ? `${ws}://${location.host}${v.janus_url}` : v.janus_url;
  return { janus_url: url, mountpoint: v.mountpoint };
}

let scripts = null;
function loadScripts() {
  const one = (src) => new Promise((resolve, reject) => {
    const s = document.createElement('script');
    s.src = src;
    s.onload = resolve;
    s.onerror = () => reject(new Error(`cannot load ${src}`));
    document.head.appendChild(s);
  });
  scripts ??= one('/js/adapter.js').then(() => one('/js/janus.js'));
  return scripts;
}

export class WebRtcCamera extends FrameAges {
  constructor(video, onAge, settings, onFail) {
    super();
    this.video = video;
    this.onAge = onAge;
    this.settings = settings;  // {janus_url, mountpoint}
    this.onFail = onFail;
    this.on = false;
    this.failed = false;
    this.janus = null;
    this.frames = new Map();    // RTP timestamp as sent -> {seq, drawn}
    this.candidates = null;     // RTP offsets still possible (null: none seen yet)
    this.matched = 0;
    this.offset = null;         // the offset, once trusted
    this.timer = null;
  }

  async start() {
    if (this.on || this.failed) return;
    this.on = true;
    this.timer = setTimeout(() => this.fail('no picture within ' + FIRST_FRAME_MS + ' ms'),
                            FIRST_FRAME_MS);
    try {
      await loadScripts();
    } catch (e) {
      this.fail(e.message);
      return;
    }
    const Janus = window.Janus;
    Janus.init({ debug: ['error'], dependencies: Janus.useDefaultDependencies(), callback: () => {
      if (!this.on) return;
      this.janus = new Janus({
        server: this.settings.janus_url, iceServers: [],
        success: () => this.attach(Janus),
        error: (e) => this.fail('janus: ' + e),
      });
    } });
  }

  attach(Janus) {
    let handle = null;
    this.janus.attach({
      plugin: 'janus.plugin.streaming',
      success: (h) => { handle = h; h.send({ message: { request: 'watch', id: this.settings.mountpoint } }); },
      error: (e) => this.fail('attach: ' + e),
      onmessage: (msg, jsep) => {
        if (msg && msg.error) { this.fail('streaming: ' + msg.error); return; }
        if (!jsep) return;
        handle.createAnswer({
          jsep, tracks: [{ type: 'data' }],
          success: (answer) => handle.send({ message: { request: 'start' }, jsep: answer }),
          error: (e) => this.fail('answer: ' + e),
        });
      },
      onremotetrack: (track, mid, on) => {
        if (!on || track.kind !== 'video' || this.video.srcObject) return;
        Janus.attachMediaStream(this.video, new MediaStream([track]));
        this.video.muted = true;
        this.video.play().catch(() => {});
        this.video.requestVideoFrameCallback((now, meta) => this.shown(now, meta));
      },
      ondata: (data) => this.message(data),
      iceState: (state) => { if (state === 'failed') this.fail('ICE failed'); },
    });
  }

  // A frame message: text, or (as Janus 1.1 relays a text data port) its bytes.
  message(data) {
    let m;
    try {
      m = JSON.parse(typeof data === 'string' ? data : new TextDecoder().decode(data));
    } catch (e) { return; }
    if (m.type !== 'frame' || !Number.isFinite(m.rtp)) return;
    this.video.dataset.frameMessages = String((Number(this.video.dataset.frameMessages) || 0) + 1);
    this.frames.set(m.rtp >>> 0, { seq: m.seq, drawn: m.drawn_unix_ms });
    const old = this.serverNow() - KEEP_MS;
    for (const [ts, f] of this.frames) { if (f.drawn < old) this.frames.delete(ts); else break; }
  }

  shown(now, meta) {
    if (!this.on) return;
    this.video.requestVideoFrameCallback((n, m) => this.shown(n, m));
    clearTimeout(this.timer);
    this.timer = null;
    this.video.dataset.framesShown = String((Number(this.video.dataset.framesShown) || 0) + 1);
    this.video.dataset.rtpTimestamps = String(Number.isFinite(meta.rtpTimestamp));
    if (!Number.isFinite(meta.rtpTimestamp)) return;
    const rtp = meta.rtpTimestamp >>> 0;
    if (this.offset === null) {
      const fits = [...this.frames.keys()].map((sent) => (rtp - sent) >>> 0);
      this.candidates = this.candidates === null ? new Set(fits)
        : new Set(fits.filter((c) => this.candidates.has(c)));
      if (this.candidates.size === 1 && ++this.matched >= SHOW_AFTER_MATCHES)
        this.offset = [...this.candidates][0];
      if (this.candidates.size === 0) { this.candidates = null; this.matched = 0; }
      this.video.dataset.offsetCandidates = String(this.candidates ? this.candidates.size : 0);
      if (this.offset === null) return;
    }
    const frame = this.frames.get((rtp - this.offset) >>> 0);
    if (!frame || !this.synced) return;
    // When the frame is on the screen, in the server's clock, less when it was drawn.
    const shownAt = this.serverNow() + (meta.expectedDisplayTime - now);
    const age = Math.max(0, shownAt - frame.drawn);
    this.video.dataset.frameSeq = String(frame.seq);
    this.video.dataset.frameAge = String(Math.round(age));
    this.ages.push(age);
    this.onAge(age);
  }

  fail(why) {
    if (this.failed) return;
    this.failed = true;
    console.warn('webrtc camera: ' + why + ': back to MJPEG');
    this.stop();
    this.onFail(why);
  }

  stop() {
    this.on = false;
    clearTimeout(this.timer);
    this.timer = null;
    if (this.janus) { try { this.janus.destroy({ cleanupHandles: true }); } catch (e) { /* gone */ } }
    this.janus = null;
    this.video.srcObject = null;
    this.frames.clear();
    this.candidates = null;
    this.matched = 0;
    this.offset = null;
    this.onAge(null);
  }
}
