// seamap's viewer: the sessions, and the chosen one's map in 3-D, kept live from the
// push channel (GET /v1/sessions/{id}/watch, docs/http.md). The map is loaded once with
// a box query of everything, then each delta is applied to a replica keyed by voxel
// centre; the occupied voxels (and, when asked, free and unknown ones) are drawn as one
// instanced mesh. Each vehicle's keyframe path, its newest pose, its two sonar fans and
// its camera frustum come from GET /v1/sessions/{id}/vehicles/{vehicle}/path. State for
// tests and scripts is on #view's data attributes: data-voxels (voxels drawn),
// data-drawn-as (cubes, or points past CUBES_AT_MOST), data-map-version, data-vehicles (vehicles drawn), data-path-points, data-fps.

import * as THREE from 'three';
import { OrbitControls } from '/viewer/OrbitControls.js';

const $ = (id) => document.getElementById(id);
const view = $('view');
const tokenInput = $('token');
tokenInput.value = localStorage.getItem('seamap-token') || '';

// --- the HTTP API --------------------------------------------------------------------

async function api(path, body) {
  const headers = {};
  if (tokenInput.value) headers.Authorization = `Bearer ${tokenInput.value}`;
  const options = { headers };
  if (body !== undefined) {
    headers['Content-Type'] = 'application/json';
    options.method = 'POST';
    options.body = JSON.stringify(body);
  }
  const response = await fetch(path, options);
  const answer = await response.json().catch(() => ({}));
  if (!response.ok) throw new Error(answer.error || `HTTP ${response.status}`);
  return answer;
}

function showError(text) {
  $('error').textContent = text;
}

// --- the scene -----------------------------------------------------------------------

const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio);
view.prepend(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x0b1622);
const camera = new THREE.PerspectiveCamera(50, 1, 0.01, 2000);
camera.up.set(0, 0, 1); // the map frame has z up
camera.position.set(-4, -4, 3);
const controls = new OrbitControls(camera, renderer.domElement);
scene.add(new THREE.AmbientLight(0xffffff, 0.7));
const sun = new THREE.DirectionalLight(0xffffff, 1.2);
sun.position.set(2, -3, 5);
scene.add(sun);
// A grid of 1 m cells in the map's x–y plane, 40 m across, one segment per cell edge
// (some software renderers drop a whole line that passes behind the camera).
const gridLines = [];
for (let k = -20; k <= 20; k++) {
  for (let j = -20; j < 20; j++) {
    gridLines.push(new THREE.Vector3(k, j, 0), new THREE.Vector3(k, j + 1, 0));
    gridLines.push(new THREE.Vector3(j, k, 0), new THREE.Vector3(j + 1, k, 0));
  }
}
scene.add(new THREE.LineSegments(
  new THREE.BufferGeometry().setFromPoints(gridLines),
  new THREE.LineBasicMaterial({ color: 0x4a6a8a }),
));
scene.add(new THREE.AxesHelper(1));

function resize() {
  const { clientWidth: w, clientHeight: h } = view;
  renderer.setSize(w, h);
  camera.aspect = w / Math.max(h, 1);
  camera.updateProjectionMatrix();
}
window.addEventListener('resize', resize);

// --- the replica and its instances ---------------------------------------------------

const replica = new Map(); // "x,y,z" → { x, y, z, p, v, s }
let chosen = null;
let version = 0;
let resolution = 0.05;
let lastUpdate = null;
let dirty = false;
let framed = false;
let mesh = null;
let drawn = []; // instance index → voxel

function apply(delta) {
  if (delta.reset) replica.clear();
  resolution = delta.resolution_m || resolution;
  const c = delta.voxels;
  for (let i = 0; i < c.probability.length; i++) {
    const x = c.xyz_m[3 * i], y = c.xyz_m[3 * i + 1], z = c.xyz_m[3 * i + 2];
    const key = `${x},${y},${z}`;
    // A voxel a navigation correction left without data is unobserved again.
    if (c.observed && c.observed[i] === false) replica.delete(key);
    else replica.set(key, { x, y, z, p: c.probability[i], v: c.variance[i], s: c.state[i] });
  }
  version = delta.map_version;
  lastUpdate = performance.now();
  dirty = true;
}

