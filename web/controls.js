// Controller and spring parameters. Every change sends the whole parameter set; the
// controller checks it as a whole (ranges, and the ceilings and floors of the safety
// configuration) and blends it in, so nothing jumps. The sliders, their ends and the IK
// methods are what Rust says (`handle.panel()`).
import { $, messageOf } from './page.js';

/**
 * One slider, built from what Rust says of it: the field it sets, its label, unit, step
 * and ends.
 * @param {Slider} spec
 * @param {(key: string, value: number) => void} onInput
 */
function slider(spec, onInput) {
  const label = document.createElement('label');
  label.className = 'slider';
  label.innerHTML = `<span>${spec.label}</span><input type="range" min="${spec.min}" max="${spec.max}" step="${spec.step}"><output></output>`;
  const input = /** @type {HTMLInputElement} */ (label.querySelector('input'));
  const out = /** @type {HTMLOutputElement} */ (label.querySelector('output'));
  input.dataset.key = spec.name;
  const show = () => { out.textContent = `${Number(input.value).toFixed(spec.digits)} ${spec.unit}`; };
  input.addEventListener('input', () => { show(); onInput(spec.name, Number(input.value)); });
  return {
    label,
    /** @param {number} v */
    // An announcement from a bridge must not move the thumb under the user's pointer.
    set(v) { if (document.activeElement !== input) { input.value = String(v); show(); } },
    /**
     * The ends under the safety configuration in force: its ceiling or floor where it has
     * one (named in the tooltip), else the slider's own span within the parameter's range.
     * @param {Slider} now this slider as `handle.panel()` gives it now
     */
    limit(now) {
      input.min = String(now.min);
      input.max = String(now.max);
      const bounds = [
        now.floor != null ? `floor ${now.floor} ${spec.unit}` : null,
        now.ceiling != null ? `ceiling ${now.ceiling} ${spec.unit}` : null,
      ].filter(Boolean);
      input.dataset.ceiling = String(now.ceiling ?? '');
      input.dataset.floor = String(now.floor ?? '');
      label.title = bounds.length ? `${spec.name}: ${bounds.join(', ')} (safety configuration)` : spec.name;
    },
  };
}

/**
 * One line on the safety configuration in force.
 * @param {Required<Safety>} safety
 */
function safetySummary(safety) {
  const zones = safety.zones ?? [];
  /** @type {ZoneKind[]} */
  const order = ['keep_in', 'keep_out', 'floor'];
  const kinds = order
    .map((k) => /** @type {[ZoneKind, number]} */ ([k, zones.filter((z) => z.kind === k).length]))
    .filter(([, n]) => n > 0)
    .map(([k, n]) => `${n} ${k.replaceAll('_', '-')}`);
  const c = safety.ceilings;
  return `safety: speed ≤ ${c.speed_cap_m_per_s} m/s, force ≤ ${c.saturation_n} N, push stop ${c.replay_stop_force_n} N; ` +
    (kinds.length ? `zones: ${kinds.join(', ')}` : 'no zones');
}

/**
 * @typedef {import('./pkg/dragteach_web.js').Params} Params
 * @typedef {import('./pkg/dragteach_web.js').Safety} Safety
 * @typedef {import('./pkg/dragteach_web.js').Slider} Slider
 * @typedef {import('./pkg/dragteach_web.js').SpringParams} SpringParams
 * @typedef {import('./pkg/dragteach_web.js').ZoneKind} ZoneKind
 */

/**
 * The controller's and the spring's controls, the presets and the page's own safety
 * configuration.
 * @param {import('./pkg/dragteach_web.js').WebHandle} handle
 * @param {typeof import('./pkg/dragteach_web.js').WebHandle} WebHandle
 */
