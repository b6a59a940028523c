// End-to-end test of the page in headless Chromium: drag the end effector, compare W(q)
// with configuration optimization on and off, record and replay, e-stop, bad input, and the
// loop's timing. Usage: node drag_teach.mjs http://127.0.0.1:PORT/
// Set DRAGTEACH_E2E_WEBGPU=1 to run on WebGPU (SwiftShader Vulkan) instead of WebGL2.
import { chromium } from 'playwright-core';
import { join } from 'node:path';
import {
  artifacts, assert, brief, CALL_MS, chromiumArgs as args, dot, drag as dragOn, evaluate, norm, runTests,
  sleep, stateOf, sub, until, untilInPage, within, withinLimits, worstMiss,
} from './support.mjs';

const url = process.argv[2] ?? 'http://127.0.0.1:8080/';

const browser = await chromium.launch({ executablePath: '/usr/bin/chromium', args });
const viewport = { width: Number(process.env.DRAGTEACH_E2E_WIDTH ?? 1280), height: Number(process.env.DRAGTEACH_E2E_HEIGHT ?? 800) };
const page = await browser.newPage({ viewport });
page.setDefaultTimeout(CALL_MS);
const consoleErrors = [];
page.on('console', (m) => { if (m.type() === 'error') consoleErrors.push(m.text()); });
page.on('pageerror', (e) => consoleErrors.push(String(e)));

const state = () => stateOf(page);
const figures = {};
const drag = (segments, options) => dragOn(page, segments, options);

// Home drives the arm there (a smooth joint move): wait until it has arrived.
async function home() {
  await page.click('#home');
  await until(page, (s) => !s.homing, 'the arm arrives home', 20_000);
  await sleep(200);
}

// Waits until the page is ready or shows an error; returns what it showed.
async function started(p, what) {
  const { seen } = await untilInPage(p, () => {
    const d = window.dragteach;
    const seen = { ready: !!d?.ready, error: d?.error ?? null };
    return { done: seen.ready || !!seen.error, seen };
  }, null, what, 90_000);
  return seen;
}

const meanW = (samples) => samples.reduce((a, s) => a + s.w, 0) / samples.length;

// The mean colour of a 5×5 patch of a screenshot around (x, y) CSS pixels, decoded by the
// page itself (a canvas that draws the PNG), so no image library is needed here.
async function patchColour(png, x, y) {
  return page.evaluate(async ([b64, cx, cy]) => {
    const img = new Image();
    img.src = `data:image/png;base64,${b64}`;
    await img.decode();
    const c = document.createElement('canvas');
    c.width = img.width;
    c.height = img.height;
    const ctx = c.getContext('2d');
    ctx.drawImage(img, 0, 0);
    const scale = img.width / window.innerWidth;
    const d = ctx.getImageData(Math.round(cx * scale) - 2, Math.round(cy * scale) - 2, 5, 5).data;
    const sum = [0, 0, 0];
    for (let i = 0; i < d.length; i += 4) for (let k = 0; k < 3; k++) sum[k] += d[i + k];
    return sum.map((v) => v / 25);
  }, [png.toString('base64'), x, y]);
}

// Where a world point is in the viewport, CSS pixels.
async function clientPx(p) {
  return page.evaluate(([x, y, z]) => {
    const px = window.dragteach.handle.screen_px(x, y, z);
    const r = document.getElementById('canvas').getBoundingClientRect();
    return px ? [r.left + px[0], r.top + px[1]] : null;
  }, p);
}

// Two animation frames: what was set is drawn.
const frames = () => page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));

