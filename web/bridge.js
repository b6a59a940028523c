// The link to a bridge (`dragteach serve`): the page becomes the console of a real (or the
// bridge's simulated) arm. This file owns the WebSocket; the wasm module reads and writes
// the protocol's messages. The URL comes from the field or from the page's own URL:
//   ?bridge=ws://HOST:PORT/ws&token=TOKEN     (`?bridge` alone: this page's own server)
import { $, messageOf } from './page.js';

// Reconnection after the link drops: first try soon, then back off.
const RETRY_FIRST_MS = 500;
const RETRY_MAX_MS = 5000;

/**
 * The WebSocket URL for `base` (ws://, http:// or a path) with `token` added.
 * @param {string | null} base
 * @param {string | null} token
 */
export function socketUrl(base, token) {
  const url = new URL(base || '/ws', window.location.href);
  if (url.protocol === 'http:') url.protocol = 'ws:';
  if (url.protocol === 'https:') url.protocol = 'wss:';
  if (url.pathname === '/' || url.pathname === '') url.pathname = '/ws';
  if (token) url.searchParams.set('token', token);
  return url;
}

/**
 * The URL as shown: the token left out.
 * @param {string | URL} url
 */
function shown(url) {
  const copy = new URL(url);
  copy.searchParams.delete('token');
  return copy.toString();
}

/**
 * The WebSocket to a bridge: the wasm module reads and writes its messages.
 * @param {import('./pkg/dragteach_web.js').WebHandle} handle
 * @param {{ onHello: (base: URL) => void, onParams: () => void, onRecording: () => void, onConnectionChange: () => void, onError: (message: string) => void }} events
 *   (`onHello` gets the bridge's HTTP address, where it serves the robot's mesh files)
 */
export function setupBridge(handle, { onHello, onParams, onRecording, onConnectionChange, onError }) {
  /** @type {WebSocket | null} */
  let ws = null;
  /** @type {{ url: string } | null} while the user wants the link up */
  let wanted = null;
  let retryMs = RETRY_FIRST_MS;
  /** @type {ReturnType<typeof setTimeout> | null} */
  let retryTimer = null;
  const field = /** @type {HTMLInputElement} */ ($('bridge-url'));
  const button = $('bridge-connect');

  const flush = () => {
    const messages = handle.bridge_outbox();
    const socket = ws;
    if (socket?.readyState === WebSocket.OPEN) messages.forEach((m) => socket.send(m));
  };

  /** @param {{ url: string }} link */
  function open({ url }) {
    handle.bridge_connect(shown(url));
    const socket = new WebSocket(url);
    ws = socket;
    socket.addEventListener('message', (e) => {
      if (socket !== ws) return;
      if (typeof e.data !== 'string') return;
      try {
        const kind = handle.bridge_message(e.data);
        if (kind === 'hello') {
          retryMs = RETRY_FIRST_MS;
          const base = new URL('/', url);
          base.protocol = base.protocol === 'wss:' ? 'https:' : 'http:';
          onHello(base);
        } else if (kind === 'params') {
          onParams();
        } else if (kind === 'recording') {
          onRecording();
        }
      } catch (err) {
        onError(messageOf(err));
      }
      flush();
    });
    socket.addEventListener('close', (e) => {
      if (socket !== ws) return;
      const why = e.reason || (e.code === 1006 ? 'the bridge is unreachable or went away' : `closed (${e.code})`);
      handle.bridge_closed(why);
      ws = null;
      if (wanted) {
        retryTimer = setTimeout(() => { retryTimer = null; if (wanted) open(wanted); }, retryMs);
        retryMs = Math.min(RETRY_MAX_MS, retryMs * 2);
      }
      onConnectionChange();
    });
    onConnectionChange();
  }

  /**
   * @param {string | null} base
   * @param {string | null} token
   */
  function connect(base, token) {
    disconnect();
    let url;
    try {
      url = socketUrl(base, token);
    } catch (e) {
      onError(`not a bridge URL: ${base}`);
      return;
    }
    wanted = { url: url.toString() };
    field.value = shown(url);
    retryMs = RETRY_FIRST_MS;
    open(wanted);
  }

  function disconnect() {
    wanted = null;
    if (retryTimer) clearTimeout(retryTimer);
    retryTimer = null;
    const socket = ws;
    ws = null;
    socket?.close(1000, 'the page disconnected');
    handle.bridge_disconnect();
    onConnectionChange();
  }

  button.addEventListener('click', () => {
    if (wanted) {
      disconnect();
    } else {
      // A pasted URL may carry its token; the page's own ?token= is used otherwise.
      const typed = field.value.trim();
      const token = new URLSearchParams(window.location.search).get('token');
      const hasToken = typed.includes('token=');
      connect(typed, hasToken ? null : token);
    }
  });
  field.addEventListener('keydown', (e) => { if (e.key === 'Enter') button.click(); });

  const query = new URLSearchParams(window.location.search);
  if (query.has('bridge')) connect(query.get('bridge'), query.get('token'));

  return {
    connect,
    disconnect,
    flush,
    /** True while the user wants the link (connected or reconnecting). */
    active: () => wanted !== null,
  };
}

