// The admin dashboard: the live view pushed over /ws/admin (camera, map, run, crowd, the paper's
// Figure 4 as it happens, recruiting), the controls (POST /api/admin/<action>), and the runs with
// their report (trajectory, Figure 3 bars, Figure 4) and CSV downloads. Served as ES modules
// without a build step, one a section of the page: api.js (the token and the HTTP API), dom.js
// (small helpers), live.js (the live state), socket.js (the socket and its messages), panels.js
// (run, header, recruiting, lobby, controls, plan), crowd.js (the crowd table), charts.js (the
// canvases: map, timeline, bars), runs.js (the runs, the report, CSV). This one starts the page.
import { $ } from './dom.js';
import { logout, token } from './api.js';
import { scheduleDraw } from './charts.js';
import { buildMetricRows, wireControls } from './panels.js';
import { wireCrowd } from './crowd.js';
import { drawReportSoon, loadRuns, wireRuns } from './runs.js';
import { connect, render } from './socket.js';
import { WebRtcCamera, webrtcSettings } from '../webrtc_camera.js';

// The camera: MJPEG, whose stream reconnects when it breaks (the server restarted, the
// network blinked); with video.transport "webrtc" the picture comes through Janus as on the
// worker page (../webrtc_camera.js), the MJPEG stream closed meanwhile, and back to it when
// WebRTC fails.
function wireCamera() {
  const camera = $('camera');
  let mjpeg = true;
  camera.addEventListener('error', () => {
    if (mjpeg) setTimeout(() => { if (mjpeg) camera.src = '/stream.mjpg?' + Date.now(); }, 2000);
  });
  webrtcSettings().then((settings) => {
    if (!settings) return;
    const video = $('camera-rtc');
    const rtc = new WebRtcCamera(video, () => {}, settings, () => {
      video.hidden = true;
      camera.hidden = false;
      mjpeg = true;
      camera.src = '/stream.mjpg?' + Date.now();
    });
    mjpeg = false;
    camera.removeAttribute('src');
    camera.hidden = true;
    video.hidden = false;
    rtc.start();
  }).catch(() => {});
}

function wire() {
  wireCrowd();
  wireControls();
  wireRuns();
  wireCamera();
  // Canvases follow their boxes' widths (a rotated tablet, a resized window).
  const observer = new ResizeObserver(() => { scheduleDraw(); drawReportSoon(); });
  for (const id of ['map', 'timeline', 'report-map', 'report-bars']) observer.observe($(id).parentElement);
}

if (!token) {
  logout();
} else {
  buildMetricRows();
  wire();
  render();
  scheduleDraw();
  loadRuns();
  connect();
}
