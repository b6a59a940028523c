// End-to-end test of the robot chooser in headless Chromium: the page's own arm becomes the
// UR5e and the Panda, each is dragged and its state judged (the tool point is the FK of the
// joints, computed here from the URDF file itself; the joints stay within the file's limits;
// the tool moved the drag's way), the panel follows the joint count, a program is taught on
// the 7-joint arm, guided there in full pose (translation only, and the rotation ring), a
// robot is opened from the page's address (`?robot=`), and a broken URDF is refused with its
// message shown and nothing lost.
// Usage: node robots.mjs http://127.0.0.1:PORT/
import { chromium } from 'playwright-core';
import { readFileSync } from 'node:fs';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';
import {
  artifacts, assert, CALL_MS, chromiumArgs as args, dot, drag, evaluate, norm, runTests, sleep,
  stateOf, sub, until, untilInPage, withinLimits,
} from './support.mjs';

const url = process.argv[2] ?? 'http://127.0.0.1:8080/';
const robotsDir = join(dirname(fileURLToPath(import.meta.url)), '..', '..', 'assets', 'robots');

// ---- The URDF's own forward kinematics (an independent product of its transforms) ----

const numbers = (s) => s.trim().split(/\s+/).map(Number);
const attr = (tag, name) => tag.match(new RegExp(`\\b${name}="([^"]*)"`))?.[1];
const matmul = (a, b) => a.map((row) => b[0].map((_, j) => row.reduce((s, v, k) => s + v * b[k][j], 0)));
function rpyXyz([r, p, y], [tx, ty, tz]) {
  const [cr, sr, cp, sp, cy, sy] = [Math.cos(r), Math.sin(r), Math.cos(p), Math.sin(p), Math.cos(y), Math.sin(y)];
  // URDF: fixed-axis roll, pitch, yaw = Rz(y) Ry(p) Rx(r).
  return [
    [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr, tx],
    [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr, ty],
    [-sp, cp * sr, cp * cr, tz],
    [0, 0, 0, 1],
  ];
}
function aboutAxis([x, y, z], q) {
  const n = Math.hypot(x, y, z);
  [x, y, z] = [x / n, y / n, z / n];
  const [c, s, v] = [Math.cos(q), Math.sin(q), 1 - Math.cos(q)];
  return [
    [x * x * v + c, x * y * v - z * s, x * z * v + y * s, 0],
    [x * y * v + z * s, y * y * v + c, y * z * v - x * s, 0],
    [x * z * v - y * s, y * z * v + x * s, z * z * v + c, 0],
    [0, 0, 0, 1],
  ];
}

/** The joints of a URDF (in file order: the shipped files list them base to tip) and its tool link. */
function readUrdf(text) {
  const joints = [...text.matchAll(/<joint\b([^>]*)>([\s\S]*?)<\/joint>/g)].map(([, head, body]) => {
    const origin = body.match(/<origin\b[^>]*>/)?.[0] ?? '';
    const axis = body.match(/<axis\b[^>]*>/)?.[0];
    const limit = body.match(/<limit\b[^>]*>/)?.[0];
    return {
      type: attr(head, 'type'),
      child: attr(body.match(/<child\b[^>]*>/)[0], 'link'),
      origin: rpyXyz(numbers(attr(origin, 'rpy') ?? '0 0 0'), numbers(attr(origin, 'xyz') ?? '0 0 0')),
      axis: axis ? numbers(attr(axis, 'xyz')) : [1, 0, 0],
      limit: limit ? [Number(attr(limit, 'lower')), Number(attr(limit, 'upper'))] : null,
    };
  });
  const tool = attr(text.match(/<dragteach:tool\b[^>]*>/)[0], 'link');
  return { joints, tool, moving: joints.filter((j) => j.type !== 'fixed') };
}

/** The tool link's frame at joints `q` (4×4, base frame). */
function fkFrame(urdf, q) {
  let t = rpyXyz([0, 0, 0], [0, 0, 0]);
  let i = 0;
  for (const j of urdf.joints) {
    t = matmul(t, j.origin);
    if (j.type !== 'fixed') t = matmul(t, aboutAxis(j.axis, q[i++]));
    if (j.child === urdf.tool) break;
  }
  return t;
}

/** The tool link's origin at joints `q`, metres. */
function fk(urdf, q) {
  const t = fkFrame(urdf, q);
  return [t[0][3], t[1][3], t[2][3]];
}