function ensureMesh(count) {
  if (mesh && count <= mesh.instanceMatrix.count && mesh.userData.resolution === resolution) return;
  if (mesh) {
    scene.remove(mesh);
    mesh.geometry.dispose();
    mesh.material.dispose();
    mesh.dispose();
  }
  const edge = resolution * 0.95;
  mesh = new THREE.InstancedMesh(
    new THREE.BoxGeometry(edge, edge, edge),
    new THREE.MeshLambertMaterial(),
    Math.max(1024, 2 * count),
  );
  mesh.userData.resolution = resolution;
  mesh.instanceMatrix.setUsage(THREE.DynamicDrawUsage);
  mesh.count = 0;
  scene.add(mesh);
}

const colour = new THREE.Color();
// OctoMap's height map: the hue runs through the spectrum with height.
function paint(voxel, mode, zRange, maxVariance) {
  if (mode === 'probability') {
    colour.setHSL(0.66 * (1 - Math.min(1, Math.max(0, (voxel.p - 0.5) * 2))), 1, 0.5);
  } else if (mode === 'variance') {
    const t = maxVariance > 0 && Number.isFinite(voxel.v) ? voxel.v / maxVariance : 0;
    colour.setHSL(0.33 - 0.33 * t, 1, 0.25 + 0.35 * t);
  } else {
    const t = zRange[1] > zRange[0] ? (voxel.z - zRange[0]) / (zRange[1] - zRange[0]) : 0;
    colour.setHSL(0.8 * (1 - t), 1, 0.5);
  }
  return colour;
}

// Past this many voxels they are drawn as points a voxel wide, not cubes: twelve
// triangles a voxel is more than a software renderer (or a laptop) keeps interactive.
const CUBES_AT_MOST = 4000;
const points = new THREE.Points(
  new THREE.BufferGeometry(),
  new THREE.PointsMaterial({ size: 0.05, sizeAttenuation: true, vertexColors: true }),
);
points.visible = false;
scene.add(points);

const matrix = new THREE.Matrix4();
function redraw() {
  const show = { occupied: true, free: $('show-free').checked, unknown: $('show-unknown').checked };
  drawn = [];
  let zRange = [Infinity, -Infinity];
  let maxVariance = 0;
  for (const voxel of replica.values()) {
    if (!show[voxel.s]) continue;
    drawn.push(voxel);
    zRange = [Math.min(zRange[0], voxel.z), Math.max(zRange[1], voxel.z)];
    if (Number.isFinite(voxel.v)) maxVariance = Math.max(maxVariance, voxel.v);
  }
  const mode = $('colour').value;
  const asCubes = drawn.length <= CUBES_AT_MOST;
  ensureMesh(asCubes ? drawn.length : 0);
  const positions = asCubes ? null : new Float32Array(3 * drawn.length);
  const colours = asCubes ? null : new Float32Array(3 * drawn.length);
  drawn.forEach((voxel, i) => {
    const c = paint(voxel, mode, zRange, maxVariance);
    if (asCubes) {
      matrix.makeTranslation(voxel.x, voxel.y, voxel.z);
      mesh.setMatrixAt(i, matrix);
      mesh.setColorAt(i, c);
    } else {
      positions.set([voxel.x, voxel.y, voxel.z], 3 * i);
      colours.set([c.r, c.g, c.b], 3 * i);
    }
  });
  mesh.count = asCubes ? drawn.length : 0;
  mesh.instanceMatrix.needsUpdate = true;
  if (mesh.instanceColor) mesh.instanceColor.needsUpdate = true;
  mesh.computeBoundingSphere();
  points.visible = !asCubes;
  points.geometry.dispose();
  points.geometry = new THREE.BufferGeometry();
  if (!asCubes) {
    points.geometry.setAttribute('position', new THREE.BufferAttribute(positions, 3));
    points.geometry.setAttribute('color', new THREE.BufferAttribute(colours, 3));
    points.material.size = resolution;
  }
  view.dataset.voxels = String(drawn.length);
  view.dataset.drawnAs = asCubes ? 'cubes' : 'points';
  view.dataset.mapVersion = String(version);
  if (!framed && drawn.length > 0) frame(zRange);
}

