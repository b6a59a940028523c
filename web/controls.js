// Controller and spring parameters. Every change sends the whole parameter set; the
// controller checks it as a whole (ranges, and the ceilings and floors of the safety
// configuration) and blends it in, so nothing jumps.
const $ = (id) => document.getElementById(id);

// The span each slider offers. Where the safety configuration in force has a ceiling or a
// floor (handle.param_ranges(), from the core: the default one, or the bridge's), the slider
// stops there instead, so those ends are not written here.
const SLIDERS = [
  { key: 'admittance_m_per_n_s', label: 'admittance Ka', min: 0, step: 0.0005, unit: 'm/(N·s)', digits: 4 },
  { key: 'kp_per_s', label: 'Kp', min: 0, max: 50, step: 0.5, unit: '1/s', digits: 1 },
  { key: 'ki_per_s2', label: 'Ki', min: 0, max: 20, step: 0.5, unit: '1/s²', digits: 1 },
  { key: 'kd', label: 'Kd', min: 0, max: 3, step: 0.05, unit: '', digits: 2 },
  { key: 'speed_cap_m_per_s', label: 'speed cap', min: 0.01, step: 0.01, unit: 'm/s', digits: 2 },
  { key: 'deadband_n', label: 'deadband', max: 10, step: 0.5, unit: 'N', digits: 1 },
  { key: 'filter_time_constant_s', label: 'force filter τ', min: 0, max: 0.2, step: 0.005, unit: 's', digits: 3 },
  { key: 'null_space_gain_per_s', label: 'null-space gain', min: 0, max: 20, step: 0.5, unit: '1/s', digits: 1 },
];
const SPRING = [
  { key: 'stiffness_n_per_m', label: 'mouse spring k', min: 20, max: 1000, step: 10, unit: 'N/m', digits: 0 },
  { key: 'max_force_n', label: 'mouse force cap', min: 1, max: 100, step: 1, unit: 'N', digits: 0 },
];
const METHODS = [
  ['augmented', 'augmented Jacobian (paper)'],
  ['projection', 'gradient projection'],
  ['dls', 'damped least squares'],
  ['sampling', 'geometric, ε sampled (paper)'],
];

function slider(spec, onInput) {
  const label = document.createElement('label');
  label.className = 'slider';
  label.innerHTML = `<span>${spec.label}</span><input type="range" min="${spec.min ?? 0}" max="${spec.max ?? 1}" step="${spec.step}"><output></output>`;
  const input = label.querySelector('input');
  const out = label.querySelector('output');
  input.dataset.key = spec.key;
  const show = () => { out.textContent = `${Number(input.value).toFixed(spec.digits)} ${spec.unit}`; };
  input.addEventListener('input', () => { show(); onInput(spec.key, Number(input.value)); });
  return {
    label,
    // An announcement from a bridge must not move the thumb under the user's pointer.
    set(v) { if (document.activeElement !== input) { input.value = v; show(); } },
    // The ends: the safety configuration's ceiling or floor where it has one, else the
    // slider's own span within the core's range.
    limit(range) {
      if (!range) return;
      const min = range.floor ?? Math.max(spec.min ?? range.min, range.min);
      const max = range.ceiling ?? Math.min(spec.max ?? range.max, range.max);
      input.min = String(min);
      input.max = String(max);
      const bounds = [
        range.floor != null ? `floor ${range.floor} ${spec.unit}` : null,
        range.ceiling != null ? `ceiling ${range.ceiling} ${spec.unit}` : null,
      ].filter(Boolean);
      input.dataset.ceiling = range.ceiling ?? '';
      input.dataset.floor = range.floor ?? '';
      label.title = bounds.length ? `${spec.key}: ${bounds.join(', ')} (safety configuration)` : spec.key;
    },
  };
}

// One line on the safety configuration in force.
function safetySummary(safety) {
  const zones = safety.zones ?? [];
  const kinds = ['keep_in', 'keep_out', 'floor']
    .map((k) => [k, zones.filter((z) => z.kind === k).length])
    .filter(([, n]) => n > 0)
    .map(([k, n]) => `${n} ${k.replaceAll('_', '-')}`);
  const c = safety.ceilings;
  return `safety: speed ≤ ${c.speed_cap_m_per_s} m/s, force ≤ ${c.saturation_n} N, push stop ${c.replay_stop_force_n} N; ` +
    (kinds.length ? `zones: ${kinds.join(', ')}` : 'no zones');
}

export function setupControls(handle, WebHandle) {
  const box = $('controls');
  const err = $('params-error');
  const fail = (e) => { err.textContent = e?.message ?? String(e); err.hidden = false; };
  const ok = () => { err.hidden = true; };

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
  const applySpring = (change) => {
    try {
      handle.set_spring({ ...handle.spring(), ...change });
      ok();
    } catch (e) {
      fail(e);
      refresh();
    }
  };

  const sliders = SLIDERS.map((s) => slider(s, (key, v) => apply({ [key]: v })));
  const springs = SPRING.map((s) => slider(s, (key, v) => applySpring({ [key]: v })));
  sliders.forEach((s) => box.appendChild(s.label));

  const axes = document.createElement('div');
  axes.className = 'row';
  axes.innerHTML = '<span class="muted">axes</span>' +
    ['x', 'y', 'z'].map((a, i) => `<label><input type="checkbox" data-axis="${i}"> ${a}</label>`).join('');
  box.appendChild(axes);
  const axisBoxes = [...axes.querySelectorAll('input')];
  axisBoxes.forEach((cb) => cb.addEventListener('change', () => apply({ axis_mask: axisBoxes.map((b) => b.checked) })));

  const methodRow = document.createElement('label');
  methodRow.className = 'row';
  methodRow.innerHTML = '<span class="muted">IK method</span><select id="ik-method"></select>';
  const select = methodRow.querySelector('select');
  METHODS.forEach(([v, t]) => select.add(new Option(t, v)));
  select.addEventListener('change', () => apply({ ik_method: select.value }));
  box.appendChild(methodRow);

  const optRow = document.createElement('label');
  optRow.className = 'row';
  optRow.innerHTML = '<input id="optimize" type="checkbox"> configuration optimization (lower W(q))';
  const optimize = optRow.querySelector('input');
  optimize.addEventListener('change', () => apply({ optimize: optimize.checked }));
  box.appendChild(optRow);
  springs.forEach((s) => box.appendChild(s.label));

  const safetyStatus = $('safety-status');
  function refresh() {
    const p = handle.params();
    const ranges = new Map(handle.param_ranges().map((r) => [r.name, r]));
    SLIDERS.forEach((s, i) => {
      sliders[i].limit(ranges.get(s.key));
      sliders[i].set(p[s.key]);
    });
    if (safetyStatus) safetyStatus.textContent = safetySummary(handle.safety());
    axisBoxes.forEach((b, i) => { b.checked = p.axis_mask[i]; });
    select.value = p.ik_method;
    optimize.checked = p.optimize;
    const sp = handle.spring();
    SPRING.forEach((s, i) => springs[i].set(sp[s.key]));
  }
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
    const file = e.target.files?.[0];
    if (file) loadSafety(await file.text());
    e.target.value = '';
  });
  refresh();
  return { apply, applySpring, refresh, preset, loadSafety };
}
