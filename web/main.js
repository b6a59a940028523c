// The page: starts the wasm module, runs the animation loop, routes pointer and key events,
// and exposes `window.dragteach` for tests and scripting.
import init, { WebHandle } from './pkg/dragteach_web.js';
import { setupControls } from './controls.js';
import { setupReadouts } from './readouts.js';
import { Plots } from './plots.js';
import { setupTeach } from './teach.js';
import { setupProgram } from './program.js';
import { setupBridge, showLink } from './bridge.js';
import { robotFromAddress, setupRobots } from './robots.js';
import { $, download, messageOf } from './page.js';

/** @typedef {import('./pkg/dragteach_web.js').State} State */

// Frame statistics over the last ~2 s, for the page and for tests.
const FRAME_WINDOW = 120;
/** @type {{ intervalsMs: number[], workMs: number[], ticks: number[] }} */
const frameStats = { intervalsMs: [], workMs: [], ticks: [] };
/**
 * @param {number[]} list
 * @param {number} v
 */
function pushStat(list, v) {
  list.push(v);
  if (list.length > FRAME_WINDOW) list.shift();
}
/** @param {number[]} xs */
const mean = (xs) => (xs.length ? xs.reduce((a, b) => a + b, 0) / xs.length : 0);

const api = {
  ready: false,
  /** @type {string | null} */
  error: null,
  /** @type {WebHandle | null} */
  handle: null,
  /** @type {string | null} */
  backend: null,
  /** @type {State | null} */
  lastState: null,
  /** Control ticks run since the page started, by frames and by the timer alike. */
  ticks: 0,
  /** @type {ReturnType<typeof setupControls> | undefined} */
  controls: undefined,
  /** @type {ReturnType<typeof setupTeach> | undefined} */
  teach: undefined,
  /** @type {ReturnType<typeof setupBridge> | undefined} */
  bridge: undefined,
  /** @type {ReturnType<typeof setupProgram> | undefined} */
  program: undefined,
  /** @type {ReturnType<typeof setupRobots> | undefined} */
  robots: undefined,
  /**
   * Joint angles, end effector, force, W and the end effector's screen position: as they
   * are now (a command given since the last frame shows), not as the last frame drew them.
   */
  state() {
    const st = api.handle && api.lastState ? api.handle.state() : null;
    if (!st) return null;
    const rect = $('canvas').getBoundingClientRect();
    const px = st.ee_screen_px;
    return {
      ...st,
      ready: api.ready,
      ee_client_px: px ? [rect.left + px[0], rect.top + px[1]] : null,
    };
  },
  /**
   * Mean frame interval, work per frame and ticks per frame over the last ~2 s, and the
   * pacing: render scale and the least interval between drawn frames.
   */
  frameStats() {
    return {
      frame_interval_ms: mean(frameStats.intervalsMs),
      frame_work_ms: mean(frameStats.workMs),
      ticks_per_frame: mean(frameStats.ticks),
      tick_us: api.handle ? api.handle.tick_us() : null,
      render_scale: pacing.scale,
      draw_interval_ms: pacing.drawIntervalMs,
      frames: frameStats.ticks.length,
    };
  },
  /** Median microseconds per controller tick over about n ticks, in this browser. */
  benchController(n = 2000) {
    return WebHandle.bench_controller(n);
  },
  /** Median milliseconds to check and time an n-waypoint program, in this browser. */
  benchPlan(n = 100, repeats = 9) {
    return WebHandle.bench_plan(n, repeats);
  },
};
window.dragteach = api;

/** @param {unknown} message */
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
window.addEventListener('unhandledrejection', (e) => showError(messageOf(e.reason)));

/**
 * Runs `fn`; an exception becomes a message on the page instead of a silent console line.
 * @template {unknown[]} A
 * @template R
 * @param {(...args: A) => R} fn
 * @returns {(...args: A) => R | undefined}
 */
function guarded(fn) {
  return (...args) => {
    try {
      return fn(...args);
    } catch (e) {
      showError(messageOf(e));
      return undefined;
    }
  };
}

// Frame pacing. A slow renderer (a software rasterizer, a weak GPU at a high pixel ratio)
// first draws fewer pixels, then fewer frames: every animation frame still runs the ticks
// due, the link to a bridge (virtual force, ping) and the readouts; only drawing is skipped,
// so that a busy GPU (or, with a software one, a busy CPU) leaves time for the pointer and
// the WebSocket. What decides is how long the frame after a drawn one comes, against the
// display's own frame period (the shortest interval after a frame not drawn): every 2 s, when drawn frames
// came after more than 20 ms and a quarter more than the period, a step down (to half the
// device pixels, then to 30, 15 and 10 drawn frames a second); when they came within the
// period and 2 ms, a step back up.
const pacing = {
  scale: 1, drawIntervalMs: 0, since: 0, afterDraw: /** @type {number[]} */ ([]), shortest: Infinity, lastDrawMs: -Infinity, drewLast: false,
};
const RESOLUTION_STEPS = [1, 0.75, 0.5];
const DRAW_INTERVAL_STEPS_MS = [0, 33, 66, 100];
// Between animation frames held back by a slow draw, the link is kept alive from a timer:
// the bridge drops a virtual force not refreshed within its deadman (0.25 s). The timer
// looks more often than it pumps: one of the same period as the pump's would alias with
// the frames (a frame just before each look) and refresh the force only every other
// period.
const PUMP_MS = 50;
const PUMP_LOOK_MS = 20;

