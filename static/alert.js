// The call's alert, for a worker who waits with another tab in front: a chime made with
// WebAudio (no file to load), the tab title flashing, and a notification where the worker
// allowed one. Browsers play a page's sound only after a click or key on it, so the page
// unlocks the audio on the worker's first gesture (the lobby's "Test the alert sound" is one);
// nothing here waits on a permission.
// (Inside MTurk's iframe the title is the frame's, not the tab's, and Chrome refuses
// notification requests from cross-origin frames: the sound is the alert that always works.)

const title = document.title;
const FLASH = "🔔 Flight ready: press I'm ready";
let audio = null;   // the AudioContext, made on the first gesture
let chime = null;   // the gain node the current alert's beeps play through
let flash = null;   // the title's setInterval
let notice = null;  // the notification on screen

// Returns the AudioContext, resumed when the browser allows it (always from a gesture's
// handler), or null without WebAudio.
export function unlockAudio() {
  const Context = window.AudioContext || window.webkitAudioContext;
  if (!Context) return null;
  if (!audio) {
    try { audio = new Context(); } catch (e) { return null; }
  }
  if (audio.state === 'suspended') audio.resume().catch(() => {});
  return audio;
}

// Schedules a rising three-note chime every 2 s for `seconds` on the audio clock, which runs
// on time in a background tab where timers do not; returns the node to disconnect to stop it.
function chimes(ctx, seconds) {
  const out = ctx.createGain();
  out.gain.value = 0.3;
  out.connect(ctx.destination);
  const start = ctx.currentTime + 0.05;
  for (let k = 0; k * 2 < seconds; k++) {
    [660, 880, 1320].forEach((hz, i) => {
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

// The lobby's test button: one chime. Returns false without WebAudio.
export function testSound() {
  const ctx = unlockAudio();
  if (!ctx) return false;
  chimes(ctx, 1);
  return true;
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

// Starts the alert: chimes for `seconds`, the flashing title, a notification saying `body`.
// body.dataset.sound records whether the chime could play ('running') or waits for a
// gesture ('suspended').
export function startAlert(seconds, body) {
  stopAlert();
  const ctx = unlockAudio();
  if (ctx) chime = chimes(ctx, Math.min(Math.max(seconds, 2), 30));
  document.body.dataset.sound = ctx ? ctx.state : 'unavailable';
  let lit = true;
  document.title = FLASH;
  flash = setInterval(() => { lit = !lit; document.title = lit ? FLASH : title; }, 700);
  if (notificationState() === 'granted') {
    try {
      const shown = new Notification('CrowdDrone: the flight is ready', {
        body, tag: 'crowddrone-call', requireInteraction: true });
      shown.onclick = () => { window.focus(); shown.close(); };
      notice = shown;
    } catch (e) {
      notice = null;  // Chrome on Android shows notifications only from a service worker
    }
  }
  if (navigator.vibrate) navigator.vibrate([300, 150, 300]);
}

export function stopAlert() {
  if (chime) chime.disconnect();  // the beeps still scheduled play into nothing
  chime = null;
  clearInterval(flash);
  flash = null;
  document.title = title;
  if (notice) notice.close();
  notice = null;
}
