// Tandem operator interface (docs/interface.md): the live 3-D view, the mode menu and the
// plots on a desktop; in a WebXR headset the same scene over the real one, the menu as a panel
// in the world (controller trigger), and the viewer pose streamed as the head input.
import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';

const PROTOCOL_VERSION = 1;
const HEAD_MIN_INTERVAL_MS = 1000 / 100; // stay under the server's head rate limit

// ---------------------------------------------------------------- connection
const params = new URLSearchParams(location.search);
const token = params.get('token');
const ui = {
  connection: document.getElementById('connection'),
  message: document.getElementById('message'),
  status: document.getElementById('status'),
  warnings: document.getElementById('warnings'),
  xr: document.getElementById('xr'),
};
// What the tests and the console read: the server's latest messages.
const tandem = (window.tandem = { state: null, welcome: null, acks: [], errors: [], xr: null, send, sceneBackground: () => scene.background });
let ws = null;
let nextId = 1;

function send(msg) {
  if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify(msg));
}

function connect() {
  ws = new WebSocket(`${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws`);
  ws.onopen = () => send(token ? { type: 'hello', version: PROTOCOL_VERSION, token } : { type: 'hello', version: PROTOCOL_VERSION });
  ws.onmessage = (ev) => {
    let msg;
    try { msg = JSON.parse(ev.data); } catch { return; }
    if (msg.type === 'state') onState(msg);
    else if (msg.type === 'welcome') onWelcome(msg);
    else if (msg.type === 'ack') { tandem.acks.push(msg); highlight(msg.applied.mode, msg.applied.theta_d_deg); say(`applied: ${msg.applied.mode}, θd ${msg.applied.theta_d_deg}°`); release(); }
    else if (msg.type === 'error') { tandem.errors.push(msg); say(`refused (${msg.code}): ${msg.message}`); release(); }
    else if (msg.type === 'calibration_ack') say(`calibration point ${msg.points}${msg.rms_m != null ? `, fit rms ${(msg.rms_m * 1000).toFixed(1)} mm` : ''}`);
  };
  ws.onclose = () => {
    ui.connection.textContent = 'disconnected — retrying';
    ui.connection.className = 'badge down';
    setTimeout(connect, 1000);
  };
}

function onWelcome(msg) {
  tandem.welcome = msg;
  ui.connection.textContent = msg.can_control ? `connected (${msg.session})` : `view-only (${msg.session}): open the URL with the token to control`;
  ui.connection.className = msg.can_control ? 'badge ok' : 'badge viewonly';
}

function say(text) { ui.message.textContent = text; }

function command(choice) { send({ type: 'command', id: nextId++, ...choice }); }

document.querySelectorAll('[data-mode]').forEach((b) => b.addEventListener('click', () => command({ mode: b.dataset.mode })));
document.querySelectorAll('[data-theta]').forEach((b) => b.addEventListener('click', () => command({ theta_d_deg: Number(b.dataset.theta) })));

