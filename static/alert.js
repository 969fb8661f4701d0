// The call's alert, for a worker who waits with another tab in front: a chime made with
// WebAudio (no file to load), the tab title flashing, and a notification where the worker
// allowed one. Browsers play a page's sound only after a click or key on it, so the lobby's
// first step is a click on "Turn on the call alert" (turnOn), which starts the audio and
// plays the chime once; the page then reports alertOn() in its heartbeat, and asks again
// whenever the audio is not running (after a reload, say).
//
// What a page inside MTurk's cross-origin iframe can use (framed()): the chime only. The
// title that flashes is the frame's, not the tab's (the tab keeps MTurk's), Chrome denies
// notifications to a cross-origin frame without asking (they follow MTurk's own permission),
// and vibration is blocked. In a window of its own (popout.js) all three work.

const title = document.title;
const FLASH = { call: "🔔 Flight ready: press I'm ready", warning: '⏳ The flight starts soon' };
let audio = null;   // the AudioContext, made on the first gesture
let chime = null;   // the gain node the current alert's beeps play through
let flash = null;   // the title's setInterval
let notice = null;  // the notification on screen
let onChange = () => {};

export function framed() {
  try { return window.top !== window; } catch (e) { return true; }
}

// Returns the AudioContext, resumed when the browser allows it (always from a gesture's
// handler), or null without WebAudio.
export function unlockAudio() {
  const Context = window.AudioContext || window.webkitAudioContext;
  if (!Context) return null;
  if (!audio) {
    try { audio = new Context(); } catch (e) { return null; }
    audio.onstatechange = () => onChange(alertState());
  }
  if (audio.state === 'suspended') audio.resume().catch(() => {});
  return audio;
}

// 'on' when the chime can play now, 'off' when a click is needed, 'unavailable' without
// WebAudio.
export function alertState() {
  const Context = window.AudioContext || window.webkitAudioContext;
  if (!Context) return 'unavailable';
  return audio && audio.state === 'running' ? 'on' : 'off';
}

export function alertOn() { return alertState() === 'on'; }

// Calls `handler(state)` whenever the alert's state changes.
export function watchAlert(handler) { onChange = handler; }

// Schedules a rising three-note chime every 2 s for `seconds` on the audio clock, which runs
// on time in a background tab where timers do not; returns the node to disconnect to stop it.
function chimes(ctx, seconds, notes = [660, 880, 1320]) {
  const out = ctx.createGain();
  out.gain.value = 0.3;
  out.connect(ctx.destination);
  const start = ctx.currentTime + 0.05;
  for (let k = 0; k * 2 < seconds; k++) {
    notes.forEach((hz, i) => {
      const t = start + k * 2 + i * 0.16;
      const osc = ctx.createOscillator();
      const env = ctx.createGain();
      osc.frequency.value = hz;
      env.gain.setValueAtTime(0.0001, t);
      env.gain.exponentialRampToValueAtTime(1, t + 0.01);
      env.gain.exponentialRampToValueAtTime(0.0001, t + 0.15);
      osc.connect(env).connect(out);
      osc.start(t);
      osc.stop(t + 0.16);
    });
  }
  return out;
}

// The lobby's step, from a click or tap: starts the audio and plays one chime. Resolves to
// the state it reached.
export async function turnOn() {
  const ctx = unlockAudio();
  if (!ctx) return 'unavailable';
  try { await ctx.resume(); } catch (e) { /* stays suspended */ }
  if (ctx.state === 'running') chimes(ctx, 1);
  onChange(alertState());
  return alertState();
}

export function notificationState() {
  return 'Notification' in window ? Notification.permission : 'unsupported';
}

// Asks for notifications; call it from a click. Resolves to the permission, never rejects.
export function askNotifications() {
  if (!('Notification' in window)) return Promise.resolve('unsupported');
  try {
    return Promise.resolve(Notification.requestPermission()).catch(() => Notification.permission);
  } catch (e) {
    return Promise.resolve(Notification.permission);
  }
}

// Starts an alert of `kind` ('call': chimes for the whole `seconds` to answer; 'warning': a
// few, lower), the flashing title and a notification saying `body`. body.dataset.sound
// records whether the chime could play ('running') or waits for a gesture ('suspended');
// body.dataset.alerting the kind sounding.
export function startAlert(kind, seconds, body) {
  stopAlert();
  const ctx = unlockAudio();
  const length = kind === 'call' ? Math.max(seconds, 2) : Math.min(Math.max(seconds, 2), 6);
  if (ctx) chime = chimes(ctx, length, kind === 'call' ? undefined : [440, 660]);
  document.body.dataset.sound = ctx ? ctx.state : 'unavailable';
  document.body.dataset.alerting = kind;
  let lit = true;
  document.title = FLASH[kind];
  flash = setInterval(() => { lit = !lit; document.title = lit ? FLASH[kind] : title; }, 700);
  if (notificationState() === 'granted') {
    try {
      const shown = new Notification(kind === 'call' ? 'CrowdDrone: the flight is ready'
                                                      : 'CrowdDrone: the flight starts soon', {
        body, tag: 'crowddrone-call', requireInteraction: kind === 'call' });
      shown.onclick = () => { window.focus(); shown.close(); };
      notice = shown;
    } catch (e) {
      notice = null;  // Chrome on Android shows notifications only from a service worker
    }
  }
  if (navigator.vibrate && !framed()) navigator.vibrate([300, 150, 300]);
}

export function stopAlert() {
  if (chime) chime.disconnect();  // the beeps still scheduled play into nothing
  chime = null;
  clearInterval(flash);
  flash = null;
  document.title = title;
  delete document.body.dataset.alerting;
  if (notice) notice.close();
  notice = null;
}

// Plays the chime once (the lobby's "Play the chime"). False without WebAudio.
export function testSound() {
  const ctx = unlockAudio();
  if (!ctx) return false;
  chimes(ctx, 1);
  return true;
}
