// Headful Debian chromium under Xvfb, launched directly (not through Playwright) and driven
// over the Chrome DevTools Protocol on --remote-debugging-pipe (fds 3 and 4, JSON messages
// ended by a NUL byte), with flat sessions. Playwright's launch turns background throttling
// off, keeps every tab "visible" and emulates focus; this one does none of that, so a tab
// put behind another really is hidden (document.visibilityState 'hidden', timers
// throttled) and the default autoplay policy applies. Standard library only.
//
//   startXvfb({width, height, depth}) -> {display, pid, stop()}
//       Xvfb on the first free display (-displayfd), 1280x1024x24, -nolisten tcp.
//   launchChromium({display, userDataDir, executable, args, log, timeout}) -> Browser
//       /usr/bin/chromium with DISPLAY set, a fresh profile (removed on close), CHROMIUM_FLAGS
//       and no --headless, no throttling or backgrounding switch, no autoplay-policy switch.
//       log: a file for chromium's stderr; timeout: of every CDP call (15 s).
//   startHeadful(options) -> {xvfb, browser, stop()}: the two above.
//   Browser
//     .send(method, params, sessionId, {timeout}) -> result; rejects "CDP <method>: ..."
//     .on(event, (params, sessionId) => ...) -> off();  .waitForEvent(event, {sessionId,
//       predicate, timeout}) -> params;  .until(check, events, {timeout, what}) -> check's value
//     .targets: Map targetId -> targetInfo (from Target.setDiscoverTargets; its titles lag)
//     .initialTargetId: the about:blank window of the launch
//     .newContext() -> browserContextId (cookies and storage of their own, like a profile)
//     .newWindow(url, {browserContextId, left, top, width, height}) -> Page, loaded
//     .newTab(url, inWindowOf) -> Page, loaded: a foreground tab in the window of inWindowOf
//       (a targetId or Page), checked to be in that window; inWindowOf becomes hidden (a
//       Page: waited for)
//     .attach(targetId) -> Page (page session; its OOPIFs and workers auto-attached)
//     .activate(targetOrPage): its tab to the front of its window, the window raised (a
//       Page: waits until it is 'visible')
//     .closeTarget(targetOrPage);  .titleOf(targetOrPage) -> what the tab strip shows
//     .windowOf(targetOrPage) -> {windowId, bounds}
//     .waitForTarget(predicate, {timeout}) -> targetInfo (there already, or coming)
//     .waitForPopup({urlPrefix, openerId, timeout}) -> Page of a page target that comes
//       (window.open() from a frame: openerId is the top page's targetId, openerFrameId the
//       frame's); start waiting before the click
//     .grantNotifications(origin, {browserContextId})
//     .stderr() -> chromium's last lines;  .close(): Browser.close, then kill (its group)
//   Session (an OOPIF or worker) and Page (a Session of a top-level target)
//     .id (sessionId), .targetId, .type, .url, .parent, .browser, .send(method, params,
//     {timeout}), .on(event, params => ...) -> off(), .frames() -> OOPIF Sessions under it
//     page.goto(url): waits for the load event of that navigation (loaderId)
//     page.frame(originOrPredicate, {timeout}) -> the Session of the cross-origin frame whose
//       URL starts with the origin, once it runs and its document has loaded
//   evaluate(session, exprOrFunction, ...args) -> value: Runtime.evaluate, returnByValue,
//       awaitPromise, no userGesture (reading gives the page no user activation); a function
//       is called with the JSON of args.  evaluateTimed(session, ms, exprOrFunction, ...args)
//   waitForLoad(session);  waitForVisibility(session, 'hidden'|'visible', {timeout})
//   clickAt(page, x, y);  clickElement(page, frameSession|null, selector) -> {x, y};
//   pressKey(page, key)  (Arrow*, Enter, Escape, Tab, ' ', Page*, Home, End, one character);
//   tap(page, x, y).  Real input through the top-level page's session: like a worker's
//       click, it gives the frame under it a user activation (and focus). CDP input would
//       reach a hidden tab too, which no worker can do: these throw unless the page is
//       visible (pass {allowHidden: true} to skip the check). Coordinates: CSS px of the top
//       page's viewport; clickElement adds the <iframe>'s content box (DOM.getFrameOwner).
//   screenshot(page, path) (PNG);  setDeviceMetrics(page, {width: 390, height: 844,
//       mobile: true, deviceScaleFactor: 3, touch: true});  clearDeviceMetrics(page)
//
// Seen in chromium 156 here (bare Xvfb, no window manager, no sound card):
//   - a tab behind another in its window is 'hidden' (the page and its frames), 100 ms timers
//     run at 1 s, 1 s timers stay at 1 s, a dedicated worker's are not throttled; an audible
//     tab (an oscillator playing) is not throttled. Overlapping windows all stay 'visible'.
//   - document.hasFocus() across several windows is unreliable (no window manager): check
//     focus only inside one window (after a click into the frame it is the frame's).
//   - audio goes to a fake output: an AudioContext made without a gesture in the
//     cross-origin frame is 'suspended', resume() on a real click makes it 'running', and
//     currentTime advances, hidden or not.
//   - notifications: a cross-origin frame gets the permission of the top-level origin (the
//     "MTurk" page's), not its own: granted to the frame's origin alone it stays 'denied'.
//   - window.open(url, name) without features opens a TAB in the same window (foreground):
//     the HIT tab becomes hidden; opener.postMessage back to the frame works.
//   - device metrics apply to the top page only: an OOPIF keeps devicePixelRatio 1 (Chrome
//     refuses the override on its session); touch is set per frame here, for frames to come
//     before their document runs, so navigate after setDeviceMetrics for 'ontouchstart'.
//   - the targetInfo titles in .targets lag behind; titleOf asks Target.getTargets.
//   - chromium exits when its last window closes: keep one open (the initial one will do).
//
// Every process started here (its whole process group) is killed when node exits, even on an
// uncaught error, and on SIGINT/SIGTERM/SIGHUP; a watchdog kills it if node is SIGKILLed.
// Every temporary profile is removed.
import { spawn } from 'node:child_process';
import { createWriteStream, mkdtempSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';

const DEFAULT_TIMEOUT = 15000;

// ---- processes that must not outlive node -------------------------------------------------

const live = new Map();      // pid -> kill(): the process (group) started here, still running
const tempDirs = new Set();  // profiles to remove at exit

function cleanupNow() {
  for (const kill of live.values()) { try { kill(); } catch { /* already gone */ } }
  live.clear();
  for (const dir of tempDirs) { try { rmSync(dir, { recursive: true, force: true }); } catch { /* busy */ } }
  tempDirs.clear();
}
process.on('exit', cleanupNow);
for (const [signal, number] of [['SIGINT', 2], ['SIGTERM', 15], ['SIGHUP', 1]]) {
  process.once(signal, () => { cleanupNow(); process.exit(128 + number); });
}

// Kills the process group of a child spawned with detached: true (its pgid is its pid).
const killGroup = (pid, signal = 'SIGKILL') => { try { process.kill(-pid, signal); } catch { /* gone */ } };

// Keeps track of a child spawned with detached: true (Xvfb, chromium: its own process group)
// so that the group is killed when node exits; and, for a node killed by SIGKILL (no exit
// handler runs), a watchdog: a sh reading its stdin, our end of a pipe, which kills the group
// when that pipe closes, as it does however node ends (and then removes removeDir, if given).
function guard(proc, what, removeDir = null) {
  if (proc.pid === undefined) {  // not started (ENOENT...): 'error' comes next
    return new Promise((resolve, reject) => proc.once('error', (e) => reject(new Error(`${what}: ${e.message}`))));
  }
  const script = `read _ignored; kill -s KILL -- -${proc.pid} 2>/dev/null;` +
                 (removeDir ? ' sleep 1; rm -rf -- "$1"' : '');
  const dog = spawn('/bin/sh', ['-c', script, 'cdp-watchdog', ...(removeDir ? [removeDir] : [])],
                    { stdio: ['pipe', 'ignore', 'ignore'], detached: true });
  dog.on('error', () => {});
  dog.stdin.on('error', () => {});
  dog.unref();
  dog.stdin.unref();
  live.set(proc.pid, () => { killGroup(proc.pid); dog.kill('SIGKILL'); });
  proc.on('exit', () => {
    live.delete(proc.pid);
    killGroup(proc.pid);  // what it left in its group (chromium's renderers, zygote, GPU process)
    dog.kill('SIGKILL');
  });
  return null;
}

function exited(proc) {
  if (proc.exitCode !== null || proc.signalCode !== null) return Promise.resolve();
  return new Promise((resolve) => proc.once('exit', () => resolve()));
}
function within(promise, ms) {
  let timer;
  return Promise.race([promise.then(() => true),
                       new Promise((resolve) => { timer = setTimeout(() => resolve(false), ms); })])
    .finally(() => clearTimeout(timer));
}

// ---- Xvfb ---------------------------------------------------------------------------------

export async function startXvfb({ width = 1280, height = 1024, depth = 24, timeout = 10000 } = {}) {
  const proc = spawn('/usr/bin/Xvfb', ['-displayfd', '3', '-screen', '0', `${width}x${height}x${depth}`,
                                       '-nolisten', 'tcp', '-noreset'],
                     { stdio: ['ignore', 'ignore', 'pipe', 'pipe'], detached: true });
  await guard(proc, 'Xvfb');
  let err = '';
  proc.stderr.on('data', (d) => { err = (err + d).slice(-4000); });
  const display = await new Promise((resolve, reject) => {
    let out = '';
    const timer = setTimeout(() => fail(new Error('Xvfb gave no display in time: ' + err)), timeout);
    function fail(e) { clearTimeout(timer); killGroup(proc.pid); reject(e); }
    proc.stdio[3].on('data', (d) => {
      out += d;
      const m = out.match(/^(\d+)\n/);
      if (m) { clearTimeout(timer); resolve(':' + m[1]); }
    });
    proc.once('exit', (code, signal) => fail(new Error(`Xvfb exited (${code ?? signal}): ${err}`)));
  });
  proc.stdio[3].destroy();
  return {
    display, pid: proc.pid,
    async stop() {
      killGroup(proc.pid, 'SIGTERM');
      if (!(await within(exited(proc), 3000))) killGroup(proc.pid, 'SIGKILL');
      await exited(proc);
    },
  };
}

// Xvfb and chromium on it: {xvfb, browser, stop()} (stop closes both; safe to call twice).
export async function startHeadful(options = {}) {
  const xvfb = await startXvfb();
  let browser;
  try {
    browser = await launchChromium({ ...options, display: xvfb.display });
  } catch (e) {
    await xvfb.stop();
    throw e;
  }
  return { xvfb, browser, async stop() { await browser.close(); await xvfb.stop(); } };
}

// ---- chromium -----------------------------------------------------------------------------

export const CHROMIUM_FLAGS = [
  '--no-sandbox', '--remote-debugging-pipe', '--no-first-run', '--no-default-browser-check',
  '--disable-background-networking', '--disable-component-update', '--disable-sync',
  '--disable-quic', '--password-store=basic', '--window-size=1200,900',
];

export async function launchChromium({ display, userDataDir, executable = '/usr/bin/chromium',
                                       args = [], log = null, timeout = DEFAULT_TIMEOUT } = {}) {
  if (!display) throw new Error('launchChromium: no display (startXvfb() first)');
  const ownDir = !userDataDir;
  if (ownDir) { userDataDir = mkdtempSync(join(tmpdir(), 'crowddrone-cdp-')); tempDirs.add(userDataDir); }
  const proc = spawn(executable, [...CHROMIUM_FLAGS, `--user-data-dir=${userDataDir}`, ...args, 'about:blank'],
                     { stdio: ['ignore', 'ignore', 'pipe', 'pipe', 'pipe'], detached: true,
                       env: { ...process.env, DISPLAY: display } });
  await guard(proc, executable, ownDir ? userDataDir : null);
  const browser = new Browser(proc, { timeout, userDataDir, ownDir, log });
  try {
    await browser.start();
  } catch (e) {
    await browser.close();
    throw new Error(`${e.message}\nchromium's stderr:\n${browser.stderr()}`);
  }
  return browser;
}

class Browser {
  constructor(proc, { timeout, userDataDir, ownDir, log }) {
    this.proc = proc;
    this.timeout = timeout;
    this.userDataDir = userDataDir;
    this.ownDir = ownDir;
    this.targets = new Map();
    this.sessions = new Map();   // sessionId -> Session / Page
    this.nextId = 1;
    this.pending = new Map();    // id -> {method, resolve, reject, timer}
    this.listeners = new Map();  // event -> Set(handler)
    this.closed = false;
    this.exitError = null;

    this.errTail = [];
    const logStream = log ? createWriteStream(log) : null;
    let partial = '';
    proc.stderr.on('data', (d) => {
      if (logStream) logStream.write(d);
      const lines = (partial + d).split('\n');
      partial = lines.pop();
      this.errTail.push(...lines);
      if (this.errTail.length > 200) this.errTail.splice(0, this.errTail.length - 200);
    });

    this.writer = proc.stdio[3];
    this.writer.on('error', () => { /* the exit below rejects what is pending */ });
    let chunks = [];
    proc.stdio[4].on('data', (data) => {
      let start = 0;
      for (let end = data.indexOf(0); end !== -1; end = data.indexOf(0, start)) {
        chunks.push(data.subarray(start, end));
        const text = Buffer.concat(chunks).toString('utf8');
        chunks = [];
        start = end + 1;
        this.dispatch(text);
      }
      if (start < data.length) chunks.push(data.subarray(start));
    });
    proc.on('exit', (code, signal) => {
      logStream?.end();
      this.exitError = new Error(`chromium exited (${code ?? signal})`);
      for (const p of this.pending.values()) {
        clearTimeout(p.timer);
        p.reject(new Error(`CDP ${p.method}: ${this.exitError.message}`));
      }
      this.pending.clear();
      this.emit('exit', { code, signal });
    });
  }

  async start() {
    await this.send('Target.setDiscoverTargets', { discover: true });
    // Browser.getVersion answers only once the browser is up; the first window is there too.
    this.version = await this.send('Browser.getVersion');
    const { targetInfos } = await this.send('Target.getTargets');
    for (const info of targetInfos) this.targets.set(info.targetId, info);
    // The window chromium opened at launch (about:blank, default context): attach() to use it.
    this.initialTargetId = targetInfos.find((t) => t.type === 'page')?.targetId ?? null;
  }

  stderr() { return this.errTail.join('\n'); }

  dispatch(text) {
    let msg;
    try { msg = JSON.parse(text); } catch { return; }
    if (msg.id !== undefined) {
      const p = this.pending.get(msg.id);
      if (!p) return;
      this.pending.delete(msg.id);
      clearTimeout(p.timer);
      if (msg.error) p.reject(new Error(`CDP ${p.method}: ${msg.error.message}${msg.error.data ? ' (' + msg.error.data + ')' : ''}`));
      else p.resolve(msg.result);
      return;
    }
    const { method, params = {}, sessionId } = msg;
    switch (method) {
      case 'Target.targetCreated':
      case 'Target.targetInfoChanged':
        this.targets.set(params.targetInfo.targetId, params.targetInfo);
        break;
      case 'Target.targetDestroyed':
        this.targets.delete(params.targetId);
        break;
      case 'Target.attachedToTarget':
        if (sessionId && this.sessions.has(sessionId)) this.adoptChild(this.sessions.get(sessionId), params);
        break;
      case 'Target.detachedFromTarget': {
        const gone = this.sessions.get(params.sessionId);
        if (gone) { gone.detached = true; this.sessions.delete(params.sessionId); gone.parent?.children.delete(gone); }
        break;
      }
    }
    this.emit(method, params, sessionId);
  }

  emit(event, params, sessionId) {
    for (const handler of [...(this.listeners.get(event) || [])]) {
      try { handler(params, sessionId); } catch (e) { console.error(`cdp: a handler of ${event} threw:`, e); }
    }
  }

  on(event, handler) {
    if (!this.listeners.has(event)) this.listeners.set(event, new Set());
    this.listeners.get(event).add(handler);
    return () => this.listeners.get(event)?.delete(handler);
  }

  send(method, params = {}, sessionId = undefined, { timeout = this.timeout } = {}) {
    if (this.exitError) return Promise.reject(new Error(`CDP ${method}: ${this.exitError.message}`));
    const id = this.nextId++;
    const msg = { id, method, params };
    if (sessionId) msg.sessionId = sessionId;
    return new Promise((resolve, reject) => {
      const timer = setTimeout(() => {
        this.pending.delete(id);
        reject(new Error(`CDP ${method}: no answer in ${timeout} ms`));
      }, timeout);
      this.pending.set(id, { method, resolve, reject, timer });
      this.writer.write(JSON.stringify(msg) + '\0');
    });
  }

  // Resolves with the first event's params that passes predicate (sessionId given: only its).
  waitForEvent(event, { sessionId, predicate = () => true, timeout = this.timeout } = {}) {
    return this.until((p, sid) => (sessionId === undefined || sid === sessionId) && predicate(p) ? p : undefined,
                      [event], { timeout, what: event, checkNow: false });
  }

  // Resolves with check()'s first non-undefined result: tried now (unless checkNow is false)
  // and after every one of `events` (check gets the event's params and sessionId).
  until(check, events, { timeout = this.timeout, what = 'a condition', checkNow = true } = {}) {
    return new Promise((resolve, reject) => {
      const offs = [];
      const done = (fn, value) => { clearTimeout(timer); offs.forEach((off) => off()); fn(value); };
      const attempt = (...a) => {
        let value;
        try { value = check(...a); } catch (e) { done(reject, e); return; }
        if (value !== undefined && value !== false) done(resolve, value);
      };
      const timer = setTimeout(() => done(reject, new Error(`cdp: waited ${timeout} ms for ${what}`)), timeout);
      for (const e of events) offs.push(this.on(e, attempt));
      offs.push(this.on('exit', () => done(reject, new Error(`cdp: chromium exited while waiting for ${what}`))));
      if (checkNow) attempt();
    });
  }

  waitForTarget(predicate, { timeout = this.timeout, what = 'a target' } = {}) {
    return this.until(() => [...this.targets.values()].find(predicate),
                      ['Target.targetCreated', 'Target.targetInfoChanged'], { timeout, what });
  }

  async newContext() {
    const { browserContextId } = await this.send('Target.createBrowserContext', {});
    return browserContextId;
  }

  async newWindow(url, { browserContextId, left, top, width, height } = {}) {
    const params = { url: 'about:blank', newWindow: true };
    if (browserContextId) params.browserContextId = browserContextId;
    Object.assign(params, Object.fromEntries(Object.entries({ left, top, width, height })
                                            .filter(([, v]) => v !== undefined)));
    const { targetId } = await this.send('Target.createTarget', params);
    const page = await this.attach(targetId);
    if (url) await page.goto(url);
    return page;
  }

  // A new foreground tab in the window that shows inWindowOf (activated first, so that it is
  // that profile's last active window, which is where Target.createTarget puts a tab).
  async newTab(url, inWindowOf) {
    const ofId = targetIdOf(inWindowOf);
    const { windowId } = await this.windowOf(ofId);
    await this.activate(ofId);
    const params = { url: 'about:blank', newWindow: false };
    const context = this.targets.get(ofId)?.browserContextId;
    if (context) params.browserContextId = context;
    const { targetId } = await this.send('Target.createTarget', params);
    const got = await this.windowOf(targetId);
    if (got.windowId !== windowId) {
      await this.closeTarget(targetId).catch(() => {});
      throw new Error(`newTab: the tab opened in window ${got.windowId}, not in ${windowId} (of ${ofId})`);
    }
    const page = await this.attach(targetId);
    if (inWindowOf instanceof Session) await waitForVisibility(inWindowOf, 'hidden');
    if (url) await page.goto(url);
    return page;
  }

  async attach(targetId) {
    const { sessionId } = await this.send('Target.attachToTarget', { targetId, flatten: true });
    const info = this.targets.get(targetId) || { type: 'page' };
    const page = new Page(this, sessionId, targetId, info.type, null);
    this.sessions.set(sessionId, page);
    await page.setUp();
    await page.send('Page.enable');
    await page.send('Page.setLifecycleEventsEnabled', { enabled: true });
    return page;
  }

  // Auto-attached child of `parent` (an OOPIF, a dedicated worker...): recorded, made to
  // auto-attach its own children, and let run.
  adoptChild(parent, { sessionId, targetInfo, waitingForDebugger }) {
    const child = new Session(this, sessionId, targetInfo.targetId, targetInfo.type, parent);
    this.sessions.set(sessionId, child);
    parent.children.add(child);
    child.ready = (async () => {
      try {
        if (targetInfo.type === 'iframe') {
          await child.setUp();
          // Touch emulation is per frame; set before the frame's document runs.
          if (child.root().touch) await child.send('Emulation.setTouchEmulationEnabled', { enabled: true, maxTouchPoints: 5 });
        }
      } finally {
        if (waitingForDebugger) await child.send('Runtime.runIfWaitingForDebugger').catch(() => {});
      }
    })().catch(() => { /* detached meanwhile */ });
    this.emit('cdp.childAttached', { session: child }, parent.id);
  }

  // Given a Page, resolves once it is 'visible'.
  async activate(target) {
    await this.send('Target.activateTarget', { targetId: targetIdOf(target) });
    if (target instanceof Session) await waitForVisibility(target, 'visible');
  }

  async closeTarget(target) {
    const targetId = targetIdOf(target);
    if (!this.targets.has(targetId)) return;
    const gone = this.until(() => !this.targets.has(targetId) || undefined, ['Target.targetDestroyed'],
                            { what: `target ${targetId} to close` });
    await this.send('Target.closeTarget', { targetId });
    await gone;
  }

  async titleOf(target) {
    const targetId = targetIdOf(target);
    const { targetInfos } = await this.send('Target.getTargets');
    const info = targetInfos.find((t) => t.targetId === targetId);
    if (!info) throw new Error(`titleOf: no target ${targetId}`);
    return info.title;
  }

  async windowOf(target) {
    return this.send('Browser.getWindowForTarget', { targetId: targetIdOf(target) });
  }

  // A page target that window.open() made (its URL starting with urlPrefix; opened by
  // openerId, if given), attached.
  // Start waiting before the click that opens it: targets already there do not count.
  async waitForPopup({ urlPrefix = '', openerId, timeout = this.timeout } = {}) {
    const known = new Set(this.targets.keys());
    const info = await this.waitForTarget(
      (t) => t.type === 'page' && !known.has(t.targetId) && t.url.startsWith(urlPrefix) &&
             (openerId === undefined || t.openerId === openerId),
      { timeout, what: `a popup at ${urlPrefix}` });
    return this.attach(info.targetId);
  }

  async grantNotifications(origin, { browserContextId } = {}) {
    const params = { permission: { name: 'notifications' }, setting: 'granted', origin };
    if (browserContextId) params.browserContextId = browserContextId;
    await this.send('Browser.setPermission', params);
  }

  async close() {
    if (this.closed) return;
    this.closed = true;
    if (!this.exitError) {
      this.send('Browser.close', {}, undefined, { timeout: 5000 }).catch(() => {});
      if (!(await within(exited(this.proc), 5000))) killGroup(this.proc.pid);
    }
    await exited(this.proc);
    killGroup(this.proc.pid);
    if (this.ownDir) { rmSync(this.userDataDir, { recursive: true, force: true }); tempDirs.delete(this.userDataDir); }
  }
}

const targetIdOf = (t) => (typeof t === 'string' ? t : t.targetId);

// ---- sessions -----------------------------------------------------------------------------

class Session {
  constructor(browser, id, targetId, type, parent) {
    Object.assign(this, { browser, id, targetId, type, parent, children: new Set(), detached: false });
    this.ready = Promise.resolve();
  }
  send(method, params = {}, options = {}) { return this.browser.send(method, params, this.id, options); }
  on(event, handler) { return this.browser.on(event, (p, sid) => { if (sid === this.id) handler(p); }); }
  get url() { return this.browser.targets.get(this.targetId)?.url ?? ''; }
  root() { let s = this; while (s.parent) s = s.parent; return s; }
  async setUp() {
    await this.send('Target.setAutoAttach', { autoAttach: true, waitForDebuggerOnStart: true, flatten: true });
  }
  frames() {
    const all = [];
    const walk = (s) => { for (const c of s.children) if (c.type === 'iframe') { all.push(c); walk(c); } };
    walk(this);
    return all;
  }
}

class Page extends Session {
  // Navigates the top frame and waits for the load event of that very navigation.
  async goto(url, { timeout = this.browser.timeout } = {}) {
    const seen = [];
    let wanted = null, resolveLoad;
    const loaded = new Promise((resolve) => { resolveLoad = resolve; });
    const off = this.on('Page.lifecycleEvent', (p) => {
      if (p.frameId !== this.targetId || p.name !== 'load') return;
      if (wanted === null) seen.push(p.loaderId); else if (p.loaderId === wanted) resolveLoad();
    });
    try {
      const r = await this.send('Page.navigate', { url }, { timeout });
      if (r.errorText) throw new Error(`goto ${url}: ${r.errorText}`);
      wanted = r.loaderId;
      if (wanted === undefined || seen.includes(wanted)) return;
      if (!(await within(loaded, timeout))) throw new Error(`goto ${url}: no load event in ${timeout} ms`);
    } finally {
      off();
    }
  }

  // The Session of the cross-origin frame (anywhere under this page) whose URL starts with
  // `match` (or passes match(session)), once it runs and its document has loaded.
  async frame(match, { timeout = this.browser.timeout } = {}) {
    const test = typeof match === 'function' ? match : (s) => s.url.startsWith(match);
    const frame = await this.browser.until(
      () => this.frames().find((s) => !s.detached && test(s)),
      ['Target.targetInfoChanged', 'cdp.childAttached'], { timeout, what: `a frame ${match}` });
    await frame.ready;
    await waitForLoad(frame, { timeout });
    return frame;
  }
}

// ---- in the page --------------------------------------------------------------------------

// Runtime.evaluate in the session's main world: returnByValue, awaitPromise and no
// userGesture. A function is called with the JSON of args.
export function evaluate(session, expression, ...args) {
  return evaluateTimed(session, undefined, expression, ...args);
}

// The same with a timeout of its own (ms; undefined: the browser's).
export function evaluateTimed(session, timeout, expression, ...args) {
  if (typeof expression === 'function') {
    expression = `(${expression})(${args.map((a) => JSON.stringify(a) ?? 'undefined').join(', ')})`;
  }
  return run(session, expression, { timeout });
}

async function run(session, expression, { timeout } = {}) {
  const r = await session.send('Runtime.evaluate',
                               { expression, returnByValue: true, awaitPromise: true, userGesture: false },
                               { timeout });
  if (r.exceptionDetails) {
    const d = r.exceptionDetails;
    throw new Error(`evaluate: ${d.exception?.description || d.exception?.value || d.text}`);
  }
  return r.result.value;
}

export function waitForLoad(session, { timeout } = {}) {
  return run(session, `document.readyState === 'complete' ||
    new Promise((resolve) => addEventListener('load', () => resolve(true), { once: true }))`, { timeout });
}

// Resolves once document.visibilityState is `state` (at once if it is already).
export function waitForVisibility(session, state, { timeout } = {}) {
  return run(session, `document.visibilityState === ${JSON.stringify(state)} ||
    new Promise((resolve) => document.addEventListener('visibilitychange', function seen() {
      if (document.visibilityState !== ${JSON.stringify(state)}) return;
      document.removeEventListener('visibilitychange', seen);
      resolve(true);
    }))`, { timeout });
}

// ---- real input (through the top-level page's session) -------------------------------------

// A worker cannot click or type into a tab behind another, but CDP input would still reach
// it: the input functions refuse a hidden page unless {allowHidden: true}.
async function mustBeVisible(page, what, { allowHidden = false } = {}) {
  if (allowHidden) return;
  const state = await run(page, 'document.visibilityState');
  if (state !== 'visible') throw new Error(`${what}: the page is ${state} (activate its tab first)`);
}

export async function clickAt(page, x, y, options = {}) {
  await mustBeVisible(page, 'clickAt', options);
  const base = { x, y, button: 'left', modifiers: 0 };
  await page.send('Input.dispatchMouseEvent', { type: 'mouseMoved', x, y, button: 'none' });
  await page.send('Input.dispatchMouseEvent', { ...base, type: 'mousePressed', buttons: 1, clickCount: 1 });
  await page.send('Input.dispatchMouseEvent', { ...base, type: 'mouseReleased', buttons: 0, clickCount: 1 });
}

// Where the frame's viewport starts in the top page's viewport (CSS px): the content box of
// its <iframe> element in the parent, added up to the top.
async function frameOffset(frame) {
  let x = 0, y = 0;
  for (let s = frame; s.parent; s = s.parent) {
    const { backendNodeId } = await s.parent.send('DOM.getFrameOwner', { frameId: s.targetId });
    const { object } = await s.parent.send('DOM.resolveNode', { backendNodeId });
    const r = await s.parent.send('Runtime.callFunctionOn', {
      objectId: object.objectId, returnByValue: true,
      functionDeclaration: `function () {
        const r = this.getBoundingClientRect(), cs = getComputedStyle(this);
        return { x: r.left + this.clientLeft + parseFloat(cs.paddingLeft),
                 y: r.top + this.clientTop + parseFloat(cs.paddingTop) };
      }`,
    });
    await s.parent.send('Runtime.releaseObject', { objectId: object.objectId }).catch(() => {});
    x += r.result.value.x;
    y += r.result.value.y;
  }
  return { x, y };
}

// Clicks the centre of `selector` (in frame, or in the page itself when frame is null),
// scrolled into view first. Returns the point clicked, in the top page's coordinates.
export async function clickElement(page, frame, selector, options = {}) {
  await mustBeVisible(page, 'clickElement', options);
  const where = frame || page;
  if (frame) {
    // The <iframe> element into view in its parent(s), then the element inside the frame.
    for (let s = frame; s.parent; s = s.parent) {
      const { backendNodeId } = await s.parent.send('DOM.getFrameOwner', { frameId: s.targetId });
      await s.parent.send('DOM.scrollIntoViewIfNeeded', { backendNodeId }).catch(() => {});
    }
  }
  const rect = await evaluate(where, (sel) => {
    const el = document.querySelector(sel);
    if (!el) return null;
    el.scrollIntoView({ block: 'nearest', inline: 'nearest' });
    const r = el.getBoundingClientRect();
    return { x: r.left + r.width / 2, y: r.top + r.height / 2, w: r.width, h: r.height };
  }, selector);
  if (!rect) throw new Error(`clickElement: no ${selector} in ${where.url}`);
  if (!rect.w || !rect.h) throw new Error(`clickElement: ${selector} has no size`);
  const offset = frame ? await frameOffset(frame) : { x: 0, y: 0 };
  const point = { x: offset.x + rect.x, y: offset.y + rect.y };
  await clickAt(page, point.x, point.y, { allowHidden: true });
  return point;
}

const KEYS = {
  ArrowUp: 38, ArrowDown: 40, ArrowLeft: 37, ArrowRight: 39,
  Enter: 13, Escape: 27, Tab: 9, ' ': 32, Backspace: 8, PageDown: 34, PageUp: 33, Home: 36, End: 35,
};
export async function pressKey(page, key, options = {}) {
  await mustBeVisible(page, 'pressKey', options);
  let code, keyCode, text;
  if (key in KEYS) {
    keyCode = KEYS[key];
    code = key === ' ' ? 'Space' : key;
    text = key === 'Enter' ? '\r' : key === ' ' ? ' ' : undefined;
  } else if (key.length === 1) {
    const upper = key.toUpperCase();
    keyCode = upper.charCodeAt(0);
    code = /[A-Z]/.test(upper) ? 'Key' + upper : /[0-9]/.test(key) ? 'Digit' + key : undefined;
    text = key;
  } else {
    throw new Error(`pressKey: unknown key ${key}`);
  }
  const base = { key, code, windowsVirtualKeyCode: keyCode, nativeVirtualKeyCode: keyCode };
  await page.send('Input.dispatchKeyEvent',
                  text ? { ...base, type: 'keyDown', text, unmodifiedText: text } : { ...base, type: 'rawKeyDown' });
  await page.send('Input.dispatchKeyEvent', { ...base, type: 'keyUp' });
}

// ---- looks --------------------------------------------------------------------------------

export async function screenshot(page, path) {
  const { data } = await page.send('Page.captureScreenshot', { format: 'png' });
  writeFileSync(path, Buffer.from(data, 'base64'));
  return path;
}

// The size and scale apply to the top page (an OOPIF keeps devicePixelRatio 1: Chrome refuses
// the override on a frame's session); touch is set on every frame, present and coming.
// 'ontouchstart' in window appears only in documents created after: navigate (goto) after it.
export async function setDeviceMetrics(page, { width = 390, height = 844, mobile = true,
                                               deviceScaleFactor = 3, touch = true } = {}) {
  await page.send('Emulation.setDeviceMetricsOverride', { width, height, deviceScaleFactor, mobile });
  await setTouch(page, touch);
}

export async function clearDeviceMetrics(page) {
  await page.send('Emulation.clearDeviceMetricsOverride');
  await setTouch(page, false);
}

async function setTouch(page, enabled) {
  page.touch = enabled;
  const params = { enabled, maxTouchPoints: enabled ? 5 : 1 };
  await page.send('Emulation.setTouchEmulationEnabled', params);
  for (const frame of page.frames()) await frame.send('Emulation.setTouchEmulationEnabled', params).catch(() => {});
}

export async function tap(page, x, y, options = {}) {
  await mustBeVisible(page, 'tap', options);
  await page.send('Input.dispatchTouchEvent', { type: 'touchStart', touchPoints: [{ x, y }] });
  await page.send('Input.dispatchTouchEvent', { type: 'touchEnd', touchPoints: [] });
}