// ---------------------------------------------------------------- scene
// Which WebGL implementation draws: a software one (SwiftShader, llvmpipe: no GPU) fills every
// pixel on the CPU, and while it draws a frame the browser shows nothing new (a clicked button
// included). There the view is drawn without multisampling, at half a pixel per CSS pixel
// (`?view_scale=` to change it), with Lambert instead of physically based shading, and less
// often (the loop below): docs/interface.md, "Without a GPU".
function probeGl() {
  try {
    const gl = document.createElement('canvas').getContext('webgl2') ?? document.createElement('canvas').getContext('webgl');
    if (!gl) return { name: 'none', software: true };
    const info = gl.getExtension('WEBGL_debug_renderer_info');
    const name = String(gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
    gl.getExtension('WEBGL_lose_context')?.loseContext();
    return { name, software: /swiftshader|llvmpipe|softpipe|software/i.test(name) };
  } catch { return { name: 'unknown', software: true }; }
}
const gpu = (tandem.gpu = probeGl());
const container = document.getElementById('view');
const renderer = new THREE.WebGLRenderer({ antialias: !gpu.software, alpha: true });
const viewScale = Number(new URLSearchParams(location.search).get('view_scale')) || (gpu.software ? 0.5 : Math.min(window.devicePixelRatio, 2));
renderer.setPixelRatio(Math.min(Math.max(viewScale, 0.1), 2));
container.appendChild(renderer.domElement);
const scene = new THREE.Scene();
const background = new THREE.Color(0x20242b);
scene.background = background;
const camera = new THREE.PerspectiveCamera(50, 1, 0.02, 50);
camera.position.set(2.6, 1.6, 1.6);
const orbit = new OrbitControls(camera, renderer.domElement);
orbit.target.set(0, 0.4, 0);
scene.add(new THREE.HemisphereLight(0xffffff, 0x404050, 2.2));
const sun = new THREE.DirectionalLight(0xffffff, 1.5);
sun.position.set(2, 4, 3);
scene.add(sun);

// The robot world W (z up) inside the three.js scene (y up): on a desktop a fixed rotation; in
// XR the inverse of the headset calibration (reference space → W) sent by the server.
const world = new THREE.Group();
const desktopWorld = new THREE.Matrix4().makeRotationX(-Math.PI / 2);
world.matrixAutoUpdate = false;
world.matrix.copy(desktopWorld);
scene.add(world);
const grid = new THREE.GridHelper(4, 16, 0x556070, 0x39404c);
grid.rotation.x = Math.PI / 2;
world.add(grid);

const mat = (color, extra = {}) => (gpu.software
  ? new THREE.MeshLambertMaterial({ color, ...extra })
  : new THREE.MeshStandardMaterial({ color, roughness: 0.6, metalness: 0.1, ...extra }));
const materials = {
  robot: mat(0xf08a24),
  operator: mat(0x6fa8dc, { transparent: true, opacity: 0.85 }),
  obstacle: mat(0x8e9aaf, { transparent: true, opacity: 0.7 }),
  target: mat(0x00e0a0, { emissive: 0x007050 }),
  head: mat(0xffe066, { emissive: 0x665500 }),
};
const Y = new THREE.Vector3(0, 1, 0);
const v3 = (a) => new THREE.Vector3(a[0], a[1], a[2]);

// A pool of meshes drawn from the solids of each snapshot.
class SolidPool {
  constructor(material) { this.material = material; this.meshes = []; this.group = new THREE.Group(); world.add(this.group); }
  update(solids) {
    solids.forEach((s, i) => {
      const key = s.kind === 'capsule' ? `c${s.r.toFixed(3)}:${v3(s.a).distanceTo(v3(s.b)).toFixed(3)}` : `b${s.half.map((h) => h.toFixed(3)).join(',')}`;
      let m = this.meshes[i];
      if (!m || m.userData.key !== key) {
        if (m) { this.group.remove(m); m.geometry.dispose(); }
        const g = s.kind === 'capsule'
          ? new THREE.CapsuleGeometry(Math.max(s.r, 1e-3), v3(s.a).distanceTo(v3(s.b)), 6, 16)
          : new THREE.BoxGeometry(2 * s.half[0], 2 * s.half[1], 2 * s.half[2]);
        m = new THREE.Mesh(g, this.material);
        m.userData.key = key;
        this.meshes[i] = m;
        this.group.add(m);
      }
      m.visible = true;
      if (s.kind === 'capsule') {
        const a = v3(s.a), b = v3(s.b);
        m.position.copy(a).add(b).multiplyScalar(0.5);
        const dir = b.clone().sub(a);
        if (dir.lengthSq() > 1e-12) m.quaternion.setFromUnitVectors(Y, dir.normalize());
      } else {
        const r = s.rotation;
        const basis = new THREE.Matrix4().set(r[0], r[1], r[2], 0, r[3], r[4], r[5], 0, r[6], r[7], r[8], 0, 0, 0, 0, 1);
        m.quaternion.setFromRotationMatrix(basis);
        m.position.copy(v3(s.center));
      }
    });
    for (let i = solids.length; i < this.meshes.length; i++) this.meshes[i].visible = false;
  }
}
const robot = new SolidPool(materials.robot);
const operator = new SolidPool(materials.operator);
const obstacles = new SolidPool(materials.obstacle);

function line(color, n) {
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(new Float32Array(3 * n), 3));
  const l = new THREE.Line(g, new THREE.LineBasicMaterial({ color }));
  l.frustumCulled = false;
  world.add(l);
  return l;
}
function setLine(l, points) {
  const a = l.geometry.attributes.position;
  const n = Math.min(points.length, a.count);
  for (let i = 0; i < n; i++) a.setXYZ(i, points[i][0], points[i][1], points[i][2]);
  a.needsUpdate = true;
  l.geometry.setDrawRange(0, n);
  l.visible = n > 1;
}
const circlePath = line(0x00e0a0, 64);
const plannedPath = line(0xffffff, 32);
const sightLine = line(0xffe066, 2);
const target = new THREE.Mesh(new THREE.SphereGeometry(0.025, 16, 12), materials.target);
world.add(target);
const headMarker = new THREE.Mesh(new THREE.SphereGeometry(0.04, 16, 12), materials.head);
world.add(headMarker);
const limitSphere = new THREE.Mesh(new THREE.SphereGeometry(1, 32, 16), new THREE.MeshBasicMaterial({ color: 0x7fb2ff, wireframe: true, transparent: true, opacity: 0.12 }));
world.add(limitSphere);
const ssmSphere = new THREE.Mesh(new THREE.SphereGeometry(1, 24, 12), new THREE.MeshBasicMaterial({ color: 0x33cc66, transparent: true, opacity: 0.06, depthWrite: false }));
world.add(ssmSphere);
const repulsion = new THREE.ArrowHelper(new THREE.Vector3(1, 0, 0), new THREE.Vector3(), 0.1, 0xff3355);
world.add(repulsion);

