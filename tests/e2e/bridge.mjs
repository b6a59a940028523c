// End-to-end test of the page as the console of a bridge: starts `dragteach serve` (the
// simulated sensor and arm) serving the built page, opens the page with ?bridge=…&token=…,
// drags the bridge's arm, watches it from a second page without the token, e-stops and
// resets through the bridge, records and replays on the bridge, teaches a program on the
// page and runs it on the bridge (and has one with an unreachable waypoint refused by the
// bridge, its reason under the waypoint), and checks the deadman when the controlling page
// vanishes mid-drag.
// Usage: node bridge.mjs PATH/TO/dragteach WEB_DIR
import { chromium } from 'playwright-core';
import { spawn } from 'node:child_process';
import { randomBytes } from 'node:crypto';
import { mkdirSync, mkdtempSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';
import {
  artifacts, assert, brief, CALL_MS, chromiumArgs, dot, drag, evaluate, norm, runTests, sleep,
  stateOf, sub, until, untilInPage, within, withinLimits, worstMiss,
} from './support.mjs';

const [bin, webDir] = process.argv.slice(2);
assert(bin && webDir, 'usage: node bridge.mjs PATH/TO/dragteach WEB_DIR');
const token = randomBytes(12).toString('hex');

// The bridge, on a free port; its first line names the address. It runs beside Chromium's
// software renderer on a small machine and this test measures no real-time figures: no
// real-time priority, locked memory or busy wait (`--no-rt`), as a user would run it on a
// desktop. The loop's timing is measured on its own (`tests/serve_timing.rs`). The deadman
// is the default, named here because the replay test reads it.
const DEADMAN_S = 0.25;
const serve = spawn(bin, [
  'serve', '--listen', '127.0.0.1:0', '--web-dir', webDir, '--token', token,
  // The simulated sensor on the tool, as the paper mounts it: the payload calibration needs it.
  '--sensor', 'sim?frame=tool', '--arm', 'sim', '--no-rt', '--deadman-s', String(DEADMAN_S),
  // No MCAP files left in the tree; the recording has tests of its own (serve_record.rs).
  '--no-record',
], { stdio: ['ignore', 'pipe', 'inherit'] });
const serveExit = new Promise((resolve) => serve.on('exit', (code, signal) => resolve({ code, signal })));
const addr = await new Promise((resolve, reject) => {
  let out = '';
  const timer = setTimeout(() => reject(new Error(`the bridge did not start: ${out}`)), 30_000);
  serve.stdout.on('data', (chunk) => {
    out += chunk;
    const m = out.match(/listening on http:\/\/([^/\s]+)\//);
    if (m) {
      clearTimeout(timer);
      resolve(m[1]);
    }
  });
  serve.on('exit', (code) => reject(new Error(`the bridge exited (${code}): ${out}`)));
});
serve.stdout.resume();

const browser = await chromium.launch({ executablePath: '/usr/bin/chromium', args: chromiumArgs });
const consoleErrors = [];
async function openPage(url, viewport) {
  const page = await browser.newPage({ viewport });
  page.setDefaultTimeout(CALL_MS);
  // When the page sent each `virtual_force`, its keep-alive of the bridge's deadman (and of
  // a replay): a page whose main thread stalls past the deadman has its replay stopped.
  await page.addInitScript(() => {
    const sentMs = [];
    window.keepAlivesSentMs = sentMs;
    // The bridge's `state` stream as it arrived (while `window.streamStates`): the arm's
    // joints and tool, and the program's run, at the bridge's full rate.
    const streamed = [];
    window.streamedStates = streamed;
    window.streamStates = false;
    const listen = WebSocket.prototype.addEventListener;
    WebSocket.prototype.addEventListener = function (type, listener, options) {
      if (type === 'message') {
        listen.call(this, 'message', (e) => {
          if (!window.streamStates || typeof e.data !== 'string' || !e.data.startsWith('{"type":"state"')) return;
          const s = JSON.parse(e.data);
          streamed.push({ t_s: s.t_s, q_rad: s.q_rad, position_m: s.position_m, mode: s.mode, run: s.program?.run ?? null });
        });
      }
      return listen.call(this, type, listener, options);
    };
    const send = WebSocket.prototype.send;
    WebSocket.prototype.send = function (data) {
      if (typeof data === 'string' && data.includes('"type":"virtual_force"')) sentMs.push(performance.now());
      return send.call(this, data);
    };
  });
  page.on('console', (m) => { if (m.type() === 'error') consoleErrors.push(m.text()); });
  page.on('pageerror', (e) => consoleErrors.push(String(e)));
  await page.goto(url, { waitUntil: 'domcontentloaded', timeout: 60_000 });
  const { seen } = await untilInPage(page, () => {
    const d = window.dragteach;
    const st = d?.ready ? d.state() : null;
    const seen = { error: d?.error ?? null, ready: !!d?.ready, remote: st?.remote, link: st?.link?.phase };
    return { done: !!d?.error || (!!st?.remote && st.link?.phase === 'connected'), seen };
  }, null, 'the page connects to the bridge', 90_000);
  assert(!seen.error, `the page shows an error: ${seen.error}`);
  return page;
}

// The text of `selector` once it matches `re`: the page writes it on its next animation
// frame, which a slow renderer holds back.
async function shownText(page, selector, re, what) {
  const { seen } = await untilInPage(page, ([sel, source]) => {
    const text = document.querySelector(sel)?.textContent ?? '';
    return { done: new RegExp(source).test(text), seen: text };
  }, [selector, re.source], what, 5000);
  return seen;
}

// Lets the arm come to rest after a drag: its tool still for a few reads.
async function settled(page) {
  let last = (await stateOf(page)).position_m;
  for (let i = 0; i < 60; i++) {
    await sleep(150);
    const p = (await stateOf(page)).position_m;
    if (norm(sub(p, last)) < 2e-5) return;
    last = p;
  }
  throw new Error('the arm did not come to rest');
}

let console_; // the page with the token: it controls
let observer; // the page without it
const figures = {};

const tests = [
  ['the page connects to the bridge, takes control and shows the bridge\'s arm', async () => {
    console_ = await openPage(`http://${addr}/?bridge=ws://${addr}/ws&token=${token}`, { width: 1280, height: 800 });
    const st = await stateOf(console_);
    assert(st.link.you_control && st.link.can_control, `control: ${JSON.stringify(st.link)}`);
    assert(/^dragteach/.test(st.link.server), `server ${st.link.server}`);
    assert(st.link.sensor_spec.startsWith('sim') && st.link.arm_spec.startsWith('sim'), 'drivers named');
    assert(st.q_rad.length === 4 && withinLimits(st), 'four joints within limits');
    await shownText(console_, '#bridge-status', /you control the arm/, 'the status says this page controls');
    assert(!(await console_.inputValue('#bridge-url')).includes(token), 'the token is not shown');
  }],

  ['a page without the token observes the same arm and may only e-stop it', async () => {
    observer = await openPage(`http://${addr}/?bridge`, { width: 480, height: 360 });
    const st = await stateOf(observer);
    assert(!st.link.can_control && !st.link.you_control, `observer: ${JSON.stringify(st.link)}`);
    const mine = await stateOf(console_);
    assert(norm(sub(st.position_m, mine.position_m)) < 0.005, 'both pages show one arm');
    // The e-stop is every page's, like the stop button on any pendant; only the controller
    // may reset it.
    await observer.click('#estop');
    await until(console_, (s) => s.mode === 'e_stopped', "an observer's e-stop did not stop the arm", 3000);
    await console_.click('#reset');
    await until(observer, (s) => s.mode === 'guiding', 'the controller\'s reset did not resume guiding', 3000);
  }],

  ['dragging on the page moves the bridge\'s arm that way, within the limits', async () => {
    const before = await stateOf(console_);
    const samples = await drag(console_, [[0.1, 0]], {
      holdMs: 2000,
      onHold: () => console_.screenshot({ path: join(artifacts, 'e2e-bridge.png') }),
    });
    await sleep(500);
    const after = await stateOf(console_);
    const moved = sub(after.position_m, before.position_m);
    const along = dot(moved, before.camera_right);
    figures.bridge_drag_along_m = along;
    assert(along > 0.06, `the bridge's arm moved ${(along * 100).toFixed(1)} cm along the drag (want > 6)`);
    const across = norm(moved.map((v, i) => v - along * before.camera_right[i]));
    assert(across < 0.03, `moved ${(across * 100).toFixed(1)} cm off the drag direction`);
    assert(samples.every(withinLimits), 'a joint left its limits');
    const peak = Math.max(...samples.map((s) => dot(s.force_raw_n, before.camera_right)));
    assert(peak > 2, `the bridge saw at most ${peak.toFixed(1)} N along the drag`);
    const seen = await stateOf(observer);
    assert(norm(sub(seen.position_m, after.position_m)) < 0.01, 'the observer sees where the arm went');
    figures.force_to_state_ms = after.link.force_latency_ms;
    figures.state_rate_hz = after.link.state_rate_hz;
    assert(after.link.force_latency_ms !== null && after.link.force_latency_ms < 500, `force→state ${after.link.force_latency_ms} ms (want < 500)`);
  }],

  ['the link stays responsive while both pages render: ping and state age', async () => {
    // The page answers the bridge between frames however slow its renderer is: it draws
    // fewer pixels and fewer frames rather than let messages queue up.
    const rtts = [];
    const ages = [];
    let last;
    for (let i = 0; i < 8; i++) {
      await sleep(1000);
      last = await stateOf(console_);
      if (last.link.rtt_ms !== null) rtts.push(last.link.rtt_ms);
      ages.push(last.link.state_age_ms);
    }
    const pacing = await evaluate(console_, () => window.dragteach.frameStats());
    figures.ping_rtt_ms = { min: Math.min(...rtts), max: Math.max(...rtts) };
    figures.state_age_max_ms = Math.max(...ages);
    figures.console_pacing = {
      frame_interval_ms: pacing.frame_interval_ms, render_scale: pacing.render_scale, draw_interval_ms: pacing.draw_interval_ms,
    };
    // Within the bridge's deadman (250 ms): a pull refreshed at the page's pace holds. The
    // state's age, read at a random moment, may catch a stall of the loaded machine now and
    // then; most reads find a fresh one.
    assert(rtts.length >= 4, `${rtts.length} pings came back in 8 s`);
    assert(Math.max(...rtts) < 250, `ping round trips ${rtts.map((r) => r.toFixed(0)).join(', ')} ms (want < 250): ${brief(last)}`);
    const median = [...ages].sort((a, b) => a - b)[ages.length >> 1];
    assert(median < 50, `states ${ages.map((a) => a.toFixed(0)).join(', ')} ms old when read (want a median < 50)`);
  }],

  ['a parameter change on the console reaches the bridge and the observer page', async () => {
    await evaluate(console_, () => window.dragteach.controls.apply({ speed_cap_m_per_s: 0.2, kd: 0.3 }));
    await untilInPage(observer, () => {
      const { speed_cap_m_per_s, kd } = window.dragteach.handle.params();
      return { done: speed_cap_m_per_s === 0.2 && kd === 0.3, seen: { speed_cap_m_per_s, kd } };
    }, null, 'the observer adopts the new parameters', 5000);
    const shown = await evaluate(observer, () => document.querySelector('input[data-key="speed_cap_m_per_s"]').value);
    assert(Number(shown) === 0.2, `the observer's slider shows ${shown}`);
    await evaluate(console_, () => window.dragteach.controls.preset('default'));
    await untilInPage(observer, () => {
      const { speed_cap_m_per_s } = window.dragteach.handle.params();
      return { done: speed_cap_m_per_s === 0.25, seen: { speed_cap_m_per_s } };
    }, null, 'the observer adopts the default preset', 5000);
  }],

  ['the console\'s sliders stop at the bridge\'s ceilings; its envelope activity is shown', async () => {
    const safety = await console_.evaluate(() => window.dragteach.handle.safety());
    const ceiling = safety.ceilings.speed_cap_m_per_s;
    const max = await console_.$eval('input[data-key="speed_cap_m_per_s"]', (i) => Number(i.max));
    assert(max === ceiling, `the speed-cap slider stops at ${max}, the bridge's ceiling is ${ceiling}`);
    // A set past the ceiling is refused on the page, naming it, and never reaches the bridge.
    await console_.evaluate(() => window.dragteach.controls.apply({ speed_cap_m_per_s: 0.5 }));
    const message = await console_.textContent('#params-error');
    assert(/speed_cap_m_per_s/.test(message) && message.includes(String(ceiling)), `message: ${message}`);
    await sleep(300);
    const theirs = await observer.evaluate(() => window.dragteach.handle.params().speed_cap_m_per_s);
    assert(theirs === ceiling, `the bridge took ${theirs}`);
    await console_.evaluate(() => window.dragteach.controls.apply({}));
    // Dragging hard: the bridge's state says the self-motion runs (and which limit bound).
    const samples = await drag(console_, [[0.3, 0.15]], { holdMs: 1200 });
    const optimizing = samples.some((st) => st.optimizing);
    figures.bridge_bound_while_dragging_hard = [...new Set(samples.flatMap((st) => st.bound))];
    assert(optimizing, 'the console never showed the bridge\'s self-motion');
    await sleep(1500);
  }],

  ['Esc on the page e-stops the bridge\'s arm; Reset resumes', async () => {
    await within(console_.keyboard.press('Escape'), CALL_MS, 'the Escape key');
    const stopped = await until(observer, (s) => s.mode === 'e_stopped', 'the bridge did not e-stop');
    await drag(console_, [[0.08, 0]], { holdMs: 800 });
    const after = await stateOf(observer);
    assert(norm(sub(after.position_m, stopped.position_m)) < 0.002, 'the arm moved under e-stop');
    await console_.click('#reset');
    await until(observer, (s) => s.mode === 'guiding', 'reset did not resume guiding');
  }],

  ['a recording on the bridge replays near the recorded points', async () => {
    // The observer is not needed again until the deadman's tests: closed, its software
    // rendering leaves the machine's cores to the console, whose keep-alives the replay, the
    // program and the calibration depend on.
    await within(observer.close(), CALL_MS, 'closing the observer page');
    observer = null;
    await console_.click('#record');
    await until(console_, (s) => s.recording, 'the bridge did not start recording');
    await drag(console_, [[-0.08, 0], [0, 0.05]], { holdMs: 1500 });
    await sleep(300);
    await console_.click('#record');
    await until(console_, (s) => !s.recording, 'the bridge did not stop recording');
    const rec = JSON.parse(await evaluate(console_, () => window.dragteach.handle.recording_json()));
    assert(rec.samples.length > 100, `${rec.samples.length} samples kept by the page`);
    // The bridge's deadman stops a replay whose page is not heard from for DEADMAN_S, as it
    // should. On a loaded machine the page's main thread (Chromium's software renderer
    // beside the bridge on two cores) can stall that long: such a replay is played again,
    // a few times at most. A replay is taken to be the deadman's when the page's keep-alives
    // came more than half the deadman apart (the trip to the bridge, as slow, adds the
    // rest; unloaded they come at most about 100 ms apart); one cut short while they came
    // in time fails.
    const attempts = 5;
    let worst = Infinity;
    for (let attempt = 1; ; attempt += 1) {
      await drag(console_, [[0.06, 0]], { holdMs: 1000 }); // somewhere else first
      const sentFrom = await evaluate(console_, () => window.keepAlivesSentMs.length);
      await console_.click('#replay');
      const started = await until(console_, (s) => s.replay && s.mode === 'tracking', 'the bridge replays');
      const startedMs = Date.now();
      // The bridge's replay lasts as long as its recording (speed 1), then settles 0.5 s.
      const lastsMs = (started.replay.duration_s + 0.5) * 1000;
      const deadline = startedMs + lastsMs + 10_000;
      const visited = [];
      for (;;) {
        const st = await stateOf(console_);
        visited.push(st.position_m);
        assert(withinLimits(st), 'a joint left its limits during the replay');
        if (!st.replay && st.mode !== 'tracking') break;
        assert(Date.now() < deadline, `the replay of ${started.replay.duration_s.toFixed(1)} s did not end within ${((lastsMs + 10_000) / 1000).toFixed(1)} s: last seen ${brief(st)}`);
        await sleep(30);
      }
      const playedMs = Date.now() - startedMs;
      figures.bridge_replay_duration_s = started.replay.duration_s;
      worst = worstMiss(rec.samples, visited);
      figures.bridge_replay_worst_miss_m = worst;
      figures.bridge_replay_attempts = attempt;
      const sent = await evaluate(console_, (from) => window.keepAlivesSentMs.slice(from), sentFrom);
      const longestGapMs = Math.max(0, ...sent.slice(1).map((t, i) => t - sent[i]));
      figures.bridge_replay_longest_keep_alive_gap_ms = longestGapMs;
      const cutShort = playedMs < started.replay.duration_s * 1000;
      if (!cutShort || worst < 0.02) break;
      assert(longestGapMs > DEADMAN_S * 1000 / 2,
        `the replay of ${started.replay.duration_s.toFixed(1)} s ended after ${(playedMs / 1000).toFixed(1)} s, missing a recorded point by ${(worst * 100).toFixed(1)} cm, while the page kept it alive (longest gap ${longestGapMs.toFixed(0)} ms)`);
      assert(attempt < attempts,
        `the bridge's deadman cut the replay short ${attempts} times: the page's keep-alive came ${longestGapMs.toFixed(0)} ms apart (deadman ${DEADMAN_S * 1000} ms); the machine is too loaded for this test`);
      console.log(`     the page's keep-alives came ${longestGapMs.toFixed(0)} ms apart: the deadman stopped the replay after ${(playedMs / 1000).toFixed(1)} s; again`);
    }
    assert(worst < 0.02, `the replay missed a recorded point by ${(worst * 100).toFixed(1)} cm`);
  }],

  ['the bridge\'s recording downloads to the page, and the page\'s uploads to the bridge', async () => {
    const held = (await stateOf(console_)).link.teach;
    assert(held && held.state === 'idle' && held.samples > 100, `the bridge holds ${JSON.stringify(held)}`);
    const before = await evaluate(console_, () => window.dragteach.teach.recordings().length);
    await console_.click('#bridge-recording-get');
    await untilInPage(console_, (n) => {
      const names = window.dragteach.teach.recordings();
      return { done: names.length > n, seen: names };
    }, before, 'the bridge\'s recording joins the list', 10_000);
    const got = JSON.parse(await evaluate(console_, () => window.dragteach.handle.recording_json()));
    assert(got.samples.length === held.samples, `${got.samples.length} samples downloaded of the bridge's ${held.samples}`);
    figures.bridge_recording_downloaded_samples = got.samples.length;
    // The page's own take of the same drag (kept every 10 ms, the bridge's at its state
    // rate) goes up and becomes the bridge's.
    const own = await evaluate(console_, () => {
      const kept = JSON.parse(localStorage.getItem('dragteach.recordings.v1'));
      const take = kept.filter((r) => r.name.startsWith('take ')).pop();
      window.dragteach.handle.load_recording(take.json);
      return JSON.parse(take.json).samples.length;
    });
    assert(own !== held.samples, `the page's take has as many samples as the bridge's (${own})`);
    await console_.click('#bridge-recording-put');
    await until(console_, (s) => s.link.teach.samples === own, `the bridge holds the page's ${own} samples`);
    const err = await evaluate(console_, () => document.getElementById('teach-error').hidden);
    assert(err, 'the upload showed an error');
  }],

  ['a program taught on the page runs on the bridge: its arm reaches every waypoint as taught', async () => {
    await evaluate(console_, () => window.dragteach.handle.program_clear());
    for (const move of [null, [[0.08, 0.04]], [[-0.02, -0.1]]]) {
      if (move) await drag(console_, move, { holdMs: 1200 });
      await settled(console_);
      const count = (await stateOf(console_)).program.waypoints;
      await console_.click('#add-waypoint');
      await until(console_, (s) => s.program.waypoints === count + 1, 'a waypoint added');
    }
    // A short rest at each waypoint: the arm arrives and stays, for the stream to show it.
    await evaluate(console_, () => {
      for (let i = 0; i < 3; i++) window.dragteach.handle.program_set_segment(i, { motion: 'joint', speed: 0.5, blend_radius_m: 0, dwell_s: 0.3 });
    });
    const wps = (await evaluate(console_, () => window.dragteach.handle.program())).program.waypoints;
    const gaps = wps.slice(1).map((w, i) => norm(sub(w.position_m, wps[i].position_m)));
    assert(gaps.every((g) => g > 0.03), `the drags did not move the arm between waypoints: ${gaps}`);
    // As the replay above: a run the deadman stopped while the page's keep-alives came late
    // (a loaded machine) runs again, a few times at most; one stopped while they came in
    // time fails.
    const attempts = 5;
    for (let attempt = 1; ; attempt += 1) {
      await drag(console_, [[0.05, 0.05]], { holdMs: 800 }); // away from the first waypoint
      await settled(console_);
      const sentFrom = await evaluate(console_, () => {
        window.streamedStates.length = 0;
        window.streamStates = true;
        return window.keepAlivesSentMs.length;
      });
      await console_.click('#program-run');
      // From the stream: a run the deadman stops at once is over before a poll would see it.
      await untilInPage(console_, () => {
        const runs = window.streamedStates.map((s) => s.run).filter(Boolean);
        return { done: runs.some((r) => ['approaching', 'running'].includes(r.phase)), seen: runs.at(-1) ?? null };
      }, null, 'the bridge runs the program', 10_000);
      const end = await until(console_, (s) => s.program.run && !s.program.running, 'the run on the bridge ends', 60_000);
      const stream = await evaluate(console_, () => { window.streamStates = false; return window.streamedStates; });
      const sent = await evaluate(console_, (from) => window.keepAlivesSentMs.slice(from), sentFrom);
      const longestGapMs = Math.max(0, ...sent.slice(1).map((t, i) => t - sent[i]));
      figures.bridge_program_longest_keep_alive_gap_ms = longestGapMs;
      figures.bridge_program_attempts = attempt;
      if (end.program.run.phase !== 'done') {
        const why = stream.at(-1)?.run?.stopped;
        assert(why === 'deadman' && longestGapMs > DEADMAN_S * 1000 / 2,
          `the run on the bridge ended ${end.program.run.phase} (${why}) while the page kept it alive (longest gap ${longestGapMs.toFixed(0)} ms)`);
        assert(attempt < attempts, `the bridge's deadman stopped the program ${attempts} times: the machine is too loaded for this test`);
        console.log(`     the page's keep-alives came ${longestGapMs.toFixed(0)} ms apart: the deadman stopped the program; again`);
        continue;
      }
      assert(stream.length > 100, `${stream.length} states streamed during the run`);
      assert(stream.some((s) => s.mode === 'moving'), 'the bridge\'s controller never followed the run');
      // Each waypoint: the closest the streamed arm came to it, tool and joints at once.
      const misses = wps.map((w) => {
        let best = { mm: Infinity, rad: Infinity };
        for (const s of stream) {
          const mm = 1e3 * norm(sub(s.position_m, w.position_m));
          const rad = Math.max(...s.q_rad.map((q, i) => Math.abs(q - w.q_rad[i])));
          if (Math.max(mm, rad * 100) < Math.max(best.mm, best.rad * 100)) best = { mm, rad };
        }
        return best;
      });
      figures.bridge_program_misses_mm_rad = misses.map((m) => [+m.mm.toFixed(3), +m.rad.toFixed(5)]);
      misses.forEach((m, k) => assert(m.mm < 1 && m.rad < 0.01,
        `waypoint ${k + 1}: the bridge's arm came ${m.mm.toFixed(2)} mm and ${m.rad.toFixed(4)} rad from it at best`));
      const reached = new Set(stream.map((s) => s.run?.waypoint).filter((k) => k !== undefined));
      assert([0, 1, 2].every((k) => reached.has(k)), `the run's status named waypoints ${[...reached]}`);
      break;
    }
  }],

  ['a program with an unreachable waypoint is refused by the bridge, its reason under the waypoint', async () => {
    const good = JSON.parse(await evaluate(console_, () => window.dragteach.handle.program_json()));
    const far = { ...good.waypoints[1], name: 'far', q_rad: null, position_m: [3.0, 0.0, 0.4] };
    const bad = { ...good, name: 'unreachable', waypoints: [good.waypoints[0], far, good.waypoints[2]] };
    await evaluate(console_, (t) => window.dragteach.program.load(t), JSON.stringify(bad));
    const phaseBefore = (await stateOf(console_)).program.run?.phase;
    await console_.click('#program-run');
    // The bridge's own check: its issues come back as words and show as the page's do.
    const { seen } = await untilInPage(console_, () => {
      const v = window.dragteach.handle.program();
      const reported = v.issues.filter((i) => i.problem.kind === 'reported');
      return { done: reported.length > 0, seen: { outcome: v.outcome, issues: reported.length ? reported : v.issues } };
    }, null, 'the bridge\'s refusal', 10_000);
    const issue = seen.issues.find((i) => i.waypoint === 1 && i.part === 'point');
    assert(seen.outcome === 'refused' && issue && /out of reach/.test(issue.message), `refused: ${JSON.stringify(seen.issues)}`);
    const row = '#waypoints li[data-index="1"]';
    const escaped = issue.message.replace(/[.*+?^${}()|[\]\\]/g, '\\$&');
    await shownText(console_, `${row} .wp-issue`, new RegExp(escaped), 'the reason under the waypoint');
    assert(await console_.$eval(row, (li) => li.classList.contains('refused')), 'the refused waypoint is not marked');
    figures.bridge_refusal = issue.message;
    const st = await stateOf(console_);
    assert(/the program was refused/.test(st.link.last_error), `the link says ${st.link.last_error}`);
    await sleep(1000);
    const after = await stateOf(console_);
    assert(after.program.run?.phase === phaseBefore && after.mode === 'guiding', `a run started: ${JSON.stringify(after.program.run)} ${after.mode}`);
    // Loaded back, the good program is as it was.
    await evaluate(console_, (t) => window.dragteach.program.load(t), JSON.stringify(good));
  }],

  ['Calibrate payload takes the bridge\'s arm through its poses and shows the fit', async () => {
    // The calibration lives on the page's keep-alives, as a program's run: one the deadman
    // ended while they came late (a loaded machine) runs again, a few times at most; one
    // that failed while they came in time fails the test. It lasts about three times as
    // long as the program's run, so it gets more tries.
    const attempts = 8;
    for (let attempt = 1; ; attempt += 1) {
      await until(console_, (s) => s.mode === 'guiding', 'the arm guiding before the calibration', 10_000);
      const before = await stateOf(console_);
      if (attempt === 1) assert(!before.link.payload, `a payload before calibrating: ${JSON.stringify(before.link.payload)}`);
      const sentFrom = await evaluate(console_, () => window.keepAlivesSentMs.length);
      await console_.click('#bridge-payload');
      const poses = new Set();
      let moved = 0;
      let failed = null;
      const done = await until(console_, (s) => {
        const c = s.link.payload?.calibration;
        if (c?.phase === 'measuring') poses.add(c.pose);
        moved = Math.max(moved, ...s.q_rad.map((q, i) => Math.abs(q - before.q_rad[i])));
        if (c?.phase === 'failed') {
          failed = c.error;
          return true;
        }
        return c?.phase === 'done';
      }, 'the calibration did not finish', 90_000);
      if (failed !== null) {
        const sent = await evaluate(console_, (from) => window.keepAlivesSentMs.slice(from), sentFrom);
        const longestGapMs = Math.max(0, ...sent.slice(1).map((t, i) => t - sent[i]));
        assert(/deadman/.test(failed) && longestGapMs > DEADMAN_S * 1000 / 2,
          `the calibration failed: ${failed} (the page's keep-alives came at most ${longestGapMs.toFixed(0)} ms apart)`);
        assert(attempt < attempts, `the bridge's deadman ended the calibration ${attempts} times: the machine is too loaded for this test`);
        console.log(`     the page's keep-alives came ${longestGapMs.toFixed(0)} ms apart: the deadman ended the calibration; again`);
        continue;
      }
      figures.bridge_calibration_attempts = attempt;
      const sent = await evaluate(console_, (from) => window.keepAlivesSentMs.slice(from), sentFrom);
      figures.bridge_calibration_longest_keep_alive_gap_ms = Math.max(0, ...sent.slice(1).map((t, i) => t - sent[i]));
      const c = done.link.payload.calibration;
      assert(poses.size === c.poses, `measured at poses ${[...poses]} of ${c.poses}`);
      assert(moved > 0.3, `the arm moved only ${moved} rad`);
      const back = Math.max(...done.q_rad.map((q, i) => Math.abs(q - before.q_rad[i])));
      assert(back < 0.11, `the arm ended ${back} rad from where it started`);
      assert(Math.abs(done.link.payload.active.mass_kg) < 1e-3, `fitted ${JSON.stringify(done.link.payload.active)}`);
      await shownText(console_, '#bridge-status', /payload -?0\.000 kg .* calibrated, residual/, 'the status shows the fit');
      // The fit is kept with the robot: Save robot writes the URDF with it.
      await untilInPage(console_, () => ({ done: !document.getElementById('bridge-save-robot')?.hidden, seen: 'hidden' }), null, 'the Save robot button', 5000);
      const urdf = await evaluate(console_, () => window.dragteach.handle.robot_urdf());
      const saved = urdf.match(/<dragteach:payload mass="([^"]+)"[^>]*force_bias="([^"]+)"/);
      assert(saved && Math.abs(Number(saved[1]) - done.link.payload.active.mass_kg) < 1e-9, `the saved robot's payload: ${saved?.[0]}`);
      const bias = saved[2].split(' ').map(Number);
      const fitted = done.link.payload.active.force_bias_n;
      assert(bias.every((v, i) => Math.abs(v - fitted[i]) < 1e-9), `saved force bias ${bias}, fitted ${fitted}`);
      await until(console_, (s) => s.mode === 'guiding', 'the arm did not go back to guiding', 10_000);
      return;
    }
  }],

  ['the deadman stops the arm when the controlling page hangs mid-drag', async () => {
    observer ??= await openPage(`http://${addr}/?bridge`, { width: 480, height: 360 });
    await drag(console_, [[0.12, 0]], { moveMs: 300, holdMs: 200, release: false });
    // The page's main thread stops for 2 s: no frame, no virtual force refresh.
    await evaluate(console_, () => setTimeout(() => { const end = Date.now() + 2000; while (Date.now() < end); }, 0));
    await until(observer, (s) => s.faults.watchdog, 'no watchdog fault while the page hung', 1500);
    await sleep(600);
    const a = await stateOf(observer);
    await sleep(300);
    const b = await stateOf(observer);
    assert(a.faults.watchdog && norm(sub(b.position_m, a.position_m)) < 0.002,
      `still moving ${norm(sub(b.position_m, a.position_m))} m in 0.3 s while the page hung`);
    await sleep(1500);
    await within(console_.mouse.up(), CALL_MS, 'a mouse release');
    await until(observer, (s) => !s.faults.watchdog, 'the next virtual force did not clear the watchdog', 3000);
  }],

  ['the arm comes to rest when the controlling page vanishes mid-drag', async () => {
    await drag(console_, [[-0.12, 0]], { moveMs: 300, holdMs: 200, release: false });
    // A crash: no release, no close frame from the page.
    console_.on('crash', () => {});
    await console_.goto('chrome://crash').catch(() => {});
    await until(observer, (s) => s.faults.watchdog, 'no watchdog fault after the page vanished', 3000);
    await sleep(600);
    const a = await stateOf(observer);
    await sleep(400);
    const b = await stateOf(observer);
    assert(norm(sub(b.position_m, a.position_m)) < 0.002, `still moving ${norm(sub(b.position_m, a.position_m))} m in 0.4 s`);
    await until(observer, (s) => s.link.controller === null, 'control stayed with the vanished page', 3000);
  }],

  ['a page following a bridge on a URDF with a mesh draws the mesh the bridge serves', async () => {
    // A package laid out as ROS has it: urdf/ beside meshes/, one link's visual an STL cube.
    const dir = mkdtempSync(join(tmpdir(), 'dragteach-e2e-mesh-'));
    mkdirSync(join(dir, 'arm', 'urdf'), { recursive: true });
    mkdirSync(join(dir, 'arm', 'meshes'), { recursive: true });
    const robots = join(dirname(fileURLToPath(import.meta.url)), '..', '..', 'assets', 'robots');
    const six = readFileSync(join(robots, 'schunk_6dof.urdf'), 'utf8');
    const meshed = six.replace('<sphere radius="0.02"/>', '<mesh filename="package://arm/meshes/link.stl" scale="0.04 0.04 0.04"/>');
    assert(meshed !== six, 'the edit took');
    const c = (i) => [(i & 1) - 0.5, ((i >> 1) & 1) - 0.5, ((i >> 2) & 1) - 0.5];
    const quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
    const facet = (t) => `facet normal 0 0 0\nouter loop\n${t.map((i) => `vertex ${c(i).join(' ')}\n`).join('')}endloop\nendfacet\n`;
    writeFileSync(join(dir, 'arm', 'meshes', 'link.stl'), `solid c\n${quads.map((q) => facet([q[0], q[1], q[2]]) + facet([q[0], q[2], q[3]])).join('')}endsolid c\n`);
    const urdf = join(dir, 'arm', 'urdf', 'arm.urdf');
    writeFileSync(urdf, meshed);
    const second = spawn(bin, [
      'serve', '--robot', urdf, '--listen', '127.0.0.1:0', '--web-dir', webDir, '--no-rt', '--no-record',
    ], { stdio: ['ignore', 'pipe', 'inherit'] });
    const exited = new Promise((resolve) => second.on('exit', (code) => resolve(code)));
    try {
      const at = await new Promise((resolve, reject) => {
        let out = '';
        const timer = setTimeout(() => reject(new Error(`the second bridge did not start: ${out}`)), 30_000);
        second.stdout.on('data', (chunk) => {
          out += chunk;
          const m = out.match(/listening on http:\/\/([^/\s]+)\//);
          if (m) {
            clearTimeout(timer);
            resolve(m[1]);
          }
        });
      });
      second.stdout.resume();
      const page = await openPage(`http://${at}/?bridge`, { width: 480, height: 360 });
      try {
        await until(page, (s) => s.q_rad.length === 6 && s.link?.phase === 'connected', "the bridge's 6-joint arm is shown", 30_000);
        await page.waitForFunction(() => window.dragteach.handle.meshes_missing().length === 0, null, { timeout: 10_000 });
        const note = await evaluate(page, () => window.dragteach.robots.meshNote());
        assert(note === '', `no mesh is said missing: ${note}`);
      } finally {
        await page.close();
      }
    } finally {
      second.kill('SIGINT');
      await Promise.race([exited, sleep(10_000)]);
      rmSync(dir, { recursive: true, force: true });
    }
  }],

  ['no errors in the console', async () => {
    assert(consoleErrors.length === 0, consoleErrors.join('\n'));
  }],
];

const [passed, failed] = await runTests(tests);
await observer?.screenshot({ path: join(artifacts, 'e2e-bridge-observer.png') }).catch(() => {});
await within(browser.close(), CALL_MS, "closing the browser").catch((e) => console.log(`note: ${e.message}`));
serve.kill('SIGINT');
const exit = await Promise.race([serveExit, sleep(10_000).then(() => null)]);
let stopFailed = 0;
if (!exit || exit.code !== 0) {
  stopFailed = 1;
  console.log(`FAIL the bridge stops cleanly on Ctrl-C: ${JSON.stringify(exit)}`);
  serve.kill('SIGKILL');
} else {
  console.log('ok   the bridge stops cleanly on Ctrl-C');
}
const loop = (await stateOf(observer).catch(() => null))?.link?.loop_stats;
if (loop) {
  // A debug build beside Chromium, without real-time measures: what the page shows, not
  // what the loop achieves (tests/serve_timing.rs measures that).
  figures.bridge_loop_debug_no_rt = { tick_us: loop.tick_cost_p50_us, jitter_p99_us: loop.jitter_p99_us, missed_cycles: loop.missed_cycles };
}
console.log(`figures ${JSON.stringify(figures)}`);
console.log(`${passed + 1 - stopFailed} passed, ${failed + stopFailed} failed`);
process.exit(failed + stopFailed === 0 ? 0 : 1);
