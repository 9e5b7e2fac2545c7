// star view: the panels of scene.json (skinned GLBs, per-frame penetration masks and
// self-contact marks, Pen %),
// played in step on one frame counter. Units in the GLBs are metres, Y up, facing +Z.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';

// The colours of `star render` (render/raster.py), given in sRGB.
const BASE = new THREE.Color().setRGB(0.70, 0.73, 0.78, THREE.SRGBColorSpace);
const RED = new THREE.Color().setRGB(0.90, 0.08, 0.08, THREE.SRGBColorSpace);
const KEPT = new THREE.Color().setRGB(0.16, 0.66, 0.27, THREE.SRGBColorSpace);
const LOST = new THREE.Color().setRGB(0.98, 0.56, 0.05, THREE.SRGBColorSpace);
const PLOT_COLOURS = ['#333333', '#1f77b4', '#2ca02c', '#9467bd', '#ff7f0e', '#8c564b'];

const $ = (id) => document.getElementById(id);
const canvas = $('view');
const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio);
const scene = new THREE.Scene();
scene.background = new THREE.Color().setRGB(0.96, 0.96, 0.96, THREE.SRGBColorSpace);
const camera = new THREE.PerspectiveCamera(30, 1, 0.01, 100);
scene.add(camera);
scene.add(new THREE.HemisphereLight(0xffffff, 0x888888, 1.6));
const headlight = new THREE.DirectionalLight(0xffffff, 1.4);
headlight.position.set(0, 0, 1);
camera.add(headlight);
const controls = new OrbitControls(camera, canvas);

const state = {
  frame: 0, playing: true, time: 0, speed: 1, penetration: true, contacts: true, panels: [],
};

function bit(bytes, rowStart, vertex) {
  return (bytes[rowStart + (vertex >> 3)] >> (vertex & 7)) & 1;  // numpy packbits, "little"
}

function paint(panel) {
  const colours = panel.colours.array, overlay = panel.overlayColours.array;
  const row = state.frame * panel.rowBytes;
  const marks = 2 * row;  // a frame's kept bits, then its lost bits (render/viewer.py)
  for (let v = 0; v < panel.numVertices; v++) {
    const red = state.penetration && bit(panel.mask, row, v);
    const lost = state.contacts && bit(panel.contacts, marks + panel.rowBytes, v);
    const kept = state.contacts && bit(panel.contacts, marks, v);
    const c = red ? RED : lost ? LOST : kept ? KEPT : BASE;
    colours[3 * v] = c.r; colours[3 * v + 1] = c.g; colours[3 * v + 2] = c.b;
    overlay[4 * v + 3] = red ? 1 : 0;
  }
  panel.colours.needsUpdate = true;
  panel.overlayColours.needsUpdate = true;
}

function showFrame(frame) {
  state.frame = frame;
  for (const panel of state.panels) {
    panel.mixer.setTime(frame / data.fps);
    paint(panel);
  }
  $('scrub').value = String(frame);
  const pens = state.panels.map((p) => `${p.label} ${(100 * p.pen[frame]).toFixed(1)} %`);
  $('frame').textContent = `frame ${frame}`;
  $('legend').innerHTML = state.panels.map((p, k) =>
    `<span style="color:${PLOT_COLOURS[k % PLOT_COLOURS.length]}">&#9632; ${pens[k]}</span>`).join('');
  drawPlot();
}