/** The angle of the rotation between the tool frames at `q0` and `q1`, radians. */
function turned(urdf, q0, q1) {
  const [a, b] = [fkFrame(urdf, q0), fkFrame(urdf, q1)];
  let trace = 0;
  for (let i = 0; i < 3; i++) for (let k = 0; k < 3; k++) trace += a[k][i] * b[k][i];
  return Math.acos(Math.min(1, Math.max(-1, (trace - 1) / 2)));
}

// ---- The page ----

const browser = await chromium.launch({ executablePath: '/usr/bin/chromium', args });
const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
page.setDefaultTimeout(CALL_MS);
const consoleErrors = [];
page.on('console', (m) => { if (m.type() === 'error') consoleErrors.push(m.text()); });
page.on('pageerror', (e) => consoleErrors.push(String(e)));
const state = () => stateOf(page);
const figures = {};

async function home() {
  await page.click('#home');
  await until(page, (s) => !s.homing, 'the arm arrives home', 20_000);
  await sleep(200);
}

/** Chooses a shipped robot in the chooser; waits for the page to show its joints. */
async function choose(file, dof) {
  await page.selectOption('#robot-choice', file);
  const st = await until(page, (s) => s.q_rad.length === dof, `the page shows ${file}'s ${dof} joints`, 10_000);
  // The readouts and the plots are rebuilt on the page's next animation frame.
  await untilInPage(page, (n) => {
    const rows = document.querySelectorAll('#joints > *').length;
    return { done: rows === n, seen: rows };
  }, dof, `the readouts have a row per joint of ${file}`, 5000);
  return st;
}

/** The FK of the page's joints against its tool point, and the joints against the file's limits. */
function judge(urdf, st, what) {
  const miss = norm(sub(fk(urdf, st.q_rad), st.position_m));
  assert(miss < 1e-6, `${what}: the tool point is ${miss.toExponential(2)} m from the URDF's FK of the joints`);
  urdf.moving.forEach((j, i) => {
    if (!j.limit) return;
    const q = st.q_rad[i];
    assert(q >= j.limit[0] - 1e-9 && q <= j.limit[1] + 1e-9, `${what}: joint ${i + 1} at ${q} is outside the file's [${j.limit}]`);
  });
  return miss;
}

/**
 * Drags right, then up, judging each; returns how far the tool went the drag's way (along the
 * screen's right; up in the world for the screen's up, which the camera looks at from a little
 * above, so a screen motion up is mostly a world motion up).
 */
async function dragAndJudge(file) {
  const urdf = readUrdf(readFileSync(join(robotsDir, file), 'utf8'));
  const moved = [];
  for (const [dx, dy] of [[0.08, 0], [0, 0.06]]) {
    const before = await state();
    judge(urdf, before, `${file} before the drag`);
    const samples = await drag(page, [[dx, dy]], { holdMs: 1500 });
    await sleep(400);
    const after = await state();
    const delta = sub(after.position_m, before.position_m);
    const right = dot(delta, before.camera_right);
    const [along, across, want] = dx
      ? [right, norm(delta.map((v, i) => v - right * before.camera_right[i])), 0.6 * dx]
      : [delta[2], Math.abs(right), 0.4 * dy];
    assert(along > want, `${file}: the tool moved ${(along * 100).toFixed(1)} cm the drag's way (want > ${(want * 100).toFixed(1)})`);
    assert(across < 0.5 * along, `${file}: the tool moved ${(across * 100).toFixed(1)} cm off the drag's way`);
    assert(samples.every(withinLimits), `${file}: a joint left its limits during the drag`);
    for (const s of samples.filter((_, i) => i % 5 === 0)) judge(urdf, s, `${file} during the drag`);
    judge(urdf, after, `${file} after the drag`);
    moved.push(Number(along.toFixed(4)));
  }
  return moved;
}

/** Opens the page at `?robot=QUERY` (more parameters may follow) and waits for it to start. */
async function open(query) {
  await page.goto(`${url}?robot=${query}`, { waitUntil: 'domcontentloaded', timeout: 60_000 });
  await untilInPage(page, () => {
    const d = window.dragteach;
    const seen = { ready: !!d?.ready, error: d?.error ?? null };
    return { done: seen.ready || !!seen.error, seen };
  }, null, `the page starts with ?robot=${query}`, 90_000);
  return state();
}

