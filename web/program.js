// The teach program: Add waypoint (the button and the space bar), the list (select, rename,
// reorder, duplicate, delete, each segment's motion, speed, blend radius and dwell), check,
// run with pause, step, stop and the speed override, the timeline, and JSON, CSV and ROS
// files. The program itself lives in the wasm module (the teach crate's); this script only
// shows it and passes edits on, each refused there with the reason when it is bad.
import { $, download, messageOf } from './page.js';

/** @typedef {import('./pkg/dragteach_web.js').State} State */
/** @typedef {import('./pkg/dragteach_web.js').ProgramView} ProgramView */
/** @typedef {import('./pkg/dragteach_web.js').Waypoint} Waypoint */

/**
 * Sets an element's text only when it changes (a write of the same text still costs the
 * page a style pass every frame).
 * @param {string} id
 * @param {string} text
 */
function setText(id, text) {
  const e = $(id);
  if (e.textContent !== text) e.textContent = text;
}

/**
 * @param {string} tag
 * @param {Partial<HTMLElement> & Record<string, unknown>} props
 * @param {(Node | string)[]} children
 */
function el(tag, props = {}, children = []) {
  const e = document.createElement(tag);
  Object.assign(e, props);
  e.append(...children);
  return e;
}

/**
 * The program panel.
 * @param {import('./pkg/dragteach_web.js').WebHandle} handle
 * @param {() => void} flush sends what the module queued for a bridge
 */
