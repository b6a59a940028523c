// What the browser end-to-end tests share: Chromium's flags, small vector helpers, bounded
// waits, the drag gesture and the test runner.
import { mkdirSync } from 'node:fs';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';

const here = dirname(fileURLToPath(import.meta.url));
/** Screenshots go here (gitignored). */
export const artifacts = join(here, '..', 'artifacts');
mkdirSync(artifacts, { recursive: true });

/**
 * Headless Chromium as root, SwiftShader for WebGL2 (and WebGPU when asked), composited in
 * the GPU process as a browser with a GPU does (`--ignore-gpu-blocklist` with ANGLE on
 * SwiftShader). Without it Chromium composites in software: each frame the WebGL canvas
 * changed, the page's main thread reads its pixels back (waiting for SwiftShader to finish
 * drawing them), tens of milliseconds on two cores, in which no message of the page's
 * goes out. No desktop browser with a GPU does that. `DRAGTEACH_E2E_SOFTWARE_COMPOSITING=1`
 * runs them composited in software all the same.
 */
export const chromiumArgs = [
  '--no-sandbox', '--disable-dev-shm-usage', '--disable-background-networking',
  '--disable-component-update', '--disable-sync', '--no-first-run',
  '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist', '--use-gl=angle', '--use-angle=swiftshader',
];
if (process.env.DRAGTEACH_E2E_SOFTWARE_COMPOSITING === '1') chromiumArgs.splice(chromiumArgs.indexOf('--ignore-gpu-blocklist'), 3);
if (process.env.DRAGTEACH_E2E_WEBGPU === '1') {
  chromiumArgs.push('--enable-unsafe-webgpu', '--enable-features=Vulkan', '--use-vulkan=swiftshader', '--use-angle=swiftshader');
}

export const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
export const sub = (a, b) => a.map((v, i) => v - b[i]);
export const dot = (a, b) => a.reduce((s, v, i) => s + v * b[i], 0);
export const norm = (a) => Math.hypot(...a);
export function assert(cond, message) {
  if (!cond) throw new Error(message);
}
export const withinLimits = (s) => s.q_rad.every((q, i) => q >= s.q_min_rad[i] - 1e-9 && q <= s.q_max_rad[i] + 1e-9);

// Every wait is bounded. A page that stops answering (a hung main thread) fails the step
// that waited on it, saying what it waited for, instead of stalling the run.
/** How long one call into a page (evaluate, a mouse or key event) may take. */
export const CALL_MS = 15_000;
/** How long one test may take in all. */
export const TEST_MS = 180_000;

/** `promise`, or an error naming `what` when it has not settled within `ms`. */
export function within(promise, ms, what) {
  let timer;
  const late = new Promise((_, reject) => {
    timer = setTimeout(() => reject(new Error(`${what}: no answer within ${ms} ms`)), ms);
  });
  promise.catch(() => {}); // an answer after the deadline is no longer awaited
  return Promise.race([promise, late]).finally(() => clearTimeout(timer));
}

/** `page.evaluate(fn, arg)` within [`CALL_MS`]. */
export const evaluate = (page, fn, arg, what = 'page.evaluate') => within(page.evaluate(fn, arg), CALL_MS, what);

/** The page's `window.dragteach.state()`. */
export const stateOf = (page) => evaluate(page, () => window.dragteach.state(), undefined, "the page's state()");

/** The parts of a state that say where a wait stands, for failure messages. */
export function brief(st) {
  if (!st) return 'no state yet';
  const faults = Object.entries(st.faults ?? {}).filter(([, v]) => v).map(([k]) => k);
  const p = st.position_m?.map((v) => v.toFixed(3)).join(',');
  const link = st.link
    ? ` link ${st.link.phase}, state ${st.link.state_age_ms?.toFixed(0)} ms old, ping ${st.link.rtt_ms?.toFixed(0)} ms`
    : '';
  const replay = st.replay ? ` replay ${st.replay.time_s.toFixed(1)}/${st.replay.duration_s.toFixed(1)} s` : '';
  return `mode ${st.mode}${replay}${st.recording ? ' recording' : ''}, faults [${faults}], at ${p}${link}`;
}