/**
 * Whether this frame draws: the first, and then at most one per `drawIntervalMs`.
 * @param {number} now
 */
function shouldDraw(now) {
  // Half a 60 Hz frame of slack: a 33 ms interval draws every second frame, not every third.
  return now - pacing.lastDrawMs >= pacing.drawIntervalMs - 8;
}

/**
 * @param {number} now
 * @param {number} intervalMs
 * @param {HTMLCanvasElement} canvas
 * @param {WebHandle} handle
 */
function adaptPacing(now, intervalMs, canvas, handle) {
  if (pacing.drewLast) pacing.afterDraw.push(intervalMs);
  else pacing.shortest = Math.min(pacing.shortest, Math.max(4, intervalMs));
  if (now - pacing.since < 2000 || pacing.afterDraw.length < 10) return;
  const cost = mean(pacing.afterDraw);
  // Drawing every frame, no frame shows the display's period: take 60 Hz.
  const period = Number.isFinite(pacing.shortest) ? pacing.shortest : 1000 / 60;
  const r = RESOLUTION_STEPS.indexOf(pacing.scale);
  const d = DRAW_INTERVAL_STEPS_MS.indexOf(pacing.drawIntervalMs);
  let { scale, drawIntervalMs } = pacing;
  if (cost > 20 && cost > 1.25 * period) {
    if (r < RESOLUTION_STEPS.length - 1) scale = RESOLUTION_STEPS[r + 1];
    else if (d < DRAW_INTERVAL_STEPS_MS.length - 1) drawIntervalMs = DRAW_INTERVAL_STEPS_MS[d + 1];
  } else if (cost < period + 2) {
    if (d > 0) drawIntervalMs = DRAW_INTERVAL_STEPS_MS[d - 1];
    else if (r > 0) scale = RESOLUTION_STEPS[r - 1];
  }
  pacing.since = now;
  pacing.afterDraw = [];
  pacing.shortest = Infinity;
  pacing.drawIntervalMs = drawIntervalMs;
  if (scale !== pacing.scale) {
    pacing.scale = scale;
    fitCanvas(canvas, handle);
  }
}

/**
 * @param {HTMLCanvasElement} canvas
 * @param {WebHandle | null} handle
 */
function fitCanvas(canvas, handle) {
  const dpr = (window.devicePixelRatio || 1) * pacing.scale;
  const w = Math.max(1, Math.round(canvas.clientWidth * dpr));
  const h = Math.max(1, Math.round(canvas.clientHeight * dpr));
  if (canvas.width !== w || canvas.height !== h) {
    canvas.width = w;
    canvas.height = h;
  }
  handle?.resize(canvas.clientWidth, canvas.clientHeight);
}

/**
 * @param {HTMLCanvasElement} canvas
 * @param {WebHandle} handle
 */
