// The robot chooser: the shipped arms, or a robot description (URDF, or dragteach's D-H JSON)
// opened with the file button or dropped onto the page. A file that is not a robot is refused
// with the reason shown, and the arm shown stays as it was.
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