export function setupControls(handle, WebHandle) {
  const box = $('controls');
  const err = $('params-error');
  /** @param {unknown} e */
  const fail = (e) => { err.textContent = messageOf(e); err.hidden = false; };
  const ok = () => { err.hidden = true; };

  /** @param {Partial<Params>} change */
  const apply = (change) => {
    try {
      const params = { ...handle.params(), ...change };
      handle.set_params(params);
      ok();
    } catch (e) {
      fail(e);
      refresh();
    }
  };
  /** @param {Partial<SpringParams>} change */
  const applySpring = (change) => {
    try {
      handle.set_spring({ ...handle.spring(), ...change });
      ok();
    } catch (e) {
      fail(e);
      refresh();
    }
  };

  const panel = handle.panel();
  const sliders = panel.sliders.map((s) => slider(s, (key, v) => apply({ [key]: v })));
  const springs = panel.spring.map((s) => slider(s, (key, v) => applySpring({ [key]: v })));
  sliders.forEach((s) => box.appendChild(s.label));

  const axes = document.createElement('div');
  axes.className = 'row';
  axes.innerHTML = '<span class="muted">axes</span>' +
    ['x', 'y', 'z'].map((a, i) => `<label><input type="checkbox" data-axis="${i}"> ${a}</label>`).join('');
  box.appendChild(axes);
  const axisBoxes = [...axes.querySelectorAll('input')];
  /** @returns {[boolean, boolean, boolean]} */
  const axisMask = () => [axisBoxes[0].checked, axisBoxes[1].checked, axisBoxes[2].checked];
  axisBoxes.forEach((cb) => cb.addEventListener('change', () => apply({ axis_mask: axisMask() })));

  const methodRow = document.createElement('label');
  methodRow.className = 'row';
  methodRow.innerHTML = '<span class="muted">IK method</span><select id="ik-method"></select>';
  const select = /** @type {HTMLSelectElement} */ (methodRow.querySelector('select'));
  panel.ik_methods.forEach((m) => select.add(new Option(m.label, m.name)));
  select.addEventListener('change', () => apply({ ik_method: /** @type {Params['ik_method']} */ (select.value) }));
  box.appendChild(methodRow);

  const optRow = document.createElement('label');
  optRow.className = 'row';
  optRow.innerHTML = '<input id="optimize" type="checkbox"> configuration optimization (lower W(q))';
  const optimize = /** @type {HTMLInputElement} */ (optRow.querySelector('input'));
  optimize.addEventListener('change', () => apply({ optimize: optimize.checked }));
  box.appendChild(optRow);

  // Guiding: the task (full pose on arms of six joints or more), the mode, the rotation locks.
  const taskRow = document.createElement('label');
  taskRow.className = 'row';
  taskRow.innerHTML = '<span class="muted">task</span><select id="task">' +
    '<option value="position">tool position</option><option value="pose">full pose (force and torque)</option></select>';
  const task = /** @type {HTMLSelectElement} */ (taskRow.querySelector('select'));
  task.addEventListener('change', () => { apply({ task: /** @type {Params['task']} */ (task.value) }); refresh(); });
  box.appendChild(taskRow);
  const guidingRow = document.createElement('label');
  guidingRow.className = 'row';
  guidingRow.innerHTML = '<span class="muted">guiding</span><select id="guiding"></select>';
  const guiding = /** @type {HTMLSelectElement} */ (guidingRow.querySelector('select'));
  panel.guiding_modes.forEach((m) => guiding.add(new Option(m.label, m.name)));
  guiding.addEventListener('change', () => apply({ guiding: /** @type {Params['guiding']} */ (guiding.value) }));
  box.appendChild(guidingRow);
  const rotations = document.createElement('div');
  rotations.className = 'row';
  rotations.id = 'rotation-locks';
  rotations.innerHTML = '<span class="muted">turn about</span>' +
    ['x', 'y', 'z'].map((a, i) => `<label><input type="checkbox" data-rotation="${i}"> ${a}</label>`).join('');
  box.appendChild(rotations);
  const rotationBoxes = [...rotations.querySelectorAll('input')];
  /** @returns {[boolean, boolean, boolean]} */
  const rotationMask = () => [rotationBoxes[0].checked, rotationBoxes[1].checked, rotationBoxes[2].checked];
  rotationBoxes.forEach((cb) => cb.addEventListener('change', () => apply({ rotation_mask: rotationMask() })));
  springs.forEach((s) => box.appendChild(s.label));

  const safetyStatus = $('safety-status');
  function refresh() {
    const p = handle.params();
    // The ends under the safety configuration in force (the page's, or the bridge's). Each
    // slider's name is a field of the parameters (Rust's panel tests say so).
    const now = handle.panel();
    now.sliders.forEach((s, i) => {
      sliders[i].limit(s);
      sliders[i].set(Number(p[/** @type {keyof Params} */ (s.name)]));
    });
    if (safetyStatus) safetyStatus.textContent = safetySummary(handle.safety());
    axisBoxes.forEach((b, i) => { b.checked = p.axis_mask[i]; });
    // The methods the robot shown can use (the paper's geometric IK needs its arm).
    if (select.options.length !== now.ik_methods.length) {
      select.replaceChildren(...now.ik_methods.map((m) => new Option(m.label, m.name)));
    }
    select.value = p.ik_method;
    optimize.checked = p.optimize;
    // The full pose task only where the arm has the joints for it.
    taskRow.hidden = !now.full_pose;
    rotations.hidden = !now.full_pose || p.task !== 'pose';
    task.value = p.task ?? 'position';
    guiding.value = p.guiding ?? 'free';
    const locks = p.rotation_mask ?? [true, true, true];
    rotationBoxes.forEach((b, i) => { b.checked = locks[i]; });
    const sp = handle.spring();
    now.spring.forEach((s, i) => springs[i].set(Number(sp[/** @type {keyof SpringParams} */ (s.name)])));
  }
  /** @param {string} name */
  const preset = (name) => {
    try {
      handle.set_params(WebHandle.preset(name));
      ok();
    } catch (e) {
      fail(e);
    }
    refresh();
  };
  $('preset-default').addEventListener('click', () => preset('default'));
  $('preset-paper').addEventListener('click', () => preset('paper'));

  // A safety configuration for the page's own simulation (zones, tighter limits).
  /** @param {string} text */
  const loadSafety = (text) => {
    try {
      const fitted = handle.set_safety(text);
      ok();
      refresh();
      return fitted;
    } catch (e) {
      fail(e);
      return null;
    }
  };
  $('load-safety')?.addEventListener('change', async (e) => {
    const target = /** @type {HTMLInputElement} */ (e.target);
    const file = target.files?.[0];
    if (file) loadSafety(await file.text());
    target.value = '';
  });
  refresh();
  return { apply, applySpring, refresh, preset, loadSafety };
}
