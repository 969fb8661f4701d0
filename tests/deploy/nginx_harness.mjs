// What the nginx tests share (tests/deploy/nginx_proxy.mjs, and its --janus part under
// scripts/netem): free ports, nginx -t, a temporary nginx as the calling user around the
// shipped locations, plain requests through it, and children killed on every way out.
import { spawn, spawnSync } from 'node:child_process';
import { randomBytes } from 'node:crypto';
import { existsSync, readFileSync } from 'node:fs';
import http from 'node:http';
import net from 'node:net';
import { dirname, join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';

import { stopServer } from '../browser/harness.mjs';

export const nginxBin = process.env.NGINX_BIN || '/usr/sbin/nginx';
const root = resolve(dirname(fileURLToPath(import.meta.url)), '..', '..');
export const shippedLocations = join(root, 'deploy', 'crowddrone-locations.conf');
export const shippedJanus = join(root, 'deploy', 'crowddrone-janus.conf');
export const shippedTls = join(root, 'deploy', 'crowddrone-tls.conf');
export const shippedSite = join(root, 'deploy', 'nginx.conf');

// Every process started here is killed on every way out.
const children = new Set();
export const own = (child) => {
  children.add(child);
  child.on('exit', () => children.delete(child));
  return child;
};
process.on('exit', () => { for (const c of children) c.kill('SIGKILL'); });
for (const s of ['SIGINT', 'SIGTERM']) process.on(s, () => process.exit(1));

export const freePort = () => new Promise((done, fail) => {
  const s = net.createServer();
  s.on('error', fail);
  s.listen(0, '127.0.0.1', () => { const { port } = s.address(); s.close(() => done(port)); });
});

// Runs nginx -t; resolves with {ok, said} (what nginx printed).
export function nginxTest(prefix, conf, errorLog) {
  const r = spawnSync(nginxBin, ['-t', '-p', prefix + '/', '-c', conf, '-e', errorLog], { encoding: 'utf8' });
  if (r.error) return { ok: false, said: `${nginxBin}: ${r.error.message}` };
  return { ok: r.status === 0, said: (r.stderr + r.stdout).trim() };
}

// The temporary nginx around the shipped locations: everything nginx writes under `dir`.
// With `janusPort`, also the shipped Janus location (deploy/crowddrone-janus.conf) in
// front of the Janus WebSocket API on that port.
export function proxyConfig(dir, nginxPort, serverPort, janusPort = 0) {
  const janusUpstream = janusPort ? `  upstream crowddrone_test_janus {
    server 127.0.0.1:${janusPort};
  }
` : '';
  const janusLocation = janusPort ? `    set $crowddrone_janus_upstream crowddrone_test_janus;
    include ${shippedJanus};
` : '';
  return `# written by tests/deploy/nginx_harness.mjs
daemon off;
master_process off;
worker_processes 1;
pid ${dir}/nginx.pid;
error_log ${dir}/error.log info;
events { worker_connections 256; }
http {
  access_log ${dir}/access.log;
  client_body_temp_path ${dir}/body;
  proxy_temp_path ${dir}/proxy;
  fastcgi_temp_path ${dir}/fastcgi;
  uwsgi_temp_path ${dir}/uwsgi;
  scgi_temp_path ${dir}/scgi;
  upstream crowddrone_test {
    server 127.0.0.1:${serverPort};
    keepalive 4;
  }
${janusUpstream}  server {
    # A small send buffer toward the clients, as over a slow link: a viewer that
    # stops reading backs up to the server after seconds, not megabytes.
    listen 127.0.0.1:${nginxPort} sndbuf=32k;
    server_name localhost;
    set $crowddrone_upstream crowddrone_test;
    include ${shippedLocations};
${janusLocation}  }
}
`;
}

// Starts nginx; resolves once it answers /api/health through the proxy.
export async function startNginx(dir, conf, port) {
  const errorLog = join(dir, 'error.log');
  const t = nginxTest(dir, conf, errorLog);
  if (!t.ok) throw new Error(`nginx -t refuses ${conf}:\n${t.said}`);
  const nginx = own(spawn(nginxBin, ['-p', dir + '/', '-c', conf, '-e', errorLog],
                          { stdio: ['ignore', 'inherit', 'inherit'] }));
  let exited = null;
  nginx.on('exit', (code, signal) => { exited = signal || code; });
  const deadline = Date.now() + 10000;
  for (;;) {
    if (exited !== null) {
      throw new Error(`nginx exited (${exited}): ` +
                      (existsSync(errorLog) ? readFileSync(errorLog, 'utf8') : ''));
    }
    const r = await request({ port, path: '/api/health' }).catch(() => null);
    if (r && r.status === 200) return nginx;
    if (Date.now() > deadline) throw new Error('nginx did not answer /api/health within 10 s');
    await sleep(100);
  }
}

export async function stopNginx(nginx) {
  if (nginx.exitCode !== null || nginx.signalCode !== null) return;
  const gone = new Promise((done) => nginx.on('exit', done));
  nginx.kill('SIGTERM');
  const timer = setTimeout(() => nginx.kill('SIGKILL'), 5000);
  await gone;
  clearTimeout(timer);
}

// One plain request to the proxy from `from` (a loopback address of its own);
// resolves with the status and the body.
export function request({ port, path, from = '127.0.0.1', headers = {} }) {
  return new Promise((done, fail) => {
    const req = http.get({ host: '127.0.0.1', port, path, localAddress: from, headers, agent: false },
      (res) => {
        let body = '';
        res.setEncoding('utf8');
        res.on('data', (d) => { body += d; });
        res.on('end', () => done({ status: res.statusCode, body }));
      });
    req.on('error', fail);
    req.setTimeout(5000, () => req.destroy(new Error(`GET ${path}: no answer in 5 s`)));
  });
}

export const sleep = (ms) => new Promise((done) => setTimeout(done, ms));

// A WebSocket handshake from `from` (a loopback address of its own), with an Origin and
// more headers if given; resolves with the status (101 or the refusal) and the answer's
// headers.
export function handshake({ port, path, origin, from = '127.0.0.2', extra = {} }) {
  return new Promise((done, fail) => {
    const headers = { Connection: 'Upgrade', Upgrade: 'websocket', 'Sec-WebSocket-Version': '13',
                      'Sec-WebSocket-Key': randomBytes(16).toString('base64'), ...extra };
    if (origin) headers.Origin = origin;
    const req = http.request({ host: '127.0.0.1', port, path, headers, localAddress: from, agent: false });
    req.on('upgrade', (res, socket) => { socket.destroy(); done({ status: res.statusCode, headers: res.headers }); });
    req.on('response', (res) => { res.resume(); done({ status: res.statusCode, headers: res.headers }); });
    req.on('error', fail);
    req.setTimeout(5000, () => req.destroy(new Error(`${path}: no handshake answer in 5 s`)));
    req.end();
  });
}

// The end of a test: the browser, nginx and the server stopped, in that order; returns the
// server's exit status (null when none was started).
export async function stopAll({ context, nginx, server }) {
  if (context) await context.close().catch(() => {});
  if (nginx) await stopNginx(nginx);
  if (!server) return null;
  return server.exitCode ?? server.signalCode ?? await stopServer(server);
}

// After a failure: the end of nginx's error log in `dir`, printed.
export function printErrorLog(dir) {
  const errorLog = join(dir, 'error.log');
  if (!existsSync(errorLog) || !readFileSync(errorLog, 'utf8').trim()) return;
  console.log(`nginx's error log (${errorLog}), the end:`);
  console.log(readFileSync(errorLog, 'utf8').trim().split('\n').slice(-30).join('\n'));
}