/**
 * The 6-joint arm with its second link's visual a mesh in a ROS package `lab`
 * (`package://lab/meshes/link.stl`) and its third one a mesh nobody has (`gone.stl`), and a
 * unit cube centred on its frame as ASCII STL.
 */
function meshyLab() {
  const six = readFileSync(join(robotsDir, 'schunk_6dof.urdf'), 'utf8');
  let k = 0;
  const meshy = six.replace(/<geometry>\s*<cylinder\b[^>]*\/>\s*<\/geometry>/g, (m) => {
    k += 1;
    if (k === 2) return '<geometry><mesh filename="package://lab/meshes/link.stl" scale="0.06 0.06 0.2"/></geometry>';
    if (k === 3) return '<geometry><mesh filename="package://lab/meshes/gone.stl"/></geometry>';
    return m;
  });
  assert(k >= 3 && meshy.includes('link.stl') && meshy.includes('gone.stl'), `the edit took (${k} cylinders)`);
  const c = (i) => [(i & 1) - 0.5, ((i >> 1) & 1) - 0.5, ((i >> 2) & 1) - 0.5];
  const quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
  const facet = (t) => `facet normal 0 0 0\nouter loop\n${t.map((i) => `vertex ${c(i).join(' ')}\n`).join('')}endloop\nendfacet\n`;
  const cube = `solid cube\n${quads.map((q) => facet([q[0], q[1], q[2]]) + facet([q[0], q[2], q[3]])).join('')}endsolid cube\n`;
  return { meshy, cube };
}