// Points the camera at the map the first time there is one.
function frame(zRange) {
  framed = true;
  const box = new THREE.Box3();
  for (const v of drawn) box.expandByPoint(new THREE.Vector3(v.x, v.y, v.z));
  const centre = box.getCenter(new THREE.Vector3());
  const size = Math.max(box.getSize(new THREE.Vector3()).length(), 1);
  controls.target.copy(centre);
  camera.position.set(centre.x - size, centre.y - size, centre.z + 0.8 * size + (zRange[1] - zRange[0]));
  controls.update();
}

// --- vehicles: path, pose, sonar fans, camera frustum ----------------------------------

const PATH_COLOURS = [0xffffff, 0xff66cc, 0x66ff99, 0xffcc33];
const vehicles = new Map(); // id → { path: THREE.Line, body: THREE.Group }
const vehicleLayer = new THREE.Group();
scene.add(vehicleLayer);

function placed(object, t) {
  object.position.set(t.xyz[0], t.xyz[1], t.xyz[2]);
  object.quaternion.set(t.wxyz[1], t.wxyz[2], t.wxyz[3], t.wxyz[0]);
  return object;
}

// The vehicle frame's axes, each sonar's fan in its own x–y plane (x forward, the
// aperture across it, from its minimum to its maximum range), and the camera's frustum
// (its image corners' rays, to 0.6 m).
function rigDrawing(rig) {
  const body = new THREE.Group();
  body.add(new THREE.AxesHelper(0.25));
  for (const [mount, colour] of [[rig.horizontal, 0x33ccff], [rig.vertical, 0xffaa33]]) {
    const a = THREE.MathUtils.degToRad(mount.horizontal_aperture_deg);
    const fan = new THREE.Mesh(
      new THREE.RingGeometry(mount.min_range_m, mount.max_range_m, 32, 1, -a / 2, a),
      new THREE.MeshBasicMaterial({ color: colour, transparent: true, opacity: 0.06, side: THREE.DoubleSide, depthWrite: false }),
    );
    body.add(placed(fan, mount.t_vehicle_sonar));
  }
  if (rig.camera && rig.camera.corner_rays.length === 4) {
    const far = rig.camera.corner_rays.map((r) => new THREE.Vector3(...r).normalize().multiplyScalar(0.6));
    const o = new THREE.Vector3();
    const lines = [o, far[0], o, far[1], o, far[2], o, far[3], far[0], far[1], far[1], far[2], far[2], far[3], far[3], far[0]];
    const frustum = new THREE.LineSegments(
      new THREE.BufferGeometry().setFromPoints(lines),
      new THREE.LineBasicMaterial({ color: 0xeeeeaa }),
    );
    body.add(placed(frustum, rig.camera.t_vehicle_camera));
  }
  return body;
}

function showVehicle(vehicle) {
  let drawn = vehicles.get(vehicle.vehicle_id);
  if (!drawn) {
    const colour = PATH_COLOURS[vehicles.size % PATH_COLOURS.length];
    drawn = {
      path: new THREE.Line(new THREE.BufferGeometry(), new THREE.LineBasicMaterial({ color: colour })),
      body: rigDrawing(vehicle.rig),
    };
    vehicleLayer.add(drawn.path, drawn.body);
    vehicles.set(vehicle.vehicle_id, drawn);
  }
  drawn.path.geometry.dispose();
  drawn.path.geometry = new THREE.BufferGeometry();
  drawn.path.geometry.setAttribute('position', new THREE.Float32BufferAttribute(vehicle.keyframes.xyz_m, 3));
  drawn.body.visible = vehicle.pose !== null;
  if (vehicle.pose) placed(drawn.body, vehicle.pose);
}

function clearVehicles() {
  for (const { path, body } of vehicles.values()) {
    vehicleLayer.remove(path, body);
    path.geometry.dispose();
  }
  vehicles.clear();
}

