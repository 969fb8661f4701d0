// The admin token and the HTTP API: every request carries the token as a bearer header; a 401
// sends the page back to the login page, a 429 is shown in the banner (the caller may retry).
import { $ } from './dom.js';

const TOKEN_KEY = 'crowddrone.admin.token';
export const RETRY_429_MS = 30000;

export const token = (() => {
  const fromUrl = new URLSearchParams(location.search).get('token');
  let t = fromUrl;
  try {
    if (fromUrl) sessionStorage.setItem(TOKEN_KEY, fromUrl);
    else t = sessionStorage.getItem(TOKEN_KEY);
  } catch (e) { /* storage blocked: the token lives in memory for this page only */ }
  history.replaceState(null, '', '/admin');
  return t;
})();
let leaving = false;

// The token is refused (or missing): forget it and show the login page.
export function logout() {
  if (leaving) return;
  leaving = true;
  try { sessionStorage.removeItem(TOKEN_KEY); } catch (e) { /* nothing kept */ }
  location.replace('/admin');
}

// Whether the page is leaving for the login page (the token was refused or is missing).
export function isLeaving() { return leaving; }

let bannerIsLimit = false;  // the banner says the rate limit refused us (cleared by the next success)
export function banner(text) {
  bannerIsLimit = false;
  const el = $('banner');
  el.textContent = text || '';
  el.hidden = !text;
}

export const tooMany = () => `Too many failed attempts from this address: the server refuses for now ` +
  `(retrying in ${RETRY_429_MS / 1000} s).`;

// fetch with the bearer header. Resolves with the Response, or null after a 401 (the page is
// leaving) or a 429 (the banner says so; the caller may retry).
export async function request(path, options = {}) {
  const headers = Object.assign({ Authorization: 'Bearer ' + token }, options.headers || {});
  const res = await fetch(path, Object.assign({}, options, { headers }));
  if (res.status === 401) { logout(); return null; }
  if (res.status === 429) {
    banner(tooMany());
    bannerIsLimit = true;
    return null;
  }
  if (bannerIsLimit) banner('');
  return res;
}

// A control: POST /api/admin/<action> with a JSON body. Resolves with the answer's JSON
// ({ok:…}) or a made-up {ok:false,error} when there is none.
export async function control(action, body) {
  let res;
  try {
    res = await request('/api/admin/' + action, {
      method: 'POST', headers: { 'Content-Type': 'application/json' },
      body: JSON.stringify(body || {}),
    });
  } catch (e) {
    return { ok: false, error: 'the server did not answer (' + e.message + ')' };
  }
  if (!res) return { ok: false, error: leaving ? 'the token was refused' : tooMany() };
  try {
    const answer = await res.json();
    if (answer && typeof answer === 'object') return answer;
  } catch (e) { /* not JSON */ }
  return { ok: res.ok, error: res.ok ? '' : `HTTP ${res.status}` };
}
