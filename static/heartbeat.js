// The heartbeat's clock, run as a dedicated Worker: browsers slow a background tab's timers
// (Chrome, after five minutes hidden, to as little as once a minute) but not a dedicated
// worker's, and a worker who waits in the lobby with another tab in front must not look
// away to the server.
// Messages in: {"every_ms": 2000} starts (or restarts) the beat, {"every_ms": 0} stops it.
// Messages out: "beat", once a period; the page sends the ping itself.
'use strict';
let timer = null;
self.onmessage = (ev) => {
  clearInterval(timer);
  timer = null;
  const every = Number(ev.data && ev.data.every_ms) || 0;
  if (every > 0) timer = setInterval(() => self.postMessage('beat'), every);
};