// Control points (coloured by risk) and the segment to each one's nearest obstacle point.
// The spheres are one instanced mesh: one draw call for all of them (a software renderer pays
// per draw call).
const MAX_CP = 32;
const cpSpheres = new THREE.InstancedMesh(new THREE.SphereGeometry(1, 12, 8), new THREE.MeshBasicMaterial({ transparent: true, opacity: 0.5 }), MAX_CP);
cpSpheres.count = 0;
cpSpheres.frustumCulled = false;
world.add(cpSpheres);
const cpPose = new THREE.Matrix4(), cpColour = new THREE.Color();
const nearestLines = new THREE.LineSegments(new THREE.BufferGeometry(), new THREE.LineBasicMaterial({ color: 0xff8080 }));
nearestLines.geometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(6 * MAX_CP), 3));
nearestLines.frustumCulled = false;
world.add(nearestLines);
const riskColor = (f, out = new THREE.Color()) => out.setRGB(0.2 + 0.8 * f, 0.85 * (1 - f) + 0.1, 0.25);

// Depth points coloured by risk.
const MAX_POINTS = 20000;
const cloud = new THREE.Points(new THREE.BufferGeometry(), new THREE.PointsMaterial({ size: 0.012, vertexColors: true }));
cloud.geometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(3 * MAX_POINTS), 3));
cloud.geometry.setAttribute('color', new THREE.BufferAttribute(new Float32Array(3 * MAX_POINTS), 3));
cloud.frustumCulled = false;
world.add(cloud);