function drawPlot() {
  const plot = $('plot');
  const w = plot.clientWidth, h = plot.clientHeight;
  if (plot.width !== w || plot.height !== h) { plot.width = w; plot.height = h; }
  const g = plot.getContext('2d');
  g.clearRect(0, 0, w, h);
  const top = Math.max(0.01, ...state.panels.flatMap((p) => p.pen));
  const x = (t) => 40 + (w - 50) * t / Math.max(1, data.numFrames - 1);
  const y = (pen) => h - 18 - (h - 28) * pen / top;
  g.fillStyle = '#666'; g.font = '11px sans-serif';
  g.fillText(`${(100 * top).toFixed(0)} %`, 2, y(top) + 4);
  g.fillText('0 %', 2, y(0) + 4);
  g.fillText('Pen per frame', 44, h - 4);
  state.panels.forEach((p, k) => {
    g.strokeStyle = PLOT_COLOURS[k % PLOT_COLOURS.length];
    g.beginPath();
    p.pen.forEach((pen, t) => (t ? g.lineTo(x(t), y(pen)) : g.moveTo(x(t), y(pen))));
    g.stroke();
  });
  g.strokeStyle = '#000';
  g.beginPath(); g.moveTo(x(state.frame), 4); g.lineTo(x(state.frame), h - 16); g.stroke();
}

function layout() {
  // Each panel's whole path (every vertex of every frame) side by side, or all overlaid.
  const side = $('layout').value === 'side';
  const size = (p, axis) => p.bounds[1][axis] - p.bounds[0][axis];
  const spacing = 1.2 * Math.max(...state.panels.map((p) => size(p, 0)));
  state.panels.forEach((p, k) => {
    const centre = (p.bounds[0][0] + p.bounds[1][0]) / 2;
    p.root.position.x = (side ? (k - (state.panels.length - 1) / 2) * spacing : 0) - centre;
  });
  const z = [Math.min(...state.panels.map((p) => p.bounds[0][2])),
             Math.max(...state.panels.map((p) => p.bounds[1][2]))];
  const height = Math.max(...state.panels.map((p) => p.bounds[1][1]));
  const width = side ? spacing * state.panels.length : spacing;
  const fit = Math.max(height, width / camera.aspect) / 2;
  const distance = 1.1 * fit / Math.tan(THREE.MathUtils.degToRad(camera.fov / 2)) + z[1] - z[0];
  controls.target.set(0, height / 2, (z[0] + z[1]) / 2);
  camera.position.set(0, height / 2 + 0.25 * distance, z[1] + distance);
  controls.update();
  // A 0.5 m floor grid that stays in front of the camera: SwiftShader (Chromium's WebGL on
  // a CPU) drops lines with an end behind the camera.
  const reach = Math.min(10, 0.9 * (camera.position.z - controls.target.z));
  const half = Math.max(0.5, Math.floor(reach / 0.5) * 0.5);
  if (grid) scene.remove(grid);
  grid = new THREE.GridHelper(2 * half, 4 * half, 0x999999, 0xbbbbbb);
  grid.position.z = controls.target.z;
  scene.add(grid);
}

function setXray(on) {
  for (const p of state.panels) {
    p.material.transparent = on;
    p.material.opacity = on ? 0.35 : 1;
    p.material.depthWrite = !on;
    p.material.needsUpdate = true;
  }
}

function resize() {
  const w = canvas.clientWidth, h = canvas.clientHeight;
  renderer.setSize(w, h, false);
  camera.aspect = w / h;
  camera.updateProjectionMatrix();
  drawPlot();
}

