// What the browser tests share: the server binary and artifacts folder from
// the environment, ok:/FAILED: lines with the closing count, the server
// started on a free loopback port, and Debian's chromium.
import { spawn } from 'node:child_process';
import { mkdtempSync, mkdirSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { chromium } from 'playwright-core';

export const bin = process.env.CROWDDRONE_BIN;
export const artifacts = process.env.CROWDDRONE_ARTIFACTS || join(process.cwd(), 'test-artifacts');
if (!bin) throw new Error('CROWDDRONE_BIN is not set');
mkdirSync(artifacts, { recursive: true });

let passed = 0, failed = 0;
export function check(ok, what) {
  if (ok) { passed++; console.log(`ok: ${what}`); }
  else { failed++; console.log(`FAILED: ${what}`); }
}
// Prints the count (the last line) and exits non-zero on any failure.
// Whether the page's camera (#camera) shows a frame of the stream (its
// natural width 640) within `timeout` ms. The wait's own answer, not a
// reading after it: naturalWidth reads 0 for a moment while the next frame's
// blob loads.
export function cameraShows(page, timeout = 15000) {
  return page.waitForFunction(() => document.getElementById('camera').naturalWidth === 640, null,
                              { timeout }).then(() => true, () => false);
}

// A small picture of what the element `id` (the camera's <img> or <video>) shows, as a data
// URL, to see it change.
export function snapshot(page, id) {
  return page.evaluate((el) => {
    const c = document.createElement('canvas');
    c.width = 160;
    c.height = 120;
    c.getContext('2d').drawImage(document.getElementById(el), 0, 0, 160, 120);
    return c.toDataURL();
  }, id);
}

export function finish() {
  console.log(`${passed} passed, ${failed} failed`);
  process.exit(failed === 0 ? 0 : 1);
}

// A directory of the test's own under the system's temporary one; removed at
// exit when every check passed (kept, and named, for a failure's evidence).
const tempDirs = [];
export function tempDir(prefix) {
  const dir = mkdtempSync(join(tmpdir(), prefix));
  tempDirs.push(dir);
  return dir;
}
process.on('exit', () => {
  if (failed > 0 || process.exitCode) {
    if (tempDirs.length) console.log(`kept for inspection: ${tempDirs.join(' ')}`);
    return;
  }
  for (const dir of tempDirs) {
    try { rmSync(dir, { recursive: true, force: true }); } catch { /* a process still writing */ }
  }
});

// Starts `crowddrone serve ARGS` and resolves with the process and the page's URL.
export async function startServer(args) {
  const { server, url } = await startServerFor(args, { url: /Open (http:\/\/[^ ]+\/)/ });
  return { server, url };
}

// Starts `crowddrone serve ARGS` and resolves once stdout has matched every pattern of
// `wanted` ({name: a regex with one group}): the process and, by name, each match's group
// (e.g. {url: /Open (http:\/\/[^ ]+\/)/, admin: /Admin: (http:\/\/\S+)/}); on a free port, or
// on `port` (a test behind scripts/netem, whose line shapes one port).
export async function startServerFor(args, wanted, port = 0) {
  const server = spawn(bin, ['serve', '--port', String(port), ...args],
                       { stdio: ['ignore', 'pipe', 'inherit'] });
  const found = await new Promise((resolve, reject) => {
    let out = '';
    const timer = setTimeout(() => reject(new Error('server did not start: ' + out)), 15000);
    server.stdout.on('data', (d) => {
      out += d;
      const got = {};
      for (const [name, pattern] of Object.entries(wanted)) {
        const m = out.match(pattern);
        if (!m) return;
        got[name] = m[1];
      }
      clearTimeout(timer);
      resolve(got);
    });
    server.on('exit', (code) => reject(new Error('server exited with ' + code + ': ' + out)));
  });
  return { server, ...found };
}

// SIGTERM, and the exit status.
export async function stopServer(server) {
  server.kill('SIGTERM');
  return new Promise((resolve) => server.on('exit', resolve));
}

// Debian's chromium, headless, with a fresh profile.
export function launch(extraArgs = []) {
  return chromium.launchPersistentContext(tempDir('crowddrone-chromium-'), {
    executablePath: '/usr/bin/chromium',
    headless: true,
    args: ['--no-sandbox', '--headless', '--disable-gpu', '--disable-background-networking',
           '--disable-component-update', '--disable-sync', '--no-first-run', '--disable-quic',
           ...extraArgs],
    viewport: { width: 1200, height: 760 },
  });
}