/**
 * Polls `page` until `pred(state)` holds and returns that state; past `timeoutMs` fails with
 * `what` and the last state seen.
 */
export async function until(page, pred, what, timeoutMs = 5000) {
  const deadline = Date.now() + timeoutMs;
  for (;;) {
    const st = await stateOf(page);
    if (st && pred(st)) return st;
    assert(Date.now() < deadline, `${what} within ${timeoutMs} ms: last seen ${brief(st)}`);
    await sleep(50);
  }
}

/**
 * Polls `probe` in the page until it returns `{ done: true }`; past `timeoutMs` fails with
 * `what` and the last `seen` it returned.
 */
export async function untilInPage(page, probe, arg, what, timeoutMs) {
  const deadline = Date.now() + timeoutMs;
  let last;
  for (;;) {
    try {
      last = await evaluate(page, probe, arg, what);
      if (last?.done) return last;
    } catch (e) {
      // A page still loading destroys its context: try again until the deadline.
      last = { seen: e.message };
    }
    assert(Date.now() < deadline, `${what} within ${timeoutMs} ms: last seen ${JSON.stringify(last?.seen)}`);
    await sleep(100);
  }
}

/** Mouse input, each event within [`CALL_MS`]. */
const mouse = (page) => ({
  move: (x, y) => within(page.mouse.move(x, y), CALL_MS, 'a mouse move'),
  down: () => within(page.mouse.down(), CALL_MS, 'a mouse press'),
  up: () => within(page.mouse.up(), CALL_MS, 'a mouse release'),
});

/**
 * Drags from the end effector by (dxM, dyM) metres of screen at the end effector (right,
 * up) per segment, each over `moveMs` of wall time however slowly the page answers, then
 * holds for `holdMs` while sampling (calling `onHold` once half way); releases unless
 * `release` is false. Returns the samples.
 */
export async function drag(page, segments, { moveMs = 800, holdMs = 2000, onHold, release = true } = {}) {
  const st = await stateOf(page);
  assert(st.ee_client_px && st.px_per_m, 'the end effector is on screen');
  const [x0, y0] = st.ee_client_px;
  const samples = [st];
  const m = mouse(page);
  await m.move(x0, y0);
  await m.down();
  let [x, y] = [x0, y0];
  for (const [dxM, dyM] of segments) {
    const [tx, ty] = [x + dxM * st.px_per_m, y - dyM * st.px_per_m];
    const start = Date.now();
    for (;;) {
      const f = Math.min(1, (Date.now() - start) / moveMs);
      await m.move(x + (tx - x) * f, y + (ty - y) * f);
      samples.push(await stateOf(page));
      if (f >= 1) break;
      await sleep(moveMs / 20);
    }
    [x, y] = [tx, ty];
  }
  const end = Date.now() + holdMs;
  let held = false;
  while (Date.now() < end) {
    await sleep(100);
    samples.push(await stateOf(page));
    if (onHold && !held && Date.now() > end - holdMs / 2) {
      held = true;
      await onHold();
    }
  }
  if (release) await m.up();
  return samples;
}

/** The worst distance from a recorded point (every 10th) to the nearest visited point. */
export function worstMiss(recordedSamples, visited) {
  let worst = 0;
  for (const s of recordedSamples.filter((_, i) => i % 10 === 0)) {
    const nearest = Math.min(...visited.map((v) => norm(sub(v, s.position_m))));
    worst = Math.max(worst, nearest);
  }
  return worst;
}

/** Runs `[name, fn]` pairs in order, each within [`TEST_MS`], printing each; returns [passed, failed]. */
export async function runTests(tests) {
  let passed = 0;
  let failed = 0;
  for (const [name, fn] of tests) {
    const t0 = Date.now();
    try {
      await within(fn(), TEST_MS, `the test "${name}"`);
      passed += 1;
      console.log(`ok   ${name} (${((Date.now() - t0) / 1000).toFixed(1)} s)`);
    } catch (e) {
      failed += 1;
      console.log(`FAIL ${name} (${((Date.now() - t0) / 1000).toFixed(1)} s)\n     ${e.message}`);
    }
  }
  return [passed, failed];
}
