// End-to-end test of the teach program in headless Chromium: waypoints taught by dragging
// the arm and added by the button and the space bar, one edited in the list, bad input
// refused with nothing lost, the program run on the page's arm (through the controller's
// envelope) and stepped waypoint by waypoint, judged on the arm's state; the time to check
// and time a 100-waypoint program in this browser, printed.
// Usage: node program.mjs http://127.0.0.1:PORT/
import { chromium } from 'playwright-core';
import { join } from 'node:path';
import {
  artifacts, assert, CALL_MS, chromiumArgs as args, drag as dragOn, evaluate, norm, runTests,
  sleep, stateOf, sub, until, untilInPage, within, withinLimits,
} from './support.mjs';

const url = process.argv[2] ?? 'http://127.0.0.1:8080/';

const browser = await chromium.launch({ executablePath: '/usr/bin/chromium', args });
const page = await browser.newPage({ viewport: { width: 1280, height: 900 } });
page.setDefaultTimeout(CALL_MS);
const consoleErrors = [];
page.on('console', (m) => { if (m.type() === 'error') consoleErrors.push(m.text()); });
page.on('pageerror', (e) => consoleErrors.push(String(e)));

const state = () => stateOf(page);
const figures = {};
const view = () => evaluate(page, () => window.dragteach.handle.program(), undefined, 'the program');
/** The waypoint (from 0) the edit gave a straight line. */
let lineTo = -1;
const maxAbs = (a, b) => Math.max(...a.map((v, i) => Math.abs(v - b[i])));

// Lets the arm come to rest after a drag: its tool still for a few frames.
async function settled() {
  let last = (await state()).position_m;
  for (let i = 0; i < 60; i++) {
    await sleep(150);
    const p = (await state()).position_m;
    if (norm(sub(p, last)) < 2e-5) return;
    last = p;
  }
  throw new Error('the arm did not come to rest');
}

/** Adds a waypoint by `how` and checks it holds the arm's pose and joints as they were. */
async function addWaypoint(how) {
  await settled();
  const before = await state();
  const count = before.program.waypoints;
  if (how === 'button') await page.click('#add-waypoint');
  else await within(page.keyboard.press('Space'), CALL_MS, 'the space bar');
  const after = await until(page, (s) => s.program.waypoints === count + 1, `a waypoint added by ${how}`);
  const w = (await view()).program.waypoints[after.program.selected];
  assert(maxAbs(w.q_rad, before.q_rad) < 1e-3, `the waypoint's joints ${w.q_rad} are not the arm's ${before.q_rad}`);
  assert(norm(sub(w.position_m, before.position_m)) < 1e-3, 'the waypoint is not where the tool was');
}

