// The way out of MTurk's frame: "Open the lobby in its own window" opens this page on the
// study's own origin in a top-level window (a tab, in Chrome), where the title flashes and a
// notification can be asked for. The frame asks the server for a hand-off code (single use,
// 60 s, for its assignment only) and puts it in the new window's URL fragment, which no
// server sees; the window presents it once, over the socket, and gets a token of its own
// (its storage is not the frame's). The server closes the frame's socket (popped_out) and
// the frame shows where the worker is.
//
// Back to the frame: when the window's part is done it tells its opener (postMessage), and
// the frame, watching the window, takes the assignment back with its own token (when the
// window says so, or is closed early): a done assignment shows its code and the Submit
// form, which posts from the frame as MTurk requires; one still waiting goes on here.

const WINDOW_NAME = 'crowddrone-lobby';
const MESSAGE = 'crowddrone-own-window';
let popup = null;   // the window this frame opened
let watch = null;   // its setInterval
let pendingOpen = null;

// The code this window was opened with, taken out of the URL at once (so that a copied
// address does not carry it), or null.
export function takeHandoffCode() {
  const m = /(?:^#|&)handoff=([0-9a-f]{16,64})/.exec(location.hash);
  if (!m) return null;
  history.replaceState(null, '', location.pathname + location.search);
  try { sessionStorage.setItem('crowddrone.own-window', '1'); } catch (e) { /* memory only */ }
  return m[1];
}

// Whether this page is the window of its own (opened with a code, here or before a reload).
export function isOwnWindow() {
  try { return sessionStorage.getItem('crowddrone.own-window') === '1'; } catch (e) { return false; }
}

// From the click: opens the window at once (a click's user activation allows it), blank
// until `requestCode()`'s answer comes to navigateTo(). Returns false when blocked.
export function openFromClick(requestCode) {
  popup = window.open('', WINDOW_NAME);
  if (!popup) return false;
  pendingOpen = popup;
  requestCode();
  return true;
}

// The server's code for the window opened by openFromClick.
export function navigateTo(code) {
  if (!pendingOpen) return;
  const url = location.origin + location.pathname + location.search + '#handoff=' + code;
  try { pendingOpen.location.replace(url); } catch (e) { pendingOpen.location = url; }
  pendingOpen = null;
}

// The frame, after popped_out: calls `back()` once, when the window says its part is done
// or is closed.
export function watchWindow(back) {
  clearInterval(watch);
  let called = false;
  const once = () => {
    if (called) return;
    called = true;
    clearInterval(watch);
    window.removeEventListener('message', onMessage);
    back();
  };
  const onMessage = (ev) => {
    if (ev.origin === location.origin && ev.data && ev.data.type === MESSAGE) once();
  };
  window.addEventListener('message', onMessage);
  watch = setInterval(() => { if (!popup || popup.closed) once(); }, 1000);
}

export function stopWatching() { clearInterval(watch); }

// The window, when its part is done: tells the frame that opened it.
export function tellOpener(phase) {
  try {
    if (window.opener) window.opener.postMessage({ type: MESSAGE, phase }, location.origin);
  } catch (e) { /* the frame is gone: the worker submits from MTurk's page anyway */ }
}
