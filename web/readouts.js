// Joint angles with limit bars, end-effector position, force, W and loop figures.
const $ = (id) => document.getElementById(id);
const deg = (rad) => (rad * 180) / Math.PI;
const fmt3 = (v, k = 1, d = 1) => v.map((x) => (x * k).toFixed(d).padStart(6)).join(' ');

export function setupReadouts() {
  const joints = $('joints');
  let rows = null;
  return {
    update(st) {
      if (!rows || rows.length !== st.q_rad.length) {
        joints.replaceChildren();
        rows = st.q_rad.map((_, i) => {
          const row = document.createElement('div');
          row.className = 'joint';
          row.innerHTML = `<span>q${i + 1}</span><div class="bar"><i></i></div><span></span>`;
          joints.appendChild(row);
          return { bar: row.querySelector('.bar'), mark: row.querySelector('i'), text: row.lastChild };
        });
      }
      st.q_rad.forEach((q, i) => {
        const lo = st.q_min_rad[i];
        const hi = st.q_max_rad[i];
        const u = Math.min(1, Math.max(0, (q - lo) / (hi - lo)));
        rows[i].mark.style.left = `calc(${(u * 100).toFixed(2)}% - 1px)`;
        rows[i].bar.classList.toggle('near', u < 0.05 || u > 0.95);
        rows[i].text.textContent = `${deg(q).toFixed(1)}°`;
      });
      $('ro-position').textContent = `${fmt3(st.position_m, 100, 1)} cm`;
      const f = st.force_raw_n;
      $('ro-force').textContent = `${Math.hypot(...f).toFixed(1)} N (${fmt3(f, 1, 1)})`;
      $('ro-w').textContent = st.w.toFixed(3);
      const faults = Object.entries(st.faults).filter(([, on]) => on).map(([k]) => k);
      $('ro-mode').textContent = st.mode + (faults.length ? ` — ${faults.join(', ')}` : '');
      $('ro-loop').textContent = st.remote
        ? 'the bridge runs the loop (see Bridge)'
        : `${st.ticks_last_frame} ticks/frame, t = ${st.t_s.toFixed(1)} s`;
    },
    /** Forget the joint rows (the robot changed). */
    reset() {
      rows = null;
    },
  };
}
