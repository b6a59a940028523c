// What the browser end-to-end tests share: Chromium's flags, small vector helpers, the
// drag gesture and the test runner.
import { mkdirSync } from 'node:fs';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';

const here = dirname(fileURLToPath(import.meta.url));
/** Screenshots go here (gitignored). */
export const artifacts = join(here, '..', 'artifacts');
mkdirSync(artifacts, { recursive: true });

/** Headless Chromium as root, SwiftShader for WebGL2 (and WebGPU when asked). */
export const chromiumArgs = [
  '--no-sandbox', '--disable-dev-shm-usage', '--disable-background-networking',
  '--disable-component-update', '--disable-sync', '--no-first-run',
  '--enable-unsafe-swiftshader',
];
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

/** The page's `window.dragteach.state()`. */
export const stateOf = (page) => page.evaluate(() => window.dragteach.state());

/**
 * Drags from the end effector by (dxM, dyM) metres of screen at the end effector (right,
 * up) per segment, over `moveMs` each, then holds for `holdMs` while sampling (calling
 * `onHold` once half way); releases unless `release` is false. Returns the samples.
 */
export async function drag(page, segments, { moveMs = 800, holdMs = 2000, onHold, release = true } = {}) {
  const st = await stateOf(page);
  assert(st.ee_client_px && st.px_per_m, 'the end effector is on screen');
  const [x0, y0] = st.ee_client_px;
  const samples = [st];
  await page.mouse.move(x0, y0);
  await page.mouse.down();
  let [x, y] = [x0, y0];
  for (const [dxM, dyM] of segments) {
    const [tx, ty] = [x + dxM * st.px_per_m, y - dyM * st.px_per_m];
    const steps = 20;
    for (let i = 1; i <= steps; i++) {
      await page.mouse.move(x + ((tx - x) * i) / steps, y + ((ty - y) * i) / steps);
      await sleep(moveMs / steps);
      samples.push(await stateOf(page));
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
  if (release) await page.mouse.up();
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

/** Runs `[name, fn]` pairs in order, printing each; returns [passed, failed]. */
export async function runTests(tests) {
  let passed = 0;
  let failed = 0;
  for (const [name, fn] of tests) {
    try {
      await fn();
      passed += 1;
      console.log(`ok   ${name}`);
    } catch (e) {
      failed += 1;
      console.log(`FAIL ${name}\n     ${e.message}`);
    }
  }
  return [passed, failed];
}