async function loadPanel(entry, loader) {
  const bytes = (file) => fetch(file).then((r) => {
    if (!r.ok) throw new Error(`${file}: HTTP ${r.status}`);
    return r.arrayBuffer();
  });
  const [gltf, maskBytes, contactBytes] = await Promise.all([
    loader.loadAsync(entry.glb), bytes(entry.mask), bytes(entry.contacts),
  ]);
  const root = gltf.scene;
  let mesh = null;
  root.traverse((o) => { if (o.isSkinnedMesh) mesh = o; });
  if (!mesh) throw new Error(`${entry.glb}: no skinned mesh`);
  const material = new THREE.MeshLambertMaterial({ vertexColors: true, flatShading: true });
  mesh.material = material;
  mesh.frustumCulled = false;  // the bounding box is the bind pose's, not the animated one
  const colours = new THREE.BufferAttribute(new Float32Array(3 * entry.num_vertices), 3);
  mesh.geometry.setAttribute('color', colours);
  // As in `star render`: red also where the body hides it (a hand inside the belly), drawn
  // a second time over everything at 70 % opacity; other vertices have alpha 0 (discarded).
  const overlayGeometry = new THREE.BufferGeometry();
  for (const [name, attribute] of Object.entries(mesh.geometry.attributes)) {
    if (name !== 'color') overlayGeometry.setAttribute(name, attribute);
  }
  overlayGeometry.setIndex(mesh.geometry.index);
  const overlayColours = new THREE.BufferAttribute(new Float32Array(4 * entry.num_vertices), 4);
  for (let v = 0; v < entry.num_vertices; v++) {
    overlayColours.array.set([RED.r, RED.g, RED.b, 0], 4 * v);
  }
  overlayGeometry.setAttribute('color', overlayColours);
  const overlay = new THREE.SkinnedMesh(overlayGeometry, new THREE.MeshBasicMaterial({
    vertexColors: true, transparent: true, opacity: 0.7, alphaTest: 0.5, depthTest: false,
  }));
  overlay.bind(mesh.skeleton, mesh.bindMatrix);
  overlay.frustumCulled = false;
  overlay.renderOrder = 1;
  mesh.parent.add(overlay);
  const mixer = new THREE.AnimationMixer(root);
  mixer.clipAction(gltf.animations[0]).play();
  const skeleton = new THREE.SkeletonHelper(root);
  skeleton.visible = false;
  scene.add(root, skeleton);
  return {
    label: entry.label, pen: entry.pen, numVertices: entry.num_vertices,
    rowBytes: Math.ceil(entry.num_vertices / 8), mask: new Uint8Array(maskBytes),
    contacts: new Uint8Array(contactBytes),
    root, mesh, material, colours, overlayColours, mixer, skeleton, bounds: entry.bounds_m,
  };
}

let data = null;
let grid = null;
let lastMs = performance.now();

function tick() {
  const now = performance.now();
  const dt = (now - lastMs) / 1000;
  lastMs = now;
  if (state.playing && data.numFrames > 1) {
    state.time += dt * state.speed;
    const frame = Math.floor(state.time * data.fps) % data.numFrames;
    if (frame !== state.frame) showFrame(frame);
  }
  renderer.render(scene, camera);
}

async function main() {
  data = await fetch('scene.json').then((r) => r.json());
  data.numFrames = data.num_frames;
  const loader = new GLTFLoader();
  state.panels = await Promise.all(data.panels.map((entry) => loadPanel(entry, loader)));
  $('scrub').max = String(data.numFrames - 1);
  $('scrub').addEventListener('input', (e) => {
    state.playing = false; $('play').textContent = 'Play';
    showFrame(Number(e.target.value));
    state.time = state.frame / data.fps;
  });
  $('play').addEventListener('click', () => {
    state.playing = !state.playing;
    $('play').textContent = state.playing ? 'Pause' : 'Play';
    state.time = state.frame / data.fps;
  });
  $('speed').addEventListener('change', (e) => { state.speed = Number(e.target.value); });
  $('penetration').addEventListener('change', (e) => {
    state.penetration = e.target.checked; showFrame(state.frame);
  });
  $('contacts').addEventListener('change', (e) => {
    state.contacts = e.target.checked; showFrame(state.frame);
  });
  $('xray').addEventListener('change', (e) => setXray(e.target.checked));
  $('skeleton').addEventListener('change', (e) => {
    for (const p of state.panels) p.skeleton.visible = e.target.checked;
  });
  $('layout').addEventListener('change', layout);
  window.addEventListener('resize', resize);
  resize();
  layout();
  showFrame(0);
  renderer.setAnimationLoop(tick);
  // For scripted use (and the browser test): the frame counter and a settled render.
  window.starViewer = { showFrame, state, render: () => renderer.render(scene, camera) };
  document.body.dataset.ready = '1';
}

main().catch((err) => {
  $('error').textContent = `star view: ${err.message}`;
  console.error(err);
});
