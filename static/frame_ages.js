// What both cameras (camera.js, MJPEG; webrtc_camera.js, WebRTC) know of the frames they
// show: the server's clock, from the pings' pongs (the sample with the shortest round trip
// of the recent ones wins; a slowly growing allowance lets the offset follow drift), and the
// ages of the frames shown since the heartbeat last asked (p50, p95, frames per second).
export class FrameAges {
  constructor() {
    this.offsetMs = 0;        // server clock - this page's clock
    this.synced = false;      // a pong has set offsetMs (no ages before it)
    this.bestRtt = Infinity;
    this.ages = [];           // since the last summary
    this.since = performance.now();
  }

  // A pong's server time, with when its ping left and when it came back.
  pong(serverMs, sentAt, receivedAt) {
    const rtt = receivedAt - sentAt;
    this.bestRtt += 5;
    if (!Number.isFinite(serverMs) || rtt > this.bestRtt) return;
    this.bestRtt = rtt;
    this.offsetMs = serverMs - (sentAt + receivedAt) / 2;
    this.synced = true;
  }

  // Now on the server's clock (ms since the epoch).
  serverNow() {
    return Date.now() + this.offsetMs;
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
}