async function pollVehicles(session) {
  const id = session.session_id;
  let points = 0;
  for (const v of session.vehicles) {
    const vehicle = await api(`/v1/sessions/${encodeURIComponent(id)}/vehicles/${encodeURIComponent(v.vehicle_id)}/path`);
    if (chosen !== id) return;
    showVehicle(vehicle);
    points += vehicle.keyframes.stamp_s.length;
  }
  view.dataset.vehicles = String(vehicles.size);
  view.dataset.pathPoints = String(points);
}

for (const id of ['colour', 'show-free', 'show-unknown']) $(id).addEventListener('change', () => (dirty = true));

// --- one session: the map once, then the push channel ---------------------------------

let events = null;
async function choose(id) {
  if (events) events.close();
  events = null;
  chosen = id;
  replica.clear();
  version = 0;
  framed = false;
  dirty = true;
  clearVehicles();
  $('info').textContent = 'click a voxel';
  delete $('info').dataset.probability;
  history.replaceState(null, '', id ? `?session=${encodeURIComponent(id)}` : location.pathname);
  renderSessions();
  if (!id) return;
  try {
    const everything = { min: [-1e6, -1e6, -1e6], max: [1e6, 1e6, 1e6], states: ['occupied', 'free', 'unknown'] };
    const map = await api(`/v1/sessions/${encodeURIComponent(id)}/box`, everything);
    const statistics = await api(`/v1/sessions/${encodeURIComponent(id)}/statistics`);
    if (chosen !== id) return;
    const xyz = map.voxels.flatMap((v) => v.centre);
    apply({
      map_version: map.map_version,
      reset: true,
      resolution_m: statistics.resolution_m,
      voxels: {
        xyz_m: xyz,
        probability: map.voxels.map((v) => v.probability),
        variance: map.voxels.map((v) => v.variance),
        state: map.voxels.map((v) => v.state),
      },
    });
    const token = tokenInput.value ? `&access_token=${encodeURIComponent(tokenInput.value)}` : '';
    events = new EventSource(`/v1/sessions/${encodeURIComponent(id)}/watch?from_version=${map.map_version}${token}`);
    events.onmessage = (e) => apply(JSON.parse(e.data));
    events.onopen = () => showError('');
    events.onerror = () => showError('push channel interrupted; reconnecting');
  } catch (e) {
    showError(`${id}: ${e.message}`);
  }
}

// --- the session list ------------------------------------------------------------------

let sessions = [];
let ingest = { at: performance.now(), received: new Map(), rate: 0 };
function renderSessions() {
  const rows = sessions.map((s) => {
    const sum = (f) => s.vehicles.reduce((a, v) => a + v[f], 0);
    const tr = document.createElement('tr');
    tr.className = `session${s.session_id === chosen ? ' chosen' : ''}`;
    tr.dataset.session = s.session_id;
    const stats = s.statistics || {};
    const cells = [s.session_id, s.method, s.vehicles.length, sum('keyframes'), stats.occupied ?? '', sum('queue_depth'), s.state];
    cells.forEach((text, column) => {
      const td = document.createElement('td');
      td.textContent = String(text);
      td.title = String(text); // the whole of a long id, which the cell cuts with an ellipsis
      if (column >= 2 && column <= 5) td.className = 'count';
      tr.append(td);
    });
    tr.onclick = () => choose(s.session_id);
    return tr;
  });
  $('sessions').replaceChildren(...rows);
}

async function pollSessions() {
  try {
    sessions = (await api('/v1/sessions')).sessions;
    const now = performance.now();
    const current = sessions.find((s) => s.session_id === chosen);
    if (current) {
      const received = current.vehicles.reduce((a, v) => a + v.received, 0);
      const before = ingest.received.get(chosen);
      if (before !== undefined) ingest.rate = ((received - before) * 1000) / (now - ingest.at);
      ingest.received.set(chosen, received);
      await pollVehicles(current);
    }
    ingest.at = now;
    renderSessions();
    if (chosen === null && sessions.length > 0) {
      const asked = new URLSearchParams(location.search).get('session');
      await choose(sessions.some((s) => s.session_id === asked) ? asked : sessions[0].session_id);
    }
  } catch (e) {
    showError(`sessions: ${e.message}`);
  }
}

