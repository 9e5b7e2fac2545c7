// Checks written GLB files the way users open them: the Khronos glTF validator (errors,
// warnings) and three.js's GLTFLoader (bones, skinned meshes, materials, clips).
//   npm install gltf-validator@2.0.0-dev.3.10 three@0.187.0
//   node scripts/glb_check.mjs out.glb [more.glb ...]
// Node has no DOM, so images decode to 1x1 stand-ins; geometry, skins and clips are checked.
import fs from 'fs';
import validator from 'gltf-validator';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';

globalThis.self = globalThis;
globalThis.createImageBitmap = async () => ({ width: 1, height: 1, close() {} });
let failed = false;
for (const file of process.argv.slice(2)) {
  const data = fs.readFileSync(file);
  const report = await validator.validateBytes(new Uint8Array(data), { maxIssues: 0 });
  const buffer = data.buffer.slice(data.byteOffset, data.byteOffset + data.byteLength);
  const gltf = await new Promise((ok, fail) => new GLTFLoader().parse(buffer, '', ok, fail));
  const bones = new Set();
  const materials = new Set();
  let skinned = 0;
  gltf.scene.traverse((o) => {
    if (o.isBone) bones.add(o.name);
    if (o.isSkinnedMesh) {
      skinned += 1;
      o.skeleton.bones.forEach((b) => bones.add(b.name));
      [].concat(o.material).forEach((m) => materials.add(m.name));
    }
  });
  failed ||= report.issues.numErrors > 0;
  console.log(JSON.stringify({
    file, errors: report.issues.numErrors, warnings: report.issues.numWarnings,
    bones: bones.size, skinnedMeshes: skinned, materials: [...materials],
    clips: gltf.animations.map((a) => `${a.name} (${a.tracks.length} tracks)`),
  }));
}
process.exit(failed ? 1 : 0);
