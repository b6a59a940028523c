// The page: starts the wasm module, runs the animation loop, routes pointer and key events,
// and exposes `window.dragteach` for tests and scripting.
import init, { WebHandle } from './pkg/dragteach_web.js';
import { setupControls } from './controls.js';
import { setupReadouts } from './readouts.js';
import { Plots } from './plots.js';
import { setupTeach } from './teach.js';
import { setupBridge, showLink } from './bridge.js';

const $ = (id) => document.getElementById(id);

// Frame statistics over the last ~2 s, for the page and for tests.
const FRAME_WINDOW = 120;
const frameStats = { intervalsMs: [], workMs: [], ticks: [] };
function pushStat(list, v) {
  list.push(v);
  if (list.length > FRAME_WINDOW) list.shift();
}
const mean = (xs) => (xs.length ? xs.reduce((a, b) => a + b, 0) / xs.length : 0);

const api = {
  ready: false,
  error: null,
  handle: null,
  backend: null,
  lastState: null,
  /** Joint angles, end effector, force, W and the end effector's screen position. */
  state() {
    const st = api.lastState;
    if (!st) return null;
    const rect = $('canvas').getBoundingClientRect();
    const px = st.ee_screen_px;
    return {
      ...st,
      ready: api.ready,
      ee_client_px: px ? [rect.left + px[0], rect.top + px[1]] : null,
    };
  },
  /** Mean frame interval, work per frame and ticks per frame over the last ~2 s. */
  frameStats() {
    return {
      frame_interval_ms: mean(frameStats.intervalsMs),
      frame_work_ms: mean(frameStats.workMs),
      ticks_per_frame: mean(frameStats.ticks),
      tick_us: api.handle ? api.handle.tick_us() : null,
      render_scale: resolution.scale,
      frames: frameStats.ticks.length,
    };
  },
  /** Median microseconds per controller tick over about n ticks, in this browser. */
  benchController(n = 2000) {
    return WebHandle.bench_controller(n);
  },
};
window.dragteach = api;

function showError(message) {
  // A Rust panic leaves its message here before the module aborts.
  api.error = window.dragteachPanic ? `${window.dragteachPanic}\n(${message})` : String(message);
  const box = $('error');
  box.textContent = api.error;
  box.hidden = false;
  $('loading').hidden = true;
  $('status').textContent = 'error';
}
window.addEventListener('error', (e) => showError(e.message || e.error));
window.addEventListener('unhandledrejection', (e) => showError(e.reason?.message ?? e.reason));

// Runs `fn`; an exception becomes a message on the page instead of a silent console line.
function guarded(fn) {
  return (...args) => {
    try {
      return fn(...args);
    } catch (e) {
      showError(e?.message ?? e);
      return undefined;
    }
  };
}

// Adaptive resolution: a slow renderer (a software rasterizer, a weak GPU at a high pixel
// ratio) draws fewer pixels rather than fewer frames. Every 2 s the mean frame interval
// since the last change decides: above 20 ms a step down (to half the device pixels at
// least), below 14 ms a step back up.
const resolution = { scale: 1, since: 0, intervals: [] };
const RESOLUTION_STEPS = [1, 0.75, 0.5];
function adaptResolution(now, intervalMs, canvas, handle) {
  resolution.intervals.push(intervalMs);
  if (now - resolution.since < 2000 || resolution.intervals.length < 30) return;
  const interval = mean(resolution.intervals);
  const i = RESOLUTION_STEPS.indexOf(resolution.scale);
  let next = resolution.scale;
  if (interval > 20 && i < RESOLUTION_STEPS.length - 1) next = RESOLUTION_STEPS[i + 1];
  else if (interval < 14 && i > 0) next = RESOLUTION_STEPS[i - 1];
  resolution.since = now;
  resolution.intervals = [];
  if (next !== resolution.scale) {
    resolution.scale = next;
    fitCanvas(canvas, handle);
  }
}

function fitCanvas(canvas, handle) {
  const dpr = (window.devicePixelRatio || 1) * resolution.scale;
  const w = Math.max(1, Math.round(canvas.clientWidth * dpr));
  const h = Math.max(1, Math.round(canvas.clientHeight * dpr));
  if (canvas.width !== w || canvas.height !== h) {
    canvas.width = w;
    canvas.height = h;
  }
  handle?.resize(canvas.clientWidth, canvas.clientHeight);
}