const tests = [
  ['the page starts', async () => {
    await page.goto(url, { waitUntil: 'domcontentloaded', timeout: 60_000 });
    const { seen } = await untilInPage(page, () => {
      const d = window.dragteach;
      return { done: !!d?.ready || !!d?.error, seen: { ready: !!d?.ready, error: d?.error ?? null } };
    }, null, 'the page starts', 90_000);
    assert(seen.ready, `the page failed: ${seen.error}`);
  }],

  ['four waypoints taught by dragging, added by the button and the space bar', async () => {
    await addWaypoint('button');
    await dragOn(page, [[0.12, 0.05]], { holdMs: 1500 });
    await addWaypoint('space');
    await dragOn(page, [[0.0, -0.12]], { holdMs: 1500 });
    await addWaypoint('space');
    await dragOn(page, [[-0.1, 0.04]], { holdMs: 1500 });
    await addWaypoint('button');
    const v = await view();
    assert(v.program.waypoints.length === 4, `${v.program.waypoints.length} waypoints`);
    const gaps = v.program.waypoints.slice(1).map((w, i) => norm(sub(w.position_m, v.program.waypoints[i].position_m)));
    assert(gaps.every((g) => g > 0.05), `the drags did not move the arm between waypoints: ${gaps}`);
    assert((await page.$$('#waypoints li')).length === 4, 'the list shows four rows');
  }],

  ['a waypoint is moved by dragging its ghost\'s tool; another\'s elbow slides on the self-motion', async () => {
    // Select waypoint 2 and drag its tool 50 px to the right on the canvas.
    await page.click('#waypoints li[data-index="1"] .wp-index');
    await until(page, (s) => s.program.selected === 1, 'waypoint 2 selected');
    const before = (await view()).program.waypoints[1];
    const at = await evaluate(page, (p) => {
      const px = window.dragteach.handle.screen_px(p[0], p[1], p[2]);
      const r = document.getElementById('canvas').getBoundingClientRect();
      return px ? [r.left + px[0], r.top + px[1]] : null;
    }, before.position_m);
    assert(at, 'the waypoint is on screen');
    await within(page.mouse.move(at[0], at[1]), CALL_MS, 'a mouse move');
    await within(page.mouse.down(), CALL_MS, 'a mouse press');
    for (let i = 1; i <= 10; i++) {
      await within(page.mouse.move(at[0] + 5 * i, at[1]), CALL_MS, 'a mouse move');
      await sleep(30);
    }
    // The ghost follows by the arm's spring, as the arm would: held, it comes to the cursor.
    const trailing = norm(sub((await view()).program.waypoints[1].position_m, before.position_m));
    await sleep(1000);
    await within(page.mouse.up(), CALL_MS, 'a mouse release');
    const moved = (await view()).program.waypoints[1];
    const shift = norm(sub(moved.position_m, before.position_m));
    figures.ghost_drag_m = +shift.toFixed(4);
    figures.ghost_drag_trailing_m = +trailing.toFixed(4);
    assert(shift > 0.01, `the waypoint moved ${shift} m`);
    await sleep(300);
    const kept = (await view()).program.waypoints[1];
    assert(maxAbs(kept.q_rad, moved.q_rad) === 0, 'the waypoint moved on after the release');
    // The self-motion view follows the dragged waypoint: its current point is the new joints.
    await untilInPage(page, (q) => {
      const c = window.dragteach.program.selfMotion();
      const at = c?.points[c.current]?.q_rad ?? [];
      const off = Math.max(...q.map((v, i) => Math.abs(v - (at[i] ?? Infinity))));
      return { done: off < 1e-6, seen: off };
    }, moved.q_rad, 'the self-motion curve through the dragged waypoint', 5000);
    assert(Math.sign(moved.q_rad[2]) === Math.sign(before.q_rad[2]), 'the elbow flipped');
    assert(!(await state()).dragging, 'the press dragged the arm instead');
    // Waypoint 3: its self-motion curve; a press at the least W gives it that elbow.
    await page.click('#waypoints li[data-index="2"] .wp-index');
    await until(page, (s) => s.program.selected === 2, 'waypoint 3 selected');
    await sleep(300);
    const curve = await evaluate(page, () => window.dragteach.program.selfMotion());
    assert(curve && curve.points.length > 10, 'no self-motion curve');
    const w3 = (await view()).program.waypoints[2];
    const target = curve.points[curve.optimum];
    assert(curve.optimum !== curve.current, 'the waypoint is already at the least W');
    // In view, wherever the panel's length puts it.
    await page.$eval('#self-motion', (c) => c.scrollIntoView({ block: 'center' }));
    const box = await page.$eval('#self-motion', (c) => {
      const r = c.getBoundingClientRect();
      return { left: r.left, top: r.top, width: r.width, height: r.height, cw: c.width };
    });
    const pts = curve.points;
    const s0 = pts[0].s_rad;
    const s1 = pts[pts.length - 1].s_rad;
    const xCanvas = 6 + ((target.s_rad - s0) / (s1 - s0)) * (box.cw - 12);
    await page.mouse.click(box.left + xCanvas * (box.width / box.cw), box.top + box.height / 2);
    const slid = (await view()).program.waypoints[2];
    assert(maxAbs(slid.q_rad, target.q_rad) < 1e-9, `the waypoint took ${slid.q_rad}, not ${target.q_rad}`);
    assert(norm(sub(slid.position_m, w3.position_m)) < 1e-4, 'the tool moved when the elbow slid');
    assert(maxAbs(slid.q_rad, w3.q_rad) > 0.05, 'the joints did not change');
    figures.elbow_slide_w = [+curve.points[curve.current].w.toFixed(3), +target.w.toFixed(3)];
    // Waypoint 4: its elbow dragged in the 3-D view, round half a circle from where it was. The
    // joints change along the self-motion, the tool stays, and the W of each choice shows
    // on the self-motion view as it slides.
    await page.click('#waypoints li[data-index="3"] .wp-index');
    await until(page, (s) => s.program.selected === 3, 'waypoint 4 selected');
    const w4 = (await view()).program.waypoints[3];
    const elbowAt = await evaluate(page, () => {
      const e = window.dragteach.handle.selected_elbow_m();
      const px = e && window.dragteach.handle.screen_px(e[0], e[1], e[2]);
      const r = document.getElementById('canvas').getBoundingClientRect();
      return px ? [r.left + px[0], r.top + px[1]] : null;
    });
    assert(elbowAt, 'waypoint 4 has an elbow on screen');
    const armBefore = (await state()).position_m;
    await within(page.mouse.move(elbowAt[0], elbowAt[1]), CALL_MS, 'a mouse move');
    await within(page.mouse.down(), CALL_MS, 'a mouse press');
    const wsShown = new Set();
    for (let i = 1; i <= 16; i++) {
      const a = (i / 16) * Math.PI;
      await within(page.mouse.move(elbowAt[0] + 70 * Math.sin(a), elbowAt[1] - 70 * (1 - Math.cos(a)) / 2), CALL_MS, 'a mouse move');
      await sleep(120);
      const c = await evaluate(page, () => window.dragteach.program.selfMotion());
      if (c) wsShown.add(c.points[c.current].w.toFixed(4));
    }
    const mid = (await view()).program.waypoints[3];
    await within(page.mouse.up(), CALL_MS, 'a mouse release');
    const elbowSlid = (await view()).program.waypoints[3];
    assert(maxAbs(elbowSlid.q_rad, mid.q_rad) === 0, 'the waypoint moved on after the release');
    const slidBy = maxAbs(elbowSlid.q_rad, w4.q_rad);
    figures.elbow_drag = { joints_rad: +slidBy.toFixed(3), w_shown: wsShown.size };
    assert(slidBy > 0.02, `the elbow's drag changed the joints by ${slidBy} rad`);
    assert(norm(sub(elbowSlid.position_m, w4.position_m)) < 2e-4, 'the tool moved when the elbow was dragged');
    assert(wsShown.size >= 3, `the self-motion view showed ${wsShown.size} W values during the drag`);
    const armAfter = (await state()).position_m;
    assert(norm(sub(armAfter, armBefore)) < 1e-3, 'dragging the elbow moved the arm');
    assert(!(await state()).dragging, 'the press dragged the arm instead');
  }],

  ['a waypoint is edited in the list; bad input is refused and nothing is lost', async () => {
    const row = (i) => `#waypoints li[data-index="${i}"]`;
    // The straight line goes to the first waypoint taught on the same elbow as the one
    // before it (a line between two elbows is refused, rightly).
    const wps = (await view()).program.waypoints;
    const k = wps.findIndex((w, i) => i > 0 && Math.sign(w.q_rad[2]) === Math.sign(wps[i - 1].q_rad[2]));
    assert(k > 0, `no two waypoints in a row on one elbow: ${wps.map((w) => w.q_rad[2].toFixed(2))}`);
    figures.line_to_waypoint = k + 1;
    lineTo = k;
    await page.selectOption(`${row(k)} select`, 'line');
    await page.fill(`${row(k)} input[data-field="speed"]`, '0.8');
    await page.press(`${row(k)} input[data-field="speed"]`, 'Enter');
    await page.fill(`${row(0)} .wp-name`, 'start');
    await page.press(`${row(0)} .wp-name`, 'Enter');
    let v = await view();
    assert(v.program.waypoints[k].motion === 'line' && v.program.waypoints[k].speed === 0.8, JSON.stringify(v.program.waypoints[k]));
    assert(v.program.waypoints[0].name === 'start', `renamed: ${v.program.waypoints[0].name}`);
    // A speed out of range: refused with the field named, the old value kept.
    await page.fill(`${row(k)} input[data-field="speed"]`, '7');
    await page.press(`${row(k)} input[data-field="speed"]`, 'Enter');
    assert(/speed/.test(await page.textContent('#program-error')), 'the refusal names the field');
    v = await view();
    assert(v.program.waypoints[k].speed === 0.8, `the speed became ${v.program.waypoints[k].speed}`);
    // Duplicated, then deleted: back to four.
    await page.click(`${row(3)} button[title="duplicate"]`);
    assert((await view()).program.waypoints.length === 5, 'duplicated');
    await page.click(`${row(4)} button[title="delete"]`);
    const saved = await evaluate(page, () => window.dragteach.handle.program_json());
    // A broken file: refused with the reason, the program stays.
    await evaluate(page, (t) => window.dragteach.program.load(t), saved.slice(0, saved.length / 2));
    assert(/not a program/.test(await page.textContent('#program-error')), 'the broken file is refused with its reason');
    const kept = await evaluate(page, () => window.dragteach.handle.program_json());
    assert(kept === saved, 'the broken file changed the program');
    // The saved program loads back as it was.
    await evaluate(page, (t) => window.dragteach.program.load(t), saved);
    assert((await evaluate(page, () => window.dragteach.handle.program_json())) === saved, 'the saved program does not load back');
  }],

  ['the program runs on the page\'s arm through the controller', async () => {
    await dragOn(page, [[0.05, 0.08]], { holdMs: 800 });
    await settled();
    await page.click('#program-check');
    let v = await view();
    if (v.outcome === 'refused') {
      // Only the straight line can be refused (a singularity or a fast turn of the elbow
      // on it, after the elbow slid): the reason shows under its waypoint, in red; as a
      // joint motion the program passes.
      assert(v.issues.every((i) => i.waypoint === lineTo && i.part === 'segment'), `refused: ${JSON.stringify(v.issues)}`);
      const row = `#waypoints li[data-index="${lineTo}"]`;
      assert(await page.$eval(row, (li) => li.classList.contains('refused')), 'the refused waypoint is not marked');
      const shown = await page.textContent(`${row} .wp-issue`);
      assert(shown && shown.includes(v.issues[0].message), `the reason is not shown: ${shown}`);
      figures.line_refused = v.issues[0].message;
      await page.selectOption(`${row} select`, 'joint');
      await page.click('#program-check');
      v = await view();
    }
    assert(v.outcome === 'planned', `refused: ${JSON.stringify(v.issues)}`);
    figures.duration_s = v.duration_s;
    // The timeline's profile: from rest, moving, under the tool speed cap.
    const speeds = v.timeline.map((p) => p.speed_m_per_s);
    const cap = (await evaluate(page, () => window.dragteach.handle.params())).speed_cap_m_per_s;
    assert(speeds.length > 100 && speeds[0] < 1e-6 && Math.max(...speeds) > 0.01, 'the timeline has no motion');
    assert(Math.max(...speeds) <= cap * 1.001, `the planned tool speed ${Math.max(...speeds)} passes the cap ${cap}`);
    await page.click('#program-run');
    const samples = [];
    let st = await state();
    const deadline = Date.now() + 60_000;
    while (!st.program.run || st.program.running) {
      samples.push(st);
      assert(Date.now() < deadline, `the run did not end: ${JSON.stringify(st.program.run)}`);
      await sleep(40);
      st = await state();
    }
    assert(st.program.run.phase === 'done', `the run ended ${st.program.run.phase} (${st.program.run.stopped})`);
    assert(samples.some((s) => s.mode === 'moving'), 'the controller never followed the run');
    assert(samples.every(withinLimits), 'a joint left its limits');
    await sleep(300);
    const last = v.program.waypoints[3];
    const end = await state();
    const miss = norm(sub(end.position_m, last.position_m));
    const dq = maxAbs(end.q_rad, last.q_rad);
    figures.run_end_miss_mm = 1e3 * miss;
    figures.run_end_joint_error_rad = dq;
    assert(miss < 1e-3 && dq < 0.01, `the run ended ${miss} m and ${dq} rad from the last waypoint`);
    assert(end.mode === 'guiding', `handed back: ${end.mode}`);
    // The timeline under the program shows what the run did: its tool speed (within the
    // cap), W and the hand force (none: nobody touched it), over the program's whole clock.
    const trace = await evaluate(page, () => window.dragteach.program.trace());
    assert(trace.length > 20, `${trace.length} points traced`);
    const tracedTo = trace[trace.length - 1].t_s;
    assert(tracedTo >= v.duration_s - 0.1, `traced to ${tracedTo} s of ${v.duration_s} s`);
    const tracedSpeed = Math.max(...trace.map((p) => p.speed_m_per_s));
    figures.run_trace = { points: trace.length, max_speed_m_per_s: +tracedSpeed.toFixed(4), max_force_n: Math.max(...trace.map((p) => p.force_n)) };
    assert(tracedSpeed > 0.01 && tracedSpeed <= cap * 1.001, `the traced tool speed ${tracedSpeed} against the cap ${cap}`);
    assert(trace.every((p) => p.force_n < 0.5 && Number.isFinite(p.w)), 'a hand force on the trace of an untouched run');
    // The command stream itself, judged tick by tick in the page as it left the controller.
    const stream = await evaluate(page, () => window.dragteach.handle.program_stream());
    const period = (await evaluate(page, () => window.dragteach.handle.params())).period_s;
    assert(stream && stream.commands > 0.9 * v.duration_s / period, `the stream was judged: ${JSON.stringify(stream)}`);
    for (const k of ['worst_joint_speed_ratio', 'worst_joint_acceleration_ratio', 'worst_joint_jerk_ratio', 'worst_cap_ratio']) {
      assert(stream[k] <= 1 + 1e-9, `${k} ${stream[k]} over its limit`);
    }
    assert(stream.joint_limit_violations === 0 && stream.zone_violations === 0, `limits or zones: ${JSON.stringify(stream)}`);
    figures.run_stream = Object.fromEntries(Object.entries(stream).map(([k, x]) => [k, Number.isInteger(x) ? x : +x.toFixed(4)]));
    await page.screenshot({ path: join(artifacts, 'e2e-program.png') });
  }],

  ['stepped, the arm rests at every waypoint within 1 mm and 0.01 rad of it as taught', async () => {
    await dragOn(page, [[-0.06, 0.06]], { holdMs: 800 });
    await settled();
    const v = await view();
    await page.click('#program-run');
    const misses = [];
    for (let k = 0; k < v.program.waypoints.length; k++) {
      await page.click('#program-step');
      const st = await until(page, (s) => s.program.run && (s.program.run.phase === 'paused' || s.program.run.phase === 'done')
        && s.program.run.waypoint === k, `the step to waypoint ${k + 1}`, 30_000);
      await sleep(200);
      const at = await state();
      const w = v.program.waypoints[k];
      const miss = norm(sub(at.position_m, w.position_m));
      const dq = maxAbs(at.q_rad, w.q_rad);
      misses.push([+(1e3 * miss).toFixed(3), +dq.toFixed(5)]);
      assert(miss < 1e-3, `waypoint ${k + 1}: the tool rests ${(1e3 * miss).toFixed(2)} mm away (${st.program.run.phase})`);
      assert(dq < 0.01, `waypoint ${k + 1}: the joints are ${dq} rad from the taught ones`);
    }
    figures.step_misses_mm_rad = misses;
    await until(page, (s) => !s.program.running, 'the run ends at the last waypoint', 10_000)
      .catch(async () => { await page.click('#program-run'); });
  }],

  ['a 100-waypoint program is checked and timed in this browser', async () => {
    // The page keeps rendering beside it on two cores: a median of many.
    const PLAN_REPEATS = 31;
    const ms = await evaluate(page, (r) => window.dragteach.benchPlan(100, r), PLAN_REPEATS, 'the planning benchmark');
    figures.plan_100_waypoints_ms = +ms.toFixed(2);
    console.log(`plan 100 waypoints in the browser: median ${ms.toFixed(2)} ms of ${PLAN_REPEATS} (target < 5 ms)`);
    assert(Number.isFinite(ms) && ms > 0, `the benchmark gave ${ms}`);
  }],

  ['no errors in the console', async () => {
    assert(consoleErrors.length === 0, consoleErrors.join('\n'));
  }],
];

const [passed, failed] = await runTests(tests);
await within(browser.close(), CALL_MS, 'closing the browser').catch((e) => console.log(`note: ${e.message}`));
console.log(`figures ${JSON.stringify(figures)}`);
console.log(`${passed} passed, ${failed} failed`);
process.exit(failed === 0 ? 0 : 1);