const tests = [
  ['the page starts on the paper arm and lists the shipped arms', async () => {
    await page.goto(url, { waitUntil: 'domcontentloaded', timeout: 60_000 });
    const { seen } = await untilInPage(page, () => {
      const d = window.dragteach;
      const seen = { ready: !!d?.ready, error: d?.error ?? null };
      return { done: seen.ready || !!seen.error, seen };
    }, null, 'the page starts', 90_000);
    assert(!seen.error, `the page shows an error: ${seen.error}`);
    const files = await page.$$eval('#robot-choice option', (os) => os.map((o) => o.value));
    for (const f of ['schunk_4dof.json', 'schunk_6dof.urdf', 'ur5e.urdf', 'panda.urdf']) {
      assert(files.includes(f), `the chooser lists ${f}: ${files}`);
    }
    assert((await state()).q_rad.length === 4, 'the paper arm has four joints');
  }],

  ['the UR5e: chosen, dragged, its tool point the FK of its joints within its limits', async () => {
    // Chosen with the paper's geometric IK in force: the UR5e cannot use it, so it gets the
    // default method, and the panel offers only the methods it can use.
    await evaluate(page, () => window.dragteach.controls.apply({ ik_method: 'sampling' }));
    const st = await choose('ur5e.urdf', 6);
    const methods = await page.$$eval('#ik-method option', (os) => os.map((o) => o.value));
    assert(!methods.includes('sampling') && methods.includes('augmented'), `the UR5e's IK methods: ${methods}`);
    assert(await page.inputValue('#ik-method') === 'augmented', 'the UR5e runs the augmented Jacobian');
    const home = numbers(attr(readFileSync(join(robotsDir, 'ur5e.urdf'), 'utf8').match(/<dragteach:home\b[^>]*>/)[0], 'q'));
    assert(st.q_rad.every((q, i) => Math.abs(q - home[i]) < 1e-6), `starts at its home: ${st.q_rad}`);
    figures.ur5e_drag_along_m = await dragAndJudge('ur5e.urdf');
  }],

  ['the Panda: chosen, dragged, the plots and readouts follow its seven joints', async () => {
    await choose('panda.urdf', 7);
    const names = await evaluate(page, () => window.dragteach.handle.panel().joints);
    assert(names.length === 7 && names[6] === 'panda_joint7', `the panel names the Panda's joints: ${names}`);
    await untilInPage(page, () => {
      const legend = [...document.querySelectorAll('#plots .u-legend .u-series')].map((s) => s.textContent ?? '');
      return { done: legend.some((t) => t.includes('panda_joint7')), seen: legend };
    }, null, 'a plot has a series for joint 7', 5000);
    figures.panda_drag_along_m = await dragAndJudge('panda.urdf');
    await page.screenshot({ path: join(artifacts, 'e2e-panda.png') });
  }],

  ['on the Panda a program is taught and run back to its waypoints', async () => {
    await evaluate(page, () => window.dragteach.handle.program_clear());
    await home();
    await evaluate(page, () => window.dragteach.program.add());
    await drag(page, [[0.06, 0.04]], { holdMs: 1000 });
    await sleep(300);
    await evaluate(page, () => window.dragteach.program.add());
    const view = await evaluate(page, () => window.dragteach.handle.program());
    assert(view.program.waypoints.length === 2, `two waypoints: ${view.program.waypoints.length}`);
    const taught = await evaluate(page, () => window.dragteach.handle.program_json());
    const q = JSON.parse(taught).waypoints.map((w) => w.q_rad);
    assert(q.every((w) => w.length === 7), 'each waypoint has the Panda\'s seven joints');
    await home();
    const v = await evaluate(page, () => window.dragteach.handle.program_check());
    assert(v.outcome === 'planned', `refused: ${JSON.stringify(v.issues)}`);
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
    const end = await state();
    const last = v.program.waypoints[1];
    const miss = norm(sub(end.position_m, last.position_m));
    const dq = Math.max(...end.q_rad.map((x, i) => Math.abs(x - q[1][i])));
    assert(miss < 1e-3 && dq < 0.01, `the run ended ${miss} m and ${dq} rad from the last waypoint`);
    judge(readUrdf(readFileSync(join(robotsDir, 'panda.urdf'), 'utf8')), end, 'the Panda after the run');
    figures.panda_program_end_off_rad = dq;
  }],

  ['on the Panda in full pose, translation-only guiding moves the tool and holds its orientation', async () => {
    const urdf = readUrdf(readFileSync(join(robotsDir, 'panda.urdf'), 'utf8'));
    assert(await page.isVisible('#task'), 'the full pose task is offered on seven joints');
    await page.selectOption('#task', 'pose');
    await page.selectOption('#guiding', 'translation');
    const p = await evaluate(page, () => window.dragteach.handle.params());
    assert(p.task === 'pose' && p.guiding === 'translation', `the controller has them: ${p.task} ${p.guiding}`);
    assert(await page.isVisible('#rotation-locks'), 'the rotation locks show in the full pose task');
    const before = await state();
    await drag(page, [[0.07, 0.04]], { holdMs: 1200 });
    await sleep(400);
    const after = await state();
    const moved = norm(sub(after.position_m, before.position_m));
    const turn = turned(urdf, before.q_rad, after.q_rad);
    assert(moved > 0.03, `the tool moved only ${(moved * 100).toFixed(1)} cm`);
    assert(turn < 2e-3, `the tool turned ${turn.toExponential(2)} rad (by the URDF's FK)`);
    judge(urdf, after, 'the Panda after the full pose drag');
    figures.panda_full_pose_translation = { moved_m: Number(moved.toFixed(4)), turned_rad: Number(turn.toExponential(2)) };

    // Rotation only: the ring around the handle, twisted a quarter turn, turns the tool about
    // the view and holds its point.
    await page.selectOption('#guiding', 'rotation');
    await sleep(300);
    const st = await state();
    assert(st.ring_radius_m > 0, 'the ring is shown in the full pose task');
    const [x0, y0] = st.ee_client_px;
    const r = st.ring_radius_m * st.px_per_m;
    await page.mouse.move(x0 + r, y0);
    await page.mouse.down();
    const twisting = (await state()).twisting;
    for (let k = 1; k <= 20; k++) {
      const a = (k / 20) * (Math.PI / 2);
      const now = await state();
      const [cx, cy] = now.ee_client_px;
      await page.mouse.move(cx + r * Math.cos(a), cy - r * Math.sin(a));
      await sleep(40);
    }
    await sleep(1500);
    const held = await state();
    await page.mouse.up();
    await sleep(400);
    const end = await state();
    assert(twisting, 'the press on the ring twists it, not the handle');
    const twist = turned(urdf, st.q_rad, end.q_rad);
    const shift = norm(sub(end.position_m, st.position_m));
    assert(norm(held.torque_n_m) > 0.1 || twist > 0.3, `no torque while held: ${held.torque_n_m}`);
    assert(twist > 0.3, `the ring turned the tool only ${twist.toFixed(3)} rad`);
    assert(shift < 2e-3, `the tool point moved ${(shift * 1000).toFixed(2)} mm in rotation only`);
    assert(norm(end.torque_n_m) === 0, 'released: no torque');
    judge(urdf, end, 'the Panda after the twist');
    figures.panda_ring_twist = { turned_rad: Number(twist.toFixed(3)), point_moved_mm: Number((shift * 1000).toFixed(3)) };

    await page.selectOption('#task', 'position');
    await page.selectOption('#guiding', 'free');
    assert(await page.isHidden('#rotation-locks'), 'no rotation locks in the position task');
    assert((await state()).ring_radius_m == null, 'no ring in the position task');
  }],

  ['a broken URDF is refused with its message shown, and the Panda stays', async () => {
    const before = await state();
    const good = readFileSync(join(robotsDir, 'ur5e.urdf'), 'utf8');
    const broken = good.replace('<child link="shoulder_link"/>', '<child link="no_such_link"/>');
    assert(broken !== good, 'the edit took');
    // Opened with the file button, as a person would.
    await page.setInputFiles('#robot-file', { name: 'broken.urdf', mimeType: 'application/xml', buffer: Buffer.from(broken) });
    await page.waitForFunction(() => !document.getElementById('robot-error').hidden, null, { timeout: 5000 });
    const shown = await page.textContent('#robot-error');
    assert(/no_such_link/.test(shown), `the message names the element: ${shown}`);
    figures.broken_urdf_message = shown;
    const after = await state();
    assert(after.q_rad.length === 7, 'the Panda is still shown');
    assert(norm(sub(after.position_m, before.position_m)) < 1e-3, 'the arm did not move');
    assert((await evaluate(page, () => window.dragteach.handle.program())).program.waypoints.length === 2, 'the program is kept');
    // Text that is not XML, and an empty file.
    for (const text of ['<robot name="x"><link', '']) {
      const name = await evaluate(page, (t) => window.dragteach.robots.load(t, 'bad.urdf'), text);
      assert(name === null, `refused: ${JSON.stringify(text)}`);
      assert((await evaluate(page, () => window.dragteach.robots.error())).length > 10, 'a message is shown');
    }
    // A good file dropped onto the page then loads, and clears the message.
    await evaluate(page, (text) => {
      const dt = new DataTransfer();
      dt.items.add(new File([text], 'ur5e.urdf', { type: 'application/xml' }));
      document.getElementById('canvas').dispatchEvent(new DragEvent('drop', { dataTransfer: dt, bubbles: true, cancelable: true }));
    }, good);
    await until(page, (s) => s.q_rad.length === 6, 'the opened UR5e is shown', 5000);
    assert(await page.isHidden('#robot-error'), 'the message is gone');
  }],

  ['back to the paper arm: four joints, and nothing went wrong on the console', async () => {
    await choose('schunk_4dof.json', 4);
    const methods = await page.$$eval('#ik-method option', (os) => os.map((o) => o.value));
    assert(methods.includes('sampling'), `the paper arm offers its geometric IK again: ${methods}`);
    assert(consoleErrors.length === 0, `console errors: ${consoleErrors.join(' | ')}`);
    assert(await page.isHidden('#task'), 'no full pose task on four joints');
  }],

  ['?robot= opens a robot from an address or a shipped arm by name, and refuses a missing one', async () => {
    const six = readFileSync(join(robotsDir, 'schunk_6dof.urdf'), 'utf8');
    // By path: the page's own address ends with the same text in its query.
    await page.route((u) => u.pathname === '/lab/arm6.urdf', (r) => r.fulfill({ status: 200, contentType: 'application/xml', body: six }));
    await page.route((u) => u.pathname === '/lab/missing.urdf', (r) => r.fulfill({ status: 404, body: 'no such file' }));
    let st = await open('/lab/arm6.urdf');
    assert(st.q_rad.length === 6, `the addressed robot has six joints: ${st.q_rad.length}`);
    const label = await page.$eval('#robot-choice', (s) => s.selectedOptions[0]?.textContent ?? '');
    assert(/arm6\.urdf/.test(label), `the chooser says where it came from: ${label}`);
    st = await open('panda.urdf');
    assert(st.q_rad.length === 7, 'a shipped arm by its name');
    assert(await page.$eval('#robot-choice', (s) => s.value) === 'panda.urdf', 'chosen in the chooser');
    st = await open('/lab/missing.urdf');
    assert(st.q_rad.length === 4, 'a missing robot leaves the paper arm');
    const shown = await page.textContent('#robot-error');
    assert(/404/.test(shown), `the refusal says why: ${shown}`);
    figures.missing_robot_message = shown;
  }],

  ['a URDF\'s meshes come from beside its address, or with it when dropped; one not had is named', async () => {
    const { meshy, cube } = meshyLab();
    await page.route((u) => u.pathname === '/lab/urdf/meshy.urdf', (r) => r.fulfill({ status: 200, contentType: 'application/xml', body: meshy }));
    await page.route((u) => u.pathname === '/lab/meshes/link.stl', (r) => r.fulfill({ status: 200, contentType: 'model/stl', body: cube }));
    const st = await open('/lab/urdf/meshy.urdf');
    assert(st.q_rad.length === 6, `the addressed robot has six joints: ${st.q_rad.length}`);
    const missing = () => evaluate(page, () => window.dragteach.handle.meshes_missing());
    const note = () => evaluate(page, () => window.dragteach.robots.meshNote());
    let left = await missing();
    assert(JSON.stringify(left) === JSON.stringify(['package://lab/meshes/gone.stl']), `fetched from ../meshes beside the URDF: ${left}`);
    let said = await note();
    assert(/^1 mesh not drawn/.test(said) && /gone\.stl: not found/.test(said), `the missing mesh is named: ${said}`);
    figures.mesh_missing_note = said;

    // Dropped with the URDF: a file that is no mesh is refused, naming it; a good one is drawn.
    const dropFiles = (files) => evaluate(page, (fs) => {
      const dt = new DataTransfer();
      for (const [name, text] of fs) dt.items.add(new File([text], name));
      document.getElementById('canvas').dispatchEvent(new DragEvent('drop', { dataTransfer: dt, bubbles: true, cancelable: true }));
    }, files);
    await dropFiles([['meshy.urdf', meshy], ['gone.stl', 'solid broken\nfacet normal']]);
    await page.waitForFunction(() => /gone\.stl/.test(window.dragteach.robots.meshNote()) && !/not found/.test(window.dragteach.robots.meshNote()), null, { timeout: 5000 });
    said = await note();
    assert(/"gone\.stl"/.test(said), `the unreadable mesh is named: ${said}`);
    figures.mesh_unreadable_note = said;
    await dropFiles([['meshy.urdf', meshy], ['gone.stl', cube]]);
    await page.waitForFunction(() => window.dragteach.handle.meshes_missing().length === 0, null, { timeout: 5000 });
    left = await missing();
    assert(left.length === 0, `every mesh is drawn: ${left}`);
    assert(await note() === '', 'the note is gone');
    // The places looked at first answer 404, which the browser logs; nothing else may.
    const others = consoleErrors.filter((e) => !/Failed to load resource/.test(e));
    assert(others.length === 0, `console errors: ${others.join(' | ')}`);
  }],

  ['?package=NAME=URL says where a package\'s meshes are; a malformed one is refused, naming it', async () => {
    // The routes of the test before stay: the URDF and link.stl beside it. gone.stl is only
    // in the package's folder elsewhere; link.stl is not there, and comes from beside.
    const { cube } = meshyLab();
    await page.route((u) => u.pathname === '/packages/lab/meshes/gone.stl', (r) => r.fulfill({ status: 200, contentType: 'model/stl', body: cube }));
    let st = await open('/lab/urdf/meshy.urdf&package=lab=/packages/lab');
    assert(st.q_rad.length === 6, `the addressed robot: ${st.q_rad.length} joints`);
    const left = await evaluate(page, () => window.dragteach.handle.meshes_missing());
    assert(left.length === 0, `every mesh is drawn, gone.stl from the package's folder: ${left}`);
    assert(await evaluate(page, () => window.dragteach.robots.meshNote()) === '', 'no note');
    st = await open('/lab/urdf/meshy.urdf&package=lab');
    assert(st.q_rad.length === 4, `a malformed package leaves the paper arm: ${st.q_rad.length} joints`);
    const shown = await page.textContent('#robot-error');
    assert(/\?package=lab: want NAME=URL/.test(shown), `the refusal names it: ${shown}`);
    figures.bad_package_message = shown;
  }],
];

const [passed, failed] = await runTests(tests);
console.log(JSON.stringify(figures));
await browser.close();
console.log(`${passed} passed, ${failed} failed`);
process.exit(failed ? 1 : 0);