function wirePointer(canvas, handle) {
  const touches = new Map();
  let pinchDistance = null;
  const local = (e) => {
    const r = canvas.getBoundingClientRect();
    return [e.clientX - r.left, e.clientY - r.top];
  };
  const spread = () => {
    const [a, b] = [...touches.values()];
    return Math.hypot(a[0] - b[0], a[1] - b[1]);
  };
  canvas.addEventListener('pointerdown', guarded((e) => {
    if (e.pointerType === 'touch') {
      touches.set(e.pointerId, [e.clientX, e.clientY]);
      if (touches.size === 2) {
        // A second finger: the gesture becomes a pinch.
        handle.pointer_up();
        pinchDistance = spread();
        return;
      }
      if (touches.size > 2) return;
    }
    const [x, y] = local(e);
    handle.pointer_down(x, y, e.button, e.shiftKey);
    canvas.setPointerCapture(e.pointerId);
    e.preventDefault();
  }));
  canvas.addEventListener('pointermove', guarded((e) => {
    if (e.pointerType === 'touch' && touches.has(e.pointerId)) {
      touches.set(e.pointerId, [e.clientX, e.clientY]);
      if (touches.size === 2 && pinchDistance) {
        const d = spread();
        handle.pinch(d / pinchDistance);
        pinchDistance = d;
        return;
      }
    }
    const [x, y] = local(e);
    handle.pointer_move(x, y, e.shiftKey);
  }));
  const end = guarded((e) => {
    touches.delete(e.pointerId);
    if (touches.size < 2) pinchDistance = null;
    handle.pointer_up();
  });
  canvas.addEventListener('pointerup', end);
  canvas.addEventListener('pointercancel', end);
  canvas.addEventListener('lostpointercapture', end);
  canvas.addEventListener('wheel', guarded((e) => {
    e.preventDefault();
    const scale = e.deltaMode === 1 ? 33 : e.deltaMode === 2 ? 400 : 1;
    handle.wheel(e.deltaY * scale);
  }), { passive: false });
  canvas.addEventListener('contextmenu', (e) => e.preventDefault());
  // Losing the window mid-drag must not leave the hand pulling: let go.
  window.addEventListener('blur', guarded(() => handle.pointer_up()));
  document.addEventListener('visibilitychange', guarded(() => {
    if (document.hidden) handle.pointer_up();
  }));
}

async function main() {
  await init();
  const canvas = $('canvas');
  fitCanvas(canvas, null);
  let handle;
  try {
    handle = await WebHandle.start(canvas);
  } catch (e) {
    showError(`The 3D view could not start: ${e?.message ?? e}`);
    return;
  }
  api.handle = handle;
  api.backend = handle.backend();
  $('backend').textContent = api.backend;
  new ResizeObserver(() => fitCanvas(canvas, handle)).observe(canvas);
  fitCanvas(canvas, handle);
  wirePointer(canvas, handle);

  const controls = setupControls(handle, WebHandle);
  const readouts = setupReadouts();
  const plots = new Plots($('plots'));
  const teach = setupTeach(handle);
  const notice = (box) => (message) => {
    box.textContent = message;
    box.hidden = !message;
  };
  const bridgeError = notice($('bridge-error'));
  const bridge = setupBridge(handle, {
    onHello: () => {
      bridgeError('');
      controls.refresh();
      readouts.reset();
    },
    onParams: () => controls.refresh(),
    onConnectionChange: () => controls.refresh(),
    onError: bridgeError,
  });
  api.controls = controls;
  api.teach = teach;
  api.bridge = bridge;

  // Arm commands: a refusal (say, the bridge's link is down) is shown beside the buttons;
  // what could be sent goes out at once, not at the next frame.
  const armError = notice($('arm-error'));
  const command = (fn) => () => {
    try {
      fn();
      armError('');
    } catch (e) {
      armError(e?.message ?? String(e));
    }
    bridge.flush();
  };
  const estop = command(() => handle.estop());
  $('estop').addEventListener('click', estop);
  window.addEventListener('keydown', (e) => {
    if (e.key === 'Escape') {
      estop();
      e.preventDefault();
    }
  });
  $('home').addEventListener('click', command(() => handle.home()));
  $('reset').addEventListener('click', command(() => handle.reset()));
  $('bridge-take').addEventListener('click', command(() => handle.bridge_control(!api.lastState?.link?.you_control)));
  $('bridge-tare').addEventListener('click', command(() => handle.bridge_tare()));

  let lastNow = null;
  const frame = guarded((now) => {
    const t0 = performance.now();
    const ticks = handle.frame(now);
    bridge.flush();
    const st = handle.state();
    api.lastState = st;
    readouts.update(st);
    plots.push(st);
    teach.update(st);
    canvas.classList.toggle('hover', st.hover);
    canvas.classList.toggle('dragging', st.dragging);
    $('estop').classList.toggle('latched', st.estopped);
    $('status').textContent = (st.remote ? 'bridge: ' : '') + (st.estopped ? 'E-STOP (Reset to resume)' : st.mode);
    showLink(st, bridge.active());
    if (lastNow !== null) {
      pushStat(frameStats.intervalsMs, now - lastNow);
      adaptResolution(now, now - lastNow, canvas, handle);
    }
    lastNow = now;
    pushStat(frameStats.ticks, ticks);
    pushStat(frameStats.workMs, performance.now() - t0);
    if (!api.error) requestAnimationFrame(frame);
  });
  requestAnimationFrame((now) => {
    frame(now);
    // Ready once a frame has been drawn and presented (the second one).
    requestAnimationFrame(() => {
      $('loading').hidden = true;
      api.ready = true;
    });
  });
}

main().catch((e) => showError(`Starting failed: ${e?.message ?? e}`));