function updateScene(s) {
  robot.update(s.robot);
  // In XR the operator is the person wearing the headset: their simulated body is not drawn.
  operator.group.visible = !renderer.xr.isPresenting;
  operator.update(s.operator);
  obstacles.update(s.obstacles);
  target.position.copy(v3(s.target));
  setLine(circlePath, s.mode === 'circle' || s.requested_mode === 'circle' ? s.circle : []);
  setLine(plannedPath, s.planned);
  headMarker.visible = !!s.head_raw && !(renderer.xr.isPresenting);
  if (s.head_raw) {
    headMarker.position.copy(v3(s.head_raw));
    const end = v3(s.head_raw).add(v3(s.line_of_sight).multiplyScalar(0.4));
    setLine(sightLine, [s.head_raw, [end.x, end.y, end.z]]);
  } else setLine(sightLine, []);
  limitSphere.position.copy(v3(s.sphere.center));
  limitSphere.scale.setScalar(s.sphere.radius);
  const sp = Math.max(s.ssm_protective_distance, 1e-3);
  ssmSphere.position.copy(v3(s.ee_position));
  ssmSphere.scale.setScalar(sp);
  ssmSphere.material.color.set(s.ssm_margin == null || s.ssm_margin > 0 ? 0x33cc66 : 0xff3344);
  const rep = v3(s.ee_repulsion);
  const len = rep.length();
  repulsion.visible = len > 1e-4;
  if (repulsion.visible) { repulsion.position.copy(v3(s.ee_position)); repulsion.setDirection(rep.normalize()); repulsion.setLength(0.05 + len * 0.5); }
  const seg = nearestLines.geometry.attributes.position;
  let k = 0;
  const cps = s.control_points.slice(0, MAX_CP);
  cps.forEach((c, i) => {
    const r = Math.max(c.r, 0.01);
    cpSpheres.setMatrixAt(i, cpPose.makeScale(r, r, r).setPosition(c.p[0], c.p[1], c.p[2]));
    cpSpheres.setColorAt(i, riskColor(s.risk[i] ?? 0, cpColour));
    const nearest = s.nearest[i];
    if (nearest) { seg.setXYZ(2 * k, ...c.p); seg.setXYZ(2 * k + 1, ...nearest); k++; }
  });
  cpSpheres.count = cps.length;
  cpSpheres.instanceMatrix.needsUpdate = true;
  if (cpSpheres.instanceColor) cpSpheres.instanceColor.needsUpdate = true;
  seg.needsUpdate = true;
  nearestLines.geometry.setDrawRange(0, 2 * k);
  const pts = s.depth_points, n = Math.min(pts.length / 4, MAX_POINTS);
  const pos = cloud.geometry.attributes.position, col = cloud.geometry.attributes.color, c = new THREE.Color();
  for (let i = 0; i < n; i++) {
    pos.setXYZ(i, pts[4 * i], pts[4 * i + 1], pts[4 * i + 2]);
    riskColor(pts[4 * i + 3], c);
    col.setXYZ(i, c.r, c.g, c.b);
  }
  pos.needsUpdate = col.needsUpdate = true;
  cloud.geometry.setDrawRange(0, n);
  if (renderer.xr.isPresenting) setWorldFromCalibration(s.calibration);
}

function setWorldFromCalibration(cal) {
  const r = cal.rotation, t = cal.translation;
  const xToW = new THREE.Matrix4().set(r[0], r[1], r[2], t[0], r[3], r[4], r[5], t[1], r[6], r[7], r[8], t[2], 0, 0, 0, 1);
  world.matrix.copy(xToW.invert());
  world.matrixWorldNeedsUpdate = true;
}

// ---------------------------------------------------------------- panel and plots
const plots = ['position', 'pointing', 'reaction'].map((name) => ({ name, canvas: document.getElementById(`plot-${name}`), data: [] }));
const fmt = (x, d = 3) => (x == null ? '—' : Number(x).toFixed(d));

// The menu's highlighted choice: from every snapshot, and at once from the ack of this page's
// own command (before the next snapshot).
function highlight(mode, theta) {
  document.querySelectorAll('[data-mode]').forEach((b) => b.classList.toggle('active', b.dataset.mode === mode));
  document.querySelectorAll('[data-theta]').forEach((b) => b.classList.toggle('active', Number(b.dataset.theta) === theta));
}

