// Live plots of the last ~10 s: force, position, joint angles and W(q), drawn by uPlot.
import uPlot from './vendor/uPlot.esm.js';

const WINDOW_S = 10;
const COLOURS = ['#ff6b6b', '#51cf66', '#4dabf7', '#fcc419', '#cc5de8'];

const PLOTS = [
  { title: 'force (N)', series: ['|F|', 'Fx', 'Fy', 'Fz'], pick: (s) => [Math.hypot(...s.force_raw_n), ...s.force_raw_n] },
  { title: 'end effector (cm)', series: ['x', 'y', 'z'], pick: (s) => s.position_m.map((v) => v * 100) },
  { title: 'joints (°)', series: ['q1', 'q2', 'q3', 'q4'], pick: (s) => s.q_rad.map((v) => (v * 180) / Math.PI) },
  { title: 'W(q)', series: ['W'], pick: (s) => [s.w] },
];

export class Plots {
  constructor(container) {
    this.plots = PLOTS.map((spec) => {
      const div = document.createElement('div');
      container.appendChild(div);
      const data = [[], ...spec.series.map(() => [])];
      const opts = {
        title: spec.title,
        width: Math.max(100, div.clientWidth),
        height: Math.max(80, div.clientHeight - 50),
        legend: { show: true, live: false },
        cursor: { show: false },
        scales: { x: { time: false } },
        axes: [
          { stroke: '#8a93a3', grid: { stroke: '#2b313b' }, ticks: { stroke: '#2b313b' } },
          { stroke: '#8a93a3', grid: { stroke: '#2b313b' }, ticks: { stroke: '#2b313b' }, size: 45 },
        ],
        series: [{}, ...spec.series.map((label, i) => ({ label, stroke: COLOURS[i], width: 1.5, points: { show: false } }))],
      };
      const plot = new uPlot(opts, data, div);
      new ResizeObserver(() => plot.setSize({
        width: Math.max(100, div.clientWidth),
        height: Math.max(80, div.clientHeight - 50),
      })).observe(div);
      return { spec, data, plot };
    });
  }

  /** Appends one state snapshot and redraws. */
  push(st) {
    for (const { spec, data, plot } of this.plots) {
      const values = spec.pick(st);
      data[0].push(st.t_s);
      values.forEach((v, i) => data[i + 1].push(v));
      const cutoff = st.t_s - WINDOW_S;
      let drop = 0;
      while (drop < data[0].length && data[0][drop] < cutoff) drop++;
      // A time that went backwards (never, unless reset) clears the plot.
      if (data[0].length > 1 && data[0][data[0].length - 2] > st.t_s) drop = data[0].length - 1;
      if (drop > 0) data.forEach((col) => col.splice(0, drop));
      plot.setData(data);
    }
  }
}