/**
 * @param {number | null | undefined} v
 * @param {number} [digits]
 * @param {string} [unit]
 */
const fmt = (v, digits = 1, unit = '') => (v === null || v === undefined ? '–' : `${v.toFixed(digits)}${unit}`);

/**
 * The payload compensation's line: the calibration's progress or outcome, the payload in force.
 * @param {import('./pkg/dragteach_web.js').PayloadStatus | null} p
 */
function payloadText(p) {
  if (!p) return null;
  const c = p.calibration;
  if (c?.phase === 'moving' || c?.phase === 'measuring') {
    return `calibrating payload: pose ${c.pose} of ${c.poses}, ${c.phase}`;
  }
  if (c?.phase === 'failed') return `payload calibration failed: ${c.error ?? '?'}`;
  const a = p.active;
  if (!a) return null;
  const com = (a.com_m ?? [0, 0, 0]).map((v) => (v * 1000).toFixed(0)).join(', ');
  const fit = c?.phase === 'done'
    ? ` · calibrated, residual ${fmt(c.force_rms_n, 3, ' N')}${c.torque_rms_nm != null ? `, ${fmt(c.torque_rms_nm, 4, ' N·m')}` : ''}`
    : '';
  return `payload ${a.mass_kg.toFixed(3)} kg at (${com}) mm${fit}`;
}

/**
 * The link's status line and buttons, from `state().link`.
 * @param {import('./pkg/dragteach_web.js').State} st
 * @param {boolean} active
 */
export function showLink(st, active) {
  const link = st.link;
  $('bridge-connect').textContent = active ? 'Disconnect' : 'Connect';
  $('bridge-panel').classList.toggle('connected', link?.phase === 'connected');
  const take = /** @type {HTMLButtonElement} */ ($('bridge-take'));
  const tare = $('bridge-tare');
  const payload = /** @type {HTMLButtonElement} */ ($('bridge-payload'));
  const home = /** @type {HTMLButtonElement} */ ($('home'));
  if (!link) {
    $('bridge-status').textContent = 'not connected: the page runs its own simulated arm';
    take.hidden = true;
    tare.hidden = true;
    payload.hidden = true;
    home.disabled = false;
    return;
  }
  home.disabled = st.remote;
  let who;
  if (link.you_control) who = 'you control the arm';
  else if (!link.can_control) who = 'observing (no token)';
  else if (link.controller !== null) who = `observing: client #${link.controller} controls`;
  else who = 'nobody controls';
  take.hidden = link.phase !== 'connected' || !link.can_control;
  take.textContent = link.you_control ? 'Release control' : 'Take control';
  take.disabled = !link.you_control && link.controller !== null;
  tare.hidden = link.phase !== 'connected' || !link.you_control;
  payload.hidden = tare.hidden;
  const calibration = link.payload?.calibration ?? null;
  const calibrating = calibration?.phase === 'moving' || calibration?.phase === 'measuring';
  payload.disabled = calibrating;
  // A payload in force (a fit, or the robot's own) can be kept with the robot.
  $('bridge-save-robot').hidden = link.phase !== 'connected' || !link.payload?.active;
  const lines = [];
  if (link.phase === 'connected') {
    lines.push(`connected to ${link.server} — ${who}`);
    const sensor = link.sensor_fault ? `FAULT ${link.sensor_fault}` : `${fmt(link.sensor_rate_hz, 0, ' Hz')}`;
    lines.push(`sensor ${link.sensor_spec}: ${sensor} · arm ${link.arm_spec}: ${st.faults.arm ? 'FAULT' : st.mode}`);
    lines.push(`latency: ping ${fmt(link.rtt_ms, 1, ' ms')}, force→state ${fmt(link.force_latency_ms, 1, ' ms')} · state ${fmt(link.state_rate_hz, 0, ' Hz')}`);
    const ls = link.loop_stats;
    if (ls) lines.push(`bridge loop: jitter p99 ${fmt(ls.jitter_p99_us, 0, ' µs')}, tick ${fmt(ls.tick_cost_p50_us, 1, ' µs')}, missed ${ls.missed_cycles}`);
    const payloadLine = payloadText(link.payload ?? null);
    if (payloadLine) lines.push(payloadLine);
  } else if (link.phase === 'connecting') {
    lines.push(`connecting to ${link.url}…`);
  } else {
    lines.push(`link lost (${link.close_reason ?? 'closed'}); ${active ? 'reconnecting…' : 'disconnected'}`);
    if (st.remote) lines.push('the arm shown is where the bridge last reported it');
  }
  if (link.last_error) lines.push(`bridge: ${link.last_error}`);
  $('bridge-status').textContent = lines.join('\n');
}