function onState(s) {
  tandem.state = s;
  highlight(s.requested_mode, s.theta_d_deg);
  const canControl = !!tandem.welcome?.can_control;
  document.querySelectorAll('[data-mode],[data-theta]').forEach((b) => { b.disabled = !canControl; });
  const rows = [
    ['time', `${fmt(s.t, 2)} s`], ['mode', s.mode === s.requested_mode ? s.mode : `${s.mode} (chosen: ${s.requested_mode})`],
    ['θd', `${s.theta_d_deg}°`], ['head', `${s.head_status} (${s.head_source})`],
    ['position error', `${fmt(s.position_error_norm)} m`], ['pointing θ', `${fmt(s.theta == null ? null : (s.theta * 180) / Math.PI, 1)}°`],
    ['reaction', `${fmt(s.ee_reaction)} m/s`], ['min clearance', s.min_clearance == null ? 'nothing within ρ' : `${fmt(s.min_clearance)} m`],
    ['SSM margin', s.ssm_margin == null ? 'clear' : `${fmt(s.ssm_margin)} m`], ['deadline misses', s.deadline_misses],
    ['status', s.conditions.join(', ') || 'ok'],
  ];
  if (s.robot_link) {
    // The robot link's live figures (e.g. KUKA FRI): quality, latency, jitter, misses.
    const v = Object.fromEntries(s.robot_link.values);
    rows.push([`${s.robot_link.name} link`, `${v.phase ?? ''} · KRC ${v.krc_state ?? '-'}/${v.krc_quality ?? '-'}`]);
    rows.push(['link latency', `${v.latency_mean_us ?? '-'} µs mean, ${v.latency_max_us ?? '-'} µs max, jitter ${v.jitter_us ?? '-'} µs`]);
    rows.push(['link misses', `lost ${v.lost ?? '-'}, late ${v.late_answers ?? '-'}, held ${v.held_cycles ?? '-'}`]);
  }
  ui.status.innerHTML = rows.map(([k, v]) => `<dt>${k}</dt><dd>${v}</dd>`).join('');
  const names = { stale_tracker: 'stale tracker (head input)', stale_camera: 'stale camera (depth)', deadline_misses: 'control deadline misses', session_stopped: `session stopped: ${s.session_error}`, robot_link: `robot link degraded: ${s.robot_link?.summary ?? ''}` };
  ui.warnings.innerHTML = s.warnings.map((w) => `<li>${names[w] ?? w}</li>`).join('');
  const values = [s.position_error_norm, s.pointing_error, s.ee_reaction];
  plots.forEach((p, i) => {
    p.data.push([s.t, values[i]]);
    while (p.data.length && (p.data[0][0] < s.t - 10 || p.data[0][0] > s.t)) p.data.shift();
  });
  // The scene follows the latest snapshot when a frame is drawn (the loop below), not every
  // snapshot: between two drawings only the last one counts.
  sceneState = s;
  xrMenu?.highlight(s);
  dirty = true;
}
let sceneState = null;
function draw() {
  if (sceneState) { updateScene(sceneState); sceneState = null; }
  renderer.render(scene, camera);
}

function drawPlots() {
  for (const p of plots) {
    const g = p.canvas.getContext('2d'), w = p.canvas.width, h = p.canvas.height;
    g.clearRect(0, 0, w, h);
    g.fillStyle = '#9aa4b2'; g.font = '10px sans-serif'; g.fillText(p.canvas.dataset.label, 4, 11);
    const vals = p.data.map((d) => d[1]).filter((v) => v != null);
    if (!vals.length) continue;
    let lo = Math.min(0, ...vals), hi = Math.max(...vals);
    if (hi - lo < 1e-6) hi = lo + 1e-6;
    const t1 = p.data[p.data.length - 1][0], t0 = t1 - 10;
    g.fillText(hi.toPrecision(2), w - 36, 11);
    g.strokeStyle = '#7fb2ff'; g.beginPath();
    let started = false;
    for (const [t, v] of p.data) {
      if (v == null) { started = false; continue; }
      const x = ((t - t0) / 10) * w, y = h - 4 - ((v - lo) / (hi - lo)) * (h - 18);
      if (started) g.lineTo(x, y); else { g.moveTo(x, y); started = true; }
    }
    g.stroke();
  }
}