const tests = [
  ['the page starts and reports a backend', async () => {
    await page.goto(url, { waitUntil: 'domcontentloaded', timeout: 60_000 });
    const { error } = await started(page, 'the page starts');
    assert(!error, `the page shows an error: ${error}`);
    const backend = await evaluate(page, () => window.dragteach.backend);
    figures.backend = backend;
    assert(/WebGL2|WebGPU/.test(backend), `backend ${backend}`);
    const st = await state();
    assert(st.ready && st.q_rad.length === 4, 'state has four joints');
    assert(await page.isHidden('#loading'), 'the loading message is gone');
  }],

  ['dragging 10 cm to the right moves the end effector right, within the limits', async () => {
    const before = await state();
    const samples = await drag([[0.1, 0]], {
      onHold: () => page.screenshot({ path: join(artifacts, 'e2e-drag.png') }),
    });
    await sleep(500);
    const after = await state();
    const moved = sub(after.position_m, before.position_m);
    const along = dot(moved, before.camera_right);
    figures.drag_along_m = along;
    assert(along > 0.06, `moved ${(along * 100).toFixed(1)} cm along the screen's right (want > 6)`);
    const across = norm(moved.map((v, i) => v - along * before.camera_right[i]));
    assert(across < 0.03, `moved ${(across * 100).toFixed(1)} cm off the drag direction`);
    assert(samples.every(withinLimits), 'a joint left its limits');
    // The spring pulled along the drag, harder than the controller's 2 N deadband.
    const peak = Math.max(...samples.map((s) => dot(s.force_raw_n, before.camera_right)));
    assert(peak > 2, `the drag pulled with at most ${peak.toFixed(1)} N along it`);
    assert(norm(after.force_raw_n) === 0 && !after.dragging, 'released: no force');
  }],

  ['Home drives the arm back in a smooth move, not a jump', async () => {
    // Without the optimization the arm has no self-motion at rest once home.
    await evaluate(page, () => window.dragteach.controls.apply({ optimize: false }));
    const start = { q_rad: (await state()).home_rad };
    await drag([[0, 0.08]], { holdMs: 800 });
    const away = await state();
    assert(Math.max(...away.q_rad.map((q, i) => Math.abs(q - start.q_rad[i]))) > 0.05, 'dragged away first');
    await page.click('#home');
    await until(page, (s) => s.homing, 'the home move starts', 5000);
    const samples = [];
    for (let i = 0; i < 400; i++) {
      const st = await state();
      samples.push(st);
      if (!st.homing) break;
      await sleep(25);
    }
    const last = samples[samples.length - 1];
    assert(!last.homing, 'the move ended');
    assert(samples.filter((s) => s.homing).length >= 5, `the move lasted ${samples.length} samples: a jump?`);
    const miss = Math.max(...last.q_rad.map((q, i) => Math.abs(q - start.q_rad[i])));
    assert(miss < 0.01, `ended ${miss.toFixed(4)} rad from home`);
    const mid = samples[Math.floor(samples.length / 2)];
    const between = mid.q_rad.every((q, i) => {
      const [a, b] = [start.q_rad[i], away.q_rad[i]];
      return q >= Math.min(a, b) - 0.005 && q <= Math.max(a, b) + 0.005;
    });
    assert(between, 'half way, every joint is between where it was and home');
    await evaluate(page, () => window.dragteach.controls.apply({ optimize: true }));
  }],

  ['W(q) stays lower with configuration optimization on than off over the same drag', async () => {
    const run = async (optimize) => {
      // Switch first, then home: the switch is blended in, and each run starts alike.
      await evaluate(page, (o) => window.dragteach.controls.apply({ optimize: o }), optimize);
      await sleep(500);
      await home();
      const samples = await drag([[0.1, 0]], { holdMs: 2500 });
      assert(samples.every(withinLimits), 'a joint left its limits');
      return meanW(samples);
    };
    const on = await run(true);
    const off = await run(false);
    await evaluate(page, () => window.dragteach.controls.apply({ optimize: true }));
    figures.w_mean_on = on;
    figures.w_mean_off = off;
    // Lower by a clear margin (seen here: 4.31 against 4.43), not by rounding.
    assert(on < off - 0.02, `mean W with optimization ${on.toFixed(4)} vs without ${off.toFixed(4)}`);
  }],

  ['a recording replays near the recorded points', async () => {
    await home();
    await page.click('#record');
    await drag([[0.1, 0], [0, 0.06]], { holdMs: 1500 });
    await sleep(300);
    await page.click('#record');
    const rec = JSON.parse(await evaluate(page, () => window.dragteach.handle.recording_json()));
    assert(rec.samples.length > 100, `${rec.samples.length} samples recorded`);
    const stored = await evaluate(page, () => JSON.parse(localStorage.getItem('dragteach.recordings.v1')).length);
    assert(stored >= 1, 'the recording is kept in localStorage');
    await page.click('#trim');
    await home();
    await page.click('#replay');
    const visited = [];
    const first = await until(page, (s) => s.replay, 'the replay starts');
    // The replay lasts as long as the trimmed recording (speed 1).
    const deadline = Date.now() + first.replay.duration_s * 1000 + 10_000;
    for (;;) {
      const st = await state();
      visited.push(st.position_m);
      assert(withinLimits(st), 'a joint left its limits during the replay');
      if (!st.replay) break;
      assert(Date.now() < deadline, `the replay of ${first.replay.duration_s.toFixed(1)} s did not end: last seen ${brief(st)}`);
      await sleep(30);
    }
    const worst = worstMiss(rec.samples, visited);
    figures.replay_worst_miss_m = worst;
    assert(worst < 0.015, `the replay missed a recorded point by ${(worst * 100).toFixed(1)} cm`);
    const csv = await evaluate(page, () => window.dragteach.handle.recording_csv());
    assert(csv.startsWith('t_s,x_m,y_m,z_m'), 'CSV export has its header');
  }],

  ['a recording saves as MCAP and loads back from the file the same', async () => {
    const before = await evaluate(page, () => window.dragteach.handle.recording_json());
    assert(before, 'a recording to save');
    const [file] = await Promise.all([page.waitForEvent('download'), page.click('#save-mcap')]);
    assert(file.suggestedFilename() === 'dragteach-recording.mcap', `saved as ${file.suggestedFilename()}`);
    const chunks = [];
    for await (const chunk of await file.createReadStream()) chunks.push(chunk);
    const bytes = Buffer.concat(chunks);
    assert(bytes.subarray(0, 8).equals(Buffer.from([0x89, 0x4d, 0x43, 0x41, 0x50, 0x30, 0x0d, 0x0a])), 'the file starts with the MCAP magic');
    figures.recording_mcap_bytes = bytes.length;
    // Another recording is current meanwhile, so that the file's is seen to come back.
    await evaluate(page, () => window.dragteach.handle.load_recording(JSON.stringify({
      version: 1, name: 'other', samples: [
        { t_s: 0, q_rad: [0, 0.5, -0.5, 0.5], position_m: [0.4, 0, 0.3], force_n: [0, 0, 0] },
        { t_s: 0.1, q_rad: [0, 0.5, -0.5, 0.5], position_m: [0.4, 0, 0.3], force_n: [0, 0, 0] }],
    })));
    await page.setInputFiles('#load-json', { name: 'take.mcap', mimeType: 'application/octet-stream', buffer: bytes });
    await untilInPage(page, () => {
      const names = window.dragteach.teach.recordings();
      return { done: names[names.length - 1] === 'take', seen: names };
    }, null, 'the loaded file joins the list as "take"', 10_000);
    const after = await evaluate(page, () => window.dragteach.handle.recording_json());
    assert(after === before, 'the recording loaded from its MCAP file is not the one saved');
    const err = await evaluate(page, () => document.getElementById('teach-error').hidden);
    assert(err, 'the load showed an error');
  }],

  ['Esc stops the arm and Reset resumes', async () => {
    await home();
    await within(page.keyboard.press('Escape'), CALL_MS, 'the Escape key');
    await sleep(100);
    const stopped = await state();
    assert(stopped.estopped && stopped.mode === 'e_stopped', `mode ${stopped.mode}`);
    await drag([[0.1, 0]], { holdMs: 800 });
    const after = await state();
    assert(norm(sub(after.position_m, stopped.position_m)) < 0.002, 'the arm moved under e-stop');
    await page.click('#reset');
    await sleep(200);
    assert(!(await state()).estopped, 'reset clears the e-stop');
  }],

  ['bad parameters are refused with a reason and nothing moves', async () => {
    const before = await state();
    const replies = await evaluate(page, () => {
      const h = window.dragteach.handle;
      const attempt = (p) => { try { h.set_params(p); return 'accepted'; } catch (e) { return e.message; } };
      return [
        attempt({ ...h.params(), kp_per_s: NaN }),
        attempt({ ...h.params(), bogus: 1 }),
        (() => { try { h.load_recording('{"broken'); return 'accepted'; } catch (e) { return e.message; } })(),
      ];
    });
    assert(/kp_per_s/.test(replies[0]), `NaN gain: ${replies[0]}`);
    assert(/bogus/.test(replies[1]), `unknown field: ${replies[1]}`);
    assert(/not a recording/.test(replies[2]), `broken JSON: ${replies[2]}`);
    await sleep(300);
    const after = await state();
    assert(norm(sub(after.position_m, before.position_m)) < 1e-3, 'the arm moved');
  }],

  ['each frame runs the ticks its wall time requires (1 kHz), at most 100', async () => {
    await sleep(2500);
    const stats = await evaluate(page, () => window.dragteach.frameStats());
    Object.assign(figures, stats);
    assert(stats.frames >= 60, `only ${stats.frames} frames measured`);
    // 1 ms ticks: as many per frame as its milliseconds, unless the frame is longer than
    // the 100-tick cap (then the simulation runs slower than the wall clock).
    const expected = Math.min(100, stats.frame_interval_ms);
    const ratio = stats.ticks_per_frame / expected;
    assert(ratio > 0.9 && ratio < 1.1, `ticks per frame ${stats.ticks_per_frame.toFixed(1)} for ${stats.frame_interval_ms.toFixed(1)} ms frames (want ${expected.toFixed(1)})`);
    figures.wasm_controller_tick_median_us = await evaluate(page, () => window.dragteach.benchController(20000));
    await page.screenshot({ path: join(artifacts, 'e2e-page.png') });
  }],

  ['on a phone held upright the arm is in view and a finger drags it', async () => {
    const phone = await browser.newPage({ viewport: { width: 390, height: 844 }, hasTouch: true, isMobile: true, deviceScaleFactor: 2 });
    try {
      phone.on('pageerror', (e) => consoleErrors.push(String(e)));
      phone.setDefaultTimeout(CALL_MS);
      await phone.goto(url);
      const { error } = await started(phone, 'the page starts on the phone');
      assert(!error, `the page shows an error: ${error}`);
      const st = await stateOf(phone);
      const box = await evaluate(phone, () => document.getElementById('canvas').getBoundingClientRect().toJSON());
      const [x, y] = st.ee_client_px;
      assert(x > box.left + 10 && x < box.right - 10 && y > box.top + 10 && y < box.bottom - 10,
        `the end effector at ${x.toFixed(0)},${y.toFixed(0)} is outside the view ${JSON.stringify(box)}`);
      await phone.screenshot({ path: join(artifacts, 'e2e-phone.png') });
      const cdp = await phone.context().newCDPSession(phone);
      const touch = (type, px, py) => within(cdp.send('Input.dispatchTouchEvent', {
        type, touchPoints: type === 'touchEnd' ? [] : [{ x: px, y: py, id: 1 }],
      }), CALL_MS, `a ${type}`);
      const dx = 0.06 * st.px_per_m;
      await touch('touchStart', x, y);
      for (let i = 1; i <= 20; i++) {
        await touch('touchMove', x + (dx * i) / 20, y);
        await sleep(40);
      }
      await sleep(1500);
      await touch('touchEnd');
      const after = await stateOf(phone);
      const along = dot(sub(after.position_m, st.position_m), st.camera_right);
      figures.touch_drag_along_m = along;
      assert(along > 0.03, `a 6 cm finger drag moved the end effector ${(along * 100).toFixed(1)} cm along it`);
    } finally {
      await within(phone.close(), CALL_MS, "closing the phone page");
    }
  }],

  ['without WebGPU and WebGL2 the page says so', async () => {
    const bare = await chromium.launch({
      executablePath: '/usr/bin/chromium',
      args: [...args.filter((a) => !a.includes('webgpu')), '--disable-3d-apis'],
    });
    try {
      const p = await bare.newPage();
      p.setDefaultTimeout(CALL_MS);
      await p.goto(url);
      await untilInPage(p, () => {
        const d = window.dragteach;
        return { done: !!d?.error, seen: { ready: !!d?.ready, error: d?.error ?? null } };
      }, null, 'the page reports that it cannot draw', 60_000);
      const text = await p.textContent('#error');
      assert(/neither WebGPU nor WebGL2|no graphics adapter/.test(text), `message: ${text}`);
      assert(await p.isVisible('#error'), 'the message is visible');
      assert(await evaluate(p, () => !window.dragteach.ready), 'not ready');
    } finally {
      await within(bare.close(), CALL_MS, "closing the second browser");
    }
  }],

  ['the sliders stop at the safety ceilings and floors; a set past one is refused, naming it', async () => {
    const ranges = await page.evaluate(() => window.dragteach.handle.param_ranges());
    const range = (name) => ranges.find((r) => r.name === name);
    const slider = (key) => page.$eval(`input[data-key="${key}"]`, (i) => ({ min: Number(i.min), max: Number(i.max) }));
    const speed = range('speed_cap_m_per_s');
    assert(speed.ceiling === 0.25, `the default speed ceiling is ${speed.ceiling}`);
    assert((await slider('speed_cap_m_per_s')).max === speed.ceiling, 'the speed-cap slider stops at the ceiling');
    const ka = range('admittance_m_per_n_s');
    assert((await slider('admittance_m_per_n_s')).max === ka.ceiling, 'the admittance slider stops at the ceiling');
    const deadband = range('deadband_n');
    assert((await slider('deadband_n')).min === deadband.floor, 'the deadband slider stops at the floor');
    // Pushed to its ends, the slider sets its floor, then the ceiling and no more.
    await page.focus('input[data-key="speed_cap_m_per_s"]');
    await page.keyboard.press('Home');
    const low = await page.evaluate(() => window.dragteach.handle.params());
    assert(low.speed_cap_m_per_s === (await slider('speed_cap_m_per_s')).min, `at its start the slider set ${low.speed_cap_m_per_s}`);
    await page.keyboard.press('End');
    const p = await page.evaluate(() => window.dragteach.handle.params());
    assert(p.speed_cap_m_per_s === speed.ceiling, `at its end the slider set ${p.speed_cap_m_per_s}`);
    assert(await page.isHidden('#params-error'), 'no error at the ceiling');
    // Past it, as a script or an old saved set would ask: refused, with the field and its ceiling.
    await page.evaluate(() => window.dragteach.controls.apply({ speed_cap_m_per_s: 0.5 }));
    const message = await page.textContent('#params-error');
    assert(await page.isVisible('#params-error'), 'the refusal is shown');
    assert(/speed_cap_m_per_s/.test(message) && /0\.25/.test(message), `message: ${message}`);
    const after = await page.evaluate(() => window.dragteach.handle.params());
    assert(after.speed_cap_m_per_s === speed.ceiling, 'nothing changed');
    figures.speed_ceiling_message = message;
    await page.evaluate(() => window.dragteach.controls.apply({}));
    await page.evaluate(() => document.activeElement?.blur());
  }],

  ['the page ticks at the period its parameters set', async () => {
    // Ticks per wall second over 2 s of frames, counted by the page (the ticks of every
    // frame, and of the timer that runs them when frames come late). A frame later than the
    // 100 ms a frame may run drops the time past it (the simulation then runs slower than the
    // wall clock, by design): that time, which the state counts, is not wall time the ticks
    // owed.
    const rate = () => page.evaluate(() => new Promise((resolve) => {
      let frames = 0;
      const t0 = performance.now();
      const ticks0 = window.dragteach.ticks;
      const dropped0 = window.dragteach.lastState.dropped_s;
      const step = () => {
        frames += 1;
        const wall = performance.now() - t0;
        if (wall < 2000) requestAnimationFrame(step);
        else {
          const ticks = window.dragteach.ticks - ticks0;
          const dropped_ms = 1000 * (window.dragteach.lastState.dropped_s - dropped0);
          resolve({ ticks_per_s: (1000 * ticks) / (wall - dropped_ms), frame_ms: wall / frames, dropped_ms });
        }
      };
      requestAnimationFrame(step);
    }));
    await page.evaluate(() => window.dragteach.controls.apply({ period_s: 0.005 }));
    await sleep(300);
    const slow = await rate();
    await page.evaluate(() => window.dragteach.controls.apply({ period_s: 0.001 }));
    await sleep(300);
    const fast = await rate();
    figures.ticks_per_s_at_5ms = slow.ticks_per_s;
    figures.ticks_per_s_at_1ms = fast.ticks_per_s;
    figures.tick_rate_dropped_ms = [slow.dropped_ms, fast.dropped_ms];
    // Frames shorter than the 100 ms a frame may run: the tick rate is 1 / period_s.
    assert(slow.frame_ms < 90 && fast.frame_ms < 90, `frames of ${slow.frame_ms.toFixed(0)} / ${fast.frame_ms.toFixed(0)} ms`);
    assert(Math.abs(slow.ticks_per_s / 200 - 1) < 0.1, `at 5 ms: ${slow.ticks_per_s.toFixed(0)} ticks/s (want 200)`);
    assert(Math.abs(fast.ticks_per_s / 1000 - 1) < 0.1, `at 1 ms: ${fast.ticks_per_s.toFixed(0)} ticks/s (want 1000)`);
  }],

  ['dragging hard shows which envelope limit bound and the self-motion', async () => {
    await home();
    const seen = { bound: new Set(), optimizing: false, badges: new Set() };
    const look = async () => {
      const badges = await page.$$eval('#ro-envelope .badge', (bs) => bs.map((b) => b.dataset.name));
      badges.forEach((b) => seen.badges.add(b));
    };
    const samples = await drag([[0.45, 0.25]], { holdMs: 1500, onHold: look });
    for (const st of samples) {
      st.bound.forEach((b) => seen.bound.add(b));
      seen.optimizing ||= st.optimizing;
    }
    await look();
    figures.bound_while_dragging_hard = [...seen.bound];
    assert(seen.optimizing, 'the self-motion never showed while the hand guided');
    assert(seen.bound.size > 0, 'no envelope limit bound in a hard pull');
    assert(seen.badges.size > 0, 'no badge was shown');
    // At rest again: nothing binds, and the badges go.
    await sleep(1500);
    const rest = await state();
    assert(rest.bound.length === 0 && !rest.optimizing, `at rest: ${JSON.stringify([rest.bound, rest.optimizing])}`);
    assert((await page.$$('#ro-envelope .badge')).length === 0, 'the badges stay after the drag');
  }],

  ['a keep-out box and a floor are drawn translucent; the page alone refuses looser limits', async () => {
    await home();
    const centre = [0.5, -0.2, 0.2];
    const at = await clientPx(centre);
    assert(at, 'the box centre is in view');
    const before = await patchColour(await page.screenshot(), ...at);
    const fitted = await page.evaluate(() => window.dragteach.controls.loadSafety(JSON.stringify({
      zones: [
        { name: 'fixture', kind: 'keep_out', min_m: [0.4, -0.3, 0.0], max_m: [0.6, -0.1, 0.25] },
        { name: 'table', kind: 'floor', z_m: 0.03 },
      ],
    })));
    assert(Array.isArray(fitted), `the configuration was refused: ${await page.textContent('#params-error')}`);
    await frames();
    const st = await state();
    assert(st.zones === 2, `${st.zones} zones in force`);
    assert(/keep-out/.test(await page.textContent('#safety-status')), 'the panel names the zones');
    const shot = await page.screenshot({ path: join(artifacts, 'e2e-zones.png') });
    const after = await patchColour(shot, ...at);
    const redness = (c) => c[0] - (c[1] + c[2]) / 2;
    figures.zone_patch_before = before.map(Math.round);
    figures.zone_patch_after = after.map(Math.round);
    assert(redness(after) > redness(before) + 20, `the box is not drawn: ${before} → ${after}`);
    assert(after[1] > 60, `the box hides what is behind it: ${after}`);
    // A configuration looser than the default is refused, naming the field; the zones stay.
    const loose = await page.evaluate(() => window.dragteach.controls.loadSafety('{"ceilings": {"speed_cap_m_per_s": 0.5}}'));
    assert(loose === null, 'a looser ceiling was taken');
    assert(/ceilings\.speed_cap_m_per_s/.test(await page.textContent('#params-error')), 'the refusal names the field');
    assert((await state()).zones === 2, 'the zones stay after a refusal');
    // Back to the default: no zones drawn.
    await page.evaluate(() => window.dragteach.controls.loadSafety('{}'));
    await frames();
    const cleared = await patchColour(await page.screenshot(), ...at);
    assert(Math.abs(redness(cleared) - redness(before)) < 10, `the box is still drawn: ${cleared}`);
  }],

  ['no errors in the console', async () => {
    assert(consoleErrors.length === 0, consoleErrors.join('\n'));
  }],
];

const [passed, failed] = await runTests(tests);
await page.screenshot({ path: join(artifacts, 'e2e-final.png') }).catch(() => {});
await within(browser.close(), CALL_MS, "closing the browser").catch((e) => console.log(`note: ${e.message}`));
console.log(`figures ${JSON.stringify(figures)}`);
console.log(`${passed} passed, ${failed} failed`);
process.exit(failed === 0 ? 0 : 1);
