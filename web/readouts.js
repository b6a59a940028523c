// Joint angles with limit bars, end-effector position, force, W, the safety envelope's
// activity (which limit bound, the self-motion, sliding along a wall) and loop figures.
import { $ } from './page.js';

/** @typedef {import('./pkg/dragteach_web.js').State} State */

/**
 * The badges of the envelope's activity, rebuilt only when they change.
 * @param {State} st
 * @returns {[string, string, string][]}
 */
function envelopeBadges(st) {
  /** @type {[string, string, string][]} */
  const badges = st.bound.map((name) => ['bound', name, name.replaceAll('_', ' ')]);
  if (st.optimizing) badges.push(['optimizing', 'optimizing', 'self-motion']);
  if (st.sliding) badges.push(['sliding', 'sliding', 'sliding on a wall']);
  return badges;
}
/** @param {number} rad */
const deg = (rad) => (rad * 180) / Math.PI;
/**
 * @param {number[]} v
 * @param {number} [k]
 * @param {number} [d]
 */
const fmt3 = (v, k = 1, d = 1) => v.map((x) => (x * k).toFixed(d).padStart(6)).join(' ');

/**
 * The readouts of the arm shown.
 * @param {string[]} jointNames the joints' names, base first (`handle.panel().joints`)
 */
export function setupReadouts(jointNames) {
  const joints = $('joints');
  const envelope = $('ro-envelope');
  let names = jointNames;
  /** @type {{ bar: HTMLElement, mark: HTMLElement, text: HTMLElement }[] | null} */
  let rows = null;
  /** @type {string | null} */
  let envelopeKey = null;
  return {
    /** @param {State} st */
    update(st) {
      if (!rows || rows.length !== st.q_rad.length) {
        joints.replaceChildren();
        // The names' column as wide as the longest name (a URDF's are long), within reason.
        const longest = Math.max(2, ...names.map((n) => n.length));
        joints.style.setProperty('--joint-name-width', `${Math.min(9, 0.6 * longest + 0.4).toFixed(1)}em`);
        rows = st.q_rad.map((_, i) => {
          const row = document.createElement('div');
          row.className = 'joint';
          row.innerHTML = '<span></span><div class="bar"><i></i></div><span></span>';
          const [name, bar, text] = /** @type {HTMLElement[]} */ ([...row.children]);
          name.textContent = names[i] ?? '';
          name.title = names[i] ?? '';
          joints.appendChild(row);
          return { bar, mark: /** @type {HTMLElement} */ (bar.firstElementChild), text };
        });
      }
      const shown = rows;
      st.q_rad.forEach((q, i) => {
        const lo = st.q_min_rad[i];
        const hi = st.q_max_rad[i];
        const u = Math.min(1, Math.max(0, (q - lo) / (hi - lo)));
        shown[i].mark.style.left = `calc(${(u * 100).toFixed(2)}% - 1px)`;
        shown[i].bar.classList.toggle('near', u < 0.05 || u > 0.95);
        shown[i].text.textContent = `${deg(q).toFixed(1)}°`;
      });
      $('ro-position').textContent = `${fmt3(st.position_m, 100, 1)} cm`;
      const f = st.force_raw_n;
      $('ro-force').textContent = `${Math.hypot(...f).toFixed(1)} N (${fmt3(f, 1, 1)})`;
      $('ro-w').textContent = st.w.toFixed(3);
      const faults = Object.entries(st.faults).filter(([, on]) => on).map(([k]) => k);
      $('ro-mode').textContent = st.mode + (faults.length ? ` — ${faults.join(', ')}` : '');
      const badges = envelopeBadges(st);
      const key = badges.map((b) => b[1]).join(' ');
      if (envelope && key !== envelopeKey) {
        envelopeKey = key;
        envelope.replaceChildren(...badges.map(([kind, name, text]) => {
          const b = document.createElement('span');
          b.className = `badge ${kind}`;
          b.dataset.name = name;
          b.textContent = text;
          return b;
        }));
        if (!badges.length) envelope.textContent = 'within every limit';
        envelope.classList.toggle('muted', !badges.length);
      }
      $('ro-loop').textContent = st.remote
        ? 'the bridge runs the loop (see Bridge)'
        : `${st.ticks_last_frame} ticks/frame, t = ${st.t_s.toFixed(1)} s`;
    },
    /**
     * Forget the joint rows: the robot shown changed.
     * @param {string[]} jointNames its joints' names
     */
    reset(jointNames) {
      names = jointNames;
      rows = null;
    },
  };
}