// ---------------------------------------------------------------- mixed reality
// The menu as a panel in the reference space, in front of and below the operator's eyes.
class XrMenu {
  constructor() {
    this.group = new THREE.Group();
    this.group.position.set(-0.25, 1.25, -0.5);
    this.buttons = [];
    const items = [
      ['follow', { mode: 'follow' }], ['circle', { mode: 'circle' }], ['stop', { mode: 'stop' }],
      ['5°', { theta_d_deg: 5 }], ['90°', { theta_d_deg: 90 }],
    ];
    items.forEach(([label, choice], i) => {
      const canvas = document.createElement('canvas');
      canvas.width = 256; canvas.height = 96;
      const tex = new THREE.CanvasTexture(canvas);
      const m = new THREE.Mesh(new THREE.PlaneGeometry(0.14, 0.055), new THREE.MeshBasicMaterial({ map: tex, transparent: true }));
      const row = i < 3 ? 0 : 1, col = i < 3 ? i : i - 3;
      m.position.set(col * 0.155, -row * 0.07, 0);
      m.userData = { label, choice, canvas, tex, active: null };
      this.group.add(m);
      this.buttons.push(m);
      this.paint(m, false);
    });
    // A status line above the buttons: mode, head input, warnings.
    const canvas = document.createElement('canvas');
    canvas.width = 512; canvas.height = 64;
    this.status = new THREE.Mesh(new THREE.PlaneGeometry(0.45, 0.056), new THREE.MeshBasicMaterial({ map: new THREE.CanvasTexture(canvas), transparent: true }));
    this.status.position.set(0.155, 0.07, 0);
    this.status.userData = { canvas, text: null };
    this.group.add(this.status);
    scene.add(this.group);
    this.group.visible = false;
  }
  showStatus(s) {
    const warn = s.warnings.filter((w) => w !== 'deadline_misses');
    const text = `${s.mode}${s.mode !== s.requested_mode ? ` (chosen ${s.requested_mode})` : ''} · head ${s.head_status}${warn.length ? ` · ${warn.join(', ')}` : ''}`;
    const u = this.status.userData;
    if (u.text === text) return;
    u.text = text;
    const g = u.canvas.getContext('2d');
    g.clearRect(0, 0, 512, 64);
    g.fillStyle = warn.length ? 'rgba(120, 60, 0, 0.85)' : 'rgba(20, 24, 30, 0.8)';
    g.fillRect(0, 0, 512, 64);
    g.fillStyle = '#ffffff'; g.font = '28px sans-serif'; g.textBaseline = 'middle';
    g.fillText(text, 12, 33, 488);
    this.status.material.map.needsUpdate = true;
  }
  paint(m, active) {
    if (m.userData.active === active) return;
    m.userData.active = active;
    const g = m.userData.canvas.getContext('2d');
    g.fillStyle = active ? '#2f7de1' : '#2a2f38'; g.fillRect(0, 0, 256, 96);
    g.strokeStyle = active ? '#ffffff' : '#7a8494'; g.lineWidth = 6; g.strokeRect(3, 3, 250, 90);
    g.fillStyle = '#ffffff'; g.font = 'bold 44px sans-serif'; g.textAlign = 'center'; g.textBaseline = 'middle';
    g.fillText(m.userData.label, 128, 50);
    m.userData.tex.needsUpdate = true;
  }
  highlight(s) {
    this.showStatus(s);
    for (const m of this.buttons) {
      const c = m.userData.choice;
      this.paint(m, c.mode ? c.mode === s.requested_mode : c.theta_d_deg === s.theta_d_deg);
    }
  }
  // Where a button is (reference space), for the tests.
  buttonPosition(label) {
    const m = this.buttons.find((b) => b.userData.label === label);
    if (!m) return null;
    this.group.updateMatrixWorld(true);
    const p = new THREE.Vector3().setFromMatrixPosition(m.matrixWorld);
    return [p.x, p.y, p.z];
  }
  pick(controller) {
    controller.updateMatrixWorld(true);
    const origin = new THREE.Vector3().setFromMatrixPosition(controller.matrixWorld);
    const dir = new THREE.Vector3(0, 0, -1).applyQuaternion(new THREE.Quaternion().setFromRotationMatrix(controller.matrixWorld));
    const hit = new THREE.Raycaster(origin, dir).intersectObjects(this.buttons, false)[0];
    return hit?.object ?? null;
  }
}
let xrMenu = null;
let xrSession = null;
let lastHeadSent = -Infinity;