tokenInput.addEventListener('change', () => {
  localStorage.setItem('seamap-token', tokenInput.value);
  chosen = null;
  pollSessions();
});

// --- a click on a voxel: the point query ------------------------------------------------

const raycaster = new THREE.Raycaster();
renderer.domElement.addEventListener('click', async (event) => {
  if (!chosen || drawn.length === 0) return;
  const rect = renderer.domElement.getBoundingClientRect();
  const pointer = new THREE.Vector2(
    ((event.clientX - rect.left) / rect.width) * 2 - 1,
    -((event.clientY - rect.top) / rect.height) * 2 + 1,
  );
  raycaster.setFromCamera(pointer, camera);
  raycaster.params.Points.threshold = resolution / 2;
  const hit = points.visible ? raycaster.intersectObject(points)[0] : raycaster.intersectObject(mesh)[0];
  const index = hit && (points.visible ? hit.index : hit.instanceId);
  if (index === undefined || index === null) return;
  const voxel = drawn[index];
  try {
    const answer = await api(`/v1/sessions/${encodeURIComponent(chosen)}/occupancy`, { points: [[voxel.x, voxel.y, voxel.z]] });
    const e = answer.estimates[0];
    const key = [voxel.x, voxel.y, voxel.z].map((c) => Math.floor(c / resolution));
    $('info').textContent =
      `key        ${key.join(', ')}\ncentre     ${[voxel.x, voxel.y, voxel.z].map((c) => c.toFixed(3)).join(', ')} m\n` +
      `probability ${e.probability.toFixed(4)}\nvariance   ${e.variance === null ? 'n/a' : e.variance.toExponential(3)}\n` +
      `state      ${e.state}\nmap version ${answer.map_version}`;
    $('info').dataset.centre = JSON.stringify([voxel.x, voxel.y, voxel.z]);
    $('info').dataset.probability = String(e.probability);
  } catch (e) {
    showError(`point query: ${e.message}`);
  }
});

// For scripts that click a voxel: the voxels drawn, and where a map point is on the
// screen, in page pixels.
window.seamapViewer = {
  drawnVoxels() {
    return drawn.map(({ x, y, z }) => ({ x, y, z }));
  },
  screenPosition(x, y, z) {
    const p = new THREE.Vector3(x, y, z).project(camera);
    const rect = renderer.domElement.getBoundingClientRect();
    return { x: rect.left + ((p.x + 1) / 2) * rect.width, y: rect.top + ((1 - p.y) / 2) * rect.height };
  },
};

// --- the frame loop and the status bar ---------------------------------------------------

let frames = 0;
let fpsSince = performance.now();
function animate() {
  requestAnimationFrame(animate);
  if (dirty) {
    dirty = false;
    redraw();
  }
  controls.update();
  renderer.render(scene, camera);
  frames++;
}

function status() {
  const now = performance.now();
  const fps = (frames * 1000) / (now - fpsSince);
  frames = 0;
  fpsSince = now;
  view.dataset.fps = fps.toFixed(1);
  const current = sessions.find((s) => s.session_id === chosen);
  const rejected = current ? current.vehicles.reduce((a, v) => a + v.rejected, 0) : 0;
  const age = lastUpdate === null ? 'never' : `${((now - lastUpdate) / 1000).toFixed(1)} s ago`;
  $('status').textContent = chosen
    ? `${chosen}: map version ${version}, updated ${age}, ${mesh ? mesh.count : 0} voxels drawn, ` +
      `ingest ${ingest.rate.toFixed(0)} items/s, ${rejected} rejected, ${fps.toFixed(0)} frames/s`
    : 'no session chosen';
  $('scale').textContent = `grid: 1 m cells · view ${camera.position.distanceTo(controls.target).toFixed(1)} m from its centre`;
}

resize();
animate();
setInterval(status, 1000);
setInterval(pollSessions, 2000);
pollSessions();