export function setupProgram(handle, flush) {
  const err = $('program-error');
  /** @param {unknown} e */
  const fail = (e) => { err.textContent = messageOf(e); err.hidden = false; };
  /**
   * `fn`, its exceptions shown beside the program's buttons; the list redrawn after it.
   * @template {unknown[]} A
   * @template R
   * @param {(...a: A) => R} fn
   * @returns {(...a: A) => R | undefined}
   */
  const guard = (fn) => (...a) => {
    try {
      err.hidden = true;
      return fn(...a);
    } catch (e) {
      fail(e);
      return undefined;
    } finally {
      flush();
      render();
    }
  };
  /** @type {ProgramView | null} */
  let view = null;
  let shownRevision = -1;
  const overrideInput = /** @type {HTMLInputElement} */ ($('program-override'));
  const timeline = /** @type {HTMLInputElement} */ ($('program-timeline'));
  const speedOverride = () => Number(overrideInput.value) / 100;

  /**
   * A number field of a waypoint's segment.
   * @param {string} label
   * @param {number} value
   * @param {number} step
   * @param {(v: number) => void} set
   */
  function numberField(label, value, step, set) {
    const input = /** @type {HTMLInputElement} */ (el('input', { type: 'number', value: String(value), step: String(step), title: label }));
    input.setAttribute('aria-label', label);
    input.dataset.field = label;
    input.addEventListener('change', guard(() => set(input.value.trim() === '' ? NaN : Number(input.value))));
    return input;
  }

  /**
   * One waypoint's row (the module writes every field of a waypoint it gives).
   * @param {Required<Waypoint>} w
   * @param {number} i
   * @param {ProgramView} v
   */
  function row(w, i, v) {
    const issues = v.issues.filter((x) => x.waypoint === i);
    const li = el('li', { className: issues.length ? 'refused' : '' });
    li.dataset.index = String(i);
    const settings = () => ({ motion: w.motion, speed: w.speed, blend_radius_m: w.blend_radius_m, dwell_s: w.dwell_s });
    /** @param {Partial<ReturnType<typeof settings>>} change */
    const setSegment = (change) => handle.program_set_segment(i, { ...settings(), ...change });
    const name = /** @type {HTMLInputElement} */ (el('input', { type: 'text', value: w.name, className: 'wp-name', title: 'name (click to select)' }));
    name.setAttribute('aria-label', 'waypoint name');
    name.addEventListener('focus', guard(() => { if (view?.selected !== i) handle.program_select(i); }));
    name.addEventListener('change', guard(() => handle.program_rename(i, name.value)));
    const motion = /** @type {HTMLSelectElement} */ (el('select', { title: 'how the segment arriving here moves' }, [
      el('option', { value: 'joint', textContent: 'joint' }),
      el('option', { value: 'line', textContent: 'line' }),
    ]));
    motion.value = w.motion;
    motion.dataset.field = 'motion';
    motion.addEventListener('change', guard(() => setSegment({ motion: /** @type {'joint' | 'line'} */ (motion.value) })));
    /**
     * @param {string} text
     * @param {string} title
     * @param {() => void} fn
     */
    const button = (text, title, fn) => {
      const b = el('button', { textContent: text, title });
      b.addEventListener('click', guard(fn));
      return b;
    };
    const n = v.program.waypoints.length;
    const first = el('div', { className: 'wp-row' }, [
      el('span', { className: 'wp-index', textContent: String(i + 1) }),
      name,
      button('↑', 'move up', () => { if (i > 0) handle.program_reorder(i, i - 1); }),
      button('↓', 'move down', () => { if (i < n - 1) handle.program_reorder(i, i + 1); }),
      button('dup', 'duplicate', () => handle.program_duplicate(i)),
      button('✕', 'delete', () => handle.program_remove(i)),
    ]);
    const second = el('div', { className: 'wp-row wp-segment' }, [
      motion,
      el('label', { title: 'speed, a fraction of the limits' }, ['speed ', numberField('speed', w.speed, 0.05, (s) => setSegment({ speed: s }))]),
      el('label', { title: 'blend radius, m' }, ['blend ', numberField('blend_radius_m', w.blend_radius_m, 0.005, (b) => setSegment({ blend_radius_m: b }))]),
      el('label', { title: 'dwell, s' }, ['dwell ', numberField('dwell_s', w.dwell_s, 0.1, (d) => setSegment({ dwell_s: d }))]),
    ]);
    li.append(first, second, ...issues.map((x) => el('p', { className: 'error-text wp-issue', textContent: `${x.part === 'segment' ? 'segment' : 'point'}: ${x.message}` })));
    li.addEventListener('click', (e) => {
      if (e.target === li || e.target === first || /** @type {HTMLElement} */ (e.target).classList.contains('wp-index')) guard(() => handle.program_select(i))();
    });
    return li;
  }

  // Under the timeline, the planned tool speed (teal) and W (blue) along the program's clock,
  // each scaled to its own range, what the last run did (dashed: its tool speed and W on the
  // same scales; orange: the hand force on the arm, 0 to its largest, at least 1 N), and the
  // time the run (or the scrub) is at.
  const profileCanvas = /** @type {HTMLCanvasElement} */ ($('program-profile'));
  /** @type {import('./pkg/dragteach_web.js').TracePoint[]} the last run's trace */
  let trace = [];
  let traceReadMs = 0;
  /** Reads the run's trace again, at most ten times a second unless `now`. */
  const readTrace = (now = false) => {
    const t = performance.now();
    if (!now && t - traceReadMs < 100) return;
    traceReadMs = t;
    trace = handle.program_trace().points;
  };
  /**
   * @param {ProgramView | null} v
   * @param {number | null} atS
   */
  function drawTimeline(v, atS) {
    const ctx = profileCanvas.getContext('2d');
    if (!ctx || !v) return;
    const { width: w, height: h } = profileCanvas;
    ctx.clearRect(0, 0, w, h);
    const pts = v.timeline;
    if (pts.length < 2) return;
    const end = pts[pts.length - 1].t_s || 1;
    /**
     * @template {{ t_s: number }} P
     * @param {P[]} list
     * @param {(p: P) => number} f
     * @param {[number, number]} range
     * @param {string} colour
     * @param {number[]} [dash]
     */
    const series = (list, f, [lo, hi], colour, dash = []) => {
      ctx.strokeStyle = colour;
      ctx.setLineDash(dash);
      ctx.beginPath();
      list.forEach((p, i) => {
        const x = (p.t_s / end) * w;
        const y = h - 3 - ((f(p) - lo) / (hi - lo || 1)) * (h - 6);
        if (i) ctx.lineTo(x, y);
        else ctx.moveTo(x, y);
      });
      ctx.stroke();
      ctx.setLineDash([]);
    };
    /**
     * The range of `f` over the plan and the trace together.
     * @param {(p: { speed_m_per_s: number, w: number }) => number} f
     * @returns {[number, number]}
     */
    const range = (f) => {
      const ys = [...pts.map(f), ...trace.map(f)];
      return [Math.min(...ys), Math.max(...ys)];
    };
    const speed = range((p) => p.speed_m_per_s);
    const wRange = range((p) => p.w);
    series(pts, (p) => p.speed_m_per_s, speed, '#46c2a8');
    series(pts, (p) => p.w, wRange, '#4a9eff');
    if (trace.length > 1) {
      series(trace, (p) => p.speed_m_per_s, speed, '#46c2a8', [3, 2]);
      series(trace, (p) => p.w, wRange, '#4a9eff', [3, 2]);
      series(trace, (p) => p.force_n, [0, Math.max(1, ...trace.map((p) => p.force_n))], '#ff9f43');
    }
    ctx.strokeStyle = '#8a93a3';
    for (const a of v.arrivals_s) {
      ctx.beginPath();
      ctx.moveTo((a / end) * w, 0);
      ctx.lineTo((a / end) * w, 4);
      ctx.stroke();
    }
    if (atS !== null) {
      ctx.strokeStyle = '#ffd60a';
      ctx.beginPath();
      ctx.moveTo((atS / end) * w, 0);
      ctx.lineTo((atS / end) * w, h);
      ctx.stroke();
    }
  }

  let shownKey = '';
  function render() {
    const v = handle.program();
    view = v;
    shownRevision = v.revision;
    // Rebuilt only when the program or its issues changed: a new selection just moves the
    // highlight, so a field being edited keeps its focus.
    const key = JSON.stringify([v.program, v.issues]);
    const list = $('waypoints');
    if (key !== shownKey) {
      shownKey = key;
      list.replaceChildren(...v.program.waypoints.map((w, i) => row(/** @type {Required<Waypoint>} */ (w), i, v)));
    }
    for (const li of list.children) {
      li.classList.toggle('selected', Number(/** @type {HTMLElement} */ (li).dataset.index) === v.selected);
    }
    const duration = v.duration_s ?? 0;
    drawTimeline(v, null);
    timeline.max = String(duration);
    timeline.disabled = v.outcome !== 'planned';
    let text = `${v.program.waypoints.length} waypoints`;
    if (v.outcome === 'planned') text += ` · checked: ${duration.toFixed(2)} s of motion`;
    else if (v.outcome === 'refused') text += ` · refused: ${v.issues.length} issue${v.issues.length === 1 ? '' : 's'}`;
    if (v.plan_ms !== null) text += ` · checked in ${v.plan_ms.toFixed(1)} ms`;
    setText('program-summary', text);
  }

  // The self-motion view: W along the redundancy through the selected waypoint's
  // configuration (or the arm's, with none selected), the current one and the least W
  // marked. Pressing or dragging on the curve gives the waypoint that configuration: the
  // elbow slides, the tool stays.
  const curveCanvas = /** @type {HTMLCanvasElement} */ ($('self-motion'));
  /** @type {import('./pkg/dragteach_web.js').SelfMotion | null} */
  let curve = null;
  /** @type {number | null} */
  let curveFor = null;
  let curveAt = -Infinity;
  let curveRevision = -1;
  /** @type {number | null} */
  let hoverIndex = null;
  function drawCurve() {
    const ctx = curveCanvas.getContext('2d');
    if (!ctx) return;
    const { width: w, height: h } = curveCanvas;
    ctx.clearRect(0, 0, w, h);
    if (!curve || curve.points.length < 2) return;
    const pts = curve.points;
    const s0 = pts[0].s_rad;
    const s1 = pts[pts.length - 1].s_rad;
    const ws = pts.map((p) => p.w);
    const lo = Math.min(...ws);
    const hi = Math.max(...ws);
    /** @param {number} s */
    const x = (s) => 6 + ((s - s0) / (s1 - s0 || 1)) * (w - 12);
    /** @param {number} v */
    const y = (v) => h - 14 - ((v - lo) / (hi - lo || 1)) * (h - 24);
    ctx.strokeStyle = '#4a9eff';
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    pts.forEach((p, i) => (i ? ctx.lineTo(x(p.s_rad), y(p.w)) : ctx.moveTo(x(p.s_rad), y(p.w))));
    ctx.stroke();
    /**
     * @param {number} i
     * @param {string} colour
     */
    const mark = (i, colour) => {
      ctx.fillStyle = colour;
      ctx.beginPath();
      ctx.arc(x(pts[i].s_rad), y(pts[i].w), 4, 0, 2 * Math.PI);
      ctx.fill();
    };
    mark(curve.optimum, '#46a758');
    mark(curve.current, '#ffd60a');
    if (hoverIndex !== null) mark(hoverIndex, '#ffffff');
    ctx.fillStyle = '#8a93a3';
    ctx.font = '10px system-ui';
    const shown = hoverIndex ?? curve.current;
    ctx.fillText(`W ${pts[shown].w.toFixed(3)} at ${pts[shown].s_rad.toFixed(2)} rad · least ${pts[curve.optimum].w.toFixed(3)}`, 6, h - 2);
  }
  let curveArm = '';
  /**
   * @param {boolean} force
   * @param {number[]} q the arm's joints now
   */
  function refreshCurve(force, q) {
    const selected = view?.selected ?? null;
    const now = performance.now();
    // The arm's curve again at most twice a second, and only once it has moved; the
    // selected waypoint's once the program changed (its ghost dragged, a field edited), at
    // most ten times a second, so that the W of each choice shows as the ghost is dragged.
    const arm = selected === null ? q.map((v) => v.toFixed(4)).join() : '';
    const revision = view?.revision ?? -1;
    const edited = selected !== null && revision !== curveRevision && now - curveAt >= 100;
    if (!force && !edited && selected === curveFor && (selected !== null || now - curveAt < 500 || arm === curveArm)) return;
    curveFor = selected;
    curveAt = now;
    curveArm = arm;
    curveRevision = revision;
    try {
      curve = handle.self_motion(selected ?? undefined);
      if (selected === null) handle.self_motion_hide();
    } catch {
      curve = null;
      handle.self_motion_hide();
    }
    hoverIndex = null;
    drawCurve();
  }
  /** @param {PointerEvent} e */
  const curveIndex = (e) => {
    if (!curve) return null;
    const r = curveCanvas.getBoundingClientRect();
    const pts = curve.points;
    const s0 = pts[0].s_rad;
    const s1 = pts[pts.length - 1].s_rad;
    const s = s0 + ((e.clientX - r.left) * (curveCanvas.width / r.width) - 6) / (curveCanvas.width - 12) * (s1 - s0);
    let best = 0;
    pts.forEach((p, i) => { if (Math.abs(p.s_rad - s) < Math.abs(pts[best].s_rad - s)) best = i; });
    return best;
  };
  let sliding = false;
  const pick = guard((/** @type {number} */ i) => {
    if (curve && curveFor !== null) handle.program_set_joints(curveFor, curve.points[i].q_rad);
  });
  curveCanvas.addEventListener('pointerdown', (e) => {
    const i = curveIndex(e);
    if (i === null || curveFor === null) return;
    sliding = true;
    curveCanvas.setPointerCapture(e.pointerId);
    pick(i);
  });
  curveCanvas.addEventListener('pointermove', (e) => {
    hoverIndex = curveIndex(e);
    if (sliding && hoverIndex !== null) pick(hoverIndex);
    drawCurve();
  });
  const endSlide = () => {
    if (sliding) refreshCurve(true, []);
    sliding = false;
  };
  curveCanvas.addEventListener('pointerup', endSlide);
  curveCanvas.addEventListener('pointercancel', endSlide);
  curveCanvas.addEventListener('pointerleave', () => { hoverIndex = null; drawCurve(); });

  const api = {
    add: guard(() => handle.add_waypoint()),
    check: guard(() => handle.program_check()),
    run: guard((/** @type {number} */ o = speedOverride()) => handle.program_run(o)),
    pause: guard(() => handle.program_pause()),
    resume: guard(() => handle.program_resume()),
    step: guard(() => handle.program_step()),
    stop: guard(() => handle.program_stop()),
    load: guard((/** @type {string} */ text) => handle.program_load(text)),
    view: () => view,
    selfMotion: () => curve,
    /** @param {State} st */
    update(st) {
      const p = st.program;
      if (p.revision !== shownRevision) render();
      if (!sliding) refreshCurve(false, st.q_rad);
      const run = p.run;
      setText('program-run', p.running ? '■ Stop' : '▶ Run');
      $('program-run').classList.toggle('active', p.running);
      setText('program-pause', run && p.running && (run.phase === 'paused' || run.phase === 'pausing') ? 'Resume' : 'Pause');
      let status = '';
      if (run) {
        status = `run ${run.phase}${run.stopped ? ` (${run.stopped})` : ''}: ${run.time_s.toFixed(2)} / ${run.duration_s.toFixed(2)} s, to waypoint ${run.waypoint + 1}, ${Math.round(run.speed_override * 100)} %`;
        if (p.running) {
          readTrace();
          timeline.value = String(run.time_s);
          drawTimeline(view, run.time_s);
          tracing = true;
        } else if (tracing) {
          // The run ended: its whole trace, once.
          tracing = false;
          readTrace(true);
          drawTimeline(view, run.time_s);
        }
      }
      setText('program-timeline-out', `${Number(timeline.value).toFixed(1)} s`);
      setText('program-status', status);
      this.lastState = st;
    },
    /** @type {State | null} */
    lastState: null,
    /** The last run's trace as drawn. */
    trace: () => trace,
  };
  let tracing = false;

  $('add-waypoint').addEventListener('click', () => api.add());
  // The space bar adds a waypoint too, wherever the focus is but in a field (a focused
  // button would also take the key as a click: it gives the focus back first).
  window.addEventListener('keydown', (e) => {
    if (e.key !== ' ' || e.repeat || e.ctrlKey || e.metaKey || e.altKey) return;
    const t = /** @type {HTMLElement | null} */ (e.target);
    if (t && (t.tagName === 'INPUT' || t.tagName === 'SELECT' || t.tagName === 'TEXTAREA')) return;
    e.preventDefault();
    if (t && t.tagName === 'BUTTON') t.blur();
    api.add();
  });
  $('program-check').addEventListener('click', () => api.check());
  $('program-run').addEventListener('click', () => (api.lastState?.program.running ? api.stop() : api.run()));
  $('program-pause').addEventListener('click', () => {
    const run = api.lastState?.program.run;
    if (run && (run.phase === 'paused' || run.phase === 'pausing')) api.resume();
    else api.pause();
  });
  $('program-step').addEventListener('click', () => api.step());
  overrideInput.addEventListener('input', guard(() => {
    $('program-override-out').textContent = `${overrideInput.value} %`;
    if (api.lastState?.program.running) handle.program_override(speedOverride());
  }));
  // Scrubbing shows the plan's pose at that time as a ghost; letting go hides it.
  timeline.addEventListener('input', () => {
    if (api.lastState?.program.running) return;
    handle.program_preview(Number(timeline.value));
    drawTimeline(view, Number(timeline.value));
  });
  timeline.addEventListener('change', () => handle.program_preview(undefined));
  $('program-clear').addEventListener('click', guard(() => handle.program_clear()));
  $('program-save').addEventListener('click', guard(() => download('dragteach-program.json', handle.program_json(), 'application/json')));
  $('program-csv').addEventListener('click', guard(() => download('dragteach-program.csv', handle.program_csv(), 'text/csv')));
  $('program-ros').addEventListener('click', guard(() => download('dragteach-program-joint-trajectory.json', handle.program_joint_trajectory(), 'application/json')));
  $('program-load').addEventListener('change', async (e) => {
    const target = /** @type {HTMLInputElement} */ (e.target);
    const file = target.files?.[0];
    if (file) api.load(await file.text());
    target.value = '';
  });
  render();
  return api;
}