function setupControllers() {
  for (let i = 0; i < 2; i++) {
    const c = renderer.xr.getController(i);
    const ray = new THREE.Line(new THREE.BufferGeometry().setFromPoints([new THREE.Vector3(), new THREE.Vector3(0, 0, -1)]), new THREE.LineBasicMaterial({ color: 0xffffff }));
    ray.scale.z = 0.6;
    c.add(ray);
    c.addEventListener('select', () => {
      const b = xrMenu?.pick(c);
      if (b) command(b.userData.choice);
    });
    // Calibration: with the controller's tip on the robot's tool tip, squeeze (docs/interface.md).
    c.addEventListener('squeeze', () => {
      c.updateMatrixWorld(true);
      const p = new THREE.Vector3().setFromMatrixPosition(c.matrixWorld);
      send({ type: 'calibration_point', position: [p.x, p.y, p.z] });
    });
    scene.add(c);
  }
}

async function offerXr() {
  if (!navigator.xr) return;
  let mode = null;
  for (const m of ['immersive-ar', 'immersive-vr']) {
    try { if (await navigator.xr.isSessionSupported(m)) { mode = m; break; } } catch { /* not offered */ }
  }
  if (!mode) return;
  ui.xr.hidden = false;
  ui.xr.textContent = mode === 'immersive-ar' ? 'Enter mixed reality (AR)' : 'Enter VR';
  ui.xr.onclick = async () => {
    if (xrSession) { await xrSession.end(); return; }
    const session = await navigator.xr.requestSession(mode, { requiredFeatures: ['local-floor'] });
    xrSession = session;
    tandem.xr = { mode, presenting: true, blend: session.environmentBlendMode };
    renderer.xr.enabled = true;
    // `?xr_scale=0.5` renders at a fraction of the headset's resolution (slow devices).
    const scale = Number(params.get('xr_scale'));
    if (scale > 0 && scale <= 1) renderer.xr.setFramebufferScaleFactor(scale);
    renderer.xr.setReferenceSpaceType('local-floor');
    await renderer.xr.setSession(session);
    // Passthrough: the augmented objects over the real scene (no background drawn).
    if (mode === 'immersive-ar') scene.background = null;
    if (!xrMenu) { xrMenu = new XrMenu(); setupControllers(); window.tandem.xrMenu = xrMenu; }
    xrMenu.group.visible = true;
    if (tandem.state) { xrMenu.highlight(tandem.state); setWorldFromCalibration(tandem.state.calibration); }
    ui.xr.textContent = 'Leave mixed reality';
    session.addEventListener('end', () => {
      send({ type: 'head_release' });
      xrSession = null;
      tandem.xr = { mode, presenting: false };
      xrMenu.group.visible = false;
      scene.background = background;
      world.matrix.copy(desktopWorld);
      renderer.xr.enabled = false;
      ui.xr.textContent = mode === 'immersive-ar' ? 'Enter mixed reality (AR)' : 'Enter VR';
      resize();
    });
  };
}

