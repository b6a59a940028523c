// The robot chooser: the shipped arms, or a robot description (URDF, or dragteach's D-H JSON)
// opened with the file button, dropped onto the page, or named by the page's address
// (`?robot=URL`, or `?robot=panda.urdf` for a shipped arm). A file that is not a robot, or an
// address that gives none, is refused with the reason shown, and the arm shown stays as it was.
// The mesh files a URDF names are fetched from beside its address (a `package://` one from the
// folder `?package=NAME=URL` gives first), or taken from the files dropped (or opened) with it,
// by name; one not found or not read is named once beside the
// chooser, and its link is drawn as links.
import { WebHandle } from './pkg/dragteach_web.js';
import { $, messageOf } from './page.js';

/**
 * Builds the chooser and wires the file button and dropping onto the page.
 * @param {WebHandle} handle
 * @param {() => void} onChange called after the arm shown became another robot
 */
export function setupRobots(handle, onChange) {
  const select = /** @type {HTMLSelectElement} */ ($('robot-choice'));
  const file = /** @type {HTMLInputElement} */ ($('robot-file'));
  const error = $('robot-error');
  const meshNote = $('robot-meshes');
  /** The file a description was opened from, when the robot shown came from one. */
  let opened = '';

  /**
   * Reads the mesh files the robot shown names, each from the first of its `places` that
   * `bytesAt` gives bytes for (null: none there), and says which could not be had.
   * @param {(place: string) => Promise<Uint8Array | null>} bytesAt
   * @param {(name: string) => string[]} places where to look for a file the robot names
   */
  async function readMeshes(bytesAt, places = (name) => WebHandle.mesh_places(name)) {
    const problems = [];
    for (const name of handle.meshes_missing()) {
      let why = 'not found';
      for (const place of places(name)) {
        let bytes = null;
        try {
          bytes = await bytesAt(place);
        } catch {
          bytes = null;
        }
        if (!bytes) continue;
        try {
          handle.add_mesh(name, bytes);
          why = '';
        } catch (e) {
          why = messageOf(e);
        }
        break;
      }
      if (why) problems.push(why === 'not found' ? `${name}: not found` : why);
    }
    const text = problems.length
      ? `${problems.length > 1 ? `${problems.length} meshes` : '1 mesh'} not drawn (${problems.length > 1 ? 'their links are' : 'its link is'} drawn as links): ${problems.join('; ')}`
      : '';
    meshNote.textContent = text;
    meshNote.title = text;
    meshNote.hidden = !text;
    if (text) console.warn(`dragteach: ${text}`);
  }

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
    /**
     * Loads a description fetched from `url`, then its meshes: a `package://PKG/PATH` one
     * from `PATH` in the folder `packages` gives for PKG first, then from beside `url`.
     * @param {string} text
     * @param {URL} url
     * @param {Map<string, URL>} [packages] package name → the folder it is in
     */
    loadFrom: async (text, url, packages = new Map()) => {
      const name = api.load(text, url.pathname.split('/').pop() || url.host);
      if (name === null) return null;
      await readMeshes(async (place) => {
        const reply = await fetch(new URL(place, url));
        return reply.ok ? new Uint8Array(await reply.arrayBuffer()) : null;
      }, (file) => {
        const beside = WebHandle.mesh_places(file);
        const m = /^package:\/\/([^/]+)\/(.+)$/.exec(file);
        const folder = m ? packages.get(m[1]) : undefined;
        return m && folder ? [new URL(m[2], folder).href, ...beside] : beside;
      });
      return name;
    },
    /**
     * Loads the description among `files` (a .urdf, .xml or .json; else the first), then its
     * meshes from the others, matched by file name.
     * @param {File[]} files
     */
    loadFiles: async (files) => {
      const described = files.find((f) => /\.(urdf|xml|json)$/i.test(f.name)) ?? files[0];
      if (!described) return null;
      let text;
      try {
        text = await described.text();
      } catch (e) {
        showError(`${described.name} could not be read: ${messageOf(e)}`);
        return null;
      }
      const name = api.load(text, described.name);
      if (name === null) return null;
      const others = files.filter((f) => f !== described);
      await readMeshes(async (place) => {
        const base = place.split('/').pop();
        const f = others.find((o) => o.name === base);
        return f ? new Uint8Array(await f.arrayBuffer()) : null;
      });
      return name;
    },
    /**
     * Reads the meshes of the bridge's robot from the bridge at `base`, by their names.
     * @param {URL} base
     */
    fromBridge: (base) => readMeshes(async (name) => {
      const reply = await fetch(new URL(`robot/mesh?file=${encodeURIComponent(name)}`, base));
      return reply.ok ? new Uint8Array(await reply.arrayBuffer()) : null;
    }, (name) => [name]),
    /** The note on meshes not drawn ('' when none). */
    meshNote: () => (meshNote.hidden ? '' : meshNote.textContent ?? ''),
    /** Lists the robots again (the arm shown became the bridge's). */
    refresh: render,
    /** The message shown for the last refusal ('' when none). */
    error: () => (error.hidden ? '' : error.textContent ?? ''),
  };

  select.addEventListener('change', () => {
    if (select.value) api.choose(select.value);
  });
  file.addEventListener('change', () => {
    const files = Array.from(file.files ?? []);
    if (files.length) api.loadFiles(files);
    file.value = '';
  });
  // A robot file dropped anywhere on the page.
  window.addEventListener('dragover', (e) => {
    if (e.dataTransfer?.types.includes('Files')) e.preventDefault();
  });
  window.addEventListener('drop', (e) => {
    const files = Array.from(e.dataTransfer?.files ?? []);
    if (!files.length) return;
    e.preventDefault();
    api.loadFiles(files);
  });

  render();
  return api;
}

/**
 * The robot the page's address names (`?robot=`), when it names one: a shipped arm by its
 * file's name, else a URL (relative to the page) fetched and loaded as a dropped file would be.
 * Each `?package=NAME=URL` says where the package `package://NAME/…` meshes are in (a folder,
 * relative to the page), as a ROS package path does; those are looked for there first.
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
  /** @type {Map<string, URL>} */
  const packages = new Map();
  for (const spec of new URLSearchParams(window.location.search).getAll('package')) {
    const at = spec.indexOf('=');
    const [name, where] = [spec.slice(0, at), spec.slice(at + 1)];
    if (at <= 0 || !where) {
      return refuse(`?package=${spec}: want NAME=URL, the folder a package's meshes are in (?package=my_arm=/packages/my_arm/)`);
    }
    try {
      const folder = new URL(where, window.location.href);
      if (!folder.pathname.endsWith('/')) folder.pathname += '/';
      packages.set(name, folder);
    } catch (e) {
      return refuse(`?package=${spec}: ${where} is not an address: ${messageOf(e)}`);
    }
  }
  try {
    const reply = await fetch(url);
    if (!reply.ok) return refuse(`?robot=${wanted}: the server answered ${reply.status} ${reply.statusText}`);
    return await robots.loadFrom(await reply.text(), url, packages);
  } catch (e) {
    return refuse(`?robot=${wanted} could not be fetched: ${messageOf(e)}`);
  }
}
