// The robot chooser: the shipped arms, or a robot description (URDF, or dragteach's D-H JSON)
// opened with the file button, dropped onto the page, or named by the page's address
// (`?robot=URL`, or `?robot=panda.urdf` for a shipped arm). A file that is not a robot, or an
// address that gives none, is refused with the reason shown, and the arm shown stays as it was.
import { $, messageOf } from './page.js';

/** @typedef {import('./pkg/dragteach_web.js').WebHandle} WebHandle */

/**
 * Builds the chooser and wires the file button and dropping onto the page.
 * @param {WebHandle} handle
 * @param {() => void} onChange called after the arm shown became another robot
 */
export function setupRobots(handle, onChange) {
  const select = /** @type {HTMLSelectElement} */ ($('robot-choice'));
  const file = /** @type {HTMLInputElement} */ ($('robot-file'));
  const error = $('robot-error');
  /** The file a description was opened from, when the robot shown came from one. */
  let opened = '';

  /** @param {string} message */
  const showError = (message) => {
    error.textContent = message;
    error.title = message;
    error.hidden = !message;
  };

  function render() {
    const { shipped, shown } = handle.robots();
    const options = shipped.map((r) => {
      const o = document.createElement('option');
      o.value = r.file;
      o.textContent = `${r.name} (${r.joints} joints)`;
      return o;
    });
    const current = shipped.find((r) => r.name === shown && !opened);
    if (!current) {
      const o = document.createElement('option');
      o.value = '';
      o.textContent = opened ? `${shown} (from ${opened})` : shown;
      options.push(o);
    }
    select.replaceChildren(...options);
    select.value = current ? current.file : '';
  }

  /**
   * Shows another robot: `make` builds it (or throws, and nothing changes).
   * @param {() => string} make
   * @param {string} from where it came from ('' for a shipped arm)
   * @returns {string | null} the robot's name, or null when refused
   */
  function change(make, from) {
    try {
      make();
      opened = from;
      showError('');
      onChange();
      return handle.robots().shown;
    } catch (e) {
      showError(messageOf(e));
      return null;
    } finally {
      render();
    }
  }

  const api = {
    /** @param {string} name a shipped file's name, `panda.urdf` say */
    choose: (name) => change(() => handle.choose_robot(name), ''),
    /**
     * @param {string} text the description
     * @param {string} name the file's name, shown beside the robot's
     */
    load: (text, name = 'a file') => change(() => handle.load_robot(text), name),
    /** Lists the robots again (the arm shown became the bridge's). */
    refresh: render,
    /** The message shown for the last refusal ('' when none). */
    error: () => (error.hidden ? '' : error.textContent ?? ''),
  };

  select.addEventListener('change', () => {
    if (select.value) api.choose(select.value);
  });
  /** @param {File} f */
  const openFile = async (f) => {
    try {
      api.load(await f.text(), f.name);
    } catch (e) {
      showError(`${f.name} could not be read: ${messageOf(e)}`);
    }
  };
  file.addEventListener('change', () => {
    const f = file.files?.[0];
    if (f) openFile(f);
    file.value = '';
  });
  // A robot file dropped anywhere on the page.
  window.addEventListener('dragover', (e) => {
    if (e.dataTransfer?.types.includes('Files')) e.preventDefault();
  });
  window.addEventListener('drop', (e) => {
    const f = e.dataTransfer?.files?.[0];
    if (!f) return;
    e.preventDefault();
    openFile(f);
  });

  render();
  return api;
}

/**
 * The robot the page's address names (`?robot=`), when it names one: a shipped arm by its
 * file's name, else a URL (relative to the page) fetched and loaded as a dropped file would be.
 * @param {ReturnType<typeof setupRobots>} robots
 * @param {WebHandle} handle
 * @returns {Promise<string | null>} the robot's name, or null when none was named or it was refused
 */
export async function robotFromAddress(robots, handle) {
  const wanted = new URLSearchParams(window.location.search).get('robot');
  if (!wanted) return null;
  if (handle.robots().shipped.some((r) => r.file === wanted)) return robots.choose(wanted);
  const error = $('robot-error');
  /** @param {string} message */
  const refuse = (message) => {
    error.textContent = message;
    error.title = message;
    error.hidden = false;
    return null;
  };
  let url;
  try {
    url = new URL(wanted, window.location.href);
  } catch (e) {
    return refuse(`?robot=${wanted} is not an address: ${messageOf(e)}`);
  }
  try {
    const reply = await fetch(url);
    if (!reply.ok) return refuse(`?robot=${wanted}: the server answered ${reply.status} ${reply.statusText}`);
    const name = url.pathname.split('/').pop() || url.host;
    return robots.load(await reply.text(), name);
  } catch (e) {
    return refuse(`?robot=${wanted} could not be fetched: ${messageOf(e)}`);
  }
}