function wirePointer(canvas, handle) {
  /** @type {Map<number, [number, number]>} */
  const touches = new Map();
  /** @type {number | null} */
  let pinchDistance = null;
  /** @param {PointerEvent} e */
  const local = (e) => {
    const r = canvas.getBoundingClientRect();
    return [e.clientX - r.left, e.clientY - r.top];
  };
  const spread = () => {
    const [a, b] = [...touches.values()];
    return Math.hypot(a[0] - b[0], a[1] - b[1]);
  };
  canvas.addEventListener('pointerdown', guarded((/** @type {PointerEvent} */ e) => {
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
  canvas.addEventListener('pointermove', guarded((/** @type {PointerEvent} */ e) => {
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
  const end = guarded((/** @type {PointerEvent} */ e) => {
    touches.delete(e.pointerId);
    if (touches.size < 2) pinchDistance = null;
    handle.pointer_up();
  });
  canvas.addEventListener('pointerup', end);
  canvas.addEventListener('pointercancel', end);
  canvas.addEventListener('lostpointercapture', end);
  canvas.addEventListener('wheel', guarded((/** @type {WheelEvent} */ e) => {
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
  const canvas = /** @type {HTMLCanvasElement} */ ($('canvas'));
  fitCanvas(canvas, null);
  /** @type {WebHandle} */
  let handle;
  try {
    handle = await WebHandle.start(canvas);
  } catch (e) {
    showError(`The 3D view could not start: ${messageOf(e)}`);
    return;
  }
  api.handle = handle;
  api.backend = handle.backend();
  $('backend').textContent = api.backend;
  new ResizeObserver(() => fitCanvas(canvas, handle)).observe(canvas);
  fitCanvas(canvas, handle);
  wirePointer(canvas, handle);

  const controls = setupControls(handle, WebHandle);
  const { joints } = handle.panel();
  const readouts = setupReadouts(joints);
  const plots = new Plots($('plots'), joints);
  const teach = setupTeach(handle);
  /** @param {HTMLElement} box */
  const notice = (box) => (/** @type {string} */ message) => {
    box.textContent = message;
    box.hidden = !message;
  };
  const bridgeError = notice($('bridge-error'));
  const bridge = setupBridge(handle, {
    onHello: (base) => {
      bridgeError('');
      controls.refresh();
      // The arm shown is the bridge's robot now: its joints' rows and plot series.
      const { joints } = handle.panel();
      readouts.reset(joints);
      plots.setJoints(joints);
      api.robots?.refresh();
      // Its meshes, from the bridge (it serves those found beside its URDF).
      api.robots?.fromBridge(base);
    },
    onParams: () => controls.refresh(),
    onRecording: () => teach.received(),
    onConnectionChange: () => controls.refresh(),
    onError: bridgeError,
  });
  const program = setupProgram(handle, () => bridge.flush());
  api.robots = setupRobots(handle, () => {
    // Another robot of the page's own: its sliders' ranges, joints' rows and plot series.
    controls.refresh();
    const { joints } = handle.panel();
    readouts.reset(joints);
    plots.setJoints(joints);
  });
  // The robot the page's address names (`?robot=`), before the first frame.
  await robotFromAddress(api.robots, handle);
  api.controls = controls;
  api.teach = teach;
  api.bridge = bridge;
  api.program = program;

  // Arm commands: a refusal (say, the bridge's link is down) is shown beside the buttons;
  // what could be sent goes out at once, not at the next frame.
  const armError = notice($('arm-error'));
  /** @param {() => void} fn */
  const command = (fn) => () => {
    try {
      fn();
      armError('');
    } catch (e) {
      armError(messageOf(e));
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
  $('bridge-payload').addEventListener('click', command(() => handle.bridge_calibrate_payload()));
  $('bridge-save-robot').addEventListener('click', command(() => download('robot.urdf', handle.robot_urdf(), 'application/xml')));

  /** @type {number | null} */
  let lastNow = null;
  let lastFrameMs = -Infinity;
  let pumpedTicks = 0;
  const frame = guarded((/** @type {number} */ now) => {
    const t0 = performance.now();
    const draw = shouldDraw(now);
    // The timer may have run after this frame's timestamp: time only goes forward.
    const ticks = handle.frame(Math.max(now, lastFrameMs), draw) + pumpedTicks;
    pumpedTicks = 0;
    api.ticks += ticks;
    lastFrameMs = Math.max(now, lastFrameMs);
    bridge.flush();
    const st = handle.state();
    api.lastState = st;
    readouts.update(st);
    plots.push(st);
    teach.update(st);
    program.update(st);
    canvas.classList.toggle('hover', st.hover);
    canvas.classList.toggle('dragging', st.dragging);
    $('estop').classList.toggle('latched', st.estopped);
    $('status').textContent = (st.remote ? 'bridge: ' : '') + (st.estopped ? 'E-STOP (Reset to resume)' : st.mode);
    showLink(st, bridge.active());
    if (lastNow !== null) {
      pushStat(frameStats.intervalsMs, now - lastNow);
      adaptPacing(now, now - lastNow, canvas, handle);
    }
    if (draw) pacing.lastDrawMs = now;
    pacing.drewLast = draw;
    lastNow = now;
    pushStat(frameStats.ticks, ticks);
    pushStat(frameStats.workMs, performance.now() - t0);
    if (!api.error) requestAnimationFrame(frame);
  });
  // When drawing holds animation frames back, the timer runs the ticks and the link (no
  // drawing); its ticks count towards the next frame's.
  const pump = guarded(() => {
    const now = performance.now();
    if (api.error || !api.ready || now - lastFrameMs < PUMP_MS || document.hidden) return;
    pumpedTicks += handle.frame(now, false);
    lastFrameMs = now;
    bridge.flush();
    api.lastState = handle.state();
  });
  setInterval(pump, PUMP_LOOK_MS);
  requestAnimationFrame((now) => {
    frame(now);
    // Ready once a frame has been drawn and presented (the second one).
    requestAnimationFrame(() => {
      $('loading').hidden = true;
      api.ready = true;
    });
  });
}

main().catch((e) => showError(`Starting failed: ${messageOf(e)}`));
