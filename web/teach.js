// Teach: record, replay, trim, the list of recordings kept in localStorage, files (JSON, MCAP,
// CSV), and a bridge's recording down and up.
import { $, download, messageOf } from './page.js';

const STORE_KEY = 'dragteach.recordings.v1';
/** The first bytes of every MCAP file. */
const MCAP_MAGIC = [0x89, 0x4d, 0x43, 0x41, 0x50, 0x30, 0x0d, 0x0a];

/** @typedef {{ name: string, json: string }} Kept a recording kept in localStorage */

/** @returns {Kept[]} */
function loadStore() {
  try {
    const list = JSON.parse(localStorage.getItem(STORE_KEY) ?? '[]');
    return Array.isArray(list) ? list.filter((r) => typeof r?.name === 'string' && typeof r?.json === 'string') : [];
  } catch {
    return [];
  }
}

/** @typedef {import('./pkg/dragteach_web.js').State} State */

/**
 * Record, replay, trim, and the list of recordings.
 * @param {import('./pkg/dragteach_web.js').WebHandle} handle
 */
export function setupTeach(handle) {
  let list = loadStore();
  /** @type {number | null} index in list */
  let current = null;
  const err = $('teach-error');
  /** @param {unknown} e */
  const fail = (e) => { err.textContent = messageOf(e); err.hidden = false; };
  /**
   * `fn`, its exceptions shown beside the teach buttons.
   * @template {unknown[]} A
   * @template R
   * @param {(...a: A) => R} fn
   * @returns {(...a: A) => R | undefined}
   */
  const guard = (fn) => (...a) => { try { err.hidden = true; return fn(...a); } catch (e) { fail(e); return undefined; } };
  const save = () => {
    try {
      localStorage.setItem(STORE_KEY, JSON.stringify(list));
    } catch (e) {
      fail(`Could not keep the recordings in this browser (${messageOf(e)}); save them as JSON.`);
    }
  };
  const speedInput = /** @type {HTMLInputElement} */ ($('replay-speed'));
  const loopInput = /** @type {HTMLInputElement} */ ($('replay-loop'));
  // The speeds a replay may have, from Rust (the protocol's range).
  const speeds = handle.panel().replay_speed;
  speedInput.min = String(speeds.min);
  speedInput.max = String(speeds.max);
  speedInput.step = String(speeds.step);
  speedInput.value = '1';
  const speed = () => Number(speedInput.value);
  const looping = () => loopInput.checked;

  function render() {
    const ul = $('recordings');
    ul.replaceChildren(...list.map((r, i) => {
      const li = document.createElement('li');
      li.className = i === current ? 'current' : '';
      const name = document.createElement('span');
      name.textContent = r.name;
      name.title = 'use this recording';
      name.addEventListener('click', guard(() => select(i)));
      const del = document.createElement('button');
      del.textContent = '✕';
      del.title = 'delete';
      del.addEventListener('click', () => {
        list.splice(i, 1);
        if (current === i) current = null;
        else if (current !== null && current > i) current -= 1;
        save();
        render();
      });
      li.append(name, del);
      return li;
    }));
  }
  /** @param {number} i */
  function select(i) {
    handle.load_recording(list[i].json);
    current = i;
    render();
  }
  /**
   * @param {string} name
   * @param {string} json
   */
  function add(name, json) {
    list.push({ name, json });
    current = list.length - 1;
    save();
    render();
  }

  const api = {
    recordStart: guard(() => handle.record_start()),
    recordStop: guard(() => {
      const name = `take ${new Date().toLocaleTimeString()}`;
      add(name, handle.record_stop(name));
    }),
    replayStart: guard((/** @type {number} */ s = speed(), /** @type {boolean} */ l = looping()) => handle.replay_start(s, l)),
    replayStop: guard(() => handle.replay_stop()),
    trim: guard(() => {
      const json = handle.trim_recording();
      if (current !== null) {
        list[current].json = json;
        save();
      }
    }),
    load: guard((/** @type {string} */ text, /** @type {string} */ name = 'loaded') => {
      handle.load_recording(text);
      add(name, text);
    }),
    loadMcap: guard((/** @type {Uint8Array} */ bytes, /** @type {string} */ name = 'loaded') => {
      add(name, handle.load_recording_mcap(bytes));
    }),
    /** The bridge's recording came (it is the current one now): it joins the list. */
    received: guard(() => {
      const json = handle.recording_json();
      if (json) add(`bridge ${new Date().toLocaleTimeString()}`, json);
    }),
    fromBridge: guard(() => handle.bridge_get_recording()),
    toBridge: guard(() => handle.bridge_upload_recording()),
    recordings: () => list.map((r) => r.name),
    /** @param {State} st */
    update(st) {
      $('record').textContent = st.recording ? '■ Stop recording' : '● Record';
      $('record').classList.toggle('active', st.recording);
      $('replay').textContent = st.replay ? '■ Stop replay' : '▶ Replay';
      $('replay').classList.toggle('active', !!st.replay);
      let text = '';
      if (st.recording) text = `recording: ${st.recorded_samples} samples`;
      else if (st.replay) text = `replay ${st.replay.phase}: ${st.replay.time_s.toFixed(1)} / ${st.replay.duration_s.toFixed(1)} s`;
      else if (st.recording_samples) text = `current recording: ${st.recording_samples} samples`;
      else text = 'press Record, then drag the arm';
      $('teach-status').textContent = text;
      $('bridge-recording').hidden = st.link?.phase !== 'connected';
      this.lastState = st;
    },
    /** @type {State | null} */
    lastState: null,
  };

  $('record').addEventListener('click', () => (api.lastState?.recording ? api.recordStop() : api.recordStart()));
  $('replay').addEventListener('click', () => (api.lastState?.replay ? api.replayStop() : api.replayStart()));
  $('trim').addEventListener('click', () => api.trim());
  const speedChanged = guard(() => {
    $('replay-speed-out').textContent = `${speed()}×`;
    if (api.lastState?.replay) handle.replay_adjust(speed(), looping());
  });
  $('replay-speed').addEventListener('input', speedChanged);
  $('replay-loop').addEventListener('change', speedChanged);
  $('save-json').addEventListener('click', guard(() => {
    const json = handle.recording_json();
    if (!json) throw new Error('nothing recorded yet');
    download('dragteach-recording.json', json, 'application/json');
  }));
  $('export-csv').addEventListener('click', guard(() => {
    const csv = handle.recording_csv();
    if (!csv) throw new Error('nothing recorded yet');
    download('dragteach-recording.csv', csv, 'text/csv');
  }));
  $('save-mcap').addEventListener('click', guard(() => {
    download('dragteach-recording.mcap', handle.recording_mcap(), 'application/octet-stream');
  }));
  $('load-json').addEventListener('change', async (e) => {
    const target = /** @type {HTMLInputElement} */ (e.target);
    const file = target.files?.[0];
    target.value = '';
    if (!file) return;
    const bytes = new Uint8Array(await file.arrayBuffer());
    const name = file.name.replace(/\.(json|mcap)$/, '');
    if (MCAP_MAGIC.every((b, i) => bytes[i] === b)) api.loadMcap(bytes, name);
    else api.load(new TextDecoder().decode(bytes), name);
  });
  $('bridge-recording-get').addEventListener('click', () => api.fromBridge());
  $('bridge-recording-put').addEventListener('click', () => api.toBridge());
  render();
  return api;
}
