// Live plots of the last ~10 s: force, position, joint angles and W(q), drawn by uPlot.
import uPlot from './vendor/uPlot.esm.js';

/** @typedef {import('./pkg/dragteach_web.js').State} State */

const WINDOW_S = 10;
const COLOURS = ['#ff6b6b', '#51cf66', '#4dabf7', '#fcc419', '#cc5de8', '#20c997', '#ff922b', '#845ef7'];

/**
 * The plots, one series per joint of the robot shown (its joints' names, from
 * `handle.panel().joints`).
 * @param {string[]} joints
 * @returns {{ title: string, series: string[], pick: (s: State) => number[] }[]}
 */
function plotSpecs(joints) {
  return [
    { title: 'force (N)', series: ['|F|', 'Fx', 'Fy', 'Fz'], pick: (s) => [Math.hypot(...s.force_raw_n), ...s.force_raw_n] },
    { title: 'end effector (cm)', series: ['x', 'y', 'z'], pick: (s) => s.position_m.map((v) => v * 100) },
    { title: 'joints (°)', series: joints, pick: (s) => s.q_rad.map((v) => (v * 180) / Math.PI) },
    { title: 'W(q)', series: ['W'], pick: (s) => [s.w] },
  ];
}

export class Plots {
  /**
   * @param {HTMLElement} container
   * @param {string[]} joints the joints' names
   */
  constructor(container, joints) {
    this.container = container;
    /** @type {string[]} */
    this.joints = [];
    /** @type {{ spec: ReturnType<typeof plotSpecs>[number], data: number[][], plot: uPlot, resized: ResizeObserver }[]} */
    this.plots = [];
    this.setJoints(joints);
  }

  /**
   * Builds the plots for these joints (again, when the robot shown changed).
   * @param {string[]} joints
   */
  setJoints(joints) {
    if (joints.length === this.joints.length && joints.every((j, i) => j === this.joints[i])) return;
    this.joints = [...joints];
    this.plots.forEach(({ plot, resized }) => {
      resized.disconnect();
      plot.destroy();
    });
    this.container.replaceChildren();
    this.plots = plotSpecs(this.joints).map((spec) => {
      const div = document.createElement('div');
      this.container.appendChild(div);
      /** @type {number[][]} */
      const data = [[], ...spec.series.map(() => [])];
      /** @type {uPlot.Options} */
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
        series: [{}, ...spec.series.map((label, i) => ({ label, stroke: COLOURS[i % COLOURS.length], width: 1.5, points: { show: false } }))],
      };
      const plot = new uPlot(opts, /** @type {uPlot.AlignedData} */ (data), div);
      const resized = new ResizeObserver(() => plot.setSize({
        width: Math.max(100, div.clientWidth),
        height: Math.max(80, div.clientHeight - 50),
      }));
      resized.observe(div);
      return { spec, data, plot, resized };
    });
  }

  /**
   * Appends one state snapshot and redraws.
   * @param {State} st
   */
  push(st) {
    for (const { spec, data, plot } of this.plots) {
      const values = spec.pick(st);
      data[0].push(st.t_s);
      values.forEach((v, i) => data[i + 1]?.push(v));
      const cutoff = st.t_s - WINDOW_S;
      let drop = 0;
      while (drop < data[0].length && data[0][drop] < cutoff) drop++;
      // A time that went backwards (never, unless reset) clears the plot.
      if (data[0].length > 1 && data[0][data[0].length - 2] > st.t_s) drop = data[0].length - 1;
      if (drop > 0) data.forEach((col) => col.splice(0, drop));
      plot.setData(/** @type {uPlot.AlignedData} */ (data));
    }
  }
}