// Streams the viewer pose of each XR frame as the head input (throttled to the rate limit).
function streamHead(time, frame) {
  if (tandem.xr) tandem.xr.frames = (tandem.xr.frames ?? 0) + 1;
  const ref = renderer.xr.getReferenceSpace();
  const pose = ref && frame.getViewerPose(ref);
  if (!pose || time - lastHeadSent < HEAD_MIN_INTERVAL_MS) return;
  lastHeadSent = time;
  const p = pose.transform.position, q = pose.transform.orientation;
  send({ type: 'head', t_ms: performance.now(), position: [p.x, p.y, p.z], orientation: [q.x, q.y, q.z, q.w] });
}

// ---------------------------------------------------------------- loop
function resize() {
  if (renderer.xr.isPresenting) return;
  const w = container.clientWidth || 1, h = container.clientHeight || 1;
  renderer.setSize(w, h, false);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
}
window.addEventListener('resize', () => { resize(); dirty = true; });
resize();
let lastPlot = 0;
// On a desktop, a frame is drawn only when something changed (a snapshot, the camera), and no
// sooner than `gap` ms after the last one. While a frame is being drawn the browser shows
// nothing new, so a click that lands in a drawing waits for the rest of it: on average
// share × cost / 2, where cost is what a drawing costs (how much later the animation frame
// after a drawing comes than one after no drawing, smoothed) and share = cost / gap the part of
// the page's time spent drawing. The gap keeps that average wait within WAIT_MS (share at most
// one half), and at most MAX_GAP_MS, so the view still moves where drawing is very slow. A GPU
// draws in a fraction of a frame (no gap); a software renderer can take over 100 ms. And where
// drawing is slow, a press on the panel holds drawing back until the server's answer is shown
// (at most HOLD_MS), so that no new frame of the view is in the way of the one that shows it.
// In XR every frame is drawn.
const WAIT_MS = 10, MAX_GAP_MS = 1000;
const drawGap = (cost) => Math.min(Math.max(2 * cost, (cost * cost) / (2 * WAIT_MS)), MAX_GAP_MS);
const HOLD_MS = 150, SLOW_MS = 8;
let holdUntil = 0;
// A pointer over the panel is about to press it: where drawing is slow, the view is drawn only
// every PANEL_GAP_MS meanwhile, so that a press rarely lands in a drawing.
const PANEL_GAP_MS = 3000;
let overPanel = false;
document.getElementById('panel')?.addEventListener('pointerenter', () => { overPanel = true; });
document.getElementById('panel')?.addEventListener('pointerleave', () => { overPanel = false; });
document.getElementById('panel')?.addEventListener('pointerdown', () => {
  if (view.costMs > SLOW_MS) holdUntil = performance.now() + HOLD_MS;
}, true);
// The answer to this page's command is in the page: two frames to show it, then draw again.
const release = () => { holdUntil = Math.min(holdUntil, performance.now() + 34); };
const smooth = (avg, x) => 0.8 * avg + 0.2 * x;
let dirty = true;
let lastRender = -Infinity, prevFrame = null, prevDrew = false, idleMs = 1000 / 60, costMs = 0;
const view = (tandem.view = { renders: 0, costMs: 0, gapMs: 0 });
orbit.addEventListener('change', () => { dirty = true; });
renderer.setAnimationLoop((time, frame) => {
  const now = performance.now();
  if (prevFrame !== null) {
    const dt = Math.min(now - prevFrame, 1000);
    if (prevDrew) costMs = smooth(costMs, Math.max(0, dt - idleMs));
    else idleMs = smooth(idleMs, dt);
    view.costMs = costMs;
    view.gapMs = drawGap(costMs);
  }
  prevFrame = now;
  prevDrew = false;
  if (frame) {
    streamHead(time, frame);
    draw();
  } else {
    orbit.update();
    const gap = overPanel && view.costMs > SLOW_MS ? Math.max(view.gapMs, PANEL_GAP_MS) : view.gapMs;
    if (dirty && now - lastRender >= gap && now >= holdUntil) {
      draw();
      lastRender = now;
      prevDrew = true;
      dirty = false;
      view.renders++;
    }
  }
  if (time - lastPlot > 100) { lastPlot = time; drawPlots(); }
});
connect();
offerXr();
